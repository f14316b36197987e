"""``parking-data export-lerobot DATASET OUT``: route files -> a LeRobot v3.0 dataset.

One episode per route at the routes' 10 frames/s (docs/interop.md has the layout, the
features and the lines that load it). The layout, as LeRobot's v3.0 readers expect it::

    OUT/meta/info.json                       codebase_version "v3.0", fps, features, splits
    OUT/meta/stats.json                      per feature: min, max, mean, std, count
    OUT/meta/tasks.parquet                   one row per task text: task (the index), task_index
    OUT/meta/episodes/chunk-000/file-000.parquet   one row per episode (below)
    OUT/data/chunk-CCC/file-FFF.parquet      the frames of one episode
    OUT/videos/observation.images.<camera>/chunk-CCC/file-FFF.mp4   one stream per camera
    OUT/README.md                            the dataset card (the Hub's YAML header)

Each episode has its own data file and its own four video files (file index = episode
index modulo 1000, chunk index = episode index // 1000): an episode's files are written
alone, under a temporary name, and renamed when whole, so an interrupted export resumes
where it stopped and ``--workers N`` export routes side by side. The metadata files under
``meta/`` and the card are written once every episode is there.

``OUT/.parking-export/`` keeps the export's plan (the routes in episode order and the
options) and one record per finished episode (its stats and metadata): a rerun with the
same selection resumes from them; a folder that holds anything else is refused.

The optional packages (pyarrow, av) are imported here only, inside the functions that
need them: without them the command says what to install and exits 2.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from collector.dataset.routefile import (CAMERA_NAMES, DRIVER_CODES, STATUS_COMPLETE,
                                         STATUS_DRIVE_ONLY, RouteFile, RouteFileError,
                                         list_routes)
from scenarios.tools import runfolder
from scenarios.tools.cliutil import atomic_write

CODEBASE_VERSION = "v3.0"
FPS = 10
CHUNKS_SIZE = 1000  # files per chunk folder (LeRobot's default)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
TASKS_PATH = "meta/tasks.parquet"
STATE_DIR = runfolder.EXPORT_PLAN  # the export's state and its folder's marker
PLAN_VERSION = 1
INSTALL_HINT = "pip install -e '.[lerobot]'"
ROBOT_TYPE = "parking_car"
LICENSE = "mit"

# observation.state, component by component (ego frame: x forward, y left, z up)
STATE_NAMES = ("speed_kmh", "accel_x_mps2", "accel_y_mps2", "accel_z_mps2", "gear",
               "target_x_m", "target_y_m", "target_yaw_rad")
ACTION_NAMES = ("throttle", "brake", "steer", "reverse")  # the applied command
DRIVER_NAMES = tuple(sorted(DRIVER_CODES, key=DRIVER_CODES.get))  # code -> name
VIDEO_KEYS = tuple(f"observation.images.{cam}" for cam in CAMERA_NAMES)
PIX_FMTS = ("yuv444p", "yuv420p")
DEFAULT_CRF = 10  # libx264 quality: decoded frames >= 40 dB PSNR on 48 x 36 renders
GOP = 2  # a key frame every 2 frames, as LeRobot encodes (fast random access)
READ_BLOCK = 64  # frames read from the route file at a time
STATS_SAMPLES = 16  # frames per episode the image stats are taken from


class ExportError(RuntimeError):
    """The export cannot go on (one line, user-facing)."""


class MissingDependency(ExportError):
    """An optional package of the ``lerobot`` extra is not installed."""


def require(*modules: str) -> None:
    """Import ``modules`` or raise MissingDependency naming what to install."""
    import importlib

    missing = []
    for m in modules:
        try:
            importlib.import_module(m)
        except ImportError:
            missing.append(m)
    if missing:
        raise MissingDependency(f"needs {', '.join(missing)}, not installed here: "
                                f"{INSTALL_HINT}")


def task_text(route_spec: dict) -> str:
    """The episode's task in words: "reverse into slot 2-2", "drive nose-in into slot
    3-5", "parallel park in bay P-3"."""
    from scenarios.core import lot

    slot = str(route_spec.get("target_slot", "?"))
    manoeuvre = str(route_spec.get("manoeuvre", lot.REVERSE_IN))
    try:
        kind = lot.slot_kind(slot)
    except ValueError:
        kind = lot.PERPENDICULAR
    if kind == lot.PARALLEL:
        return f"parallel park in bay {slot}"
    if manoeuvre == lot.NOSE_IN:
        return f"drive nose-in into slot {slot}"
    return f"reverse into slot {slot}"


