"""Top view of the expert's trajectories, one per style, for one slot (docs/expert.md).

    python -m controls.expert.plot docs/img/expert_styles.png --slot 2-7 --offset -8
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from controls.expert.simulate import simulate_route
from scenarios import lot
from scenarios.geometry import box_corners
from scenarios.scene import generate_scene, obstacles
from scenarios.vehicle import VehicleParams

STYLE_COLOURS = {"gen1": "tab:orange", "gen2": "tab:blue"}


def plot_styles(path: str, slot_id: str = "2-7", offset: float = -8.0, seed: int | None = None,
                weather: int = 0) -> dict:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = lot.slot(slot_id)
    seed = lot.TEST_SLOTS.index(s.id) if seed is None and s.id in lot.TEST_SLOTS else (seed or 0)
    spec = generate_scene(seed, s.id, weather)
    start = lot.start_pose(s.id, offset)
    p = VehicleParams()
    fig, ax = plt.subplots(figsize=(7, 8))
    for x0, y0, x1, y1 in lot.slot_lines():
        ax.plot([x0, x1], [y0, y1], color="0.75", lw=0.8)
    for o in obstacles(spec):
        c = box_corners(o.x, o.y, o.yaw, o.half_length, o.half_width)
        colour = {"vehicle": "0.45", "pole": "k", "kerb": "0.2"}[o.kind]
        ax.fill(c[:, 0], c[:, 1], color=colour, alpha=0.55 if o.kind == "vehicle" else 1.0)
    g = box_corners(s.x, s.y, s.goal_yaw, lot.SLOT_LENGTH / 2, lot.SLOT_WIDTH / 2)
    ax.fill(g[:, 0], g[:, 1], color="tab:green", alpha=0.25, label=f"target {s.id}")
    results = {}
    for style, colour in STYLE_COLOURS.items():
        res = simulate_route(spec, s.id, start, style)
        results[style] = res
        tr = res.trajectory
        ax.plot(tr[:, 1], tr[:, 2], color=colour, lw=1.8,
                label=f"{style}: {res.outcome}, APT {res.apt:.1f} s, APE {res.ape * 100:.1f} cm")
        stops = np.flatnonzero((np.abs(tr[1:-1, 4]) < 1e-9) & (np.abs(tr[:-2, 4]) > 1e-9))
        for k in list(stops) + list(range(0, len(tr), 45)):
            c = box_corners(tr[k, 1], tr[k, 2], tr[k, 3], p.length / 2, p.width / 2)
            ax.plot(*np.vstack([c, c[:1]]).T, color=colour, lw=0.6, alpha=0.7)
        for k in stops:
            ax.plot(tr[k, 1], tr[k, 2], "o", color=colour, ms=5)
    ax.set_xlim(lot.ROW_X[3] - 6, lot.ROW_X[2] + 6)
    ax.set_ylim(s.y - 9, s.y + 12)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, world frame)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Expert styles, slot {s.id}, seed {seed}, "
                 f"start offset {offset:+.1f} m (CARLA y)\n"
                 "footprint centre path, outlines every 1.5 s, dots = direction changes")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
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
