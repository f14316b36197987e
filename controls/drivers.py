"""Who drives, behind the episode runner's one driver interface (:mod:`scenarios.episode`).

- :class:`DeviceDriver`: a human device (gamepad, keyboard) or the scripted virtual pad,
  read every physics tick (30 Hz). The loop hands it the pygame events it took from the
  queue (:meth:`DeviceDriver.feed`) before each tick. Its events become the decision's
  ``end`` (restart), ``freeze`` (a lost controller once the car has stopped, and one tick
  after it is back) and ``events`` (pause, quit-after-route: the collector's business).
- :class:`ExpertDriver`: the automatic expert (:class:`controls.expert.Expert`), deciding
  at 10 Hz on the true ego state.

A trained model's driver is ``trainer.agent.ModelDriver`` (it needs torch); all of them
have ``name``, ``ticks_per_act``, ``reset(task, world)`` and ``act(observation)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from controls.command import Command, ControlEvent
from controls.device import DEFAULT_FRAME_MS, ControlDevice, DeviceError
from scenarios.clock import TICKS_PER_CONTROL
from scenarios.episode import CannotDrive, Decision, Observation
from scenarios.goal import STOPPED_SPEED_KMH

DRIVERS = ("gamepad", "keyboard", "virtual", "auto")


class DriverError(DeviceError):
    """A driver cannot be used as asked (one line for the user)."""


@dataclass(frozen=True)
class DriverConfig:
    kind: str  # one of DRIVERS
    script: str | None = None  # virtual: the script file (or a bundled name)
    gamepad_index: int = 0
    rumble: bool = True  # the pad's rumble pulses (controls/rumble.py); False = off

    def __post_init__(self) -> None:
        if self.kind not in DRIVERS:
            raise DriverError(f"unknown driver {self.kind!r}: use one of {', '.join(DRIVERS)}")
        if (self.kind == "virtual") != (self.script is not None):
            raise DriverError("--script FILE goes with --driver virtual (and only with it)")

    @property
    def human(self) -> bool:
        """Human-style drivers are paced to real time by default."""
        return self.kind != "auto"


class DeviceDriver:
    """A device from :mod:`controls` as a driver: one read per physics tick."""

    ticks_per_act = 1
    uses_pygame = True  # the loop must pump the pygame queue and feed the events

    def __init__(self, device: ControlDevice, name: str, scripted: bool = False) -> None:
        self.device = device
        self.name = name
        self.scripted = scripted  # a script timed on the episode clock (the virtual pad)
        self._events: Sequence[Any] = ()
        self.lost = False
        self._just_back = False

    def connect(self) -> None:
        self.device.connect()

    def close(self) -> None:
        if self.device.connected:
            self.device.disconnect()

    def feed(self, events: Sequence[Any]) -> None:
        """The pygame events of this tick (the loop owns ``pygame.event.get()``)."""
        self._events = events

    def rumble(self, pattern: str) -> None:
        """A rumble pattern on the device where it has one (controls/rumble.py)."""
        fn = getattr(self.device, "rumble", None)
        if fn is not None:
            fn(pattern)

    def poll(self, t: float | None = None) -> None:
        """Between episodes (the review screen): a scripted pad posts its steps due by
        script time ``t``; a pattern's later rumble pulses go out."""
        if self.scripted and t is not None:
            self.device.virtual.tick(t)
        rumbler = getattr(self.device, "rumbler", None)
        if rumbler is not None:
            rumbler.poll()

    def reset(self, task, world) -> None:
        """A new attempt at the route's start pose: the device is back at rest."""
        if self.scripted:
            self.device.rewind()  # a virtual pad replays its script for every attempt
        else:
            self.device.reset()
        self.lost = self._just_back = False

    def act(self, obs: Observation) -> Decision:
        if self.scripted:
            reading = self.device.read(self._events, frame_ms=DEFAULT_FRAME_MS, sim_time=obs.t)
        else:
            reading = self.device.read(self._events, frame_ms=DEFAULT_FRAME_MS)
        self._events = ()
        end = ""
        for ev in reading.events:
            if ev is ControlEvent.RESTART_ROUTE:
                end = "restart"
            elif ev is ControlEvent.CONTROLLER_LOST:
                self.lost = True
            elif ev is ControlEvent.CONTROLLER_BACK:
                self.lost = False
                self._just_back = True
        # a reconnected pad reads "at rest" until its first input: resume a tick later,
        # with the first command read from the pad's fresh state
        freeze = self._just_back or (self.lost and obs.state.speed_kmh < STOPPED_SPEED_KMH)
        self._just_back = False
        return Decision(reading.command, reading.raw, freeze=freeze, end=end,
                        events=reading.events)


