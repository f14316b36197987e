"""Gymnasium environment ``E2EParking-v0``: park the ego in the target slot from camera images.

Composes the world, cameras and goal check; the physics knows nothing of rewards.
Decisions at 10 Hz (``physics_per_step`` = 3 ticks of 1/30 s).

Observation (Dict):
    ``images``   (4, H, W, 3) uint8, cameras front, left, right, rear
    ``ego``      (6,) float32: speed km/h, signed speed m/s, acc_x, acc_y (ego frame, m/s^2),
                 yaw rate rad/s, gear (+1 forward / -1 reverse)
    ``target``   (3,) float32: target slot centre x, y (m) and slot yaw (rad) in the ego frame
Action (Box(4)): throttle 0..1, brake 0..1, steer -1..1, reverse (> 0.5 selects reverse).
Each episode is a :class:`scenarios.sim.episode.EpisodeRunner` episode, judged by
:class:`scenarios.core.goal.EpisodeJudge` exactly as the closed-loop test and the collector are:
``terminated`` on its verdicts CR (collision, reward -1), OR (out of the lot > 10 s,
reward -1), TSR (parked in the target: stopped in its success window for more than 2 s,
reward +1), NTSR / TFR / NTFR (a wrong slot or a failure window, reward 0);
``truncated`` on TR (the time limit). Otherwise the reward is -0.001 x the distance to the
goal. ``info["outcome"]`` names the verdict ("" while the episode runs).
Reset options: ``target_slot``, ``start_offset`` (CARLA-frame metres, as the test protocol),
``weather``, ``scene_seed``, ``condition`` (light and sky, scenarios.core.conditions: noon
by default), ``agents`` (moving people and cars, scenarios.core.agents: 0 by default;
``info["agents"]`` holds their poses, (N, 4) x, y, yaw, visible).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from scenarios.core import goal, lot
from scenarios.render.cameras import CAMERAS
from scenarios.core.clock import CONTROL_HZ, TICKS_PER_CONTROL
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.core.types import Decision, Stop
from scenarios.core.goal import Outcome
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.geometry import pose_in_frame
from scenarios.core.scene import generate_scene
from scenarios.render.sensors import CameraRig
from scenarios.core.vehicle import VehicleParams
from scenarios.sim.world import ParkingWorld


REWARDS = {Outcome.TSR: 1.0, Outcome.CR: -1.0, Outcome.OR: -1.0}  # other verdicts: 0


class _ActionDriver:
    """The env's action as the runner's driver: held for one env step."""

    name = "env"

    def __init__(self, ticks_per_act: int) -> None:
        self.ticks_per_act = ticks_per_act
        self.command = Stop()

    def reset(self, task, world) -> None:
        self.command = Stop()

    def act(self, obs) -> Decision:
        return Decision(self.command)


@dataclass(frozen=True)
class EnvConfig:
    time_limit_s: float = 30.0
    physics_per_step: int = TICKS_PER_CONTROL  # 30 Hz physics, 10 Hz decisions
    speed_limit_kmh: float | None = 7.5
    renderer: str = "auto"

    def __post_init__(self) -> None:
        if self.time_limit_s <= 0 or self.physics_per_step < 1:
            raise ValueError("time_limit_s must be > 0 and physics_per_step >= 1")


class E2EParkingEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None) -> None:
        self.config = config or EnvConfig()
        self.render_mode = render_mode
        cam = CAMERAS[0]
        self.observation_space = spaces.Dict({
            "images": spaces.Box(0, 255, (len(CAMERAS), cam.height, cam.width, 3), np.uint8),
            "ego": spaces.Box(-1e3, 1e3, (6,), np.float32),
            "target": spaces.Box(-1e3, 1e3, (3,), np.float32),
        })
        self.action_space = spaces.Box(np.array([0, 0, -1, 0], np.float32),
                                       np.array([1, 1, 1, 1], np.float32))
        self.world: ParkingWorld | None = None
        self.rig: CameraRig | None = None
        self._scene_key = None
        self._reverse = False
        self._driver = _ActionDriver(self.config.physics_per_step)
        self.runner: EpisodeRunner | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        target = options.get("target_slot") or str(rng.choice(lot.TRAIN_SLOTS))
        offset = float(options.get("start_offset", rng.choice(lot.START_OFFSETS_CARLA)))
        weather = int(options.get("weather", 0))
        scene_seed = int(options.get("scene_seed", rng.integers(0, 2**31 - 1)))
        condition = str(options.get("condition", "noon"))
        agents = int(options.get("agents", 0))  # moving people and cars (scenarios.core.agents)
        key = (scene_seed, target, weather)
        if key != self._scene_key:
            if self.world is not None:
                self.world.close()
            params = VehicleParams(speed_limit_kmh=self.config.speed_limit_kmh)
            self.world = ParkingWorld(generate_scene(scene_seed, target, weather), params,
                                      renderer=self.config.renderer)
            self.rig = CameraRig(self.world)
            self._scene_key = key
        self.world.set_condition(condition)  # RGB only: the scene's geometry stays
        task = TaskSpec("env", "env", "test", scene_seed, target, weather, "flexible",
                         lot.start_pose(target, offset),
                         speed_limit_kmh=self.config.speed_limit_kmh, condition=condition,
                         agents=agents)
        self.runner = EpisodeRunner(self.world, task, self._driver,
                                    EpisodeRules(time_limit_s=self.config.time_limit_s))
        self._reverse = False
        return self._observation(), self._info(collisions=())

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low,
                    self.action_space.high)
        throttle, brake, steer, reverse = float(a[0]), float(a[1]), float(a[2]), a[3] > 0.5
        self._reverse = bool(reverse)
        self._driver.command = Stop(throttle, brake, steer, bool(reverse))
        runner = self.runner
        collisions: tuple = ()
        for _ in range(self.config.physics_per_step):
            if not runner.tick():
                break
        v = runner.verdict
        outcome = v.outcome if v is not None else None  # None: running (or not judged)
        if outcome is Outcome.CR:
            collisions = self.world.collisions()
        s = self.world.state
        err = goal.parking_error(s.x, s.y, s.yaw, self.world.spec.target_slot)
        terminated = outcome is not None and outcome is not Outcome.TR
        truncated = outcome is Outcome.TR
        reward = REWARDS.get(outcome, 0.0) if terminated else -0.001 * err.distance
        info = self._info(collisions, outcome is Outcome.TSR)
        info["outcome"] = outcome.value if outcome is not None else ""
        return self._observation(), reward, terminated, truncated, info

    def _observation(self) -> dict:
        s = self.world.state
        frames = self.rig.render()
        images = np.stack([frames[c.name].rgb for c in CAMERAS])
        t = lot.slot(self.world.spec.target_slot)
        tx, ty, tyaw = pose_in_frame(t.x, t.y, t.goal_yaw, s.x, s.y, s.yaw)
        ego = np.array([s.speed_kmh, s.v, s.accel, s.lateral_accel, s.yaw_rate,
                        -1.0 if self._reverse else 1.0], np.float32)
        return {"images": images, "ego": ego, "target": np.array([tx, ty, tyaw], np.float32)}

    def _info(self, collisions, parked: bool = False) -> dict:
        s = self.world.state
        err = goal.parking_error(s.x, s.y, s.yaw, self.world.spec.target_slot)
        return {"time": self.world.time, "pose": (s.x, s.y, s.yaw), "speed_kmh": s.speed_kmh,
                "collisions": [c.name for c in collisions], "parked": parked,
                "in_lot": self.world.in_lot(), "position_error": err.distance,
                "orientation_error_deg": err.yaw_deg,
                "agents": self.world.agent_poses()}  # (N, 4) x, y, yaw, visible

    def render(self):
        if self.render_mode == "rgb_array" and self.rig is not None:
            return self.rig.render_camera(CAMERAS[0]).rgb
        return None

    def close(self) -> None:
        if self.world is not None:
            self.world.close()
            self.world = None


def make_env(**kwargs) -> E2EParkingEnv:
    return E2EParkingEnv(**kwargs)


__all__ = ["E2EParkingEnv", "EnvConfig", "make_env"]
