"""Who drives, behind the episode runner's one driver interface (:mod:`scenarios.sim.episode`).

- :class:`DeviceDriver`: a human device (gamepad, keyboard) or the scripted virtual pad,
  read every physics tick (30 Hz). The loop hands it the pygame events it took from the
  queue (:meth:`DeviceDriver.feed`) before each tick. Its events become the decision's
  ``end`` (restart), ``freeze`` (a lost controller once the car has stopped, and one tick
  after it is back) and ``events`` (pause, quit-after-route: the collector's business).
- ``controls.expert.driver.ExpertDriver``: the automatic expert
  (:class:`controls.expert.Expert`), deciding at 10 Hz on the true ego state; it lives with
  the expert (whose kinematic check drives it) and is imported here only when chosen.

- :class:`TakeoverDriver`: any driver with a human device beside it (``--takeover``): the
  device takes over the moment a stick or trigger leaves its dead zone or a button is
  pressed, and its HAND_BACK button gives the car back.

A trained model's driver is ``trainer.evaluation.episode.ModelDriver`` (it needs torch); all of them
have ``name``, ``ticks_per_act``, ``reset(task, world)`` and ``act(observation)``.

**Driver registry.** ``make_driver`` builds the built-in kinds; other packages add kinds
with :func:`register_driver` (nothing here imports them). Installed packages offer kinds
through the Python entry-point group ``parking.drivers`` (:data:`PLUGIN_GROUP`): each entry
names a function that calls :func:`register_driver`. They are loaded once, the first time
the kinds are asked for. The trainer's entry (``trainer/evaluation/plugin.py``, declared in
pyproject.toml) adds ``model``, so ``--driver model`` exists exactly where the trainer is
installed, and the collector never imports trainer.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

from controls.command import Command, ControlEvent
from controls.device import DEFAULT_FRAME_MS, ControlDevice, DeviceError
from scenarios.core.clock import TICKS_PER_CONTROL
from scenarios.core.types import Decision, Observation
from scenarios.core.goal import STOPPED_SPEED_KMH

DRIVERS = ("gamepad", "keyboard", "virtual", "expert")  # built in; more via register_driver
# other spellings of a kind, accepted silently: "auto" was the expert's first name (and stays
# the name route files record for it, see collector/command.py)
ALIASES = {"auto": "expert"}
ROLES = ("human", "expert", "model")  # who drives a frame (the route file's driver codes)


@dataclass(frozen=True)
class DriverKind:
    """A registered driver kind: ``factory(cfg) -> driver`` (built, not connected)."""

    factory: Callable[["DriverConfig"], Any]
    role: str  # one of ROLES
    needs_checkpoint: bool = False
    help: str = ""


_REGISTRY: dict[str, DriverKind] = {}
PLUGIN_GROUP = "parking.drivers"  # entry points: name = "package.module:register"
_plugins_loaded = False


def load_plugins() -> None:
    """Run every installed ``parking.drivers`` entry point once (each registers its kinds).
    A plugin that fails to load is reported in one line on stderr and left out."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    import sys
    from importlib.metadata import entry_points

    for ep in entry_points(group=PLUGIN_GROUP):
        try:
            ep.load()()
        except Exception as e:  # noqa: BLE001 - a broken plugin must not stop the collector
            print(f"driver plugin {ep.name} ({ep.value}) did not load: "
                  f"{type(e).__name__}: {e}", file=sys.stderr)


def register_driver(kind: str, factory: Callable[["DriverConfig"], Any], *, role: str,
                    needs_checkpoint: bool = False, help: str = "") -> None:
    """Add a driver kind to ``make_driver`` (and to ``parking-collect --driver``). The
    factory is called only when the kind is chosen, so it may import heavy things lazily."""
    if kind in DRIVERS or kind in ALIASES:
        raise ValueError(f"{kind!r} is a built-in driver")
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}")
    _REGISTRY[kind] = DriverKind(factory, role, needs_checkpoint, help)


def canonical_driver_kind(kind: str) -> str:
    """The kind an alias stands for (``auto`` -> ``expert``); any other name as it is."""
    return ALIASES.get(kind, kind)


def driver_kinds() -> tuple[str, ...]:
    """Every driver kind ``make_driver`` can build here (built-in and registered)."""
    load_plugins()
    return DRIVERS + tuple(k for k in _REGISTRY if k not in DRIVERS)


