"""Training cache: route files converted once into the model's inputs at a config's
resolution, so that reading a training sample is a memory copy.

One cache entry per (route file content, config shape), a folder of uncompressed ``.npy``
arrays read through ``numpy`` memory maps::

    CACHE/<route sha256[:20]>-<config key>/
        images.npy   (M, 4, 3, S, S) uint8  crop + resize of trainer.training.observation.resize_images
        depth.npy    (M, 4, F, F)    int8   depth-bin labels (-1 = none), depth_bins
        seg.npy      (M, n, n)       uint8  BEV class labels, bev_target
        tokens.npy   (M, 14)         int64  [BOS, acc, steer, gear] x 4 + [EOS]
        motion.npy   (M, 3)          f32    ego motion [speed km/h, acc_x, acc_y]
        target.npy   (M, 3)          f32    target slot in the ego frame (before jitter)
        intrinsics.npy (4, 3, 3) f32 (after crop + resize), extrinsics.npy (4, 4, 4) f32
        meta.json    source path, frames, build time, format version

int16 depth where a config has more than 127 bins. M is the number of sample frames of
the route (``trainer.training.data.sample_frames``). Target
jitter depends on the epoch, so it is applied when a sample is read, exactly as
:class:`trainer.training.data.RouteDataset` applies it: a cached sample equals a freshly read one.

Keys. A route's key is the SHA-256 of the file's bytes (about 0.7 GB/s here). Hashing is
memoised in ``CACHE/digests.json`` by (path, size, mtime_ns, inode): a file whose stat is
unchanged is not hashed again; a rewritten file is hashed again, and gets a new entry only
if its bytes changed. The config key hashes the format version and the fields that shape
the arrays (:data:`SHAPE_FIELDS`). An entry for a changed route or config is simply a
different folder; old folders stay until removed (``rm -rf CACHE``).

Verification. Every entry's ``meta.json`` records each array file's size and SHA-256 at
build time. When an entry is used, its files must exist with those sizes and with ``.npy``
headers whose shape and dtype give exactly that size (a truncated file, a broken header, a
missing array are caught before anything maps them); the first use in a process also
checks the content against the recorded checksums (random bytes over the middle of an
array). A bad entry is removed and rebuilt from its route file, with one warning line. An
entry built before checksums were recorded is checked for structure and gets its
checksums recorded then.

Kill safety. An entry is written into ``CACHE/.tmp-<name>-<pid>`` and renamed to its final
name only when complete (``os.rename`` of a folder is atomic); a folder with the final
name is therefore always whole. Leftover temporary folders of dead processes are removed
by the next build.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from collector.dataset.routefile import CAMERA_NAMES
from scenarios.tools.cliutil import atomic_write
from trainer.training import tokens as tk
from trainer.training.augment import keep_frames, photometric
from trainer.training.config import ModelConfig
from trainer.training.data import RouteDataset, jitter_target
from trainer.training.observation import (adjust_intrinsics, bev_target, crop_for, depth_bins,
                                 normalise_images, resize_images)

CACHE_VERSION = 1
SHAPE_FIELDS = ("image_crop", "image_size", "feature_stride", "depth_min", "depth_max",
                "depth_step", "bev_size", "bev_res")
ARRAYS = ("images", "depth", "seg", "tokens", "motion", "target")
FILES = (*ARRAYS, "intrinsics", "extrinsics")  # the .npy files of an entry
_VERIFIED: set[str] = set()  # entries whose content this process has checked
CHUNK_FRAMES = 16  # frames converted at once while building


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "e2e-parking" / "train-cache"


def config_key(cfg: ModelConfig, targets: str = "command") -> str:
    shape = {"version": CACHE_VERSION, **{f: getattr(cfg, f) for f in SHAPE_FIELDS}}
    if targets != "command":  # label tokens are other arrays; command keys stay as they were
        shape["targets"] = targets
    if cfg.gear_input:  # a fourth motion column; keys without it stay as they were
        shape["gear_input"] = True
    return hashlib.sha256(json.dumps(shape, sort_keys=True).encode()).hexdigest()[:12]


class DigestMemo:
    """SHA-256 of route files, remembered by (size, mtime_ns, inode) in a JSON file."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.memo = json.loads(path.read_text())
        except (OSError, ValueError):
            self.memo = {}
        self.dirty = False

    def digest(self, route: Path) -> str:
        p = str(Path(route).resolve())
        st = os.stat(p)
        stamp = [st.st_size, st.st_mtime_ns, st.st_ino]
        hit = self.memo.get(p)
        if hit and hit[:3] == stamp:
            return hit[3]
        with open(p, "rb") as f:
            d = hashlib.file_digest(f, "sha256").hexdigest()
        self.memo[p] = [*stamp, d]
        self.dirty = True
        return d

    def save(self) -> None:
        if not self.dirty:
            return
        atomic_write(self.path, json.dumps(self.memo))
        self.dirty = False


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(cache_dir: Path) -> list[Path]:
    """Remove temporary entry folders whose building process is gone."""
    removed = []
    for p in cache_dir.glob(".tmp-*"):
        try:
            pid = int(p.name.rsplit("-", 1)[1])
        except (IndexError, ValueError):
            pid = -1
        if pid != os.getpid() and (pid < 0 or not _pid_alive(pid)):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def build_entry(route: Path, cfg: ModelConfig, final: Path, targets: str = "command") -> int:
    """Convert one route file into the entry folder ``final``; returns its sample count. A
    route whose content does not match its checksum is refused in one line that names it
    (a RouteFileError): the cache never trains on damaged bytes."""
    from collector.dataset.checksum import digest_problem
    from collector.dataset.routefile import RouteFileError

    why = digest_problem(route)
    if why is not None:
        raise RouteFileError(f"training cache: {why}")
    src = RouteDataset([route], cfg, train=False, targets=targets)  # frame table: targets, motion, commands
    meta_route = src.routes[0]
    frames = [t for _, t in src.index]
    m = len(frames)
    tmp = final.parent / f".tmp-{final.name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    t0 = time.perf_counter()
    try:
        with h5py.File(route, "r") as h5:
            s = h5["sensors"]
            h, w = s[CAMERA_NAMES[0]]["rgb"].shape[1:3]
            cr = crop_for(h, w, cfg)
            f = cfg.feature_size
            out = {
                "images": np.lib.format.open_memmap(tmp / "images.npy", "w+", np.uint8,
                                                    (m, len(CAMERA_NAMES), 3, cr.size, cr.size)),
                "depth": np.lib.format.open_memmap(tmp / "depth.npy", "w+",
                                                   np.int8 if cfg.n_depth < 128 else np.int16,
                                                   (m, len(CAMERA_NAMES), f, f)),
                "seg": np.lib.format.open_memmap(tmp / "seg.npy", "w+", np.uint8,
                                                 (m, cfg.bev_size, cfg.bev_size)),
            }
            ncam, k_max = len(CAMERA_NAMES), min(m, CHUNK_FRAMES)
            # camera-major chunk buffers: each camera's frames land in one contiguous block
            rgb = np.empty((ncam, k_max, h, w, 3), np.uint8)
            depth = np.empty((ncam, k_max, h, w), s[CAMERA_NAMES[0]]["depth"].dtype)
            for a in range(0, m, CHUNK_FRAMES):
                b = min(m, a + CHUNK_FRAMES)
                k = b - a
                src_sel = np.s_[frames[a]:frames[b - 1] + 1]  # sample frames are consecutive
                for ci, c in enumerate(CAMERA_NAMES):
                    s[c]["rgb"].read_direct(rgb[ci], src_sel, np.s_[:k])
                    s[c]["depth"].read_direct(depth[ci], src_sel, np.s_[:k])
                out["images"][a:b] = resize_images(rgb[:, :k], cfg)[0].transpose(0, 1).numpy()
                out["depth"][a:b] = depth_bins(depth[:, :k], cfg).swapaxes(0, 1)
                out["seg"][a:b] = bev_target(s["bev"][src_sel], cfg, meta_route.bev_res)
            for arr in out.values():
                arr.flush()
            del out
        cmd = meta_route.commands
        np.save(tmp / "tokens.npy", np.stack([tk.control_sequence(cmd[t:t + tk.N_STEPS])
                                              for t in frames]).reshape(m, tk.SEQ_LEN))
        np.save(tmp / "motion.npy", meta_route.ego_motion[frames].reshape(m, cfg.n_motion))
        np.save(tmp / "target.npy", meta_route.targets[frames].reshape(m, 3))
        np.save(tmp / "intrinsics.npy", adjust_intrinsics(meta_route.intrinsics, cr))
        np.save(tmp / "extrinsics.npy", np.asarray(meta_route.extrinsics, np.float32))
        (tmp / "meta.json").write_text(json.dumps(
            {"version": CACHE_VERSION, "source": str(route), "frames": frames,
             "config": {k: getattr(cfg, k) for k in SHAPE_FIELDS}, "targets": targets,
             "build_s": round(time.perf_counter() - t0, 3), "files": file_records(tmp)}))
        try:
            os.rename(tmp, final)
        except OSError:  # another process finished the same entry first: keep theirs
            if not (final / "meta.json").is_file():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        src.close()
    return m


