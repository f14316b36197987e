"""Top view of the expert's two manoeuvres beyond the paper's (docs/expert.md): a parallel
bay reversed into from the road lane, and a perpendicular slot parked nose-in.

    python -m controls.expert.fig_manoeuvres docs/img/expert_kinds.png
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from controls.expert.fig_styles import draw_obstacles_and_target
from controls.expert.simulate import simulate_route
from scenarios.core import lot
from scenarios.render.lotfigure import draw_lot, draw_outline, draw_trajectory, pyplot
from scenarios.tasks.taskspec import parallel_start
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams

GEAR_COLOURS = {1: "tab:blue", -1: "tab:red"}


def _panel(ax, spec, s, start, manoeuvre: str, title: str, xlim, ylim):
    p = VehicleParams()
    draw_lot(ax, surface=False, line_colour="0.75", kerbs=False, zorder=2, bays=True)
    draw_obstacles_and_target(ax, spec, s)
    res = simulate_route(spec, s.id, start, manoeuvre=manoeuvre, max_time=40.0)
    tr = res.trajectory
    v = tr[:, 4]
    gear = np.where(v < -1e-6, -1, 1)
    for g, colour in GEAR_COLOURS.items():  # the path, coloured by gear
        seg = np.where(gear == g, tr[:, 2], np.nan)
        draw_trajectory(ax, tr[:, 1], seg, colour, lw=1.8, zorder=3,
                        label="forward" if g > 0 else "reverse")
    moving = np.abs(v) > 1e-9
    stops = np.flatnonzero(moving[:-1] & ~moving[1:])
    for k in [0, *stops, *range(0, len(tr), 60)]:
        draw_outline(ax, tr[k, 1], tr[k, 2], tr[k, 3], p.length / 2, p.width / 2,
                     color="0.1", lw=0.6, alpha=0.6)
    for k in stops:
        ax.plot(tr[k, 1], tr[k, 2], "o", color="k", ms=4)
    ax.set_title(f"{title}\n{res.outcome_name}, APT {res.park_time_s:.1f} s, APE "
                 f"{res.position_error_m * 100:.1f} cm, {len(stops)} stops", fontsize=9)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.legend(loc="lower left", fontsize=7)
    ax.set_xlabel("x (m, world frame)")
    return res


def plot_manoeuvres(path: str, parallel_slot: str = "P-3", parallel_seed: int = 1,
               parallel_position: str = "behind", nose_slot: str = "2-7",
               nose_offset: float = -8.0) -> dict:
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 6.2),
                                 gridspec_kw={"width_ratios": [1.55, 1]})
    s = lot.slot(parallel_slot)
    spec = generate_scene(parallel_seed, s.id)
    out = {"parallel": _panel(a1, spec, s, parallel_start(s.id, parallel_position),
                              lot.REVERSE_IN,
                              f"parallel bay {s.id} (seed {parallel_seed}), start "
                              f"{parallel_position}", (s.x - 12, s.x + 14),
                              (lot.ROAD_Y_MIN - 3, lot.ROAD_Y_MAX + 1.5))}
    n = lot.slot(nose_slot)
    seed = lot.TEST_SLOTS.index(n.id) if n.id in lot.TEST_SLOTS else 0
    spec = generate_scene(seed, n.id)
    out["nose-in"] = _panel(a2, spec, n, lot.start_pose(n.id, nose_offset), lot.NOSE_IN,
                            f"nose-in {n.id} (seed {seed}), start offset {nose_offset:+.1f} m",
                            (lot.ROW_X[3] - 5, lot.ROW_X[2] + 5), (n.y - 9, n.y + 12))
    a1.set_ylabel("y (m)")
    fig.suptitle("The expert's parallel and nose-in manoeuvres (kinematic check; outlines "
                 "every 2 s and at each stop)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Plot the expert's parallel and nose-in parking.")
    ap.add_argument("out", help="PNG path")
    a = ap.parse_args(argv)
    try:
        res = plot_manoeuvres(a.out)
    except ValueError as e:
        print(f"plot_manoeuvres: {e}", file=sys.stderr)
        return 2
    for k, r in res.items():
        print(k, r.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