@dataclass(frozen=True)
class ExportOptions:
    split: str | None = None  # only this split (the route files' own, as the manifest)
    limit: int | None = None  # at most this many routes (in the plan's order)
    workers: int = 1  # processes exporting routes side by side
    pix_fmt: str = "yuv444p"  # yuv420p: what browsers play (odd sizes padded)
    crf: int = DEFAULT_CRF
    include_failed: bool = False  # also routes a model failed (kept for their labels)
    license: str = LICENSE

    def plan_key(self) -> dict:
        """The options that change what is written (a resume must use the same)."""
        return {"split": self.split, "limit": self.limit, "pix_fmt": self.pix_fmt,
                "crf": self.crf, "include_failed": self.include_failed}


@dataclass
class ExportResult:
    out: Path
    episodes: int = 0  # in the export (done now or before)
    written: int = 0  # episodes written by this run
    resumed: int = 0  # episodes already there from an earlier run
    frames: int = 0
    skipped: list[tuple[Path, str]] = field(default_factory=list)  # not exported, and why
    failed: list[tuple[Path, str]] = field(default_factory=list)  # broke while exporting
    complete: bool = False  # meta/ and the card are written


# --------------------------------------------------------------------------------------
# the plan: which routes, in which episode order
# --------------------------------------------------------------------------------------
def _route_entry(path: Path, src: Path) -> dict:
    """What the plan keeps of one route (read from its attributes, no frames)."""
    with RouteFile(path) as rf:
        a = rf.attrs
        spec = rf.route_spec
        hw = tuple(rf.camera("front").rgb.shape[1:3]) if rf.has_sensors else None
        agents = rf.agents
        entry = {
            "route_id": str(a["route_id"]), "path": str(path.relative_to(src))
            if path != src else path.name, "split": rf.split, "status": rf.status,
            "n_frames": rf.n_frames, "hz": int(a.get("hz", FPS)), "outcome": rf.outcome,
            "image_hw": list(hw) if hw else None, "task": task_text(spec),
            "preset": str(a.get("preset", "")), "seed": int(spec.get("seed", -1)),
            "slot": str(spec.get("target_slot", "")),
            "manoeuvre": str(spec.get("manoeuvre", "reverse-in")),
            "weather": int(spec.get("weather", 0)), "condition": rf.condition,
            "agents": len(agents), "agents_json": json.dumps(agents),
            "driver": str(a.get("driver", "")),
            "driver_name": str(a.get("driver_name") or a.get("driver", "")),
            "sensor_profile": str(a.get("sensor_profile", "full")),
            "start": str(spec.get("start", "")), "noise": str(a.get("noise", "")),
        }
    from scenarios.core.lot import slot_kind

    try:
        entry["kind"] = f"{slot_kind(entry['slot'])} {entry['manoeuvre']}"
    except ValueError:
        entry["kind"] = entry["manoeuvre"]
    return entry