def driver_kind_role(kind: str) -> str:
    load_plugins()
    kind = canonical_driver_kind(kind)
    if kind in _REGISTRY:
        return _REGISTRY[kind].role
    return "expert" if kind == "expert" else "human"


def driver_role(driver) -> str:
    """Who drives now: "human", "expert" or "model" (a takeover driver says who holds it)."""
    d = getattr(driver, "driving", None)
    if d is not None:
        return d
    name = getattr(driver, "name", "")
    return "expert" if name == "expert" else "model" if name == "model" else "human"


class DriverError(DeviceError):
    """A driver cannot be used as asked (one line for the user)."""


@dataclass(frozen=True)
class DriverConfig:
    kind: str  # one of driver_kinds() or an alias (made canonical here)
    script: str | None = None  # virtual (or the takeover device): the script file
    gamepad_index: int = 0
    rumble: bool = True  # the pad's rumble pulses (controls/rumble.py); False = off
    checkpoint: str | None = None  # a model's checkpoint (registered kinds that need one)
    takeover: str | None = None  # the takeover device: gamepad | keyboard | virtual
    noise: str | None = None  # the expert's executed commands perturbed (controls/noise.py)

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", canonical_driver_kind(self.kind))
        if self.kind not in driver_kinds():
            hint = (" (it comes with the trainer: install the package with its training "
                    "extras and run the parking-collect console script)"
                    if self.kind == "model" else "")
            raise DriverError(f"unknown driver {self.kind!r}: use one of "
                              f"{', '.join(driver_kinds())}{hint}")
        if self.takeover not in (None, "gamepad", "keyboard", "virtual"):
            raise DriverError(f"unknown takeover device {self.takeover!r}")
        if self.takeover is not None and driver_kind_role(self.kind) == "human":
            raise DriverError("--takeover goes with a driver that is not a person "
                              "(--driver expert or model)")
        wants_script = self.kind == "virtual" or self.takeover == "virtual"
        if wants_script != (self.script is not None):
            raise DriverError("--script FILE goes with --driver virtual or a virtual takeover "
                              "pad (and only with them)")
        needs = self.kind in _REGISTRY and _REGISTRY[self.kind].needs_checkpoint
        if needs != (self.checkpoint is not None):
            raise DriverError(f"--checkpoint FILE goes with --driver {self.kind}" if needs else
                              "--checkpoint goes only with --driver model")
        if self.noise is not None:
            if self.kind != "expert" or self.takeover is not None:
                raise DriverError("--noise goes with --driver expert (or auto), without "
                                  "--takeover")
            from controls.noise import NoiseSpec, NoiseSpecError

            try:
                NoiseSpec.parse(self.noise)
            except NoiseSpecError as e:
                raise DriverError(str(e)) from None

    @property
    def human(self) -> bool:
        """Human-style drivers are paced to real time by default (a takeover is human)."""
        return driver_kind_role(self.kind) == "human" or self.takeover is not None

    @property
    def role(self) -> str:
        return driver_kind_role(self.kind)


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


