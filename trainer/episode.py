"""One closed-loop test episode in the pybullet world, for a model or the expert.

Protocol (REFERENCE section 5): physics at 30 Hz; the agent holds zero control for the
first second, then acts at 10 Hz (the model applies the first of its four predicted steps);
the route's speed limit is the car's governor; the stall boost (throttle and brake ~0 and
speed < 2 km/h for more than 10 policy steps -> throttle 0.3 for up to 10 steps, cancelled
by braking); termination by :class:`scenarios.goal.EpisodeJudge` against the closest free
slot.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from controls.command import Command
from scenarios import goal, lot
from scenarios.geometry import pose_in_frame
from scenarios.routes import RouteSpec
from scenarios.scene import generate_scene
from scenarios.vehicle import VehicleParams
from scenarios.world import ParkingWorld

HOLD_START_S = 1.0
TICKS_PER_DECISION = 3
STALL_STEPS = 10  # policy steps of standstill before the boost
BOOST_STEPS = 10
BOOST_THROTTLE = 0.3
STALL_SPEED_KMH = 2.0


@dataclass
class EpisodeResult:
    route_id: str
    epoch: int
    slot: str
    start: str
    seed: int
    outcome: str  # TSR, TFR, NTSR, NTFR, CR, OR, TR
    time_s: float
    apt_s: float = math.nan  # time at which the car came to rest in the success window
    ape_m: float = math.nan
    aoe_deg: float = math.nan
    ait_s: float = math.nan  # mean policy call wall time
    judged_slot: str = ""
    collided_with: str = ""
    trajectory: list = field(default_factory=list)  # 10 Hz [t, x, y, yaw, speed_kmh]

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class Agent:
    """A driver for the closed-loop test: reset per episode, act at 10 Hz."""

    def reset(self, world: ParkingWorld, task: RouteSpec) -> None:  # pragma: no cover
        raise NotImplementedError

    def act(self, world: ParkingWorld, t: float) -> Command:  # pragma: no cover
        raise NotImplementedError

    ait_s: list[float]


class ExpertAgent(Agent):
    def __init__(self, style: str | None = None) -> None:
        self.style = style
        self.ait_s = []

    def reset(self, world, task) -> None:
        from controls.expert import Expert

        self.expert = Expert(world.spec, task.target_slot, task.start_pose,
                             style=self.style or task.style,
                             speed_limit_kmh=task.speed_limit_kmh, params=world.params)
        self.ait_s = []

    def act(self, world, t) -> Command:
        t0 = time.perf_counter()
        cmd = self.expert.act(world.state, t - HOLD_START_S)
        self.ait_s.append(time.perf_counter() - t0)
        return cmd


class ModelAgent(Agent):
    """A trained checkpoint: renders the four cameras, predicts, applies the first step.

    Target tracking: the first step uses the true target slot in the ego frame; afterwards
    (``track_target``) the target x, y come from the centroid of the target-slot class in the
    previous step's predicted BEV, carried into the current ego frame by odometry.
    """

    def __init__(self, checkpoint: str, track_target: bool = True) -> None:
        from trainer.predict import Policy

        self.policy = Policy(checkpoint)
        self.track_target = track_target
        self.ait_s = []

    def reset(self, world, task) -> None:
        from scenarios.sensors import CameraRig

        self.rig = CameraRig(world)
        self.K = self.rig.intrinsics()
        self.T = self.rig.extrinsics()
        self.slot = lot.slot(task.target_slot)
        self._target_world: tuple[float, float] | None = None
        self.ait_s = []

    def _target_ego(self, s) -> np.ndarray:
        gx, gy = (self.slot.x, self.slot.y) if self._target_world is None else self._target_world
        x, y, yaw = pose_in_frame(gx, gy, self.slot.goal_yaw, s.x, s.y, s.yaw)
        return np.array([x, y, yaw], np.float32)

    def act(self, world, t) -> Command:
        s = world.state
        frames = self.rig.render(s)
        obs = {"images": np.stack([frames[c.name].rgb for c in self.rig.cameras]),
               "intrinsics": self.K, "extrinsics": self.T, "target_ego": self._target_ego(s),
               "ego_motion": np.array([s.speed_kmh, s.accel, s.lateral_accel], np.float32)}
        commands, bev = self.policy.predict(obs)
        self.ait_s.append(self.policy.last_ait_s)
        if self.track_target:
            self._track(bev, s)
        throttle, brake, steer, reverse = (float(v) for v in commands[0])
        return Command(min(max(throttle, 0.0), 1.0), min(max(brake, 0.0), 1.0),
                       min(max(steer, -1.0), 1.0), reverse > 0.5)

    def _track(self, bev: np.ndarray, s) -> None:
        from scenarios.geometry import ego_to_world

        rows, cols = np.nonzero(bev == 2)
        if len(rows) == 0:
            return
        n = bev.shape[0]
        res = 2 * self.policy.cfg.bev_extent / n
        half = n * res / 2
        ex = half - (rows.mean() + 0.5) * res  # row 0 = ahead
        ey = half - (cols.mean() + 0.5) * res  # column 0 = left
        wx, wy = ego_to_world(ex, ey, s.x, s.y, s.yaw)
        self._target_world = (float(wx), float(wy))


class StallBoost:
    """The original's anti-stall rule, as a pure state machine over policy steps."""

    def __init__(self) -> None:
        self.still = 0
        self.boost_left = 0

    def apply(self, cmd: Command, speed_kmh: float) -> Command:
        if cmd.brake > 0.05:
            self.boost_left = 0
            self.still = 0
            return cmd
        if self.boost_left > 0:
            self.boost_left -= 1
            return Command(BOOST_THROTTLE, 0.0, cmd.steer, cmd.reverse, cmd.hand_brake)
        if cmd.throttle < 0.05 and speed_kmh < STALL_SPEED_KMH:
            self.still += 1
            if self.still > STALL_STEPS:
                self.still = 0
                self.boost_left = BOOST_STEPS - 1
                return Command(BOOST_THROTTLE, 0.0, cmd.steer, cmd.reverse, cmd.hand_brake)
        else:
            self.still = 0
        return cmd


