"""Drive the expert through one route in the kinematic model, with the paper's episode rules.

The loop is :class:`scenarios.sim.episode.EpisodeRunner` in a
:class:`scenarios.sim.kinematic.KinematicWorld` (no pybullet); the closed-loop test's own judge
(:class:`scenarios.core.goal.EpisodeJudge`) decides, every 30 Hz tick, and its
:class:`scenarios.core.goal.Outcome` is the result's: collision with any obstacle box (margin 0)
-> CR; time > ``max_time`` -> TR; centre outside the lot for > 10 s -> OR; then, only while
stopped (no throttle, ~0 speed, reverse gear), the closest free slot's success window held
for more than 2 s -> TSR (target slot) or NTSR, else its failure window held for more than
2 s -> TFR / NTFR. An expert with no plan has no outcome (None, "no_plan").

Times: ``park_time_s`` is the time from the start (t = 0, first command) to the moment the
car stands still in the slot, i.e. the start of the 2 s hold; ``time_s`` adds the hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controls.command import Command
from controls.expert.driver import Expert, ExpertDriver
from scenarios.core import lot
from scenarios.core.goal import EpisodeResult, Outcome
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.core.types import CannotDrive, Decision
from scenarios.sim.kinematic import KinematicWorld
from scenarios.core.scene import SceneSpec
from scenarios.core.vehicle import VehicleParams

OUT_OF_LOT_S = 10.0
NO_PLAN = "no_plan"  # the outcome's name when the expert had no plan (no episode)


@dataclass
class SimulatedRoute:
    """The expert check's answer: the judge's verdict and figures (the fields of
    :class:`scenarios.core.goal.EpisodeResult`, figures for TSR / NTSR only) and what the
    kinematic run recorded."""

    outcome: Outcome | None  # the judge's verdict; None: the expert had no plan
    trajectory: np.ndarray  # (T, 5): t s, x m, y m, yaw rad, v m/s at every physics tick
    commands: list[Command] = field(default_factory=list)  # 10 Hz, as applied
    park_time_s: float = math.nan  # s, start -> stopped in the slot
    time_s: float = math.nan  # s, incl. the success hold
    position_error_m: float = math.nan  # m, footprint centre to slot centre at the end
    orientation_error_deg: float = math.nan  # deg, axis angle error at the end
    max_speed_kmh: float = 0.0
    collided_with: str = ""
    message: str = ""
    shape_index: int = -1  # which planner candidate was driven

    @property
    def parked(self) -> bool:
        """Parked in the target slot (TSR)."""
        return self.outcome is Outcome.TSR

    @property
    def outcome_name(self) -> str:
        """The outcome as text: its name, or "no_plan"."""
        return NO_PLAN if self.outcome is None else self.outcome.value

    def summary(self) -> dict:
        return {"outcome": self.outcome_name, "park_time_s": self.park_time_s,
                "time_s": self.time_s, "position_error_m": self.position_error_m,
                "orientation_error_deg": self.orientation_error_deg,
                "max_speed_kmh": self.max_speed_kmh, "collided_with": self.collided_with,
                "shape_index": self.shape_index}


def judged_route(verdict: EpisodeResult, rec: "_Record") -> SimulatedRoute:
    """The route's result from the judge's verdict and the run's record."""
    result = SimulatedRoute(verdict.outcome, np.array(rec.traj), rec.commands,
                            collided_with=verdict.collided_with, max_speed_kmh=rec.max_speed)
    if verdict.outcome.at_rest_in_window:
        result.park_time_s, result.time_s = verdict.park_time_s, verdict.time_s
        result.position_error_m = verdict.position_error_m
        result.orientation_error_deg = verdict.orientation_error_deg
    return result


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
                   expert: Expert | None = None,
                   manoeuvre: str = lot.REVERSE_IN) -> SimulatedRoute:
    """Run one route with the expert (built here unless given) and score it."""
    if expert is None:
        expert = Expert(scene_spec, target_slot, start_pose, style, speed_limit_kmh, params,
                        manoeuvre=manoeuvre)
    task = _Task(target_slot, start_pose, style, speed_limit_kmh, expert.manoeuvre)
    world = KinematicWorld(scene_spec, params)
    rules = EpisodeRules(time_limit_s=max_time, out_of_lot_s=OUT_OF_LOT_S)
    world.reset(start_pose)
    rec = _Record(world.state)
    try:
        runner = EpisodeRunner(world, task, ExpertDriver(expert=expert), rules, hooks=[rec])
    except CannotDrive as e:
        return SimulatedRoute(None, np.array(rec.traj), message=str(e))
    result = judged_route(runner.run(), rec)
    result.shape_index = expert.plan().candidate
    return result


@dataclass(frozen=True)
class _Task:
    """The fields of a task spec the runner and the expert's driver read."""

    target_slot: str
    start_pose: lot.Pose2D
    style: str
    speed_limit_kmh: float | None
    manoeuvre: str = lot.REVERSE_IN
