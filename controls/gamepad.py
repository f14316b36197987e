"""XBOX-style gamepad through SDL's GameController API, with a raw-joystick fallback.

Default mapping (remappable in TOML, see :mod:`controls.mapping` and docs/controls.md):
right trigger -> throttle, left trigger -> brake, left stick X -> steer (stick left =
positive steer = turn left), A toggles reverse, Y restarts the route, START pauses, BACK
quits after the route, LB held = hand brake.

State comes only from pygame events (axis motion, buttons, device added / removed), so a
real pad, events posted by tests and the :class:`~controls.virtual.VirtualController` all go
through the same code. Axes start at rest: a trigger that was never touched reads 0.

Hot-plug: the device follows its SDL instance id. When that device is removed, the command
becomes :data:`~controls.command.FULL_BRAKE` and ``CONTROLLER_LOST`` is raised once; when a
controller is added again it is adopted (new instance id) and ``CONTROLLER_BACK`` is raised.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from controls import curves
from controls.command import FULL_BRAKE, PAPER_GRID, Command, ControlEvent, QuantGrid
from controls.device import ControlDevice, NoControllerError
from controls.mapping import (AXES, BUTTONS, GamepadConfig, JoystickProfile, select_profile)

CONTROLLER = "controller"  # SDL knows the device: named axes and buttons
JOYSTICK = "joystick"  # raw axes and button numbers, mapped by a JoystickProfile

_ACTION_EVENTS = {
    "toggle_reverse": ControlEvent.TOGGLE_REVERSE,
    "restart_route": ControlEvent.RESTART_ROUTE,
    "pause": ControlEvent.PAUSE,
    "quit_after_route": ControlEvent.QUIT_AFTER_ROUTE,
    "hand_back": ControlEvent.HAND_BACK,
}


@dataclass(frozen=True)
class PadHandle:
    """An opened device: its SDL instance id and how to read it."""

    instance_id: int
    name: str = ""
    guid: str = ""
    kind: str = CONTROLLER
    device: Any = field(default=None, compare=False, repr=False)  # keeps SDL's handle open


def axis_code(name: str) -> int:
    import pygame

    return getattr(pygame, "CONTROLLER_AXIS_" + AXES[name])


def button_code(name: str) -> int:
    import pygame

    return getattr(pygame, "CONTROLLER_BUTTON_" + BUTTONS[name])


def init_pads() -> None:
    """Start the joystick and game-controller subsystems (and the event queue)."""
    import pygame
    from pygame._sdl2 import controller

    if not pygame.display.get_init():
        pygame.display.init()
    pygame.joystick.init()
    controller.init()


def open_pad(device_index: int) -> PadHandle:
    """Open device ``device_index``: as a game controller when SDL has a mapping for it,
    else as a raw joystick."""
    import pygame
    from pygame._sdl2 import controller

    if controller.is_controller(device_index):
        pad = controller.Controller(device_index)
        joy = pad.as_joystick()
        return PadHandle(joy.get_instance_id(), pad.name, joy.get_guid(), CONTROLLER, pad)
    joy = pygame.joystick.Joystick(device_index)
    return PadHandle(joy.get_instance_id(), joy.get_name(), joy.get_guid(), JOYSTICK, joy)


class Gamepad(ControlDevice):
    """A game controller (or a wheel through the raw-joystick fallback)."""

    def __init__(self, config: GamepadConfig = GamepadConfig(), *,
                 profiles: tuple[JoystickProfile, ...] | list[JoystickProfile] = (),
                 grid: QuantGrid = PAPER_GRID, index: int = 0,
                 handle: PadHandle | None = None,
                 opener: Callable[[int], PadHandle] = open_pad,
                 allow_absent: bool = False) -> None:
        super().__init__(grid)
        import pygame

        self._pg = pygame
        self.config = config
        self.profiles = tuple(profiles)
        self.index = index
        self._given_handle = handle
        self._opener = opener
        self.allow_absent = allow_absent
        self.handle: PadHandle | None = None
        self.lost = False
        self.profile: JoystickProfile | None = None
        self._removed_types = (pygame.CONTROLLERDEVICEREMOVED, pygame.JOYDEVICEREMOVED)
        self._added_types = (pygame.CONTROLLERDEVICEADDED, pygame.JOYDEVICEADDED)
        self.event_types = (
            pygame.CONTROLLERAXISMOTION, pygame.CONTROLLERBUTTONDOWN, pygame.CONTROLLERBUTTONUP,
            pygame.JOYAXISMOTION, pygame.JOYBUTTONDOWN, pygame.JOYBUTTONUP,
            *self._removed_types, *self._added_types)
        # game-controller codes, resolved once (no name lookups per event)
        self._throttle_code = axis_code(config.throttle_axis)
        self._brake_code = axis_code(config.brake_axis)
        self._steer_code = axis_code(config.steer_axis)
        self._buttons = {button_code(b): a for a, b in config.buttons.pairs()}
        self._axis: dict[int, float] = {}
        self._held: set[str] = set()  # held actions (hand brake)
        from controls.rumble import Rumbler

        self.rumbler = Rumbler(lambda: None if self.handle is None or self.lost
                               else self.handle.device, enabled=config.rumble)

    def rumble(self, pattern: str) -> None:
        """Play a rumble pattern (controls/rumble.py); silent on pads without rumble."""
        self.rumbler.play(pattern)

    def read(self, events=None, **kw):
        self.rumbler.poll()  # the later pulses of a pattern
        return super().read(events, **kw)

    # lifecycle ---------------------------------------------------------------
    def connect(self) -> None:
        if self._given_handle is not None:
            if not self._pg.display.get_init():
                self._pg.display.init()
            self._adopt(self._given_handle)
        else:
            init_pads()
            if self.index < self._pg.joystick.get_count():
                self._adopt(self._opener(self.index))
            elif self.allow_absent:
                self.lost = True  # full brake until a controller is plugged in
            else:
                raise NoControllerError(
                    f"no game controller found at index {self.index}; plug one in, "
                    "or drive with the keyboard")
        super().connect()

    def disconnect(self) -> None:
        self.handle = None
        super().disconnect()

    @property
    def mode(self) -> str | None:
        return self.handle.kind if self.handle else None

    def _adopt(self, handle: PadHandle) -> None:
        self.handle = handle
        self.lost = False
        self.profile = (select_profile(self.profiles, handle.name)
                        if handle.kind == JOYSTICK else None)
        self._rest()

    def _rest(self) -> None:
        """Every control released: what a never-touched axis reads."""
        self._held.clear()
        p = self.profile
        if p is None:
            self._axis = {self._throttle_code: 0.0, self._brake_code: 0.0, self._steer_code: 0.0}
        else:
            self._axis = {p.steer_axis: p.steer.rest, p.throttle_axis: p.throttle.rest,
                          p.brake_axis: p.brake.rest}

    # events ------------------------------------------------------------------
    def _handle(self, ev: Any) -> None:
        t = ev.type
        pg = self._pg
        ours = (self.handle is not None and not self.lost
                and getattr(ev, "instance_id", None) == self.handle.instance_id)
        if t in self._removed_types:
            if ours:
                self.lost = True
                self._rest()
                self._emit(ControlEvent.CONTROLLER_LOST)
            return
        if t in self._added_types:
            self._plugged(ev)
            return
        if not ours:
            return
        controller = self.handle.kind == CONTROLLER
        if t == pg.CONTROLLERAXISMOTION and controller:
            if ev.axis in self._axis:
                self._axis[ev.axis] = ev.value
        elif t == pg.JOYAXISMOTION and not controller:
            if ev.axis in self._axis:
                self._axis[ev.axis] = ev.value
        elif (t == pg.CONTROLLERBUTTONDOWN and controller) or (
                t == pg.JOYBUTTONDOWN and not controller):
            self._press(ev.button, True)
        elif (t == pg.CONTROLLERBUTTONUP and controller) or (
                t == pg.JOYBUTTONUP and not controller):
            self._press(ev.button, False)

    def _press(self, button: int, down: bool) -> None:
        if self.profile is not None:
            action = next((a for a, b in self.profile.buttons.pairs() if b == button), None)
        else:
            action = self._buttons.get(button)
        if action is None:
            return
        if action in _ACTION_EVENTS:
            if down:
                self._emit(_ACTION_EVENTS[action])
        elif down:
            self._held.add(action)
        else:
            self._held.discard(action)

    def _plugged(self, ev: Any) -> None:
        if not self.lost:
            return  # we already drive a device; ignore others (and SDL's start-up ADDED)
        if getattr(ev, "virtual", False):  # a virtual pad announces itself by instance id
            if self.handle is not None and ev.instance_id == self.handle.instance_id:
                self._adopt(self.handle)
                self._emit(ControlEvent.CONTROLLER_BACK)
            return
        try:
            handle = self._opener(ev.device_index)
        except self._pg.error:
            return  # unplugged again before we could open it
        self._adopt(handle)
        self._emit(ControlEvent.CONTROLLER_BACK)

    # command -----------------------------------------------------------------
    def _command(self, frame_ms: float) -> Command:
        if self.lost or self.handle is None:
            return FULL_BRAKE
        a = self._axis
        p = self.profile
        if p is None:
            c = self.config
            throttle = curves.pedal(curves.normalise_trigger(a[self._throttle_code]),
                                    c.trigger_dead_zone, c.throttle_scale)
            brake = curves.pedal(curves.normalise_trigger(a[self._brake_code]),
                                 c.trigger_dead_zone, c.brake_scale)
            steer = curves.steer_from_stick(curves.normalise_stick(a[self._steer_code]),
                                            c.stick_dead_zone, c.steer_scale)
        else:
            throttle = curves.pedal(curves.calibrated(a[p.throttle_axis], p.throttle.rest,
                                                      p.throttle.full), p.dead_zone,
                                    p.throttle_scale)
            brake = curves.pedal(curves.calibrated(a[p.brake_axis], p.brake.rest, p.brake.full),
                                 p.dead_zone, p.brake_scale)
            # calibrated() is already positive to the left: no sign flip here
            steer = p.steer_scale * curves.dead_zone(
                curves.calibrated(a[p.steer_axis], p.steer.rest, p.steer.full, signed=True),
                p.dead_zone) + 0.0
        return Command(throttle, brake, steer, self.reverse, "hand_brake" in self._held)