def plan_export(src: str | os.PathLike, opts: ExportOptions) -> tuple[list[dict],
                                                                       list[tuple[Path, str]]]:
    """(episodes in order, skipped routes with why). Episodes: the train routes then the
    val ones (each by route id), so that each split is one range of episode indices;
    every entry has ``episode_index`` and ``from_index`` (its first frame's global
    index). Skipped: unreadable files, drive-only routes (no sensors yet), failed
    routes (unless ``include_failed``), other splits, a camera size or frame rate other
    than the export's, routes past ``limit``."""
    src = Path(src)
    bad: list = []
    paths = [src] if src.is_file() else list_routes(src, include_drive_only=True,
                                                    unreadable=bad)
    skipped: list[tuple[Path, str]] = [(Path(p), f"unreadable: {why}") for p, why in bad]
    entries = []
    base = src.parent if src.is_file() else src
    for p in paths:
        try:
            e = _route_entry(Path(p), base)
        except (RouteFileError, OSError, KeyError, ValueError) as exc:
            skipped.append((Path(p), f"unreadable: {exc}"))
            continue
        if e["status"] == STATUS_DRIVE_ONLY or e["image_hw"] is None:
            skipped.append((Path(p), "drive-only: its sensors are not rendered yet "
                                     "(parking-data render, or the collector's render workers)"))
        elif e["status"] != STATUS_COMPLETE:
            skipped.append((Path(p), f"status {e['status']}"))
        elif e["outcome"] != "TSR" and not opts.include_failed:
            skipped.append((Path(p), f"failed {e['outcome']}, kept for its labels "
                                     "(--include-failed exports it)"))
        elif opts.split and e["split"] != opts.split:
            continue  # not asked for: not a skip
        elif e["hz"] != FPS:
            skipped.append((Path(p), f"recorded at {e['hz']} Hz, the export is {FPS} fps"))
        else:
            entries.append(e)
    order = {"train": 0, "val": 1}
    entries.sort(key=lambda e: (order.get(e["split"], 2), e["split"], e["route_id"]))
    if opts.limit is not None:
        entries = entries[:opts.limit]
    if entries:  # one camera size per export (one feature shape)
        hw = entries[0]["image_hw"]
        keep = []
        for e in entries:
            if e["image_hw"] != hw:
                skipped.append((base / e["path"], f"cameras {e['image_hw'][1]}x"
                                f"{e['image_hw'][0]}, the export's are {hw[1]}x{hw[0]} "
                                "(export them into another folder)"))
            else:
                keep.append(e)
        entries = keep
    start = 0
    tasks = sorted({e["task"] for e in entries})
    for i, e in enumerate(entries):
        e["episode_index"] = i
        e["from_index"] = start
        e["task_index"] = tasks.index(e["task"])
        start += e["n_frames"]
    return entries, skipped


def _file_of(ep: int) -> dict[str, int]:
    return {"chunk_index": ep // CHUNKS_SIZE, "file_index": ep % CHUNKS_SIZE}


def data_file(out: Path, ep: int) -> Path:
    return out / DATA_PATH.format(**_file_of(ep))


def video_file(out: Path, ep: int, key: str) -> Path:
    return out / VIDEO_PATH.format(video_key=key, **_file_of(ep))


def _record_path(out: Path, ep: int) -> Path:
    return out / STATE_DIR / "episodes" / f"{ep:06d}.json"


def _prepare_out(out: Path, src: Path, plan: list[dict], opts: ExportOptions) -> None:
    """Refuse a folder that holds something else; write or check the plan."""
    state = out / STATE_DIR / "plan.json"
    doc = {"plan_version": PLAN_VERSION, "source": str(src.resolve()),
           "options": opts.plan_key(),
           "episodes": [{k: e[k] for k in ("route_id", "path", "n_frames")} for e in plan]}
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out} is a file: give a new or empty folder")
    if out.is_dir() and any(out.iterdir()):
        if not state.is_file():
            first = sorted(p.name for p in out.iterdir())[0]
            raise ExportError(f"{out} holds other files ({first}, ...), not an export of "
                              "this command: give a new or empty folder")
        try:
            old = json.loads(state.read_text())
        except (OSError, ValueError):
            raise ExportError(f"{state} is unreadable: delete {out} and export again") from None
        if old.get("episodes") != doc["episodes"] or old.get("options") != doc["options"]:
            n = len(old.get("episodes") or [])
            raise ExportError(f"{out} holds an export of another selection ({n} route(s), "
                              f"options {old.get('options')}): give another folder, or the "
                              "same routes and options to resume it")
        return
    (out / STATE_DIR / "episodes").mkdir(parents=True, exist_ok=True)
    atomic_write(state, json.dumps(doc, indent=1))


