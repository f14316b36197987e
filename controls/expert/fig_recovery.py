"""Top view of a recovery: the expert re-plans from a pose and parks (docs/expert.md).

    python -m controls.expert.fig_recovery docs/img/expert_multipoint.png \
        --slot 2-5 --dx 0 --dy 3 --yaw 180

The start is given relative to the slot centre along the aisle (``--dy``, m, world y) and
the aisle centre line (``--dx``, m, world x), with a yaw in degrees (world frame).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from controls.expert.driver import Expert
from controls.expert.fig_styles import draw_obstacles_and_target
from controls.expert.recovery import simulate_from_state
from scenarios.core import lot
from scenarios.core.geometry import box_corners
from scenarios.render.lotfigure import draw_lot
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams, VehicleState

GEAR_COLOURS = {False: "tab:blue", True: "tab:orange"}  # reverse flag -> colour


def plot_recovery(path: str, slot_id: str = "2-5", dx: float = 0.0, dy: float = 3.0,
                  yaw_deg: float = 180.0, seed: int | None = None, weather: int = 0) -> dict:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = lot.slot(slot_id)
    seed = lot.TEST_SLOTS.index(s.id) if seed is None and s.id in lot.TEST_SLOTS else (seed or 0)
    spec = generate_scene(seed, s.id, weather)
    p = VehicleParams()
    st = VehicleState(lot.AISLE_X + dx, s.y + dy, math.radians(yaw_deg))
    expert = Expert(spec, s.id, lot.start_pose(s.id, -8.0))
    res, expert, plan_s = simulate_from_state(spec, s.id, st, expert=expert, params=p)
    tr = res.trajectory
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    draw_lot(ax, surface=False, line_colour="0.75", kerbs=False, zorder=2)
    draw_obstacles_and_target(ax, spec, s)
    # gear per tick from the 10 Hz commands (3 ticks each)
    rev = np.repeat([c.reverse for c in res.commands], 3)[:len(tr) - 1]
    moving = np.abs(tr[1:, 4]) > 1e-6
    for gear in (False, True):
        sel = np.where(moving & (rev == gear), tr[1:, 1], np.nan)
        ax.plot(sel, np.where(np.isnan(sel), np.nan, tr[1:, 2]), color=GEAR_COLOURS[gear],
                lw=2.0, label="reverse" if gear else "forward")
    stops = [0] + list(np.flatnonzero(moving[:-1] & ~moving[1:]) + 1) + [len(tr) - 1]
    for n, k in enumerate(stops):
        c = box_corners(tr[k, 1], tr[k, 2], tr[k, 3], p.length / 2, p.width / 2)
        ax.plot(*np.vstack([c, c[:1]]).T, color="k" if n == 0 else "0.3",
                lw=1.4 if n == 0 else 0.7)
        nose = (tr[k, 1] + 0.45 * p.length * math.cos(tr[k, 3]),
                tr[k, 2] + 0.45 * p.length * math.sin(tr[k, 3]))
        ax.plot(*nose, "^", color="k", ms=3)
    rp = expert.replans[0] if expert.replans else None
    ax.set_xlim(lot.ROW_X[3] - 3.5, lot.ROW_X[2] + 3.5)
    ax.set_ylim(s.y - 7.5, s.y + 7.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, world frame)")
    ax.set_ylabel("y (m)")
    title = (f"Recovery into {s.id} (seed {seed}): {res.outcome_name}, parked after "
             f"{res.park_time_s:.1f} s")
    if rp is not None:
        title += (f"\nre-plan: {rp.source}, {rp.gear_changes} gear changes; "
                  "outlines: start (bold) and each stop; triangle = nose")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return {"outcome": res.outcome_name, "park_time_s": res.park_time_s,
            "replans": expert.replans}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Plot the expert's recovery from one pose.")
    ap.add_argument("out", help="PNG path")
    ap.add_argument("--slot", default="2-5")
    ap.add_argument("--dx", type=float, default=0.0, help="m from the aisle centre line (x)")
    ap.add_argument("--dy", type=float, default=3.0, help="m from the slot centre (y)")
    ap.add_argument("--yaw", type=float, default=180.0, help="deg, world frame")
    ap.add_argument("--seed", type=int, default=None)
    a = ap.parse_args(argv)
    try:
        out = plot_recovery(a.out, a.slot, a.dx, a.dy, a.yaw, a.seed)
    except ValueError as e:
        print(f"plot_recovery: {e}", file=sys.stderr)
        return 2
    print(out)
    return 0 if out["outcome"] == "TSR" else 1


if __name__ == "__main__":
    sys.exit(main())
