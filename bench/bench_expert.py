"""Expert planning time and drive time per route, against the bare kinematic model.

    python bench/bench_expert.py                 # test protocol (96 tasks), gen2
    python bench/bench_expert.py --schedule gen2b
    python bench/bench_expert.py --schedule test --style gen1

Per route: ``plan`` = Expert.plan() (candidate legs + closed-loop sweep check), ``drive`` =
simulate_route with that plan (10 Hz expert + 30 Hz physics + per-tick collision and goal
checks). Baseline, measured in the same run: as many physics ticks of scenarios.core.vehicle.step
with a constant command and the same per-tick collision check, i.e. what any driver costs
in this loop. The ratio says what the expert adds on top.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time

import numpy as np

from controls.expert import Expert, simulate_route
from scenarios.tasks import presets
from scenarios.core.geometry import boxes_overlap_many
from scenarios.core.scene import generate_scene, obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleParams, VehicleState, step


def baseline_ticks(spec, start, n_ticks: int, params: VehicleParams) -> float:
    obs = obstacle_boxes(obstacles(spec))
    st = VehicleState(start.x, start.y, start.yaw)
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        st = step(params, st, 0.0, 0.0, 0.0, False)
        boxes_overlap_many(np.array([[st.x, st.y, st.yaw]]), params.length / 2,
                           params.width / 2, obs)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schedule", default="test", help="test (default) or a preset name")
    ap.add_argument("--style", default=None, help="override the routes' style (gen1/gen2)")
    ap.add_argument("--limit", type=int, default=0, help="first N routes only (0 = all)")
    a = ap.parse_args(argv)
    try:
        sched = list(presets.get_schedule(a.schedule))
    except ValueError as e:
        print(f"bench_expert: {e}", file=sys.stderr)
        return 2
    if a.limit:
        sched = sched[:a.limit]
    params = VehicleParams()
    plan_s, drive_s, base_s, sim_s, apts = [], [], [], [], []
    outcomes: dict[str, int] = {}
    for r in sched:
        style = a.style or r.style
        spec = generate_scene(r.seed, r.target_slot, r.weather)
        ex = Expert(spec, r.target_slot, r.start_pose, style, r.speed_limit_kmh, params)
        t0 = time.perf_counter()
        ex.plan()
        plan_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        res = simulate_route(spec, r.target_slot, r.start_pose, style, r.speed_limit_kmh,
                             params, expert=ex)
        drive_s.append(time.perf_counter() - t0)
        n_ticks = len(res.trajectory) - 1
        sim_s.append(n_ticks * params.dt)
        base_s.append(baseline_ticks(spec, r.start_pose, n_ticks, params))
        outcomes[res.outcome_name] = outcomes.get(res.outcome_name, 0) + 1
        if res.parked:
            apts.append(res.park_time_s)
    n = len(sched)
    ms = lambda xs: 1000 * statistics.mean(xs)  # noqa: E731
    print(f"machine: {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}; schedule {a.schedule}, {n} routes, "
          f"style {a.style or 'per route'}")
    print(f"outcomes: {outcomes}; mean APT {statistics.mean(apts):.2f} s")
    print(f"plan   per route: mean {ms(plan_s):7.1f} ms  max {1000 * max(plan_s):7.1f} ms")
    sim, drv = statistics.mean(sim_s), statistics.mean(drive_s)
    print(f"drive  per route: mean {ms(drive_s):7.1f} ms  (simulated {sim:.1f} s, "
          f"{sim / drv:.0f}x real time)")
    print(f"baseline (bare step + collision check, same ticks): mean {ms(base_s):7.1f} ms")
    print(f"ratio drive / baseline: {sum(drive_s) / sum(base_s):.2f}x; "
          f"(plan + drive) / baseline: {(sum(plan_s) + sum(drive_s)) / sum(base_s):.2f}x")
    print(f"total wall: plan {sum(plan_s):.1f} s + drive {sum(drive_s):.1f} s")
    return 0 if outcomes.get("TSR", 0) == n else 1


if __name__ == "__main__":
    sys.exit(main())