def _leftovers(out: Path) -> None:
    """Temporary files of an interrupted run (never read; written again)."""
    for top in ("data", "videos"):
        for p in (out / top).rglob("*.partial") if (out / top).is_dir() else ():
            p.unlink(missing_ok=True)


def _episode_done(out: Path, e: dict) -> dict | None:
    rec = _record_path(out, e["episode_index"])
    if not rec.is_file():
        return None
    try:
        doc = json.loads(rec.read_text())
    except (OSError, ValueError):
        return None
    files = [data_file(out, e["episode_index"])] + [video_file(out, e["episode_index"], k)
                                                    for k in VIDEO_KEYS]
    if doc.get("route_id") != e["route_id"] or not all(f.is_file() for f in files):
        return None
    return doc


# --------------------------------------------------------------------------------------
# one episode
# --------------------------------------------------------------------------------------
def state_vector(fr: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 8) float32 observation.state in STATE_NAMES order."""
    return np.column_stack([fr["speed_kmh"], fr["accel"][:, :3], fr["gear"],
                            fr["target_ego"][:, :3]]).astype(np.float32)


def _num_stats(a: np.ndarray) -> dict[str, Any]:
    """min, max, mean, std, count of a (N, D) or (N,) array, per component; NaN rows
    (unknown labels) left out. Counts are the frames each figure is taken over."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    ok = ~np.isnan(a).any(axis=1)
    v = a[ok]
    if not len(v):
        nan = [math.nan] * a.shape[1]
        return {"min": nan, "max": nan, "mean": nan, "std": nan, "count": [0]}
    return {"min": v.min(0).tolist(), "max": v.max(0).tolist(), "mean": v.mean(0).tolist(),
            "std": v.std(0).tolist(), "count": [int(len(v))]}


def _image_stats(samples: np.ndarray) -> dict[str, Any]:
    """Per-channel stats of (K, H, W, 3) u1 frames in [0, 1], shaped (3, 1, 1) as
    LeRobot's image stats are. Taken from each channel's 256-bin histogram: exact, and a
    few times faster than the same figures over a float copy of the pixels."""
    levels = np.arange(256, dtype=np.float64) / 255.0
    mins, maxs, means, stds = [], [], [], []
    for c in range(3):
        hist = np.bincount(samples[..., c].ravel(), minlength=256).astype(np.float64)
        seen = np.flatnonzero(hist)
        total = hist.sum()
        mean = float(hist @ levels / total)
        var = float(hist @ (levels - mean) ** 2 / total)
        mins.append(levels[seen[0]])
        maxs.append(levels[seen[-1]])
        means.append(mean)
        stds.append(math.sqrt(max(var, 0.0)))
    shape = lambda x: [[[float(c)]] for c in x]  # noqa: E731
    return {"min": shape(mins), "max": shape(maxs), "mean": shape(means),
            "std": shape(stds), "count": [int(len(samples))]}


class _VideoWriter:
    """One camera's MP4 (H.264, no B-frames, a key frame every GOP frames, pts = frame
    index at 1/fps): decodable by PyAV, torchcodec and Rerun without re-encoding."""

    def __init__(self, path: Path, h: int, w: int, pix_fmt: str, crf: int):
        import av

        self.path = path
        self.pad = (h % 2, w % 2) if pix_fmt == "yuv420p" else (0, 0)
        self.h, self.w = h + self.pad[0], w + self.pad[1]
        self.tmp = path.with_name(path.name + ".partial")
        self.tmp.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(self.tmp), "w", format="mp4")
        s = self.container.add_stream("libx264", rate=FPS)
        s.width, s.height, s.pix_fmt = self.w, self.h, pix_fmt
        s.options = {"crf": str(crf), "bf": "0", "g": str(GOP), "preset": "veryfast"}
        self.stream = s
        self.n = 0
        self._av = av

    def write(self, frames: np.ndarray) -> None:
        if any(self.pad):
            frames = np.pad(frames, ((0, 0), (0, self.pad[0]), (0, self.pad[1]), (0, 0)),
                            mode="edge")
        for f in frames:
            vf = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")
            vf.pts = self.n
            self.n += 1
            for pkt in self.stream.encode(vf):
                self.container.mux(pkt)

    def close(self) -> None:
        for pkt in self.stream.encode():
            self.container.mux(pkt)
        self.container.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self.container.close()
        except Exception:  # noqa: BLE001 - the file goes anyway
            pass
        self.tmp.unlink(missing_ok=True)