class ExpertDriver:
    """The automatic expert: plans at reset, decides at 10 Hz on the true state."""

    name = "auto"
    ticks_per_act = TICKS_PER_CONTROL
    uses_pygame = False

    def __init__(self, style: str | None = None, expert=None, label: bool = False) -> None:
        self.style = style  # None: the route's own style
        self.expert = expert  # a prebuilt Expert (kept across resets), or None
        self._prebuilt = expert is not None
        # label: drive by Expert.label (re-plans from wherever the car is) instead of act
        # (tracks the plan made at the start pose)
        self.label = label

    def connect(self) -> None: ...

    def close(self) -> None: ...

    def reset(self, task, world) -> None:
        if not self._prebuilt:
            from controls.expert import Expert

            self.expert = Expert(world.spec, task.target_slot, task.start_pose,
                                 style=self.style or task.style,
                                 speed_limit_kmh=task.speed_limit_kmh, params=world.params)

        if self.label:
            return  # label plans from the state it is asked about
        from controls.expert import PlanningError

        try:
            self.expert.plan()
        except PlanningError as e:
            raise CannotDrive(str(e)) from None

    def act(self, obs: Observation) -> Decision:
        if self.label:
            cmd = self.expert.label(obs.state)
        else:
            cmd = self.expert.act(obs.state, obs.t)
        return Decision(cmd, cmd)  # the expert's command is already on the grid


class ReplayDriver:
    """Replays a list of commands at 10 Hz (a recorded route's ``frames/command``), then
    holds the brake: for re-driving a route in another world or under another judge."""

    name = "replay"
    ticks_per_act = TICKS_PER_CONTROL

    def __init__(self, commands) -> None:
        self.commands = [c if isinstance(c, Command) else
                         Command(float(c[0]), float(c[1]), float(c[2]), bool(c[3]),
                                 bool(c[4]) if len(c) > 4 else False) for c in commands]
        self._i = 0

    def reset(self, task, world) -> None:
        self._i = 0

    def act(self, obs: Observation) -> Decision:
        if self._i < len(self.commands):
            cmd = self.commands[self._i]
            self._i += 1
        else:
            last = self.commands[-1] if self.commands else Command()
            cmd = Command(0.0, 1.0, 0.0, last.reverse)
        return Decision(cmd, cmd)


def make_driver(cfg: DriverConfig):
    """Build (not connect) the driver a config names. Raises DriverError."""
    if cfg.kind == "auto":
        return ExpertDriver()
    if cfg.kind == "keyboard":
        from controls.keyboard import Keyboard

        return DeviceDriver(Keyboard(), "keyboard")
    if cfg.kind == "virtual":
        from controls.virtual import ScriptError, VirtualGamepad

        try:
            pad = VirtualGamepad(cfg.script)
            pad.rumbler.enabled = cfg.rumble
            return DeviceDriver(pad, "virtual", scripted=True)
        except ScriptError as e:
            raise DriverError(str(e)) from None
    from controls.gamepad import Gamepad

    from controls.mapping import GamepadConfig

    return DeviceDriver(Gamepad(GamepadConfig(rumble=cfg.rumble), index=cfg.gamepad_index),
                        "gamepad")


def gamepad_connected() -> bool:
    """Whether SDL sees a joystick / game controller now (for the default driver)."""
    import pygame

    from controls.gamepad import init_pads

    init_pads()
    return pygame.joystick.get_count() > 0


__all__ = ["DRIVERS", "DriverConfig", "DriverError", "DeviceDriver", "ExpertDriver", "ReplayDriver",
           "make_driver", "gamepad_connected", "Command"]