def run_episode(task: RouteSpec, agent: Agent, world: ParkingWorld | None = None,
                time_limit_s: float = goal.EPISODE_TIME_LIMIT_S) -> EpisodeResult:
    """Drive one task to its verdict. ``world`` is reused when it holds the task's scene."""
    own = world is None
    if world is None:
        world = make_world(task)
    try:
        world.reset(task.start_pose)
        agent.reset(world, task)
        judge = goal.EpisodeJudge(task.target_slot, world.spec.free_slots(), time_limit_s)
        boost = StallBoost()
        cmd = Command()
        traj = []
        tick = 0
        verdict = None
        while verdict is None:
            t = tick * world.params.dt
            if tick % TICKS_PER_DECISION == 0:
                s = world.state
                traj.append(_traj_point(t, s))
                if t < HOLD_START_S - 1e-9:
                    cmd = Command()
                else:
                    cmd = boost.apply(agent.act(world, t), s.speed_kmh)
            r = world.step(cmd)
            tick += 1
            s = r.state
            verdict = judge.update(tick * world.params.dt, s.x, s.y, s.yaw, s.speed_kmh,
                                   cmd.throttle, cmd.reverse, r.collisions, r.in_lot)
        s = world.state
        traj.append(_traj_point(verdict.time_s, s))
        res = EpisodeResult(task.route_id, task.epoch, task.target_slot, task.start, task.seed,
                            verdict.outcome, verdict.time_s, judged_slot=verdict.slot,
                            collided_with=verdict.collided_with, trajectory=traj,
                            ait_s=float(np.mean(agent.ait_s)) if agent.ait_s else math.nan)
        if verdict.outcome == "TSR":
            res.apt_s = verdict.settled_s
            res.ape_m = verdict.error.distance
            res.aoe_deg = verdict.error.yaw_deg
        return res
    finally:
        if own:
            world.close()


def _traj_point(t: float, s) -> list[float]:
    """[t s, x m, y m, yaw rad, speed km/h], rounded to what a plot or a check needs."""
    return [round(t, 3), round(s.x, 4), round(s.y, 4), round(s.yaw, 5), round(s.speed_kmh, 3)]


def make_world(task: RouteSpec) -> ParkingWorld:
    spec = generate_scene(task.seed, task.target_slot, task.weather)
    return ParkingWorld(spec, VehicleParams(speed_limit_kmh=task.speed_limit_kmh))
