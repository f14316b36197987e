"""``parking-data verify``: check every route file of a dataset, one report per file.

On top of the schema check of :func:`collector.dataset.schemacheck.validate_route_file` (schema
version, root attributes, datasets, shapes, dtypes, NaN / inf, strictly increasing time,
target_ego consistent with pose) this reads every frame and checks

- commands in range and on the paper's grid (``controls.command.PAPER_GRID``), reverse and
  hand brake 0/1, gear +1/-1 agreeing with reverse;
- sensors present for every frame: each per-frame chunk of every camera dataset and of
  the BEV was written (a chunk never written reads back as zeros, so it is checked in the
  file's chunk index, not by value); depth finite and within [0, clip], BEV classes 0..2;
- schema 2: frames a model drove are left out of the grid check (the closed-loop test
  applies a model's command as predicted, and so does the collector); the expert's labels (where known) on the grid too, the driver codes and
  takeover flags (in the schema check); a failed route kept for its labels (``outcome``
  CR, TR, NTSR, ...) is reported as such (``failed CR``), not as a problem;
- the folder's ``manifest.json`` (when there is one) agreeing with the files: every route
  listed exists with the listed status, split and frame count, and every file is listed.

    parking-data verify data/gen2b            # exit 0 only when every file holds
    parking-data verify data/gen2b/train/r.h5 --quick   # schema and frames only
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from collector.dataset.checksum import check_digest
from collector.dataset.routefile import (BEV_CLASSES, CAMERA_FIELDS, CAMERA_NAMES, DEPTH_CLIP_M,
                                         DRIVER_CODES, PARTIAL_SUFFIX, RENDERING_SUFFIX,
                                         ROUTE_SUFFIX, STATUS_COMPLETE)
from collector.dataset.schemacheck import validate_route_file
from controls.command import PAPER_GRID, QuantGrid
from scenarios.core.goal import Outcome

UNLABELLED = 255  # camera classes of imported data that had no semantic camera
GRID_TOL = 1e-4  # commands are stored as float32: 0.1 is 0.100000001


@dataclass
class FileReport:
    path: Path
    problems: list[str] = field(default_factory=list)
    n_frames: int = 0
    status: str = ""
    outcome: str = Outcome.TSR.value
    checksum: bool = True  # False: written before route files carried a content checksum

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class VerifyReport:
    files: list[FileReport] = field(default_factory=list)
    dataset_problems: list[str] = field(default_factory=list)  # manifest, leftovers
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.dataset_problems and all(f.ok for f in self.files)

    @property
    def n_frames(self) -> int:
        return sum(f.n_frames for f in self.files)


# ------------------------------------------------------------------------- pure checks
def _off_grid(v: np.ndarray, lo: float, hi: float, step: float) -> np.ndarray:
    """Mask of values outside [lo, hi] or not a whole number of ``step``s."""
    out_of_range = (v < lo - GRID_TOL) | (v > hi + GRID_TOL)
    off = np.abs(v / step - np.round(v / step)) * step > GRID_TOL
    return out_of_range | off


def command_problems(command: np.ndarray, gear: np.ndarray,
                     grid: QuantGrid = PAPER_GRID) -> list[str]:
    """Problems of an (N, 5) command array [throttle, brake, steer, reverse, hand_brake]."""
    out = []
    if command.size == 0:
        return out
    channels = (("throttle", 0, 0.0, grid.throttle_max, grid.throttle_step),
                ("brake", 1, 0.0, grid.brake_max, grid.brake_step),
                ("steer", 2, -grid.steer_max, grid.steer_max, grid.steer_step))
    for name, i, lo, hi, step in channels:
        bad = np.flatnonzero(_off_grid(command[:, i].astype(np.float64), lo, hi, step))
        if bad.size:
            k = int(bad[0])
            out.append(f"/frames/command {name} off the grid [{lo:g}, {hi:g}] step {step:g} "
                       f"at {bad.size} frame(s), first frame {k}: {float(command[k, i]):.4g}")
    for name, i in (("reverse", 3), ("hand_brake", 4)):
        bad = np.flatnonzero((command[:, i] != 0) & (command[:, i] != 1))
        if bad.size:
            out.append(f"/frames/command {name} not 0/1 at {bad.size} frame(s), first frame "
                       f"{int(bad[0])}: {float(command[bad[0], i]):.4g}")
    both = np.flatnonzero((command[:, 0] > GRID_TOL) & (command[:, 1] > GRID_TOL))
    if both.size:
        out.append(f"/frames/command has throttle and brake together at {both.size} frame(s), "
                   f"first frame {int(both[0])}")
    want = np.where(command[:, 3] >= 0.5, -1, 1)
    bad = np.flatnonzero(gear != want)
    if bad.size:
        out.append(f"/frames/gear disagrees with command reverse at {bad.size} frame(s), first "
                   f"frame {int(bad[0])}: gear {int(gear[bad[0]])}")
    return out


def _missing_chunks(ds: h5py.Dataset, n: int) -> list[int]:
    """Frame indices whose chunk was never written."""
    step = ds.chunks[0] if ds.chunks else n
    missing = []
    zeros = (0,) * (ds.ndim - 1)
    for start in range(0, n, step):
        info = ds.id.get_chunk_info_by_coord((start, *zeros))
        if info.byte_offset is None:
            missing.extend(range(start, min(start + step, n)))
    return missing


def _frames_text(frames: list[int]) -> str:
    head = ", ".join(str(i) for i in frames[:5])
    return head + (f" ... ({len(frames)} frames)" if len(frames) > 5 else "")


BLOCK = 16  # frames read at once by the value checks


def _value_problems(name: str, ds: h5py.Dataset, n: int) -> list[str]:
    """Range checks of one sensor dataset, read in blocks (decompresses every chunk)."""
    from scenarios.sim.world import CLASS_NAMES

    bad_frames: list[int] = []
    bad_values: set[int] = set()
    n_classes = len(BEV_CLASSES) if name == "/sensors/bev" else len(CLASS_NAMES)
    for a in range(0, n, BLOCK):
        block = ds[a:min(a + BLOCK, n)]
        if name.endswith("/depth"):
            f = block.reshape(len(block), -1).astype(np.float32)  # float16 maths is slow
            lo, hi = f.min(1), f.max(1)  # NaN propagates into both
            bad = ~(np.isfinite(lo) & np.isfinite(hi) & (lo >= 0) & (hi <= DEPTH_CLIP_M))
            bad_frames += [a + int(i) for i in np.flatnonzero(bad)]
        elif name.endswith("/classes") or name == "/sensors/bev":
            if int(block.max()) >= n_classes:
                wrong = block >= n_classes
                if name != "/sensors/bev":
                    wrong &= block != UNLABELLED
                bad_values.update(int(v) for v in np.unique(block[wrong]))
        # rgb: reading it is the check (a damaged chunk raises OSError)
    if bad_frames:
        return [f"{name}: NaN, inf or outside [0, {DEPTH_CLIP_M:g}] m at frame(s) "
                f"{_frames_text(bad_frames)}"]
    if bad_values:
        return [f"{name}: class value(s) {sorted(bad_values)} unknown (classes are "
                f"0..{n_classes - 1})"]
    return []


def sensor_problems(h5: h5py.File, n: int, read_values: bool = True) -> list[str]:
    """Per-frame presence (and, with ``read_values``, value ranges) of /sensors."""
    out = []
    g = h5["sensors"]
    datasets = [(f"/sensors/{c}/{f}", g[c][f]) for c in CAMERA_NAMES for f in CAMERA_FIELDS]
    datasets.append(("/sensors/bev", g["bev"]))
    for name, ds in datasets:
        if ds.shape[0] < n:
            continue  # already reported by the schema check
        if ds.chunks is not None:
            try:
                missing = _missing_chunks(ds, n)
            except (OSError, RuntimeError, ValueError) as exc:  # a damaged chunk index
                out.append(f"{name}: chunk index damaged ({str(exc).splitlines()[0]})")
                continue
            if missing:
                out.append(f"{name}: sensor frame missing (never written) at frame(s) "
                           f"{_frames_text(missing)}")
                continue
        if not read_values:
            continue
        try:
            out += _value_problems(name, ds, n)
        except OSError as exc:
            out.append(f"{name}: unreadable data ({exc})")
    return out


# ------------------------------------------------------------------------- per file
def verify_file(path: str | os.PathLike, quick: bool = False) -> FileReport:
    """Everything wrong with one route file (empty problems when it holds). Never raises:
    a file too damaged to read is a problem of its own."""
    path = Path(path)
    rep = FileReport(path)
    try:
        return _verify_file(path, quick, rep)
    except Exception as exc:  # noqa: BLE001 - a damaged file's structure: one line, go on
        rep.problems.append(f"damaged, unreadable structure ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else ''})")
        return rep


def _verify_file(path: Path, quick: bool, rep: FileReport) -> FileReport:
    problems = validate_route_file(path)
    if problems and problems[0].startswith("not a readable HDF5 file"):
        rep.problems.append("cannot be opened as HDF5: the file is truncated or corrupt "
                            f"({problems[0].split('(', 1)[-1].rstrip(')')})")
        return rep
    rep.problems += problems
    try:
        with h5py.File(path, "r") as h5:
            rep.status = str(h5.attrs.get("status", ""))
            rep.n_frames = int(h5.attrs.get("n_frames", 0))
            rep.outcome = str(h5.attrs.get("outcome", Outcome.TSR))
            # the content against the writer's checksum (--quick reads no sensor values, so
            # it leaves the checksum out too)
            digest = None if quick else check_digest(h5)
            rep.checksum = digest != "none"
            if digest not in (None, "none"):
                rep.problems.insert(0, digest)
            if problems:  # shapes or dtypes already wrong: value checks would mislead
                return rep
            fr = h5["frames"]
            cmd, gear = fr["command"][()], fr["gear"][()]
            if "driver" in fr:  # a model's command is applied as it predicts it, off the grid
                own = fr["driver"][()] != DRIVER_CODES["model"]
                cmd, gear = cmd[own], gear[own]
            rep.problems += command_problems(cmd, gear)
            if "label" in fr:
                lab = fr["label"][()]
                lab = lab[~np.isnan(lab).any(axis=1)]
                rep.problems += [p.replace("/frames/command", "/frames/label") for p in
                                 command_problems(lab, np.where(lab[:, 3] >= 0.5, -1, 1))]
            if rep.status == STATUS_COMPLETE:
                rep.problems += sensor_problems(h5, rep.n_frames, read_values=not quick)
    except OSError as exc:
        rep.problems.append(f"read error: {exc}")
    return rep


# ------------------------------------------------------------------------- dataset
def route_candidates(root: Path) -> list[Path]:
    """Every ``*.h5`` file under ``root`` (also those ``list_routes`` would skip)."""
    if root.is_file():
        return [root]
    return sorted(p for p in root.rglob(f"*{ROUTE_SUFFIX}") if p.is_file())


def manifest_problems(folder: Path, reports: list[FileReport]) -> list[str]:
    """Disagreements between ``folder/manifest.json`` and the route files under it."""
    mpath = folder / "manifest.json"
    try:
        data = json.loads(mpath.read_text())
        routes = data["routes"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return [f"{mpath}: unreadable manifest ({exc})"]
    by_id = {}
    for r in reports:
        if r.path.parent != folder and folder not in r.path.parents:
            continue
        try:
            with h5py.File(r.path, "r") as h5:
                by_id[str(h5.attrs["route_id"])] = (r, str(h5.attrs["split"]),
                                                    str(h5.attrs.get("outcome", Outcome.TSR)))
        except (OSError, KeyError):
            continue
    out = []
    for rid, entry in routes.items():
        if rid not in by_id:
            out.append(f"{mpath}: route {rid} listed but no file holds it")
            continue
        rep, split, outcome = by_id[rid]
        for key, have in (("status", rep.status), ("split", split), ("n_frames", rep.n_frames),
                          ("outcome", outcome)):
            if key in entry and entry[key] != have:
                out.append(f"{mpath}: route {rid} {key} is {entry[key]!r} in the manifest, "
                           f"{have!r} in {rep.path.name}")
    for rid, (rep, _, _) in by_id.items():
        if rid not in routes:
            out.append(f"{mpath}: {rep.path.name} (route {rid}) is not in the manifest")
    return out


def verify_dataset(root: str | os.PathLike, quick: bool = False) -> VerifyReport:
    root = Path(root)
    rep = VerifyReport([verify_file(p, quick) for p in route_candidates(root)])
    if root.is_dir():
        for m in sorted(root.rglob("manifest.json")):
            rep.dataset_problems += manifest_problems(m.parent, rep.files)
        for p in sorted(root.rglob("*")):
            if p.name.endswith((PARTIAL_SUFFIX, RENDERING_SUFFIX)):
                rep.warnings.append(f"{p}: unfinished file left by an interrupted run "
                                    "(ignored by readers; delete it or rerun)")
    return rep


def format_report(rep: VerifyReport) -> str:
    lines = []
    for f in rep.files:
        if f.ok:
            failed = (f", failed {f.outcome}, kept for its labels" if f.outcome != Outcome.TSR
                      else "")
            unsealed = "" if f.checksum else ", no checksum: written before checksums"
            lines.append(f"OK    {f.path}  ({f.n_frames} frames, {f.status}{failed}{unsealed})")
        else:
            lines.append(f"FAIL  {f.path}")
            lines += [f"      - {p}" for p in f.problems]
    lines += [f"FAIL  {p}" for p in rep.dataset_problems]
    lines += [f"warn  {w}" for w in rep.warnings]
    bad = sum(not f.ok for f in rep.files)
    lines.append(f"{len(rep.files)} file(s), {rep.n_frames} frames: "
                 + ("all good" if rep.ok else f"{bad} file(s) failed"
                    + (f", {len(rep.dataset_problems)} dataset problem(s)"
                       if rep.dataset_problems else "")))
    return "\n".join(lines)