def frame_table(fr: dict[str, np.ndarray], e: dict):
    """The episode's frames as a pyarrow table (the data file's columns)."""
    import pyarrow as pa

    n = len(fr["time"])

    def vec(a: np.ndarray, d: int):
        a = np.ascontiguousarray(a, dtype=np.float32).reshape(n, d)
        return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1), pa.float32()), d)

    label = fr["label"][:, :4]
    known = ~np.isnan(label).any(axis=1)
    ep, start = e["episode_index"], e["from_index"]
    return pa.table({
        "observation.state": vec(state_vector(fr), len(STATE_NAMES)),
        "action": vec(fr["command"][:, :4], len(ACTION_NAMES)),
        "expert_label": vec(label, len(ACTION_NAMES)),
        "expert_label_known": pa.array(known, pa.bool_()),
        "driver": pa.array(fr["driver"].astype(np.int64), pa.int64()),
        "takeover": pa.array(fr["takeover"].astype(bool), pa.bool_()),
        "timestamp": pa.array(np.arange(n, dtype=np.float32) / FPS, pa.float32()),
        "frame_index": pa.array(np.arange(n, dtype=np.int64), pa.int64()),
        "episode_index": pa.array(np.full(n, ep, np.int64), pa.int64()),
        "index": pa.array(np.arange(start, start + n, dtype=np.int64), pa.int64()),
        "task_index": pa.array(np.full(n, e["task_index"], np.int64), pa.int64()),
    })


def export_episode(src_base: str, out: str, e: dict, pix_fmt: str, crf: int) -> dict:
    """Write one route's episode (data file, four videos) and its record; returns the
    record. Runs in a worker process with ``--workers``."""
    import pyarrow.parquet as pq

    out_p = Path(out)
    ep = e["episode_index"]
    path = Path(src_base) / e["path"]
    with RouteFile(path) as rf:
        fr = rf.load_frames()
        n = rf.n_frames
        if n != e["n_frames"]:
            raise ExportError(f"{path}: {n} frames, the plan says {e['n_frames']}")
        h, w = e["image_hw"]
        writers = [_VideoWriter(video_file(out_p, ep, k), h, w, pix_fmt, crf)
                   for k in VIDEO_KEYS]
        pick = set(np.linspace(0, n - 1, min(STATS_SAMPLES, n)).round().astype(int).tolist())
        samples: dict[str, list] = {k: [] for k in VIDEO_KEYS}
        try:
            for lo in range(0, n, READ_BLOCK):
                hi = min(n, lo + READ_BLOCK)
                for cam, key, wr in zip(CAMERA_NAMES, VIDEO_KEYS, writers):
                    block = rf.camera(cam).rgb[lo:hi]
                    wr.write(block)
                    samples[key] += [block[i - lo] for i in range(lo, hi) if i in pick]
            for wr in writers:
                wr.close()
        except BaseException:
            for wr in writers:
                wr.abort()
            raise
    table = frame_table(fr, e)
    target = data_file(out_p, ep)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".partial")
    pq.write_table(table, tmp, compression="snappy")
    os.replace(tmp, target)
    cols = {"observation.state": state_vector(fr), "action": fr["command"][:, :4],
            "expert_label": fr["label"][:, :4], "expert_label_known":
            (~np.isnan(fr["label"][:, :4]).any(axis=1)).astype(float),
            "driver": fr["driver"], "takeover": fr["takeover"].astype(float),
            "timestamp": np.arange(n) / FPS, "frame_index": np.arange(n),
            "episode_index": np.full(n, ep), "index": np.arange(e["from_index"],
                                                                  e["from_index"] + n),
            "task_index": np.full(n, e["task_index"])}
    stats = {k: _num_stats(v) for k, v in cols.items()}
    stats.update({k: _image_stats(np.stack(v)) for k, v in samples.items()})
    record = {"episode_index": ep, "route_id": e["route_id"], "length": n, "stats": stats,
              "video_hw": [writers[0].h, writers[0].w],
              "drivers": dict(Counter(DRIVER_NAMES[int(c)] if 0 <= int(c) < len(DRIVER_NAMES)
                                      else "?" for c in fr["driver"])),
              "labelled": int((~np.isnan(fr["label"][:, :4]).any(axis=1)).sum())}
    atomic_write(_record_path(out_p, ep), json.dumps(record))
    return record


