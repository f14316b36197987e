"""Why a test task timed out: what the car did in its last 10 s.

The task log's trajectory holds, at every control decision (10 Hz), ``[t, x, y, yaw,
speed_kmh, throttle, brake, steer, reverse]`` (the decision's command; logs written before
the command was recorded have the first five alone). A time-out (TR) is sorted by its last
:data:`WINDOW_S` seconds:

- ``holding still``: the car moved less than :data:`STILL_PATH_M` along its path;
- ``rocking``: the gear changed :data:`ROCK_FLIPS` times or more, and the car ended less
  than :data:`ROCK_NET_M` from where the window began (two modes averaged out: R, D, R ...);
- ``creeping away``: the distance to the goal grew by more than :data:`AWAY_M`;
- ``moving, no progress``: anything else (it drove, but not into the slot).

Each row also gives the distance and heading left to the goal at the end, the gear changes
and the share of braking decisions in the window. Logs without commands give ``gear
changes`` as None and cannot be ``rocking``.
"""

from __future__ import annotations

import math
from collections import Counter

from scenarios.core import lot

WINDOW_S = 10.0
STILL_PATH_M = 0.3
ROCK_FLIPS = 4
ROCK_NET_M = 1.0
AWAY_M = 0.5
CLASSES = ("holding still", "rocking", "creeping away", "moving, no progress")


def goal_pose(record: dict) -> lot.Pose2D:
    slot = lot.slot(record["slot"])
    return slot.goal_for(record.get("manoeuvre", lot.REVERSE_IN))


def _wrap_deg(a: float) -> float:
    return (math.degrees(a) + 180.0) % 360.0 - 180.0


def analyse(record: dict) -> dict:
    """One task's last-``WINDOW_S`` summary (any outcome; the class is meant for TR)."""
    traj = [p for p in record.get("trajectory", []) if len(p) >= 5]
    if not traj:
        return {"route_id": record["route_id"], "class": "moving, no progress",
                "dist_m": math.nan, "heading_deg": math.nan, "path_m": math.nan,
                "net_m": math.nan, "gear_changes": None, "brake_share": None}
    t_end = traj[-1][0]
    win = [p for p in traj if p[0] >= t_end - WINDOW_S - 1e-9]
    g = goal_pose(record)
    path = sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(win, win[1:]))
    net = math.hypot(win[-1][1] - win[0][1], win[-1][2] - win[0][2])
    d0 = math.hypot(win[0][1] - g.x, win[0][2] - g.y)
    d1 = math.hypot(win[-1][1] - g.x, win[-1][2] - g.y)
    cmds = [p for p in win if len(p) >= 9]
    flips = brake = None
    if cmds:
        gears = [p[8] > 0.5 for p in cmds]
        flips = sum(a != b for a, b in zip(gears, gears[1:]))
        brake = sum(p[6] > 0.5 for p in cmds) / len(cmds)
    if path < STILL_PATH_M:
        cls = "holding still"
    elif flips is not None and flips >= ROCK_FLIPS and net < ROCK_NET_M:
        cls = "rocking"
    elif d1 - d0 > AWAY_M:
        cls = "creeping away"
    else:
        cls = "moving, no progress"
    heading = _wrap_deg(win[-1][3] - g.yaw)
    return {"route_id": record["route_id"], "class": cls, "dist_m": round(d1, 2),
            "heading_deg": round(heading, 1), "path_m": round(path, 2), "net_m": round(net, 2),
            "gear_changes": flips, "brake_share": None if brake is None else round(brake, 2)}


def timeouts(results: list[dict]) -> list[dict]:
    """Every TR task of a test, analysed, in the log's order."""
    return [analyse(r) for r in results if r.get("outcome") == "TR"]


def summary(rows: list[dict]) -> dict:
    """Counts per class (every class named, zeros included)."""
    c = Counter(r["class"] for r in rows)
    return {k: c.get(k, 0) for k in CLASSES}


def markdown(rows: list[dict]) -> str:
    """The report's section: counts, then one line per time-out."""
    if not rows:
        return ""
    counts = summary(rows)
    head = ", ".join(f"{k} {v}" for k, v in counts.items())
    out = [f"## Time-outs by what the car did in its last {WINDOW_S:g} s", "",
           f"{len(rows)} time-outs: {head}.", "",
           "| task | what it did | left to goal (m) | heading off (deg) | path (m) | "
           "net move (m) | gear changes | braking |", "|---|---|---|---|---|---|---|---|"]
    order = {k: i for i, k in enumerate(CLASSES)}
    for r in sorted(rows, key=lambda r: (order[r["class"]], r["route_id"])):
        gc = "-" if r["gear_changes"] is None else str(r["gear_changes"])
        br = "-" if r["brake_share"] is None else f"{100 * r['brake_share']:.0f} %"
        out.append(f"| {r['route_id']} | {r['class']} | {r['dist_m']:.2f} | "
                   f"{r['heading_deg']:.1f} | {r['path_m']:.2f} | {r['net_m']:.2f} | {gc} | "
                   f"{br} |")
    return "\n".join(out) + "\n"
