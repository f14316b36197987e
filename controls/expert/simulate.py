"""Drive the expert through one route in the kinematic model, with the paper's episode rules.

The same checks the closed-loop test applies (REFERENCE section 5, :mod:`scenarios.goal`),
every 30 Hz tick, in this order: collision with any obstacle box (margin 0) -> "collision";
time > ``max_time`` -> "timeout"; centre outside the lot for > 10 s -> "out_of_lot"; then,
only while stopped (no throttle, ~0 speed, reverse gear), the closest free slot's success
window held for more than 2 s -> "success" (target slot) or "wrong_slot".

Times: ``apt`` is the time from the start (t = 0, first command) to the moment the car stands
still in the slot, i.e. the start of the 2 s hold; ``episode_time`` adds the hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controls.command import Command
from controls.expert.driver import Expert
from controls.expert.planner import PlanningError, obstacle_array
from controls.expert.tracker import DECISION_DT
from scenarios import goal, lot
from scenarios.geometry import boxes_overlap_many
from scenarios.scene import SceneSpec, obstacles
from scenarios.vehicle import VehicleParams, VehicleState, step

OUT_OF_LOT_S = 10.0
OUTCOMES = ("success", "wrong_slot", "collision", "timeout", "out_of_lot", "no_plan")


@dataclass
class RouteResult:
    outcome: str  # one of OUTCOMES
    trajectory: np.ndarray  # (T, 5): t s, x m, y m, yaw rad, v m/s at every physics tick
    commands: list[Command] = field(default_factory=list)  # 10 Hz, as applied
    apt: float = math.nan  # s, start -> stopped in the slot
    episode_time: float = math.nan  # s, incl. the success hold
    ape: float = math.nan  # m, footprint centre to slot centre at the end
    aoe_deg: float = math.nan  # deg, axis angle error at the end
    max_speed_kmh: float = 0.0
    collided_with: str = ""
    message: str = ""
    shape_index: int = -1  # which planner candidate was driven

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def summary(self) -> dict:
        return {"outcome": self.outcome, "apt": self.apt, "episode_time": self.episode_time,
                "ape": self.ape, "aoe_deg": self.aoe_deg, "max_speed_kmh": self.max_speed_kmh,
                "collided_with": self.collided_with, "shape_index": self.shape_index}


def simulate_route(scene_spec: SceneSpec, target_slot: str, start_pose: lot.Pose2D,
                   style: str = "gen2", speed_limit_kmh: float | None = 7.5,
                   params: VehicleParams = VehicleParams(), max_time: float = 30.0,
                   expert: Expert | None = None) -> RouteResult:
    """Run one route with the expert (built here unless given) and score it."""
    if expert is None:
        expert = Expert(scene_spec, target_slot, start_pose, style, speed_limit_kmh, params)
    st = VehicleState(start_pose.x, start_pose.y, start_pose.yaw)
    traj = [(0.0, st.x, st.y, st.yaw, st.v)]
    try:
        plan = expert.plan()
    except PlanningError as e:
        return RouteResult("no_plan", np.array(traj), message=str(e))
    obs = obstacles(scene_spec)
    obs_arr = obstacle_array(obs)
    hl, hw = params.length / 2, params.width / 2
    free = scene_spec.free_slots()
    target = lot.slot(target_slot).id
    ticks_per_decision = max(int(round(DECISION_DT / params.dt)), 1)
    n_ticks = int(round(max_time / params.dt))
    commands: list[Command] = []
    cmd = Command()
    hold_since = None
    outside_since = None
    max_speed = 0.0
    result = None
    for k in range(n_ticks):
        t = k * params.dt
        if k % ticks_per_decision == 0:
            cmd = expert.act(st, t)
            commands.append(cmd)
        st = step(params, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse, cmd.hand_brake)
        t = (k + 1) * params.dt
        traj.append((t, st.x, st.y, st.yaw, st.v))
        max_speed = max(max_speed, st.speed_kmh)
        hit = boxes_overlap_many(np.array([[st.x, st.y, st.yaw]]), hl, hw, obs_arr)
        if hit[0]:
            names = [o.name for o, row in zip(obs, obs_arr)
                     if boxes_overlap_many(np.array([[st.x, st.y, st.yaw]]), hl, hw,
                                           row[None])[0]]
            result = RouteResult("collision", np.array(traj), commands, collided_with=names[0])
            break
        if not lot.in_lot(st.x, st.y):
            outside_since = t if outside_since is None else outside_since
            if t - outside_since > OUT_OF_LOT_S:
                result = RouteResult("out_of_lot", np.array(traj), commands)
                break
        else:
            outside_since = None
        if goal.is_stopped(st.speed_kmh, cmd.throttle, cmd.reverse):
            sid = goal.closest_free_slot(st.x, st.y, free)
            err = goal.parking_error(st.x, st.y, st.yaw, sid)
            if goal.SUCCESS_WINDOW.contains(err):
                hold_since = t if hold_since is None else hold_since
                if t - hold_since > goal.HOLD_TIME_S:
                    outcome = "success" if sid == target else "wrong_slot"
                    result = RouteResult(outcome, np.array(traj), commands, apt=hold_since,
                                         episode_time=t, ape=err.distance,
                                         aoe_deg=err.yaw_deg)
                    break
            else:
                hold_since = None
        else:
            hold_since = None
    if result is None:
        result = RouteResult("timeout", np.array(traj), commands)
    result.max_speed_kmh = max_speed
    result.shape_index = plan.candidate
    return result