def file_records(entry: Path) -> dict[str, list]:
    """[size, sha256] of each array file of an entry folder (recorded in meta.json)."""
    out = {}
    for k in FILES:
        with open(entry / f"{k}.npy", "rb") as f:
            out[k] = [os.fstat(f.fileno()).st_size, hashlib.file_digest(f, "sha256").hexdigest()]
    return out


def _npy_problem(path: Path, rows: int | None) -> str | None:
    """Why ``path`` is not a whole .npy file (``rows``: its first dimension), or None."""
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            need = f.tell() + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
            have = os.fstat(f.fileno()).st_size
    except FileNotFoundError:
        return f"{path.name} is missing"
    except (OSError, ValueError, TypeError, SyntaxError) as exc:
        return f"{path.name} has a broken header ({str(exc).splitlines()[0][:80]})"
    if have != need:
        return f"{path.name} holds {have} bytes, its header says {need}"
    if rows is not None and (not shape or shape[0] != rows):
        return f"{path.name} has {shape[0] if shape else 0} rows, not {rows}"
    return None


def entry_problem(entry: Path) -> str | None:
    """Why a cache entry cannot be used as it is, or None: the sizes and headers every
    time, the content checksums on the first use in this process (module docstring)."""
    try:
        meta = json.loads((entry / "meta.json").read_text())
        rows = len(meta["frames"])
        files = meta.get("files")
    except (OSError, ValueError, KeyError, TypeError):
        return "meta.json is unreadable"
    for k in FILES:
        why = _npy_problem(entry / f"{k}.npy", rows if k in ARRAYS else None)
        if why:
            return why
        if files and (entry / f"{k}.npy").stat().st_size != files.get(k, [None])[0]:
            return f"{k}.npy is not the size recorded when it was built"
    if str(entry) in _VERIFIED:
        return None
    have = file_records(entry)
    if not files:  # built before checksums were recorded: record them now
        from scenarios.tools.cliutil import atomic_write

        try:
            atomic_write(entry / "meta.json", json.dumps({**meta, "files": have}))
        except OSError:
            pass
    else:
        for k in FILES:
            if have[k] != list(files.get(k, [])):
                return f"{k}.npy differs from its checksum (the bytes changed after the build)"
    _VERIFIED.add(str(entry))
    return None