# --------------------------------------------------------------------------------------
# the metadata, once every episode is there
# --------------------------------------------------------------------------------------
def aggregate(stats_list: list[dict]) -> dict:
    """Dataset stats from the episodes': min of mins, max of maxes, the count-weighted
    mean, and the pooled std (within-episode variance plus the spread of the means)."""
    out = {}
    for key in stats_list[0]:
        parts = [s[key] for s in stats_list if s[key]["count"][0] > 0]
        if not parts:
            out[key] = stats_list[0][key]
            continue
        cnt = np.array([p["count"][0] for p in parts], float)
        mean = np.array([p["mean"] for p in parts], float)
        std = np.array([p["std"] for p in parts], float)
        w = (cnt / cnt.sum()).reshape((-1,) + (1,) * (mean.ndim - 1))
        m = (w * mean).sum(0)
        var = (w * (std ** 2 + (mean - m) ** 2)).sum(0)
        out[key] = {"min": np.min([p["min"] for p in parts], 0).tolist(),
                    "max": np.max([p["max"] for p in parts], 0).tolist(),
                    "mean": m.tolist(), "std": np.sqrt(var).tolist(),
                    "count": [int(cnt.sum())]}
    return out


def features(video_hw: tuple[int, int], pix_fmt: str) -> dict:
    """info.json's features: what each column and video holds."""
    h, w = video_hw
    vid = {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
           "info": {"video.height": h, "video.width": w, "video.codec": "h264",
                    "video.pix_fmt": pix_fmt, "video.is_depth_map": False,
                    "video.fps": FPS, "video.channels": 3, "has_audio": False}}
    out: dict[str, Any] = {k: json.loads(json.dumps(vid)) for k in VIDEO_KEYS}
    out.update({
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)],
                              "names": list(STATE_NAMES)},
        "action": {"dtype": "float32", "shape": [len(ACTION_NAMES)],
                   "names": list(ACTION_NAMES)},
        "expert_label": {"dtype": "float32", "shape": [len(ACTION_NAMES)],
                         "names": list(ACTION_NAMES)},
        "expert_label_known": {"dtype": "bool", "shape": [1], "names": None},
        "driver": {"dtype": "int64", "shape": [1],
                   "names": [f"{i} {n}" for i, n in enumerate(DRIVER_NAMES)]},
        "takeover": {"dtype": "bool", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    })
    return out


def _splits(plan: list[dict]) -> dict[str, str]:
    out: dict[str, list[int]] = {}
    for e in plan:
        out.setdefault(e["split"], []).append(e["episode_index"])
    return {s: f"{min(v)}:{max(v) + 1}" for s, v in out.items()}


def _write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp), suffix=".parquet")


def _episodes_table(plan: list[dict], records: list[dict]):
    import pyarrow as pa

    rows: dict[str, list] = {}

    def put(k, v):
        rows.setdefault(k, []).append(v)

    for e, r in zip(plan, records):
        ep, n = e["episode_index"], r["length"]
        put("episode_index", ep)
        put("tasks", [e["task"]])
        put("length", n)
        f = _file_of(ep)
        put("data/chunk_index", f["chunk_index"])
        put("data/file_index", f["file_index"])
        put("dataset_from_index", e["from_index"])
        put("dataset_to_index", e["from_index"] + n)
        for k in VIDEO_KEYS:
            put(f"videos/{k}/chunk_index", f["chunk_index"])
            put(f"videos/{k}/file_index", f["file_index"])
            put(f"videos/{k}/from_timestamp", 0.0)
            put(f"videos/{k}/to_timestamp", n / FPS)
        put("meta/episodes/chunk_index", 0)
        put("meta/episodes/file_index", 0)
        for key in ("route_id", "split", "preset", "seed", "slot", "manoeuvre", "kind",
                    "weather", "condition", "agents", "agents_json", "outcome", "driver",
                    "driver_name", "sensor_profile", "start", "noise"):
            put(key, e[key])
        put("source", e["path"])
        put("labelled_frames", r["labelled"])
        for feat, st in r["stats"].items():
            for name, v in st.items():
                put(f"stats/{feat}/{name}", np.asarray(v, float).tolist()
                    if name != "count" else [int(v[0])])  # an image's (3, 1, 1) as nested lists
    return pa.table(rows)


