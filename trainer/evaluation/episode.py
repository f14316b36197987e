"""One closed-loop test episode in the pybullet world, for a model or the expert.

Protocol (docs/original-pipeline.md, "Closed-loop test"): the loop is
:class:`scenarios.sim.episode.EpisodeRunner` under :data:`scenarios.sim.episode.TEST_PROTOCOL`:
physics at 30 Hz; zero control for the first second, then the driver acts at 10 Hz (the
model applies the first of its four predicted steps); the route's speed limit is the
car's governor; the stall boost; termination by :class:`scenarios.core.goal.EpisodeJudge`
against the closest free slot.

This module imports no torch: :class:`ModelDriver` loads :mod:`trainer.training.predict` (and torch)
only when it is built, so the expert's test runs without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from controls.command import Command
from scenarios.core import goal, lot
from scenarios.core.goal import Outcome
from scenarios.core.clock import TICKS_PER_CONTROL
from scenarios.sim.episode import TEST_PROTOCOL, EpisodeRunner, Trajectory
from scenarios.core.types import Decision, Observation
from scenarios.core.geometry import pose_in_frame
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams
from scenarios.sim.world import ParkingWorld

THREADS_ENV = "PARKING_TORCH_THREADS"  # torch threads of a process that drives a model


def policy_threads(environ=None) -> int | None:
    """Torch intra-op threads for a model driver: ``PARKING_TORCH_THREADS`` (a whole number
    >= 1; ``0`` = leave torch's default, one per core), 1 when unset.

    One thread is the fast choice here: a single observation is too small to split well,
    and beside the physics, the render workers and other jobs every extra thread spins for
    a core. Measured (issue 24): ``Policy.predict`` cost about 390 ms a call in
    ``parking-collect --driver model`` with torch's default against 13 ms with one thread.
    """
    import os

    text = (os.environ if environ is None else environ).get(THREADS_ENV, "").strip()
    if not text:
        return 1
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise ValueError(f"{THREADS_ENV}={text!r}: give a whole number >= 1 (0 = torch's "
                         "default)")
    return n or None


@dataclass
class TaskRecord:
    """One test task: which task, the judge's :class:`scenarios.core.goal.EpisodeResult`, the
    driver's mean call time and the 10 Hz trajectory."""

    route_id: str
    epoch: int
    slot: str
    start: str
    seed: int
    result: goal.EpisodeResult
    ait_s: float = math.nan  # mean policy call wall time
    trajectory: list = field(default_factory=list)  # 10 Hz [t, x, y, yaw, speed_kmh]
    # a task with moving agents only (None: a task without, whose line has none of these)
    agents: int | None = None  # how many moved (scenarios.core.agents.for_task)
    yields: int | None = None  # the driver's yields to them (the expert's; None: not counted)
    yielded_to: list | None = None  # the agent of each yield
    collided_agent: str = ""  # the kind of agent a CR hit ("pedestrian" / "car"), else ""
    excused: list | None = None  # [t, agent] of the contacts that began while the ego stood

    def to_dict(self) -> dict:
        """The task's line of the per-task log (``tasks.jsonl``), in its keys and order;
        the figures under the paper's names (apt_s, ape_m, aoe_deg; read back by
        :meth:`trainer.evaluation.metrics.TaskResult.from_record`), for TSR only (the
        test's APE / AOE / APT average target successes), else NaN."""
        r = self.result
        tsr = r.outcome is Outcome.TSR
        d = {"route_id": self.route_id, "epoch": self.epoch, "slot": self.slot,
             "start": self.start, "seed": self.seed, "outcome": r.outcome.value,
             "time_s": r.time_s, "apt_s": r.park_time_s if tsr else math.nan,
             "ape_m": r.position_error_m if tsr else math.nan,
             "aoe_deg": r.orientation_error_deg if tsr else math.nan,
             "ait_s": self.ait_s, "judged_slot": r.slot,
             "collided_with": r.collided_with, "trajectory": self.trajectory}
        if self.agents is not None:  # keys only on a task with agents (the paper's unchanged)
            d.update(agents=self.agents, yields=self.yields, yielded_to=self.yielded_to,
                     collided_agent=self.collided_agent, excused=self.excused)
        return d


CAMERA_VIEWS = ("model", "agent", "full")


class ModelDriver:
    """A trained checkpoint: renders the four cameras, predicts, applies the first step.

    ``view``: ``"model"`` (default) renders what the model consumes at the size it consumes:
    the model view of its config (:func:`trainer.training.observation.view_profile`, drawn
    supersampled and reduced, RGB alone), as a model-view route records it.
    ``"agent"`` renders each camera's centre crop at the crop's own pixel size
    (:func:`trainer.training.observation.crop_cameras`), RGB alone, resized by the policy;
    the policy's input nearly the same as from the full-size render (a few edge pixels
    differ; tests/test_eval_speed.py, docs/evaluation.md).
    ``"full"`` renders the recorded cameras whole with depth and classes (the path before,
    kept to measure against). ``renderer``: None follows the world's option.

    Target tracking: the first step uses the true target slot in the ego frame; afterwards
    (``track_target``) the target x, y come from the centroid of the target-slot class in the
    previous step's predicted BEV, carried into the current ego frame by odometry.

    ``threads``: torch intra-op threads of this process, set where the policy is built;
    None = :func:`policy_threads` (``PARKING_TORCH_THREADS``, default 1).
    """

    name = "model"
    ticks_per_act = TICKS_PER_CONTROL

    def __init__(self, checkpoint: str, track_target: bool = True, view: str = "model",
                 renderer: str | None = None, policy=None, threads: int | None = None,
                 ensemble: float = 0.0, track_gate: float = 0.0) -> None:
        if view not in CAMERA_VIEWS:
            raise ValueError(f"view must be one of {', '.join(CAMERA_VIEWS)}, got {view!r}")
        if policy is None:
            from trainer.training.predict import Policy

            policy = Policy(checkpoint, threads=threads if threads is not None
                            else policy_threads())
        self.policy = policy
        self.track_target = track_target
        self.view = view
        self.renderer = renderer
        self.ensemble = ensemble  # > 0: temporal ensembling of the chunks (ensemble_step)
        self.track_gate = track_gate  # > 0: m a tracked target may move in one step
        self.ait_s = []

    def reset(self, task, world) -> None:
        from scenarios.render.cameras import CAMERAS
        from scenarios.render.sensors import CameraRig

        cameras = CAMERAS
        self.profile = None
        if self.view == "agent":
            from trainer.training.observation import crop_cameras

            cameras = crop_cameras(CAMERAS, self.policy.cfg)
        elif self.view == "model":
            from trainer.training.observation import view_profile

            self.profile = view_profile(self.policy.cfg)
            cameras = self.profile.render_cameras()
        if getattr(self, "rig", None) is None or self.rig.world is not world \
                or self.rig.cameras != cameras:
            self.rig = CameraRig(world, cameras, renderer=self.renderer)
        self.K = self.rig.intrinsics() if self.profile is None else np.stack(
            [c.intrinsics() for c in self.profile.cameras()]).astype(np.float32)
        self.T = self.rig.extrinsics()
        self.slot = lot.slot(task.target_slot)
        # the goal's heading: the slot's reverse-in one, flipped for a nose-in task
        self.goal_yaw = self.slot.goal_for(getattr(task, "manoeuvre", lot.REVERSE_IN)).yaw
        self._target_world: tuple[float, float] | None = None
        self._reverse = 0.0  # the gear the car is in: the last executed command's
        self._chunks: list[np.ndarray] = []  # the newest chunks, newest first
        self.ait_s = []

    def _target_ego(self, s) -> np.ndarray:
        gx, gy = (self.slot.x, self.slot.y) if self._target_world is None else self._target_world
        x, y, yaw = pose_in_frame(gx, gy, self.goal_yaw, s.x, s.y, s.yaw)
        return np.array([x, y, yaw], np.float32)

    def act(self, obs: Observation) -> Decision:
        s = obs.state
        frames = self.rig.render(s, rgb_only=self.view != "full")
        images = np.stack([frames[c.name].rgb for c in self.rig.cameras])
        if self.profile is not None:
            images = self.profile.reduce(images)[0]
        obs = {"images": images,
               "intrinsics": self.K, "extrinsics": self.T, "target_ego": self._target_ego(s),
               "ego_motion": np.array([s.speed_kmh, s.accel, s.lateral_accel, self._reverse],
                                      np.float32)}
        commands, bev = self.policy.predict(obs)
        self.ait_s.append(self.policy.last_ait_s)
        if self.track_target:
            self._track(bev, s)
        if self.ensemble > 0:
            self._chunks = [commands, *self._chunks][:len(commands)]
            now = ensemble_step(self._chunks, self.ensemble)
        else:
            now = commands[0]
        throttle, brake, steer, reverse = (float(v) for v in now)
        cmd = Command(min(max(throttle, 0.0), 1.0), min(max(brake, 0.0), 1.0),
                      min(max(steer, -1.0), 1.0), reverse > 0.5)
        self._reverse = float(cmd.reverse)
        return Decision(cmd, cmd)

    def _track(self, bev: np.ndarray, s) -> None:
        from scenarios.core.geometry import ego_to_world

        rows, cols = np.nonzero(bev == 2)
        if len(rows) == 0:
            return
        n = bev.shape[0]
        res = 2 * self.policy.cfg.bev_extent / n
        half = n * res / 2
        ex = half - (rows.mean() + 0.5) * res  # row 0 = ahead
        ey = half - (cols.mean() + 0.5) * res  # column 0 = left
        wx, wy = ego_to_world(ex, ey, s.x, s.y, s.yaw)
        new = (float(wx), float(wy))
        if self.track_gate > 0:  # a gated tracker: the slot seen beside it is not it
            old = self._target_world or (self.slot.x, self.slot.y)
            if math.hypot(new[0] - old[0], new[1] - old[1]) > self.track_gate:
                return
        self._target_world = new


def ensemble_step(chunks: list[np.ndarray], m: float) -> np.ndarray:
    """The command for now from the chunks predicted at the last decisions (newest first;
    chunk k predicted step k for now): weights exp(-m k); throttle, brake and steer
    averaged, the gear by the weighted vote (ACT's temporal ensembling, with its weights
    leaning on the newest chunk for m > 0)."""
    steps = np.stack([c[k] for k, c in enumerate(chunks)])
    w = np.exp(-m * np.arange(len(steps)))
    w /= w.sum()
    out = (w[:, None] * steps).sum(axis=0)
    out[3] = float(out[3] > 0.5)
    return out


def run_episode(task: TaskSpec, driver, world: ParkingWorld | None = None,
                time_limit_s: float = goal.EPISODE_TIME_LIMIT_S) -> TaskRecord:
    """Drive one task to its verdict. ``world`` is reused when it holds the task's scene."""
    own = world is None
    if world is None:
        world = make_world(task)
    try:
        traj = Trajectory()
        runner = EpisodeRunner(world, task, driver,
                               replace(TEST_PROTOCOL, time_limit_s=time_limit_s), hooks=[traj])
        verdict = runner.run()
        ait = getattr(driver, "ait_s", None)  # a model's own inference time, else act's
        ait_s = float(np.mean(ait)) if ait else runner.mean_act_s
        rec = TaskRecord(task.route_id, task.epoch, task.target_slot, task.start, task.seed,
                         verdict, ait_s=ait_s, trajectory=traj.points)
        if getattr(task, "agents", 0):
            _agent_fields(rec, driver, world, runner)
        return rec
    finally:
        if own:
            world.close()


def _agent_fields(rec: TaskRecord, driver, world, runner) -> None:
    """What a task with moving agents adds to its record: how many moved, the driver's
    yields (a driver that counts them: the expert), what kind of agent a CR hit, the
    excused contacts."""
    agents = tuple(getattr(world, "agents", ()))
    rec.agents = len(agents)
    if hasattr(driver, "yields"):
        rec.yields = int(driver.yields)
        rec.yielded_to = list(driver.yielded_to)
    kinds = {a.name: a.kind for a in agents}  # a replaced parked car is gone: no clash
    if rec.result.outcome is Outcome.CR:
        rec.collided_agent = kinds.get(rec.result.collided_with, "")
    rec.excused = [[round(float(t), 3), name] for t, name in runner.judge.excused]


def make_world(task: TaskSpec, renderer: str = "auto") -> ParkingWorld:
    spec = generate_scene(task.seed, task.target_slot, task.weather, task.condition)
    return ParkingWorld(spec, VehicleParams(speed_limit_kmh=task.speed_limit_kmh),
                        renderer=renderer)
