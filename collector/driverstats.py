"""Per-driver figures on a dataset, beside the expert's on the same routes.

For every route of one driver (``driver_name`` attribute, ``--driver-name``): the final
position error (m), orientation error (deg) and time to park (s) as the episode judge
measured them when it was parked (route attributes ``position_error_m``,
``orientation_error_deg``, ``park_time_s``; older files: the last frame against the target,
and the last frame's time). The expert's figures on the same routes are not recorded, so
they are computed with :func:`controls.expert.simulate_route` on each route's spec (the
kinematic world: a few ms to a few hundred ms a route) and cached by route id.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from collector.dataset.routefile import RouteFile, list_routes


@dataclass(frozen=True)
class Figures:
    routes: int = 0
    position_error_m: float = math.nan  # means
    orientation_error_deg: float = math.nan
    time_s: float = math.nan


@dataclass(frozen=True)
class DriverStats:
    driver: str
    own: Figures
    expert: Figures  # the expert on the same routes (the ones it parks)


def route_figures(rf: RouteFile) -> tuple[float, float, float]:
    a = rf.attrs
    if "position_error_m" in a:
        return (float(a["position_error_m"]), abs(float(a["orientation_error_deg"])),
                float(a["park_time_s"]))
    from scenarios.core.goal import pose_error

    f = rf.frames
    x, y, _, _, _, yaw = f["pose"][-1]
    tx, ty, tyaw = f["target_world"][-1]
    e = pose_error(x, y, yaw, tx, ty, tyaw)
    return float(e.distance), abs(float(e.yaw_deg)), float(f["time"][-1])


_EXPERT_CACHE: dict[str, tuple[float, float, float] | None] = {}


def expert_figures(route_spec: dict, scene_spec: dict) -> tuple[float, float, float] | None:
    """The expert's (position error, orientation error, time to park) on a route, or None."""
    from controls.expert import simulate_route
    from scenarios.tasks.taskspec import TaskSpec
    from scenarios.core.scene import SceneSpec

    key = str(route_spec.get("route_id")) + str(route_spec.get("seed"))
    if key in _EXPERT_CACHE:
        return _EXPERT_CACHE[key]
    try:
        spec = TaskSpec.from_dict(route_spec)
        scene = SceneSpec.from_dict(scene_spec)
        res = simulate_route(scene, spec.target_slot, spec.start_pose, spec.style,
                             spec.speed_limit_kmh)
        out = ((float(res.position_error_m), abs(float(res.orientation_error_deg)),
               float(res.park_time_s)) if res.parked else None)
    except Exception:  # a route the expert cannot plan (or an imported route): no figure
        out = None
    _EXPERT_CACHE[key] = out
    return out


def _mean(rows, i) -> float:
    return float(np.mean([r[i] for r in rows])) if rows else math.nan


def driver_stats(folder: str | Path, driver: str, expert: bool = True) -> DriverStats:
    own, exp = [], []
    for p in list_routes(folder, include_drive_only=True):
        try:
            with RouteFile(p) as rf:
                a = rf.attrs
                if str(a.get("driver_name", a.get("driver", ""))) != driver:
                    continue
                own.append(route_figures(rf))
                if expert:
                    e = expert_figures(rf.route_spec, rf.scene_spec)
                    if e is not None:
                        exp.append(e)
        except (OSError, KeyError, ValueError):
            continue
    fig = lambda rows: Figures(len(rows), _mean(rows, 0), _mean(rows, 1), _mean(rows, 2))  # noqa: E731
    return DriverStats(driver, fig(own), fig(exp))


def stats_lines(s: DriverStats | None) -> list[str]:
    """Two table rows for the dashboard: this driver, the expert on the same routes."""
    if s is None or s.own.routes == 0:
        return ["no routes of this driver on this dataset yet"]

    def row(name, f):
        return (f"{name[:12]:<12} {f.routes:>4}  {f.position_error_m:7.3f} m  "
                f"{f.orientation_error_deg:6.2f} deg  {f.time_s:6.1f} s")

    return [f"{'driver':<12} {'n':>4}  {'pos err':>9}  {'orient':>10}  {'time':>8}",
            row(s.driver, s.own), row("expert", s.expert)]
