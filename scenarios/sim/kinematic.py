"""The world without pybullet: the vehicle model and box collisions, for fast route checks.

Same interface as :class:`scenarios.sim.world.ParkingWorld` for the episode runner and the
drivers (:class:`scenarios.core.types.World`: ``reset``, ``step``, ``state``, ``time``,
``params``, ``spec``, the agents), but collisions are the footprint box against the scene's
obstacle boxes (margin 0) and nothing renders. The expert's route
check (:func:`controls.expert.simulate.simulate_route`) drives in it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Iterable

import numpy as np

from scenarios.core import lot
from scenarios.core.geometry import boxes_overlap_many
from scenarios.core.scene import SceneSpec, obstacle_boxes, obstacles
from scenarios.core.types import Collision, StepResult
from scenarios.core.vehicle import VehicleParams, VehicleState, step as vehicle_step

if TYPE_CHECKING:
    from scenarios.core.agents import Agent
    from scenarios.core.types import Command


class KinematicWorld:
    def __init__(self, spec: SceneSpec, params: VehicleParams | None = None) -> None:
        self.spec = spec
        self.params = params or VehicleParams()
        self.obstacles = obstacles(spec)
        self.boxes = obstacle_boxes(self.obstacles)
        self.state = VehicleState()
        self.time = 0.0
        self.agents: tuple[Agent, ...] = ()
        self._static = self.boxes

    def set_agents(self, agents: Iterable[Agent]) -> None:
        """The task's moving agents (scenarios.core.agents); a parked car one replaces is gone."""
        self.agents = tuple(agents)
        gone = {f"car {a.replaces}" for a in self.agents if a.replaces}
        keep = [i for i, o in enumerate(self.obstacles) if o.name not in gone]
        self._static_obstacles = [self.obstacles[i] for i in keep]
        self._static = self.boxes[keep]

    def agent_poses(self, t: float | None = None) -> np.ndarray:
        from scenarios.core.agents import poses_at

        return poses_at(self.agents, self.time if t is None else t)

    def reset(self, pose: lot.Pose2D) -> VehicleState:
        self.state = VehicleState(pose.x, pose.y, pose.yaw)
        self.time = 0.0
        return self.state

    def step(self, command: Command) -> StepResult:
        c = command
        self.state = vehicle_step(self.params, self.state, c.throttle, c.brake, c.steer,
                                  c.reverse, c.hand_brake)
        self.time += self.params.dt
        return StepResult(self.state, self.collisions(), lot.in_lot(self.state.x,
                                                                   self.state.y))

    def collisions(self) -> tuple[Collision, ...]:
        """The obstacles the footprint overlaps (margin 0), in the scene's order."""
        s = self.state
        pose = np.array([[s.x, s.y, s.yaw]])
        hl, hw = self.params.length / 2, self.params.width / 2
        hits: list[Collision] = []
        if boxes_overlap_many(pose, hl, hw, self._static)[0]:
            obs = getattr(self, "_static_obstacles", self.obstacles)
            hits += [Collision(o.kind, o.name) for o, row in zip(obs, self._static)
                     if boxes_overlap_many(pose, hl, hw, row[None])[0]]
        for a in self.agents:
            x, y, yaw, vis = a.pose_at(self.time)
            if vis and boxes_overlap_many(pose, hl, hw,
                                          np.array([[x, y, yaw, a.half_length,
                                                     a.half_width]]))[0]:
                hits.append(Collision(a.kind, a.name, moving=True))
        return tuple(hits)

    def close(self) -> None:
        pass

    def __enter__(self) -> "KinematicWorld":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
