"""Top view of the expert's trajectories, one per style, for one slot (docs/expert.md).

    python -m controls.expert.fig_styles docs/img/expert_styles.png --slot 2-7 --offset -8
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from controls.expert.simulate import simulate_route
from scenarios.core import lot
from scenarios.core.geometry import box_corners
from scenarios.render.lotmap import target_box
from scenarios.render.lotfigure import draw_lot, draw_outline, draw_trajectory, finish, pyplot
from scenarios.core.scene import generate_scene, obstacles
from scenarios.core.vehicle import VehicleParams

STYLE_COLOURS = {"gen1": "tab:orange", "gen2": "tab:blue"}


def draw_obstacles_and_target(ax, spec, s) -> None:
    """The scene's obstacle boxes (cars grey, poles black, kerbs dark) and the target slot
    ``s`` (a :class:`scenarios.core.lot.Slot`) in green, on a matplotlib axis."""
    for o in obstacles(spec):
        c = box_corners(o.x, o.y, o.yaw, o.half_length, o.half_width)
        colour = {"vehicle": "0.45", "pole": "k", "kerb": "0.2"}[o.kind]
        ax.fill(c[:, 0], c[:, 1], color=colour, alpha=0.55 if o.kind == "vehicle" else 1.0)
    g = box_corners(*target_box(s.id))
    ax.fill(g[:, 0], g[:, 1], color="tab:green", alpha=0.25, label=f"target {s.id}")


def plot_styles(path: str, slot_id: str = "2-7", offset: float = -8.0, seed: int | None = None,
                weather: int = 0) -> dict:
    plt = pyplot()
    s = lot.slot(slot_id)
    seed = lot.TEST_SLOTS.index(s.id) if seed is None and s.id in lot.TEST_SLOTS else (seed or 0)
    spec = generate_scene(seed, s.id, weather)
    start = lot.start_pose(s.id, offset)
    p = VehicleParams()
    fig, ax = plt.subplots(figsize=(7, 8))
    draw_lot(ax, surface=False, line_colour="0.75", kerbs=False, zorder=2)
    draw_obstacles_and_target(ax, spec, s)
    results = {}
    for style, colour in STYLE_COLOURS.items():
        res = simulate_route(spec, s.id, start, style)
        results[style] = res
        tr = res.trajectory
        draw_trajectory(ax, tr[:, 1], tr[:, 2], colour, lw=1.8, zorder=2,
                        label=f"{style}: {res.outcome_name}, APT {res.park_time_s:.1f} s, "
                              f"APE {res.position_error_m * 100:.1f} cm")
        stops = np.flatnonzero((np.abs(tr[1:-1, 4]) < 1e-9) & (np.abs(tr[:-2, 4]) > 1e-9))
        for k in list(stops) + list(range(0, len(tr), 45)):
            draw_outline(ax, tr[k, 1], tr[k, 2], tr[k, 3], p.length / 2, p.width / 2,
                         color=colour, lw=0.6, alpha=0.7)
        for k in stops:
            ax.plot(tr[k, 1], tr[k, 2], "o", color=colour, ms=5)
    finish(fig, ax, path,
           title=f"Expert styles, slot {s.id}, seed {seed}, start offset {offset:+.1f} m "
                 "(CARLA y)\nfootprint centre path, outlines every 1.5 s, dots = direction "
                 "changes",
           xlim=(lot.ROW_X[3] - 6, lot.ROW_X[2] + 6), ylim=(s.y - 9, s.y + 12),
           legend={"loc": "upper right", "fontsize": 8}, xlabel="x (m, world frame)",
           ylabel="y (m)", tight=False)
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Plot both expert styles for one slot.")
    ap.add_argument("out", help="PNG path")
    ap.add_argument("--slot", default="2-7")
    ap.add_argument("--offset", type=float, default=-8.0, help="start offset, CARLA y (m)")
    ap.add_argument("--seed", type=int, default=None)
    a = ap.parse_args(argv)
    try:
        res = plot_styles(a.out, a.slot, a.offset, a.seed)
    except ValueError as e:
        print(f"plot: {e}", file=sys.stderr)
        return 2
    for k, r in res.items():
        print(k, r.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
