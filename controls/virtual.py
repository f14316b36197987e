"""A scripted virtual game controller: timed stick, trigger and button values played into
pygame's event queue, so they go through exactly the mapping code of a real pad.

Script file (TOML; docs/controls.md has the full description)::

    name = "forward_then_reverse"

    [[step]]
    t = 0.0               # sim time in seconds at which the step is posted
    righttrigger = 0.6    # trigger travel 0..1
    leftx = -0.5          # stick -1 (full left) .. 1 (full right)

    [[step]]
    t = 2.0
    righttrigger = 0.0
    tap = ["a"]           # press and release: toggles reverse
    # also: down = [...], up = [...] (held buttons), unplug = true, plug = true

Axis and button names are SDL's game-controller names (see :mod:`controls.mapping`). A
value stays until a later step changes it, like a hand that holds a stick.

Use :class:`VirtualController` inside a loop that owns the queue (``tick(t)`` before
``pygame.event.get()``), or :class:`VirtualGamepad`, a device that plays the script and
maps it with :class:`~controls.gamepad.Gamepad` on each ``read``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from controls import curves
from controls.command import PAPER_GRID, QuantGrid
from controls.device import DEFAULT_FRAME_MS, DeviceReading
from controls.gamepad import CONTROLLER, Gamepad, PadHandle, axis_code, button_code
from controls.mapping import AXES, BUTTONS, STICK_AXES, GamepadConfig

#: far above SDL's instance ids (they count up from 0 per plug-in), so it never clashes
VIRTUAL_INSTANCE_ID = 1_000_000
SCRIPTS_DIR = Path(__file__).with_name("scripts")
_EPS = 1e-9  # tolerance on "due by t" so 0.1 + 0.2 style sums do not skip a step


class ScriptError(ValueError):
    """A script file is wrong; the message is one line naming the file and the step."""


@dataclass(frozen=True)
class ScriptStep:
    t: float  # seconds
    axes: tuple[tuple[str, float], ...] = ()  # (axis name, value): stick -1..1, trigger 0..1
    down: tuple[str, ...] = ()  # buttons pressed and held
    up: tuple[str, ...] = ()  # buttons released
    tap: tuple[str, ...] = ()  # pressed and released in the same tick
    unplug: bool = False
    plug: bool = False
    attempt: int = 0  # play only in the N-th play of the script (each attempt replays it;
    #                   1 = the first); 0 = in every play


@dataclass(frozen=True)
class Script:
    steps: tuple[ScriptStep, ...]
    name: str = ""

    @property
    def duration(self) -> float:
        return self.steps[-1].t if self.steps else 0.0


_STEP_KEYS = {"t", "down", "up", "tap", "unplug", "plug", "attempt", *AXES}


def _buttons(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(b, str) for b in value):
        raise ScriptError(f"{where} must be a list of button names")
    for b in value:
        if b not in BUTTONS:
            raise ScriptError(f"{where}: unknown button {b!r} (known: {', '.join(BUTTONS)})")
    return tuple(value)


def parse_script(data: dict[str, Any], source: str = "<script>") -> Script:
    extra = sorted(set(data) - {"name", "step"})
    if extra:
        raise ScriptError(f"{source}: unknown top-level key {extra[0]!r} (use name and [[step]])")
    steps_in = data.get("step", [])
    if not isinstance(steps_in, list) or not steps_in:
        raise ScriptError(f"{source}: no [[step]] tables")
    steps: list[ScriptStep] = []
    last_t = 0.0
    for i, raw in enumerate(steps_in, start=1):
        where = f"{source}: step {i}"
        unknown = sorted(set(raw) - _STEP_KEYS)
        if unknown:
            raise ScriptError(f"{where}: unknown key {unknown[0]!r} "
                              f"(known: t, {', '.join(AXES)}, down, up, tap, unplug, plug, "
                              "attempt)")
        t = raw.get("t")
        if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t) or t < 0:
            raise ScriptError(f"{where}: t must be a number of seconds >= 0, got {t!r}")
        if t < last_t:
            raise ScriptError(f"{where}: t = {t} goes back in time (previous step t = {last_t})")
        last_t = float(t)
        axes = []
        for name in AXES:
            if name in raw:
                v = raw[name]
                lo = -1.0 if name in STICK_AXES else 0.0
                if not isinstance(v, (int, float)) or isinstance(v, bool) or not lo <= v <= 1.0:
                    raise ScriptError(f"{where}: {name} must be a number in [{lo:g}, 1], got {v!r}")
                axes.append((name, float(v)))
        for flag in ("unplug", "plug"):
            if not isinstance(raw.get(flag, False), bool):
                raise ScriptError(f"{where}: {flag} must be true or false")
        attempt = raw.get("attempt", 0)
        if not isinstance(attempt, int) or isinstance(attempt, bool) or attempt < 0:
            raise ScriptError(f"{where}: attempt must be a whole number >= 0 (0 = every one)")
        steps.append(ScriptStep(float(t), tuple(axes),
                                _buttons(raw.get("down", []), f"{where}: down"),
                                _buttons(raw.get("up", []), f"{where}: up"),
                                _buttons(raw.get("tap", []), f"{where}: tap"),
                                raw.get("unplug", False), raw.get("plug", False), attempt))
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise ScriptError(f"{source}: name must be a string")
    return Script(tuple(steps), name)


def load_script(path: Path | str) -> Script:
    """Read a script file. A bare name (``"forward_then_reverse"``) looks in
    ``controls/scripts/``."""
    p = Path(path)
    if not p.exists() and p.parent == Path(".") and (SCRIPTS_DIR / p.with_suffix(".toml").name).exists():
        p = SCRIPTS_DIR / p.with_suffix(".toml").name
    try:
        with p.open("rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ScriptError(f"{p}: no such script file") from None
    except UnicodeDecodeError:
        raise ScriptError(f"{p}: not a text file in UTF-8 (TOML is UTF-8)") from None
    except tomllib.TOMLDecodeError as e:
        raise ScriptError(f"{p}: not valid TOML ({e})") from None
    return parse_script(data, str(p))


def axis_value(name: str, value: float) -> int:
    """Script value -> the int SDL would report (sticks int16, triggers 0..32767)."""
    if name in STICK_AXES and value < 0:
        return int(round(value * -curves.STICK_MIN))
    return int(round(value * curves.AXIS_MAX))


class VirtualController:
    """Posts a script's events into pygame's queue as a game controller would."""

    def __init__(self, script: Script | Path | str, *,
                 instance_id: int = VIRTUAL_INSTANCE_ID) -> None:
        import pygame

        self._pg = pygame
        self.script = script if isinstance(script, Script) else load_script(script)
        self.instance_id = instance_id
        self._next = 0
        self.attempt = 1  # the attempt at the route being played (steps with attempt = N)
        self._seq = 0  # posting order, stamped on every event (see tick)
        # codes resolved once; the script only names things
        self._axis_codes = {n: axis_code(n) for n in AXES}
        self._button_codes = {n: button_code(n) for n in BUTTONS}

    @property
    def handle(self) -> PadHandle:
        return PadHandle(self.instance_id, f"virtual:{self.script.name}", "virtual", CONTROLLER)

    @property
    def finished(self) -> bool:
        return self._next >= len(self.script.steps)

    def rewind(self) -> None:
        self._next = 0

    def tick(self, t: float) -> list[Any]:
        """Post every step due by sim time ``t`` (s) that was not posted yet; returns the
        events posted."""
        if not self._pg.display.get_init():
            self._pg.display.init()
        posted: list[Any] = []
        steps = self.script.steps
        while self._next < len(steps) and steps[self._next].t <= t + _EPS:
            step = steps[self._next]
            if step.attempt in (0, self.attempt):
                posted += self._events(step)
            self._next += 1
        for ev in posted:
            # pygame.event.get(types) returns events grouped by type, not in queue order;
            # a sequence number lets a reader restore the order they were posted in
            ev.virtual_seq = self._seq
            self._seq += 1
            self._pg.event.post(ev)
        return posted

    def _events(self, step: ScriptStep) -> list[Any]:
        pg, iid = self._pg, self.instance_id
        E = pg.event.Event
        out = []
        if step.plug:
            out.append(E(pg.CONTROLLERDEVICEADDED, device_index=-1, instance_id=iid, virtual=True))
        for name, v in step.axes:
            out.append(E(pg.CONTROLLERAXISMOTION, instance_id=iid, axis=self._axis_codes[name],
                         value=axis_value(name, v)))
        for b in step.down + step.tap:
            out.append(E(pg.CONTROLLERBUTTONDOWN, instance_id=iid, button=self._button_codes[b]))
        for b in step.up + step.tap:
            out.append(E(pg.CONTROLLERBUTTONUP, instance_id=iid, button=self._button_codes[b]))
        if step.unplug:
            out.append(E(pg.CONTROLLERDEVICEREMOVED, instance_id=iid))
        return out


class VirtualGamepad(Gamepad):
    """A :class:`Gamepad` bound to a :class:`VirtualController`: each ``read`` plays the
    steps due by the current sim time and maps them like a real pad's events.

    The clock starts at 0 and advances by ``frame_ms`` per read; pass ``sim_time`` to
    follow a loop's own clock instead. Events handed to ``read`` are processed too, so it
    drops into a drive loop that owns ``pygame.event.get()``.
    """

    def __init__(self, script: Script | Path | str, config: GamepadConfig = GamepadConfig(),
                 *, grid: QuantGrid = PAPER_GRID,
                 instance_id: int = VIRTUAL_INSTANCE_ID) -> None:
        self.virtual = VirtualController(script, instance_id=instance_id)
        super().__init__(config, grid=grid, handle=self.virtual.handle)
        self.clock = 0.0  # s

    @property
    def finished(self) -> bool:
        return self.virtual.finished

    def rewind(self) -> None:
        """Play the script again from t = 0, with the pad at rest (the next attempt)."""
        if self.clock > 0 or self.virtual._next:  # it was played: this is the next play
            self.virtual.attempt += 1
        self.virtual.rewind()
        self.clock = 0.0
        self.reset()
        if self.handle is not None:
            self._adopt(self.handle)

    def read(self, events: Sequence[Any] | None = None, *, frame_ms: float = DEFAULT_FRAME_MS,
             sim_time: float | None = None) -> DeviceReading:
        if not self.connected:
            return super().read(events, frame_ms=frame_ms)  # raises "not connected"
        t = self.clock if sim_time is None else sim_time
        self.virtual.tick(t)
        # what we just posted, and any pad events that arrived since the caller's get()
        own = self._pg.event.get(self.event_types)
        own.sort(key=lambda ev: getattr(ev, "virtual_seq", -1))  # back into posting order
        reading = super().read([*(events or ()), *own], frame_ms=frame_ms)
        self.clock = t + frame_ms / 1000.0
        return reading
