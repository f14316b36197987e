"""Drive the expert through one route in the kinematic model, with the paper's episode rules.

The closed-loop test's own judge (:class:`scenarios.goal.EpisodeJudge`, REFERENCE section 5)
decides, every 30 Hz tick, in this order: collision with any obstacle box (margin 0) ->
"collision"; time > ``max_time`` -> "timeout"; centre outside the lot for > 10 s ->
"out_of_lot"; then, only while stopped (no throttle, ~0 speed, reverse gear), the closest
free slot's success window held for more than 2 s -> "success" (target slot) or
"wrong_slot", else its failure window held for more than 2 s -> "failure".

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
OUTCOMES = ("success", "wrong_slot", "failure", "collision", "timeout", "out_of_lot",
            "no_plan")
# the closed-loop test's verdicts (scenarios.goal.EpisodeJudge) in this module's words
JUDGE_OUTCOMES = {"TSR": "success", "NTSR": "wrong_slot", "TFR": "failure", "NTFR": "failure",
                  "CR": "collision", "TR": "timeout", "OR": "out_of_lot"}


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
            cmd = expert.act(st, k * params.dt)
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
    if outcome == "success" or outcome == "wrong_slot":
        result.apt, result.episode_time = verdict.settled_s, verdict.time_s
        result.ape, result.aoe_deg = verdict.error.distance, verdict.error.yaw_deg
    result.max_speed_kmh = max_speed
    result.shape_index = plan.candidate
    return result
