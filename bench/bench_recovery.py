"""Recovery benchmark: the expert parks from perturbed states of its own routes.

    python bench/bench_recovery.py              # 1000 start states (the reported run)
    python bench/bench_recovery.py --n 60       # a quick run

Start states: the test protocol's scenes (16 test slots, seed = slot index, six starts) in
the three weathers; state i takes slot i mod 16, weather (i div 16) mod 3, start
(i div 48) mod 6, and its own ``random.Random(i)``. From the gen2 expert's route of that task
a tick is drawn and perturbed by +-1.5 m in x and y and +-30 deg in heading, by kind
(i mod 5): ``route`` (any tick), ``in_slot`` (a tick with the car at least half inside the
target slot's column, 1-3.5 m from the slot centre along the slot), ``past`` (the forward
stop, then 0.5-3 m farther along the aisle), ``near`` (a perturbation that leaves the
footprint within 0.4 m of a kerb or a parked car; up to 300 draws) and again ``route``.
Half the states stand still; the other half roll at 0.5-2.0 m/s, forward or backward (both
gears), wheels at up to +-0.6 steer. A state is kept only if its footprint is free, its
centre is in the lot, it is not already parked (success window) and, when rolling, a full
stop from it is collision free (otherwise no driver could avoid the collision).

Each state is driven twice in the kinematic model and judged by the closed-loop test's
EpisodeJudge (45 s limit): with ``Expert.label`` of the route's own expert (planned from the
route's start; it re-plans once the car is off that plan) and, as the baseline, today's
``Expert.act`` of an expert whose start pose is the state (today's planner, one plan, made as
if the car stood there). Plan times: the label's first re-plan and the baseline's
``Expert.plan()``, same run.
"""

from __future__ import annotations

import argparse
import math
import platform
import random
import statistics
import sys
import time

import numpy as np

from controls.expert import Expert, simulate_route
from controls.expert.recovery import simulate_from_state
from controls.expert.simulate import NO_PLAN
from controls.expert.search import clearance
from scenarios.core import goal, lot
from scenarios.core.geometry import boxes_overlap_many
from scenarios.tasks.taskspec import POSITION_OFFSETS_CARLA, POSITIONS
from scenarios.core.scene import generate_scene, obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleParams, VehicleState, step

KINDS = ("route", "in_slot", "past", "near", "route")
POS_RANGE = 1.5  # m
YAW_RANGE = math.radians(30.0)
NEAR = 0.4  # m


def _route(cache, slot_id, pos, params):
    key = (slot_id, pos)
    if key not in cache:
        k = lot.TEST_SLOTS.index(slot_id)
        spec = generate_scene(k, slot_id, 0)
        start = lot.start_pose(slot_id, POSITION_OFFSETS_CARLA[pos])
        res = simulate_route(spec, slot_id, start, "gen2", 7.5, params)
        cache[key] = res.trajectory
    return cache[key]


def _stop_is_free(st: VehicleState, obs: np.ndarray, params: VehicleParams) -> bool:
    poses = []
    for _ in range(60):
        if abs(st.v) < 1e-9:
            break
        st = step(params, st, 0.0, 1.0, 0.0, st.v < 0)
        poses.append((st.x, st.y, st.yaw))
    return not poses or not boxes_overlap_many(np.array(poses), params.length / 2,
                                               params.width / 2, obs).any()


