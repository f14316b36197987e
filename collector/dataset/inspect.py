"""``parking-data inspect``: what a dataset holds, and how precisely its driver parked.

Named ``dataset_inspect`` so it never shadows the standard library's ``inspect``.

Per route: id, split, preset, driver, status, frames, duration, size on disk, sensor image
size, and the driver's own precision as in the paper's expert rows, measured on the last
frame against the recorded target (``target_world``):

- position error (m): distance from the footprint centre to the target (APE);
- orientation error (deg): axis angle between the car and the slot (AOE, either
  direction along the slot counts, :func:`scenarios.core.lot.axis_angle_error`);
- parking time (s): the time the car came to rest for good (last frame moving faster than
  :data:`scenarios.core.goal.STOPPED_SPEED_KMH`, plus one frame), the APT of the paper;
- parked: the final pose inside the success window (:data:`scenarios.core.goal.SUCCESS_WINDOW`).

The dataset summary averages these over routes, next to frame counts and lengths, splits,
presets, drivers, command ranges and histograms on the paper's grid, and disk size.

**Standstills** (issue 24, :func:`standstill`): the share of standing frames (speed below
:data:`scenarios.core.goal.STOPPED_SPEED_KMH`) and their runs, split into the run that ends the
route (the final hold in the slot), the one that starts it, and those in between (a gear
change, a car that stopped mid-manoeuvre); and the share of labelled frames whose label is
a full stop (brake 1, no throttle). Behaviour cloning learns "standing means stay
standing" from data where nearly every standing frame is the final hold.

    parking-data inspect data/gen2b
    parking-data inspect data/gen2b --json > summary.json
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from collector.dataset.routefile import (DRIVER_NAMES, TAKEOVER_START, RouteFile, RouteFileError,
                                         list_routes)
from collector.dataset.manifest import DEFAULT_PARKING_KIND, parking_kind
from controls.command import PAPER_GRID
from scenarios.core import goal
from scenarios.core.goal import Outcome

COMMAND_CHANNELS = ("throttle", "brake", "steer")


@dataclass(frozen=True)
class RouteSummary:
    path: str
    route_id: str
    split: str
    preset: str
    driver: str
    status: str
    n_frames: int
    duration_s: float
    size_bytes: int
    image_hw: tuple[int, int] | None
    position_error_m: float  # last frame to the target, m
    orientation_error_deg: float
    parking_time_s: float  # nan when the car never came to rest
    parked: bool  # final pose inside the success window
    error: str = ""  # why the file could not be read ("" = fine)
    version: int = 0  # schema version of the file
    outcome: str = Outcome.TSR.value  # any other Outcome: a failed route kept for its labels
    frames_by_driver: dict = field(default_factory=dict)  # human / expert / model -> frames
    standstill: dict = field(default_factory=dict)  # standstill() of the route
    takeovers: int = 0  # takeover starts in the route
    labelled: int = 0  # frames with a known expert label
    label_agrees: int = 0  # labelled frames whose label equals the applied command
    condition: str = "noon"  # light and sky it was recorded under (scenarios.core.conditions)
    kind: str = DEFAULT_PARKING_KIND  # slot kind and manoeuvre (TaskSpec.kind)
    agents: dict = field(default_factory=dict)  # moving agents recorded: kind -> count
    agent_frames: int = 0  # frames with an agent pose row (all of them when it has agents)


def grid_values(channel: str) -> np.ndarray:
    g = PAPER_GRID
    top, step = {"throttle": (g.throttle_max, g.throttle_step),
                 "brake": (g.brake_max, g.brake_step),
                 "steer": (g.steer_max, g.steer_step)}[channel]
    lo = -top if channel == "steer" else 0.0
    n = int(round((top - lo) / step))
    return np.round(lo + step * np.arange(n + 1), 6)


def precision(pose: np.ndarray, target: np.ndarray, speed_kmh: np.ndarray,
              time: np.ndarray) -> tuple[float, float, float, bool]:
    """(position error m, orientation error deg, parking time s, parked) of one route."""
    if len(pose) == 0:
        return math.nan, math.nan, math.nan, False
    tx, ty, tyaw = (float(v) for v in target[-1])
    err = goal.pose_error(float(pose[-1, 0]), float(pose[-1, 1]), float(pose[-1, 5]), tx, ty,
                          tyaw)
    dist, aoe = err.distance, err.yaw_deg
    moving = np.flatnonzero(speed_kmh >= goal.STOPPED_SPEED_KMH)
    if moving.size == 0:
        apt = math.nan
    elif moving[-1] + 1 < len(time):
        apt = float(time[moving[-1] + 1] - time[0])
    else:
        apt = math.nan  # still moving at the end
    return dist, aoe, apt, goal.SUCCESS_WINDOW.contains(err)


def _parked_in_window(kind: str, pose: np.ndarray, target: np.ndarray) -> bool:
    """Parked in the success window of the route's slot kind (the paper's for the lot)."""
    if not len(pose):
        return False
    tx, ty, _ = (float(v) for v in target[-1])
    err = goal.pose_error(float(pose[-1, 0]), float(pose[-1, 1]), float(pose[-1, 5]), tx, ty,
                          0.0)
    success = goal.WINDOWS.get(kind, (goal.SUCCESS_WINDOW,))[0]  # a ParkingKind's name
    return success.contains(err)


def standstill(speed_kmh: np.ndarray, label: np.ndarray | None = None) -> dict:
    """Standing frames of one route and their runs (see the module's "Standstills").

    ``standing``: frames slower than STOPPED_SPEED_KMH; ``runs``: [first frame, length] of
    each run of them; ``final`` / ``start``: frames of the run that ends / starts the route;
    ``mid_runs`` / ``mid``: the other runs and their frames, ``longest_mid`` the longest;
    ``stop_labels``: labelled frames whose label is a full stop, of ``labelled``."""
    still = np.asarray(speed_kmh, float) < goal.STOPPED_SPEED_KMH
    n = len(still)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    runs = [[int(a), int(b - a)] for a, b in zip(edges[::2], edges[1::2])]
    final = runs[-1][1] if runs and runs[-1][0] + runs[-1][1] == n else 0
    # the run that starts the route (one run over the whole route counts as final only)
    start = runs[0][1] if runs and runs[0][0] == 0 and runs[0][1] < n else 0
    mid = [r for r in runs if r[0] != 0 and r[0] + r[1] != n]
    out = {"frames": n, "standing": int(still.sum()), "runs": runs, "final": final,
           "start": start, "mid_runs": len(mid), "mid": int(sum(r[1] for r in mid)),
           "longest_mid": max((r[1] for r in mid), default=0), "labelled": 0,
           "stop_labels": 0}
    if label is not None and len(label):
        lab = np.asarray(label, float)
        known = ~np.isnan(lab).any(axis=1)
        stop = known & (np.nan_to_num(lab[:, 1]) >= 1.0 - 1e-6) & (np.nan_to_num(lab[:, 0]) <= 1e-6)
        out["labelled"], out["stop_labels"] = int(known.sum()), int(stop.sum())
    return out


def summarise_route(path: Path) -> tuple[RouteSummary, dict[str, np.ndarray] | None]:
    size = path.stat().st_size if path.exists() else 0
    try:
        with RouteFile(path) as rf:
            a = rf.attrs
            fr = rf.load_frames()
            hw = tuple(rf.camera("front").rgb.shape[1:3]) if rf.has_sensors else None
            n = rf.n_frames
            outcome = rf.outcome
            condition = rf.condition
            agents = Counter(str(x.get("kind", "?")) for x in rf.agents)
            poses = rf.agent_poses() if agents else None  # frames that hold agent poses
            agent_frames = int(poses.shape[0]) if poses is not None and poses.shape[1] else 0
    except (RouteFileError, OSError, KeyError) as exc:
        return RouteSummary(str(path), "", "", "", "", "unreadable", 0, 0.0, size, None,
                            math.nan, math.nan, math.nan, False, str(exc)), None
    dur = float(fr["time"][-1] - fr["time"][0]) + 0.1 if n else 0.0
    by = Counter(DRIVER_NAMES.get(int(c), "?") for c in fr["driver"])
    known = ~np.isnan(fr["label"]).any(axis=1)
    agrees = known & np.all(np.abs(np.nan_to_num(fr["label"]) - fr["command"]) < 1e-4, axis=1)
    extra = dict(version=rf.version, outcome=outcome, condition=condition,
                 agents=dict(agents), agent_frames=agent_frames,
                 frames_by_driver=dict(by),
                 takeovers=int(np.count_nonzero(fr["takeover_event"] & TAKEOVER_START)),
                 labelled=int(known.sum()), label_agrees=int(agrees.sum()),
                 standstill=standstill(fr["speed_kmh"], fr["label"]))
    ape, aoe, apt, parked = precision(fr["pose"], fr["target_world"], fr["speed_kmh"],
                                      fr["time"])
    extra["kind"] = parking_kind(a.get("route_spec"))
    if extra["kind"] != DEFAULT_PARKING_KIND:
        parked = _parked_in_window(extra["kind"], fr["pose"], fr["target_world"])
    return RouteSummary(str(path), str(a.get("route_id", "")), str(a.get("split", "")),
                        str(a.get("preset", "")),
                        str(a.get("driver_name") or a.get("driver", "")),  # who drove
                        str(a.get("status", "")), n, dur, size, hw, ape, aoe, apt,
                        parked, **extra), fr


def _stats(v: list[float]) -> dict[str, float]:
    a = np.asarray([x for x in v if not math.isnan(x)], dtype=float)
    if a.size == 0:
        return {"mean": math.nan, "min": math.nan, "max": math.nan, "n": 0}
    return {"mean": float(a.mean()), "min": float(a.min()), "max": float(a.max()),
            "n": int(a.size)}


def inspect_dataset(root: str | os.PathLike) -> dict:
    """The whole summary as plain data (what ``--json`` prints)."""
    root = Path(root)
    bad: list = []  # files that are not readable routes: counted and named, never skipped
    paths = [root] if root.is_file() else list_routes(root, include_drive_only=True,
                                                      unreadable=bad)
    paths = sorted([*paths, *(p for p, _ in bad)])
    routes, commands = [], []
    for p in paths:
        s, fr = summarise_route(p)
        routes.append(s)
        if fr is not None and len(fr["command"]):
            commands.append(fr["command"])
    ok = [r for r in routes if not r.error]
    cmd = np.concatenate(commands) if commands else np.zeros((0, 5), np.float32)
    cmd_summary = {}
    for i, ch in enumerate(COMMAND_CHANNELS):
        vals = grid_values(ch)
        col = np.round(cmd[:, i].astype(float), 6)
        hist = {f"{v:g}": int(np.sum(np.isclose(col, v, atol=1e-4))) for v in vals}
        hist["off_grid"] = int(len(col) - sum(hist.values()))
        cmd_summary[ch] = {"min": float(col.min()) if len(col) else math.nan,
                           "max": float(col.max()) if len(col) else math.nan,
                           "histogram": hist}
    cmd_summary["reverse_fraction"] = float(cmd[:, 3].mean()) if len(cmd) else math.nan
    parked = [r for r in ok if r.parked]
    return {
        "root": str(root),
        "routes": len(routes),
        "unreadable": len(routes) - len(ok),
        "frames": int(sum(r.n_frames for r in ok)),
        "length_frames": _stats([float(r.n_frames) for r in ok]),
        "length_s": _stats([r.duration_s for r in ok]),
        "splits": dict(Counter(r.split for r in ok)),
        "presets": dict(Counter(r.preset for r in ok)),
        "conditions": dict(Counter(r.condition for r in ok)),
        "kinds": dict(Counter(r.kind for r in ok)),
        "agents": {"routes": sum(1 for r in ok if r.agents),
                   "by_kind": dict(sum((Counter(r.agents) for r in ok), Counter())),
                   "frames_with_poses": int(sum(r.agent_frames for r in ok))},
        "drivers": dict(Counter(r.driver for r in ok)),
        "frames_by_driver": dict(sum((Counter(r.frames_by_driver) for r in ok), Counter())),
        "takeovers": int(sum(r.takeovers for r in ok)),
        "failed_kept": dict(Counter(r.outcome for r in ok if r.outcome != Outcome.TSR)),
        "labelled_frames": int(sum(r.labelled for r in ok)),
        "label_agrees": int(sum(r.label_agrees for r in ok)),
        "standstill": _standstill_total(ok),
        "schema_versions": dict(Counter(str(r.version) for r in ok)),
        "statuses": dict(Counter(r.status for r in routes)),
        "image_sizes": dict(Counter(f"{r.image_hw[1]}x{r.image_hw[0]}" for r in ok
                                    if r.image_hw)),
        "disk_bytes": int(sum(r.size_bytes for r in routes)),
        "commands": cmd_summary,
        "precision": {
            "parked": len(parked),
            "position_error_m": _stats([r.position_error_m for r in ok]),
            "orientation_error_deg": _stats([r.orientation_error_deg for r in ok]),
            "parking_time_s": _stats([r.parking_time_s for r in ok]),
            "parked_only": {
                "position_error_m": _stats([r.position_error_m for r in parked]),
                "orientation_error_deg": _stats([r.orientation_error_deg for r in parked]),
                "parking_time_s": _stats([r.parking_time_s for r in parked]),
            },
        },
        "by_driver": by_driver(ok),
        "per_route": [asdict(r) for r in routes],
    }


def _standstill_total(ok) -> dict:
    """The routes' :func:`standstill` figures summed (runs left out), with shares."""
    keys = ("frames", "standing", "final", "start", "mid_runs", "mid", "labelled",
            "stop_labels")
    t = {k: int(sum(r.standstill.get(k, 0) for r in ok)) for k in keys}
    t["longest_mid"] = max((r.standstill.get("longest_mid", 0) for r in ok), default=0)
    t["standing_share"] = t["standing"] / t["frames"] if t["frames"] else math.nan
    t["stop_label_share"] = t["stop_labels"] / t["labelled"] if t["labelled"] else math.nan
    return t


def standstill_line(t: dict) -> str:
    """The standstill figures in one line of ``inspect``."""
    return (f"  standing (< {goal.STOPPED_SPEED_KMH:g} km/h) {t['standing']} of {t['frames']} "
            f"frames ({_num(t['standing_share'] * 100, '.1f')} %): final hold {t['final']}, "
            f"start {t['start']}, mid-route {t['mid']} in {t['mid_runs']} run(s), longest "
            f"{t['longest_mid']}; full-stop labels {t['stop_labels']} of {t['labelled']} "
            f"({_num(t['stop_label_share'] * 100, '.1f')} %)")


def by_driver(ok) -> dict[str, dict]:
    """Per driver (``--driver-name``, else the driver kind): routes, frames and the
    parked routes' mean errors and time."""
    out = {}
    for name in sorted({r.driver for r in ok}):
        rs = [r for r in ok if r.driver == name]
        parked = [r for r in rs if r.parked]
        out[name] = {"routes": len(rs), "frames": int(sum(r.n_frames for r in rs)),
                     "parked": len(parked),
                     "position_error_m": _stats([r.position_error_m for r in parked])["mean"],
                     "orientation_error_deg":
                         _stats([r.orientation_error_deg for r in parked])["mean"],
                     "parking_time_s": _stats([r.parking_time_s for r in parked])["mean"]}
    return out


def _num(v: float, fmt: str = ".3f") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)


