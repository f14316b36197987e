"""The contracts between the worlds, the episode runner and the drivers, in one module.

Both worlds (:class:`scenarios.sim.world.ParkingWorld`, pybullet; and
:class:`scenarios.sim.kinematic.KinematicWorld`, box checks) return a :class:`StepResult`
of :class:`Collision` s and satisfy :class:`World`; a driver answers an
:class:`Observation` with a :class:`Decision` (:class:`Driver`). Living here, below the
runner, none of them needs to import the runner (``scenarios.sim.episode``) to speak it.

``.ci/run`` type-checks this module and the two worlds against :class:`World` with mypy
(``[tool.mypy]`` in pyproject.toml; ``scenarios/sim/contract.py`` holds the assignments).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Protocol

if TYPE_CHECKING:  # types only: the runtime needs none of these here
    import numpy as np

    from scenarios.core.agents import Agent
    from scenarios.core.lot import Pose2D
    from scenarios.core.scene import SceneSpec
    from scenarios.core.vehicle import VehicleParams, VehicleState


class Command(Protocol):
    """What a world is driven by: anything with these five fields (``controls.Command``,
    :class:`Stop`, a recorded row)."""

    @property
    def throttle(self) -> float: ...

    @property
    def brake(self) -> float: ...

    @property
    def steer(self) -> float: ...

    @property
    def reverse(self) -> bool: ...

    @property
    def hand_brake(self) -> bool: ...


@dataclass(frozen=True)
class Stop:
    """A command of all zeros (the hold at the start, a driver with nothing to say)."""

    throttle: float = 0.0
    brake: float = 0.0
    steer: float = 0.0
    reverse: bool = False
    hand_brake: bool = False


@dataclass(frozen=True)
class Collision:
    """An obstacle the ego's footprint touches (scenarios.core.scene.Obstacle's kind and name)."""

    kind: str  # "vehicle", "pole", "kerb"; a moving agent's: "pedestrian", "car"
    name: str  # e.g. "car 2-5", "pedestrian 2"
    moving: bool = False  # a moving agent (scenarios.core.agents): the judge's standing rule


@dataclass(frozen=True)
class StepResult:
    """What one ``world.step(command)`` gives back, in either world (pybullet or kinematic)."""

    state: VehicleState
    collisions: tuple[Collision, ...]
    in_lot: bool

    @property
    def collided(self) -> bool:
        return bool(self.collisions)


class World(Protocol):
    """What the episode runner and the drivers use of a world; both worlds satisfy it.

    ``time`` is the world's own clock (s since ``reset``); ``params.dt`` its physics tick.
    """

    spec: SceneSpec
    params: VehicleParams
    state: VehicleState
    time: float
    agents: tuple[Agent, ...]  # the task's moving agents (set_agents); the expert yields to them

    def reset(self, pose: Pose2D) -> VehicleState: ...

    def step(self, command: Command) -> StepResult: ...

    def collisions(self) -> tuple[Collision, ...]: ...

    def set_agents(self, agents: Iterable[Agent]) -> None: ...

    def agent_poses(self, t: float | None = None) -> np.ndarray: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Observation:
    """What a driver may look at: the world (cameras render from it), its state, the time."""

    world: World  # the pybullet one also renders (a model's cameras)
    state: VehicleState
    t: float  # s on the driver's clock (0 when it takes control)


@dataclass(frozen=True)
class Decision:
    """A driver's answer for the ticks until its next ``act``."""

    command: Any = Stop()  # a Command: throttle, brake, steer, reverse, hand_brake
    raw: Any = None  # what the device asked for before quantisation (recorded)
    freeze: bool = False  # no physics, no frame this tick
    end: str = ""  # non-empty: end the episode now, with this reason
    events: tuple[Any, ...] = ()  # the driver's discrete events, for hooks (controls.ControlEvent)


class CannotDrive(Exception):
    """Raised by a driver's ``reset`` when it cannot drive this task (one line why)."""


class Driver(Protocol):
    """Anything that drives: a human device, the scripted pad, the expert, a model."""

    name: str
    ticks_per_act: int  # physics ticks per decision

    def reset(self, task: Any, world: World) -> None: ...

    def act(self, obs: Observation) -> Decision: ...