def draw_state(i: int, cache: dict, params: VehicleParams):
    """(spec, slot, kind, state, clearance, route start) of start state i (deterministic)."""
    slot_id = lot.TEST_SLOTS[i % 16]
    weather = (i // 16) % 3
    pos = POSITIONS[(i // 48) % 6]
    kind = KINDS[i % len(KINDS)]
    rng = random.Random(i)
    spec = generate_scene(lot.TEST_SLOTS.index(slot_id), slot_id, weather)
    obs = obstacle_boxes(obstacles(spec))
    tr = _route(cache, slot_id, pos, params)
    route_start = lot.start_pose(slot_id, POSITION_OFFSETS_CARLA[pos])
    s = lot.slot(slot_id)
    along = np.abs(tr[:, 1] - s.x)
    if kind == "in_slot":
        pool = np.flatnonzero((along >= 1.0) & (along <= 3.5) & (np.abs(tr[:, 2] - s.y) < 1.5))
    elif kind == "past":
        moving = np.abs(tr[:, 4]) > 1e-9
        m0 = int(np.argmax(moving))
        pool = np.array([m0 + int(np.argmax(~moving[m0:]))])  # the first stop
    else:
        pool = np.arange(len(tr))
    best = None
    for _ in range(300):
        _t, x, y, yaw, _v = tr[int(rng.choice(pool))]
        if kind == "past":
            y += math.copysign(rng.uniform(0.5, 3.0), math.sin(yaw))
        x += rng.uniform(-POS_RANGE, POS_RANGE)
        y += rng.uniform(-POS_RANGE, POS_RANGE)
        yaw = lot.wrap_angle(yaw + rng.uniform(-YAW_RANGE, YAW_RANGE))
        moving = rng.random() < 0.5
        v = rng.choice((-1, 1)) * rng.uniform(0.5, 2.0) if moving else 0.0
        wheel = rng.uniform(-0.6, 0.6) * params.max_steer_angle
        st = VehicleState(float(x), float(y), float(yaw), v, wheel)
        c = clearance((st.x, st.y, st.yaw), obs, params)
        if c < 0 or not lot.in_lot(st.x, st.y):
            continue
        err = goal.parking_error(st.x, st.y, st.yaw, slot_id)
        if goal.SUCCESS_WINDOW.contains(err):
            continue
        if moving and not _stop_is_free(st, obs, params):
            continue
        if kind == "near":
            if c < NEAR:
                return spec, slot_id, kind, st, c, route_start
            if best is None or c < best[4]:
                best = (spec, slot_id, kind, st, c, route_start)
            continue
        return spec, slot_id, kind, st, c, route_start
    if best is None:
        raise RuntimeError(f"state {i}: no valid draw")
    return best


def label_cost(cache: dict, params: VehicleParams) -> tuple[float, float, int]:
    """Mean seconds per call of ``label`` and of ``act`` on the unperturbed routes (the
    16 test slots, first start each), both fed the same states; and the calls compared."""
    t_label = t_act = 0.0
    n = 0
    for slot_id in lot.TEST_SLOTS:
        spec = generate_scene(lot.TEST_SLOTS.index(slot_id), slot_id, 0)
        start = lot.start_pose(slot_id, POSITION_OFFSETS_CARLA[POSITIONS[0]])
        res = simulate_route(spec, slot_id, start, "gen2", 7.5, params)
        a = Expert(spec, slot_id, start, "gen2", 7.5, params)
        b = Expert(spec, slot_id, start, "gen2", 7.5, params)
        a.plan()
        b.plan()
        st = VehicleState(start.x, start.y, start.yaw)
        for cmd in res.commands:
            t0 = time.perf_counter()
            a.act(st)
            t1 = time.perf_counter()
            b.label(st)
            t_act += t1 - t0
            t_label += time.perf_counter() - t1
            n += 1
            for _ in range(3):
                st = step(params, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse)
    return t_label / n, t_act / n, n


def pct(xs, q):
    return float(np.percentile(np.asarray(xs) * 1000, q)) if xs else math.nan


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="start states (default 1000)")
    ap.add_argument("--no-baseline", action="store_true", help="skip today's planner")
    ap.add_argument("--verbose", action="store_true", help="one line per failure")
    ap.add_argument("--world", choices=("kinematic", "pybullet"), default="kinematic",
                    help="where the episodes drive: the kinematic model's box collisions "
                         "(default) or the pybullet world's collisions by object")
    return ap.parse_args(argv)


def run_state(i: int, a: argparse.Namespace, cache: dict, params, world_for) -> dict:
    """Drive start state ``i`` with the route's own expert (and the baseline): one row."""
    spec, slot_id, kind, st, c, route_start = draw_state(i, cache, params)
    ex = Expert(spec, slot_id, route_start, "gen2", 7.5, params)  # the route's own expert
    res, ex, plan_s = simulate_from_state(spec, slot_id, st, driver="label", params=params,
                                          expert=ex, world=world_for(spec))
    rp = ex.replans
    row = {"i": i, "kind": kind, "moving": st.v != 0.0, "clearance": c,
           "outcome": res.outcome_name, "park_time_s": res.park_time_s, "plan_s": plan_s,
           "replan_s": [r.seconds for r in rp], "sources": [r.source for r in rp],
           "gears": rp[-1].gear_changes if rp else 0, "calls": len(res.commands),
           "collided_with": res.collided_with}
    if not a.no_baseline:
        b, _, b_plan = simulate_from_state(spec, slot_id, st, driver="act", params=params,
                                           world=world_for(spec))
        row["base_outcome"], row["base_plan_s"] = b.outcome_name, b_plan
    if a.verbose and not res.parked:
        print(f"  state {i} {kind} {slot_id} ({st.x:.2f}, {st.y:.2f}, "
              f"{math.degrees(st.yaw):.0f} deg, v {st.v:.2f}): {res.outcome_name} "
              f"{res.collided_with} {[r.source for r in rp]}", flush=True)
    return row


def run_states(a: argparse.Namespace, cache: dict, params) -> list[dict]:
    """Every start state's row; in the pybullet world one world per scene, reused."""
    worlds: dict = {}

    def world_for(spec):
        if a.world == "kinematic":
            return None
        key = spec.to_json()
        if key not in worlds:
            from scenarios.sim.world import ParkingWorld

            worlds[key] = ParkingWorld(spec, params, renderer="tiny")
        return worlds[key]

    t_all = time.perf_counter()
    rows = []
    for i in range(a.n):
        rows.append(run_state(i, a, cache, params, world_for))
        if (i + 1) % 100 == 0:
            print(f"  {i + 1}/{a.n} states, {time.perf_counter() - t_all:.0f} s", flush=True)
    return rows


def _count(values) -> dict:
    out: dict = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return out


def report_recovery(rows: list[dict], wall: float) -> None:
    """Parked / collided, by kind of start, moving or not, near an obstacle."""
    n = len(rows)
    ok = sum(r["outcome"] == "TSR" for r in rows)
    coll = sum(r["outcome"] == "CR" for r in rows)
    outcomes = _count(r["outcome"] for r in rows)
    print(f"machine: {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}; {n} start states, wall {wall:.0f} s")
    print(f"recovery (Expert.label): {ok}/{n} parked = {100 * ok / n:.1f} %, collisions {coll}; "
          f"outcomes {outcomes}")
    for kind in sorted(set(KINDS)):
        sub = [r for r in rows if r["kind"] == kind]
        print(f"  {kind:8s} {sum(r['outcome'] == 'TSR' for r in sub)}/{len(sub)}")
    for moving in (False, True):
        sub = [r for r in rows if r["moving"] == moving]
        print(f"  {'rolling ' if moving else 'standing'} "
              f"{sum(r['outcome'] == 'TSR' for r in sub)}/{len(sub)}")
    near = [r for r in rows if r["clearance"] < NEAR]
    print(f"  within {NEAR} m of an obstacle: {sum(r['outcome'] == 'TSR' for r in near)}"
          f"/{len(near)}")


def report_plans(rows: list[dict], per_label: float, per_act: float, n_calls: int) -> None:
    """Re-plan times, gear changes, the label's cost per call and the time to park."""
    first = [r["plan_s"] for r in rows if r["replan_s"]]
    every = [s for r in rows for s in r["replan_s"]]
    sources = _count(s for r in rows for s in r["sources"])
    print(f"first re-plan from the state: median {pct(first, 50):.1f} ms, p95 "
          f"{pct(first, 95):.1f} ms, max {pct(first, 100):.1f} ms ({len(first)} states; the "
          f"others stayed in the route's own plan)")
    print(f"every re-plan: median {pct(every, 50):.1f} ms, p95 {pct(every, 95):.1f} ms "
          f"({len(every)}, by source {sources})")
    gears = _count(r["gears"] for r in rows if r["sources"] and r["sources"][-1] != "failed")
    print(f"gear changes of the last plan: {dict(sorted(gears.items()))}")
    print(f"label per call on the unperturbed routes: {per_label * 1e6:.0f} us, act "
          f"{per_act * 1e6:.0f} us (ratio {per_label / per_act:.2f}x, {n_calls} calls)")
    apts = [r["park_time_s"] for r in rows if r["outcome"] == "TSR"]
    if apts:
        print(f"time to park: median {statistics.median(apts):.1f} s, "
              f"max {max(apts):.1f} s, over 30 s: {sum(t > 30 for t in apts)}")


def report_baseline(rows: list[dict]) -> None:
    """Today's planner (Expert.act) from the same states, and the plan-time ratio."""
    n = len(rows)
    first = [r["plan_s"] for r in rows if r["replan_s"]]
    bok = sum(r["base_outcome"] == "TSR" for r in rows)
    bout = _count(r["base_outcome"] for r in rows)
    bplan = [r["base_plan_s"] for r in rows if r["base_outcome"] != NO_PLAN]
    print(f"baseline (today's planner, Expert.act): {bok}/{n} parked = "
          f"{100 * bok / n:.1f} %; outcomes {bout}")
    print(f"baseline plan: median {pct(bplan, 50):.1f} ms, p95 {pct(bplan, 95):.1f} ms "
          f"({len(bplan)} planned)")
    if bplan and first:
        print(f"ratio plan time / baseline plan: median "
              f"{pct(first, 50) / pct(bplan, 50):.2f}x, p95 "
              f"{pct(first, 95) / pct(bplan, 95):.2f}x")


def main(argv=None) -> int:
    a = parse_args(argv)
    if a.n < 1:
        print("bench_recovery: --n must be >= 1", file=sys.stderr)
        return 2
    params = VehicleParams()
    cache: dict = {}
    t_all = time.perf_counter()
    rows = run_states(a, cache, params)
    wall = time.perf_counter() - t_all
    per_label, per_act, n_calls = label_cost(cache, params)
    report_recovery(rows, wall)
    report_plans(rows, per_label, per_act, n_calls)
    if not a.no_baseline:
        report_baseline(rows)
    ok = sum(r["outcome"] == "TSR" for r in rows)
    return 0 if ok >= 0.99 * len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