def _discard_entry(entry: Path) -> None:
    """Move a bad entry out of the way (one rename: no reader sees half of it), then
    remove it."""
    gone = entry.parent / f".tmp-bad-{entry.name}-{os.getpid()}"
    try:
        os.rename(entry, gone)
    except OSError:
        return
    shutil.rmtree(gone, ignore_errors=True)


def _worker_init() -> None:
    torch.set_num_threads(1)


def ensure_cache(paths: list[Path], cfg: ModelConfig, cache_dir: str | os.PathLike | None = None,
                 log=sys.stderr, workers: int | None = None,
                 targets: str = "command") -> tuple[list[Path], dict]:
    """Entry folders for ``paths`` (in order), building the missing ones, in ``workers``
    processes (default: one per core, at most 8; the HDF5 decompression dominates).

    Returns (entries, stats) with stats: built (routes), frames (sample frames built),
    seconds, frames_per_s."""
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache_dir.mkdir(parents=True, exist_ok=True)
    clean_stale(cache_dir)
    memo = DigestMemo(cache_dir / "digests.json")
    ckey = config_key(cfg, targets)
    entries, todo = [], []
    for p in paths:
        e = cache_dir / f"{memo.digest(p)[:20]}-{ckey}"
        entries.append(e)
        if e.is_dir() and e not in [t[1] for t in todo]:
            why = entry_problem(e)
            if why:
                if log is not None:
                    log.write(f"training cache: warning: the entry of {p} is damaged ({why}); "
                              "rebuilding it\n")
                _discard_entry(e)
        if not (e / "meta.json").is_file() and e not in [t[1] for t in todo]:
            todo.append((Path(p), e))
    memo.save()
    n_workers = min(len(todo), workers if workers is not None else min(8, os.cpu_count() or 1))
    t0, frames = time.perf_counter(), 0
    tty = log is not None and log.isatty()

    def progress(k: int) -> None:
        if tty:
            rate = frames / max(1e-9, time.perf_counter() - t0)
            log.write(f"\rtraining cache: built {k}/{len(todo)} routes, {frames} frames, "
                      f"{rate:.0f} frames/s")
            log.flush()

    if n_workers <= 1:
        for k, (p, e) in enumerate(todo):
            frames += build_entry(p, cfg, e, targets)
            progress(k + 1)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(n_workers, mp_context=mp.get_context("fork"),
                                 initializer=_worker_init) as pool:
            futures = [pool.submit(build_entry, p, cfg, e, targets) for p, e in todo]
            for k, fut in enumerate(as_completed(futures)):
                frames += fut.result()
                progress(k + 1)
    _VERIFIED.update(str(e) for _, e in todo)  # just built and checksummed
    if todo and log is not None:
        dt = time.perf_counter() - t0
        log.write(f"{chr(13) if tty else ''}training cache: built {len(todo)} of {len(paths)} "
                  f"routes ({frames} sample frames) in {dt:.1f} s, {frames / dt:.0f} frames/s, "
                  f"{n_workers} process{'es' if n_workers > 1 else ''}, in {cache_dir}\n")
    dt = time.perf_counter() - t0
    return entries, {"built": len(todo), "frames": frames, "seconds": dt,
                     "frames_per_s": frames / dt if dt > 0 else float("nan")}