def _agents_line(a: dict) -> str:
    """"  moving agents: N routes, {kind: count}, poses on F frames" (or none)."""
    if not a.get("routes"):
        return "  moving agents: none"
    return (f"  moving agents: {a['routes']} route(s), {a['by_kind']}, poses on "
            f"{a['frames_with_poses']} frames")


def format_summary(s: dict) -> str:
    lf, ls = s["length_frames"], s["length_s"]
    out = [f"dataset {s['root']}: {s['routes']} routes ({s['unreadable']} unreadable), "
           f"{s['frames']} frames, {_size(s['disk_bytes'])}",
           f"  length: mean {_num(lf['mean'], '.1f')} frames / {_num(ls['mean'], '.1f')} s, "
           f"min {_num(lf['min'], '.0f')}, max {_num(lf['max'], '.0f')} frames",
           f"  splits {s['splits']}  presets {s['presets']}  drivers {s['drivers']}",
           f"  conditions {s.get('conditions') or '-'}",
           f"  kinds {s['kinds']}",
           _agents_line(s.get("agents") or {}),
           f"  status {s['statuses']}  images {s['image_sizes'] or '-'}  schema "
           f"{s['schema_versions']}",
           f"  frames by driver {s['frames_by_driver']}  takeovers {s['takeovers']}  failed "
           f"routes kept {s['failed_kept'] or 0}",
           f"  expert labels on {s['labelled_frames']} of {s['frames']} frames, equal to the "
           f"applied command on {s['label_agrees']}",
           standstill_line(s["standstill"])]
    c = s["commands"]
    for ch in COMMAND_CHANNELS:
        h = c[ch]["histogram"]
        bars = " ".join(f"{k}:{v}" for k, v in h.items() if v)
        out.append(f"  {ch:8s} [{_num(c[ch]['min'], '.2f')}, {_num(c[ch]['max'], '.2f')}]  {bars}")
    out.append(f"  reverse  {_num(c['reverse_fraction'] * 100, '.1f')} % of frames")
    p = s["precision"]
    po = p["parked_only"]
    out.append(f"  precision (parked routes, {p['parked']} of {s['routes'] - s['unreadable']}): "
               f"APE {_num(po['position_error_m']['mean'])} m, "
               f"AOE {_num(po['orientation_error_deg']['mean'])} deg, "
               f"APT {_num(po['parking_time_s']['mean'], '.2f')} s")
    if s.get("by_driver"):
        out.append(f"  {'by driver':16s} {'routes':>6s} {'frames':>7s} {'parked':>6s} "
                   f"{'APE m':>7s} {'AOE deg':>7s} {'APT s':>6s}")
        for name, d in s["by_driver"].items():
            out.append(f"  {name[:16]:16s} {d['routes']:6d} {d['frames']:7d} {d['parked']:6d} "
                       f"{_num(d['position_error_m']):>7s} "
                       f"{_num(d['orientation_error_deg'], '.2f'):>7s} "
                       f"{_num(d['parking_time_s'], '.1f'):>6s}")
    out.append(f"  {'route':32s} {'split':5s} {'driver':8s} {'status':10s} {'frames':>6s} "
               f"{'APE m':>7s} {'AOE deg':>7s} {'APT s':>6s} parked")
    for r in s["per_route"]:
        if r["error"]:
            out.append(f"  {Path(r['path']).name:32s} unreadable: {r['error']}")
            continue
        out.append(f"  {r['route_id'][:32]:32s} {r['split']:5s} {r['driver'][:8]:8s} "
                   f"{r['status']:10s} {r['n_frames']:6d} {_num(r['position_error_m']):>7s} "
                   f"{_num(r['orientation_error_deg'], '.2f'):>7s} "
                   f"{_num(r['parking_time_s'], '.1f'):>6s} {'yes' if r['parked'] else 'no'}"
                   + (f"  failed {r['outcome']} (kept)" if r["outcome"] != Outcome.TSR else ""))
    return "\n".join(out)