def _tasks_table(plan: list[dict]):
    """meta/tasks.parquet as pandas writes LeRobot's: the task text is the frame's index
    (named "task"), ``task_index`` its one column."""
    import pyarrow as pa

    tasks = sorted({e["task"] for e in plan})
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()),
                      "task": pa.array(tasks, pa.string())})
    pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
         "numpy_type": "int64", "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode",
         "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0"}
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def finish(out: Path, plan: list[dict], records: list[dict], opts: ExportOptions) -> None:
    """meta/info.json, stats.json, tasks.parquet, the episodes file and the card."""
    video_hw = tuple(records[0]["video_hw"])
    total = sum(r["length"] for r in records)
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE,
        "total_episodes": len(plan), "total_frames": total,
        "total_tasks": len({e["task"] for e in plan}), "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100, "video_files_size_in_mb": 500, "fps": FPS,
        "splits": _splits(plan), "data_path": DATA_PATH, "video_path": VIDEO_PATH,
        "features": features(video_hw, opts.pix_fmt),
    }
    _write_parquet(out / TASKS_PATH, _tasks_table(plan))
    _write_parquet(out / EPISODES_PATH, _episodes_table(plan, records))
    atomic_write(out / "meta" / "stats.json",
                 json.dumps(_finite(aggregate([r["stats"] for r in records])), indent=1))
    atomic_write(out / "meta" / "info.json", json.dumps(info, indent=4))
    atomic_write(out / "README.md", dataset_card(info, plan, records, opts))