class CachedDataset(Dataset):
    """The samples of :class:`trainer.training.data.RouteDataset`, read from cache entries.

    Same index order, same (index, epoch) indexing, same tensors (dtype and value)."""

    def __init__(self, paths: list[Path], cfg: ModelConfig, train: bool = True, seed: int = 0,
                 cache_dir: str | os.PathLike | None = None, log=sys.stderr,
                 build_workers: int | None = None, targets: str = "command",
                 augment: float = 0.0, hold_keep: int = -1):
        self.cfg, self.train, self.seed = cfg, train, seed
        self.augment = augment if train else 0.0
        self.entries, self.build_stats = ensure_cache(paths, cfg, cache_dir, log, build_workers,
                                                      targets)
        self.small: list[dict[str, np.ndarray]] = []
        self.index: list[tuple[int, int]] = []
        for r, e in enumerate(self.entries):
            d = {k: np.load(e / f"{k}.npy") for k in ("tokens", "motion", "target")}
            d["intrinsics"] = torch.from_numpy(np.load(e / "intrinsics.npy"))
            d["extrinsics"] = torch.from_numpy(np.load(e / "extrinsics.npy"))
            self.small.append(d)
            frames = range(len(d["tokens"]))
            if train:
                frames = keep_frames(frames, d["motion"][:, 0], hold_keep)
            self.index += [(r, j) for j in frames]
        self._maps: dict[int, dict[str, np.ndarray]] = {}
        self._pid = None

    def __len__(self) -> int:
        return len(self.index)

    def _map(self, r: int) -> dict[str, np.ndarray]:
        if self._pid != os.getpid():
            self._maps, self._pid = {}, os.getpid()
        m = self._maps.get(r)
        if m is None:
            m = self._maps[r] = {k: np.load(self.entries[r] / f"{k}.npy", mmap_mode="r")
                                 for k in ("images", "depth", "seg")}
        return m

    def __getitem__(self, item) -> dict[str, torch.Tensor]:
        i, epoch = item if isinstance(item, tuple) else (item, 0)
        r, j = self.index[i]
        m, small = self._map(r), self.small[r]
        target = jitter_target(small["target"][j], self.cfg, self.seed, epoch, i) \
            if self.train else small["target"][j].copy()
        images = torch.from_numpy(np.array(m["images"][j]))
        if self.augment:
            images = photometric(images, self.augment, self.seed, epoch, i)
        return {"images": normalise_images(images),
                "intrinsics": small["intrinsics"], "extrinsics": small["extrinsics"],
                "target": torch.from_numpy(target),
                "ego_motion": torch.from_numpy(small["motion"][j].copy()),
                "depth": torch.from_numpy(m["depth"][j].astype(np.int64)),
                "seg": torch.from_numpy(m["seg"][j].astype(np.int64)),
                "control_seq": torch.from_numpy(small["tokens"][j].copy())}

    def close(self) -> None:
        self._maps = {}

