"""Drive a route from an arbitrary state in the kinematic model, judged like the closed-loop
test (the same :class:`scenarios.goal.EpisodeJudge` as :func:`simulate_route`).

``driver="label"`` drives with :meth:`Expert.label` (re-plans from wherever the car is);
``driver="act"`` with today's :meth:`Expert.act` (one plan from the start pose, made as if
the car stood there), the recovery benchmark's baseline.
"""

from __future__ import annotations

import time

import numpy as np

from controls.command import Command
from controls.expert.driver import Expert
from controls.expert.planner import PlanningError, obstacle_array
from controls.expert.simulate import JUDGE_OUTCOMES, OUT_OF_LOT_S, RouteResult
from controls.expert.tracker import DECISION_DT
from scenarios import goal, lot
from scenarios.geometry import boxes_overlap_many
from scenarios.scene import SceneSpec, obstacles
from scenarios.vehicle import VehicleParams, VehicleState, step

RECOVERY_TIME_S = 45.0  # s, episode limit from a recovery start


def simulate_from_state(scene_spec: SceneSpec, target_slot: str, state: VehicleState,
                        style: str = "gen2", speed_limit_kmh: float | None = 7.5,
                        params: VehicleParams = VehicleParams(),
                        max_time: float = RECOVERY_TIME_S, driver: str = "label",
                        expert: Expert | None = None) -> tuple[RouteResult, Expert, float]:
    """Run one episode from ``state``; returns (result, expert, plan seconds).

    ``expert`` defaults to one whose route starts at ``state``'s pose. Plan seconds:
    ``label``: its first re-plan (0 if the car never left the expert's own plan);
    ``act``: ``Expert.plan()``.
    """
    if driver not in ("label", "act"):
        raise ValueError(f"driver must be 'label' or 'act', got {driver!r}")
    start = lot.Pose2D(state.x, state.y, state.yaw)
    if expert is None:
        expert = Expert(scene_spec, target_slot, start, style, speed_limit_kmh, params)
    st = state
    traj = [(0.0, st.x, st.y, st.yaw, st.v)]
    plan_s = 0.0
    if driver == "act":
        t0 = time.perf_counter()
        try:
            expert.plan()
        except PlanningError as e:
            return RouteResult("no_plan", np.array(traj), message=str(e)), expert, \
                time.perf_counter() - t0
        plan_s = time.perf_counter() - t0
    obs = obstacles(scene_spec)
    obs_arr = obstacle_array(obs)
    hl, hw = params.length / 2, params.width / 2
    judge = goal.EpisodeJudge(target_slot, scene_spec.free_slots(), time_limit_s=max_time,
                              out_of_lot_s=OUT_OF_LOT_S)
    ticks_per_decision = max(int(round(DECISION_DT / params.dt)), 1)
    commands: list[Command] = []
    cmd = Command()
    max_speed = 0.0
    verdict = None
    k = 0
    while verdict is None:
        if k % ticks_per_decision == 0:
            cmd = expert.act(st, k * params.dt) if driver == "act" else expert.label(st)
            commands.append(cmd)
        st = step(params, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse, cmd.hand_brake)
        k += 1
        t = k * params.dt
        traj.append((t, st.x, st.y, st.yaw, st.v))
        max_speed = max(max_speed, st.speed_kmh)
        pose = np.array([[st.x, st.y, st.yaw]])
        hits = ()
        if boxes_overlap_many(pose, hl, hw, obs_arr)[0]:
            hits = tuple(o.name for o, row in zip(obs, obs_arr)
                         if boxes_overlap_many(pose, hl, hw, row[None])[0])
        verdict = judge.update(t, st.x, st.y, st.yaw, st.speed_kmh, cmd.throttle, cmd.reverse,
                               hits, lot.in_lot(st.x, st.y))
    outcome = JUDGE_OUTCOMES[verdict.outcome]
    result = RouteResult(outcome, np.array(traj), commands, collided_with=verdict.collided_with)
    if outcome in ("success", "wrong_slot"):
        result.apt, result.episode_time = verdict.settled_s, verdict.time_s
        result.ape, result.aoe_deg = verdict.error.distance, verdict.error.yaw_deg
    result.max_speed_kmh = max_speed
    if driver == "label" and expert.replans:
        plan_s = expert.replans[0].seconds
    return result, expert, plan_s

