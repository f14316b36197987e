"""Who drives: a human device (gamepad, keyboard, scripted virtual pad) or the expert.

Every driver gives, once per 30 Hz physics tick, a :class:`controls.DeviceReading` (raw
command, quantised command, events). Human devices are read every tick; the expert decides
at 10 Hz (every third tick) and holds its command in between, as the closed-loop agent does.
The devices keep their own gear; ``begin_attempt`` puts them back at rest for a new try.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from controls.command import Command
from controls.device import DEFAULT_FRAME_MS, ControlDevice, DeviceError, DeviceReading
from scenarios.routes import RouteSpec
from scenarios.scene import SceneSpec
from scenarios.vehicle import VehicleParams, VehicleState

DRIVERS = ("gamepad", "keyboard", "virtual", "auto")
DECISION_EVERY = 3  # physics ticks per 10 Hz decision


class DriverError(DeviceError):
    """A driver cannot be used as asked (one line for the user)."""


@dataclass(frozen=True)
class DriverConfig:
    kind: str  # one of DRIVERS
    script: str | None = None  # virtual: the script file (or a bundled name)
    gamepad_index: int = 0

    def __post_init__(self) -> None:
        if self.kind not in DRIVERS:
            raise DriverError(f"unknown driver {self.kind!r}: use one of {', '.join(DRIVERS)}")
        if (self.kind == "virtual") != (self.script is not None):
            raise DriverError("--script FILE goes with --driver virtual (and only with it)")

    @property
    def human(self) -> bool:
        """Human-style drivers are paced to real time by default."""
        return self.kind != "auto"


class Driver:
    name = ""
    uses_pygame = True  # reads pygame events (the loop must pump the queue)

    def connect(self) -> None: ...

    def close(self) -> None: ...

    def begin_attempt(self, spec: RouteSpec, scene: SceneSpec, params: VehicleParams) -> None:
        """A new attempt starts at the route's start pose."""

    def read(self, events: Sequence[Any], tick: int, loop_time: float,
             state: VehicleState) -> DeviceReading:
        raise NotImplementedError


class DeviceDriver(Driver):
    """A human-style device from :mod:`controls`."""

    def __init__(self, device: ControlDevice, name: str) -> None:
        self.device = device
        self.name = name

    def connect(self) -> None:
        self.device.connect()

    def close(self) -> None:
        if self.device.connected:
            self.device.disconnect()

    def begin_attempt(self, spec, scene, params) -> None:
        rewind = getattr(self.device, "rewind", None)
        if rewind is not None:  # a virtual pad replays its script for every attempt
            rewind()
        else:
            self.device.reset()

    def read(self, events, tick, loop_time, state) -> DeviceReading:
        if hasattr(self.device, "virtual"):  # script timed on the attempt's loop clock
            return self.device.read(events, frame_ms=DEFAULT_FRAME_MS, sim_time=loop_time)
        return self.device.read(events, frame_ms=DEFAULT_FRAME_MS)


class ExpertDriver(Driver):
    """The automatic expert (:class:`controls.expert.Expert`)."""

    name = "auto"
    uses_pygame = False

    def __init__(self) -> None:
        self.expert = None
        self._held = DeviceReading(Command(), Command())

    def begin_attempt(self, spec, scene, params) -> None:
        from controls.expert import Expert

        self.expert = Expert(scene, spec.target_slot, spec.start_pose, style=spec.style,
                             speed_limit_kmh=spec.speed_limit_kmh, params=params)
        self._held = DeviceReading(Command(), Command())

    def plan_problem(self) -> str | None:
        """Why the expert cannot drive this route, or None."""
        from controls.expert import PlanningError

        try:
            self.expert.plan()
        except PlanningError as e:
            return str(e)
        return None

    def read(self, events, tick, loop_time, state) -> DeviceReading:
        if tick % DECISION_EVERY == 0:
            cmd = self.expert.act(state, loop_time)
            self._held = DeviceReading(cmd, cmd)  # the expert's command is already on the grid
        return self._held


def make_driver(cfg: DriverConfig) -> Driver:
    """Build (not connect) the driver a config names. Raises DriverError."""
    if cfg.kind == "auto":
        return ExpertDriver()
    if cfg.kind == "keyboard":
        from controls.keyboard import Keyboard

        return DeviceDriver(Keyboard(), "keyboard")
    if cfg.kind == "virtual":
        from controls.virtual import ScriptError, VirtualGamepad

        try:
            return DeviceDriver(VirtualGamepad(cfg.script), "virtual")
        except ScriptError as e:
            raise DriverError(str(e)) from None
    from controls.gamepad import Gamepad

    return DeviceDriver(Gamepad(index=cfg.gamepad_index), "gamepad")


def gamepad_connected() -> bool:
    """Whether SDL sees a joystick / game controller now (for the default driver)."""
    from controls.gamepad import init_pads
    import pygame

    init_pads()
    return pygame.joystick.get_count() > 0
