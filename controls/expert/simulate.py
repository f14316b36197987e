"""Drive the expert through one route in the kinematic model, with the paper's episode rules.

The loop is :class:`scenarios.episode.EpisodeRunner` in a
:class:`scenarios.kinematic.KinematicWorld` (no pybullet); the closed-loop test's own judge
(:class:`scenarios.goal.EpisodeJudge`) decides, every 30 Hz tick, in this order: collision with any obstacle box (margin 0) ->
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
from controls.expert.driver import Expert, ExpertDriver
from scenarios import lot
from scenarios.episode import CannotDrive, Decision, EpisodeRules, EpisodeRunner
from scenarios.kinematic import KinematicWorld
from scenarios.scene import SceneSpec
from scenarios.vehicle import VehicleParams

OUT_OF_LOT_S = 10.0
OUTCOMES = ("success", "wrong_slot", "failure", "collision", "timeout", "out_of_lot",
            "no_plan")
# the closed-loop test's verdicts (scenarios.goal.EpisodeJudge) in this module's words
JUDGE_OUTCOMES = {"TSR": "success", "NTSR": "wrong_slot", "TFR": "failure", "NTFR": "failure",
                  "CR": "collision", "TR": "timeout", "OR": "out_of_lot"}


@dataclass
class SimulatedRoute:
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


class _Record:
    """Runner hook: the trajectory at every physics tick, the 10 Hz commands, the top speed."""

    def __init__(self, start) -> None:
        self.traj = [(0.0, start.x, start.y, start.yaw, start.v)]
        self.commands: list[Command] = []
        self.max_speed = 0.0

    def on_control(self, runner: EpisodeRunner, d: Decision) -> None:
        self.commands.append(d.command)

    def on_tick(self, runner: EpisodeRunner, step) -> None:
        st = step.state
        self.traj.append((runner.time, st.x, st.y, st.yaw, st.v))
        self.max_speed = max(self.max_speed, st.speed_kmh)


def simulate_route(scene_spec: SceneSpec, target_slot: str, start_pose: lot.Pose2D,
                   style: str = "gen2", speed_limit_kmh: float | None = 7.5,
                   params: VehicleParams = VehicleParams(), max_time: float = 30.0,
                   expert: Expert | None = None) -> SimulatedRoute:
    """Run one route with the expert (built here unless given) and score it."""
    if expert is None:
        expert = Expert(scene_spec, target_slot, start_pose, style, speed_limit_kmh, params)
    task = _Task(target_slot, start_pose, style, speed_limit_kmh)
    world = KinematicWorld(scene_spec, params)
    rules = EpisodeRules(time_limit_s=max_time, out_of_lot_s=OUT_OF_LOT_S)
    world.reset(start_pose)
    rec = _Record(world.state)
    try:
        runner = EpisodeRunner(world, task, ExpertDriver(expert=expert), rules, hooks=[rec])
    except CannotDrive as e:
        return SimulatedRoute("no_plan", np.array(rec.traj), message=str(e))
    verdict = runner.run()
    outcome = JUDGE_OUTCOMES[verdict.outcome]
    result = SimulatedRoute(outcome, np.array(rec.traj), rec.commands,
                         collided_with=verdict.collided_with)
    if outcome == "success" or outcome == "wrong_slot":
        result.apt, result.episode_time = verdict.settled_s, verdict.time_s
        result.ape, result.aoe_deg = verdict.error.distance, verdict.error.yaw_deg
    result.max_speed_kmh = rec.max_speed
    result.shape_index = expert.plan().candidate
    return result


@dataclass(frozen=True)
class _Task:
    """The fields of a route spec the runner and the expert's driver read."""

    target_slot: str
    start_pose: lot.Pose2D
    style: str
    speed_limit_kmh: float | None
