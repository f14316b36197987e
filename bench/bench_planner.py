"""Planner benchmark: plan times of today's search against the search before issue 36.

    python bench/bench_planner.py                      # parallel, nose-in, 100 recovery states
    python bench/bench_planner.py --recovery 300       # more recovery states
    python bench/bench_planner.py --protocols parallel --recovery 0

Each plan is made twice in the same run, by a fresh expert each time: with the search as it
was (``controls.expert.search.SPEEDUPS = False``) and as it is now. Protocol plans: the
expert's start plan of every task of the protocol (``Expert.plan()``: the parallel planner,
the nose-in search). Recovery plans: the re-plan the label makes from a start state of
bench/bench_recovery.py (state i as that bench draws it: perturbed, standing or rolling),
``Replanner.plan(state)``. Prints p50 / p95 / max seconds per set: before; now, cold (no
search of another task kept: the time a single plan takes); now in a run (the searches of
the tasks before kept, as in one parking-eval worker: a parallel bay's four starts share
their stagings); the ratio of the total times (before / now, cold) and how many plans are
the same (the same legs, to 1e-9 m). The compiled kernels (controls/expert/kernels.py) are
loaded first, once, and that time is printed on its own.
"""

from __future__ import annotations

import argparse
import importlib.util
import platform
import sys
import time
from pathlib import Path

import numpy as np

from controls.expert import Expert
from controls.expert import kernels, search
from controls.expert.planner import PlanningError
from scenarios.tasks.presets import protocol_schedule
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams


def _timed(make_plan, fast: bool):
    search.SPEEDUPS = fast
    try:
        t0 = time.perf_counter()
        try:
            plan = make_plan()
        except PlanningError:
            plan = None
        return time.perf_counter() - t0, plan
    finally:
        search.SPEEDUPS = True


def same_plan(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if len(a.legs) != len(b.legs) or a.trajectory.shape != b.trajectory.shape:
        return False
    return all(la.direction == lb.direction and np.allclose(la.xy, lb.xy, atol=1e-9, rtol=0)
               for la, lb in zip(a.legs, b.legs))


def protocol_plans(protocol: str):
    """(name, callable making a fresh expert's start plan) for every task of ``protocol``."""
    for r in protocol_schedule(protocol).routes:
        spec = generate_scene(r.seed, r.target_slot, r.weather)

        def make(r=r, spec=spec):
            return Expert(spec, r.target_slot, r.start_pose, r.style, r.speed_limit_kmh,
                          manoeuvre=r.manoeuvre).plan()
        yield r.route_id, make


def recovery_plans(n: int):
    """(name, callable) for the label's re-plan from bench_recovery's start states 0..n-1."""
    path = Path(__file__).with_name("bench_recovery.py")
    spec_ = importlib.util.spec_from_file_location("bench_recovery", path)
    mod = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(mod)
    params, cache = VehicleParams(), {}
    for i in range(n):
        spec, slot_id, _kind, st, _c, start = mod.draw_state(i, cache, params)

        def make(spec=spec, slot_id=slot_id, st=st, start=start):
            return Expert(spec, slot_id, start, "gen2", 7.5, params).replanner().plan(st)
        yield f"state {i}", make


def row(name: str, tasks, verbose: bool = False) -> dict:
    """Each task: today's search as a run meets it (the searches of the tasks before kept,
    as one parking-eval worker keeps them), then cold (none kept), then the old search."""
    old, new, warm, same = [], [], [], 0
    search._SEARCHES.clear()
    for task, make in tasks:
        t_warm, _ = _timed(make, True)
        kept = dict(search._SEARCHES)
        search._SEARCHES.clear()
        t_new, p_new = _timed(make, True)
        search._SEARCHES.clear()
        search._SEARCHES.update(kept)
        t_old, p_old = _timed(make, False)
        old.append(t_old)
        new.append(t_new)
        warm.append(t_warm)
        same += same_plan(p_old, p_new)
        if verbose:
            print(f"  {task}: before {t_old:.2f} s, now {t_new:.2f} s cold, {t_warm:.2f} s "
                  f"in a run{'' if same_plan(p_old, p_new) else ', another plan'}", flush=True)
    return {"set": name, "n": len(new), "old": old, "new": new, "warm": warm, "same": same}


def fmt(ts) -> str:
    return " / ".join(f"{np.percentile(ts, q):.2f}" for q in (50, 95)) + f" / {max(ts):.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocols", nargs="*", default=["parallel", "nose-in"])
    ap.add_argument("--recovery", type=int, default=100, help="recovery states (0: none)")
    ap.add_argument("--verbose", action="store_true", help="one line per plan")
    a = ap.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, python "
          f"{sys.version.split()[0]}")
    # once per process, before the first plan (the label worker does the same)
    print(f"compiled kernels loaded in {kernels.warm():.2f} s (compiled on a fresh checkout)")
    rows = [row(p, protocol_plans(p), a.verbose) for p in a.protocols]
    if a.recovery:
        rows.append(row("recovery", recovery_plans(a.recovery), a.verbose))
    print(f"{'plans':<10} {'n':>4}  {'before: p50 / p95 / max s':>26}  "
          f"{'now, cold':>20}  {'now, in a run':>20}  {'ratio':>7}  same plans")
    for r in rows:
        ratio = sum(r["old"]) / max(sum(r["new"]), 1e-9)
        print(f"{r['set']:<10} {r['n']:>4}  {fmt(r['old']):>26}  {fmt(r['new']):>20}  "
              f"{fmt(r['warm']):>20}  {ratio:>6.2f}x  {r['same']}/{r['n']}", flush=True)
    worst = max(max(r["new"]) for r in rows)
    p95 = max(float(np.percentile(r["new"], 95)) for r in rows)
    print(f"now, cold: worst p95 {p95:.2f} s (target <= 1 s), worst plan {worst:.2f} s "
          "(target <= 3 s); ratio: total time before / now, cold")
    return 0


if __name__ == "__main__":
    sys.exit(main())