def _finite(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def dataset_card(info: dict, plan: list[dict], records: list[dict],
                 opts: ExportOptions) -> str:
    """README.md: the Hub's YAML header (licence, task category, tags, the parquet files
    as the default config), then the recipe, the counts and the features."""
    c = lambda key: dict(sorted(Counter(e[key] for e in plan).items()))  # noqa: E731
    drivers: Counter = Counter()
    for r in records:
        drivers.update(r["drivers"])
    labelled = sum(r["labelled"] for r in records)
    h, w = info["features"][VIDEO_KEYS[0]]["shape"][:2]
    lines = [
        "---",
        f"license: {opts.license}",
        "task_categories:",
        "- robotics",
        "tags:",
        "- LeRobot",
        "- autonomous-driving",
        "- parking",
        "- simulation",
        "configs:",
        "- config_name: default",
        "  data_files: data/*/*.parquet",
        "---",
        "",
        "# Parking routes (e2e-parking)",
        "",
        "Routes recorded in the e2e-parking toolkit's pybullet parking lot, exported with "
        "`parking-data export-lerobot` (LeRobot dataset format v3.0). One episode per route "
        f"at {FPS} frames/s.",
        "",
        f"- **Recipe** (the schedules the routes come from): {c('preset')}",
        f"- **Episodes**: {info['total_episodes']}, **frames**: {info['total_frames']}, "
        f"**tasks**: {info['total_tasks']}",
        f"- **Splits** (episode ranges): {info['splits']}",
        f"- **Kinds**: {c('kind')}; **conditions**: {c('condition')}",
        f"- **Routes with moving agents**: {sum(1 for e in plan if e['agents'])}",
        f"- **Who drove** (frames): {dict(sorted(drivers.items()))}; expert labels on "
        f"{labelled} of {info['total_frames']} frames",
        f"- **Cameras**: {', '.join(CAMERA_NAMES)}, {w}x{h} px, H.264 {opts.pix_fmt}",
        f"- **Licence**: {opts.license}",
        "",
        "## Features",
        "",
        "| feature | shape | what |",
        "|---|---|---|",
    ]
    for k in VIDEO_KEYS:
        lines.append(f"| `{k}` | {h} x {w} x 3 | camera video |")
    lines += [
        f"| `observation.state` | {len(STATE_NAMES)} | {', '.join(STATE_NAMES)} "
        "(ego frame: x forward, y left) |",
        f"| `action` | 4 | {', '.join(ACTION_NAMES)}: the command the car received |",
        "| `expert_label` | 4 | the expert's command for this state (NaN where unknown) |",
        "| `expert_label_known` | 1 | the frame has an expert label |",
        f"| `driver` | 1 | who drove the frame: {', '.join(f'{i} {n}' for i, n in enumerate(DRIVER_NAMES))} |",
        "| `takeover` | 1 | a person took over from the driver |",
        "",
        "Per episode (meta/episodes): route_id, split, seed, slot, manoeuvre, kind, weather, "
        "condition, agents (count and `agents_json`), outcome, driver.",
        "",
        "## Load",
        "",
        "```python",
        "from lerobot.datasets.lerobot_dataset import LeRobotDataset",
        "ds = LeRobotDataset(\"local/parking\", root=\"PATH/TO/THIS/FOLDER\")",
        "frame = ds[0]  # observation.images.front, observation.state, action, ...",
        "```",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# the whole export
# --------------------------------------------------------------------------------------
def export_lerobot(src: str | os.PathLike, out: str | os.PathLike,
                   opts: ExportOptions = ExportOptions(),
                   progress: Callable[[str], None] | None = None) -> ExportResult:
    """Export the routes under ``src`` into ``out`` (resuming an interrupted export)."""
    require("pyarrow", "av")
    src, out = Path(src), Path(out)
    if opts.pix_fmt not in PIX_FMTS:
        raise ExportError(f"pixel format {opts.pix_fmt!r}: use one of {', '.join(PIX_FMTS)}")
    plan, skipped = plan_export(src, opts)
    res = ExportResult(out=out, skipped=skipped)
    if not plan:
        return res
    _prepare_out(out, src, plan, opts)
    _leftovers(out)
    base = src.parent if src.is_file() else src
    records: dict[int, dict] = {}
    todo = []
    for e in plan:
        doc = _episode_done(out, e)
        if doc is None:
            todo.append(e)
        else:
            records[e["episode_index"]] = doc
    res.resumed = len(records)
    say = progress or (lambda _m: None)
    if res.resumed:
        say(f"resuming: {res.resumed} of {len(plan)} episode(s) already exported")

    def done(e: dict, rec: dict) -> None:
        records[e["episode_index"]] = rec
        res.written += 1
        say(f"[{len(records)}/{len(plan)}] episode {e['episode_index']}: {e['route_id']} "
            f"({rec['length']} frames)")

    def failed(e: dict, exc: BaseException) -> None:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        res.failed.append((base / e["path"], why))

    if opts.workers > 1 and len(todo) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(opts.workers, mp_context=mp.get_context("spawn")) as pool:
            futs = {pool.submit(export_episode, str(base), str(out), e, opts.pix_fmt,
                                opts.crf): e for e in todo}
            try:
                for f in as_completed(futs):
                    try:
                        done(futs[f], f.result())
                    except (RouteFileError, ExportError, OSError, KeyError, ValueError) as exc:
                        failed(futs[f], exc)
            except KeyboardInterrupt:
                for f in futs:
                    f.cancel()
                raise
    else:
        for e in todo:
            try:
                done(e, export_episode(str(base), str(out), e, opts.pix_fmt, opts.crf))
            except (RouteFileError, ExportError, OSError, KeyError, ValueError) as exc:
                failed(e, exc)
    res.episodes = len(records)
    res.frames = sum(r["length"] for r in records.values())
    if len(records) == len(plan):
        finish(out, plan, [records[e["episode_index"]] for e in plan], opts)
        res.complete = True
    return res