class TakeoverDriver:
    """``base`` drives; ``human`` (a :class:`DeviceDriver`) may take over at any tick.

    The device is read every physics tick. While the base holds the car, the human takes
    over the moment a stick or trigger leaves its dead zone (a non-zero raw throttle,
    brake or steer: the device's own dead zone), the reverse button is pressed or the hand
    brake is held; from that tick on the device drives, in the gear the car was in (the
    reverse button at the takeover flips it). The HAND_BACK button (pad X, key H) gives
    the car back to the base, which decides again at once from wherever the car is (the
    expert for takeovers should re-plan: ``ExpertDriver(label=True)``). The base is asked
    at its own rate (every ``base.ticks_per_act`` physics ticks of the world's clock) and
    not while the human drives. Restart, pause and the other buttons work as always.

    ``driving`` says who holds the car ("human" or the base's role); ``takeovers`` and
    ``handbacks`` count this attempt's, ``total_takeovers`` all of them.
    """

    ticks_per_act = 1
    uses_pygame = True

    def __init__(self, base, human: DeviceDriver) -> None:
        self.base = base
        self.human = human
        self.name = getattr(base, "name", "driver")
        self.base_role = driver_role(base)
        self.human_in = False
        self.takeovers = self.handbacks = self.total_takeovers = 0
        self._bd: Decision | None = None
        self._last_tick = -1

    @property
    def driving(self) -> str:
        return "human" if self.human_in else self.base_role

    def connect(self) -> None:
        getattr(self.base, "connect", lambda: None)()
        self.human.connect()

    def close(self) -> None:
        try:
            getattr(self.base, "close", lambda: None)()
        finally:
            self.human.close()

    def feed(self, events: Sequence[Any]) -> None:
        self.human.feed(events)

    def reset(self, task, world) -> None:
        self.human.reset(task, world)
        self.human_in = False
        self.takeovers = self.handbacks = 0
        self._bd = None
        self._last_tick = -1
        self.base.reset(task, world)  # CannotDrive goes up

    @staticmethod
    def wants_control(d: Decision) -> bool:
        r = d.raw if d.raw is not None else d.command
        eps = 1e-6
        return (r.throttle > eps or r.brake > eps or abs(r.steer) > eps or bool(r.hand_brake)
                or ControlEvent.TOGGLE_REVERSE in d.events)

    def act(self, obs: Observation) -> Decision:
        hd = self.human.act(obs)
        events = tuple(e for e in hd.events if e is not ControlEvent.HAND_BACK)
        if self.human_in and ControlEvent.HAND_BACK in hd.events:
            self.human_in = False
            self.handbacks += 1
            self._bd = None  # the base decides now, from here
        elif not self.human_in and self.wants_control(hd):
            self.human_in = True
            self.takeovers += 1
            self.total_takeovers += 1
            gear = self._bd.command.reverse if self._bd is not None else False
            if ControlEvent.TOGGLE_REVERSE in hd.events:
                gear = not gear
            self.human.device.reverse = gear  # drive on in the car's gear
            hd = replace(hd, command=replace(hd.command, reverse=gear),
                         raw=replace(hd.raw, reverse=gear) if hd.raw is not None else None)
        if self.human_in:
            return replace(hd, events=events)
        tick = int(round(obs.world.time / obs.world.params.dt))
        every = getattr(self.base, "ticks_per_act", TICKS_PER_CONTROL)
        if self._bd is None or (tick % every == 0 and tick != self._last_tick):
            self._bd = self.base.act(obs)
            self._last_tick = tick
        bd = self._bd
        return Decision(bd.command, bd.raw, freeze=bd.freeze, end=hd.end or bd.end,
                        events=events + tuple(bd.events))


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
    if cfg.takeover is not None:
        from controls.expert.driver import ExpertDriver

        base = make_driver(replace(cfg, takeover=None, script=None))
        if isinstance(base, ExpertDriver):
            base.label = True  # after a hand-back the expert re-plans from where the car is
        human = _device_driver(cfg.takeover, cfg.script, cfg.gamepad_index, cfg.rumble)
        return TakeoverDriver(base, human)
    load_plugins()
    if cfg.kind in _REGISTRY:
        return _REGISTRY[cfg.kind].factory(cfg)
    if cfg.kind == "expert":
        from controls.expert.driver import ExpertDriver

        if cfg.noise is not None:
            from controls.noise import NoiseSpec, NoisyDriver

            # the driving expert re-plans from wherever the noise puts the car
            return NoisyDriver(ExpertDriver(label=True), NoiseSpec.parse(cfg.noise))
        return ExpertDriver()
    return _device_driver(cfg.kind, cfg.script, cfg.gamepad_index, cfg.rumble)


def _device_driver(kind: str, script: str | None, gamepad_index: int,
                   rumble: bool = True) -> DeviceDriver:
    if kind == "keyboard":
        from controls.keyboard import Keyboard

        return DeviceDriver(Keyboard(), "keyboard")
    if kind == "virtual":
        from controls.virtual import ScriptError, VirtualGamepad

        try:
            pad = VirtualGamepad(script)
            pad.rumbler.enabled = rumble
            return DeviceDriver(pad, "virtual", scripted=True)
        except ScriptError as e:
            raise DriverError(str(e)) from None
    from controls.gamepad import Gamepad

    from controls.mapping import GamepadConfig

    return DeviceDriver(Gamepad(GamepadConfig(rumble=rumble), index=gamepad_index), "gamepad")


def gamepad_connected() -> bool:
    """Whether SDL sees a joystick / game controller now (for the default driver)."""
    import pygame

    from controls.gamepad import init_pads

    init_pads()
    return pygame.joystick.get_count() > 0


__all__ = ["DRIVERS", "ALIASES", "ROLES", "canonical_driver_kind", "DriverConfig", "DriverError",
           "DeviceDriver", "TakeoverDriver", "ReplayDriver", "make_driver", "register_driver",
           "driver_kinds", "driver_role", "driver_kind_role", "gamepad_connected", "Command"]
