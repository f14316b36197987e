"""Button and axis mappings as data: the game-controller layout and raw-joystick profiles.

Pure (no pygame): names follow SDL's game-controller names ("a", "leftshoulder",
"righttrigger", ...) and the device modules turn them into pygame constants. Both are
loaded from TOML (see docs/controls.md for the format); every mistake in a file is a
:class:`MappingError` with one line naming the file, the key and what is allowed.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

# SDL game-controller names -> pygame constant suffix (CONTROLLER_AXIS_* / CONTROLLER_BUTTON_*)
STICK_AXES = {"leftx": "LEFTX", "lefty": "LEFTY", "rightx": "RIGHTX", "righty": "RIGHTY"}
TRIGGER_AXES = {"lefttrigger": "TRIGGERLEFT", "righttrigger": "TRIGGERRIGHT"}
AXES = {**STICK_AXES, **TRIGGER_AXES}
BUTTONS = {
    "a": "A", "b": "B", "x": "X", "y": "Y", "back": "BACK", "guide": "GUIDE",
    "start": "START", "leftstick": "LEFTSTICK", "rightstick": "RIGHTSTICK",
    "leftshoulder": "LEFTSHOULDER", "rightshoulder": "RIGHTSHOULDER",
    "dpup": "DPAD_UP", "dpdown": "DPAD_DOWN", "dpleft": "DPAD_LEFT", "dpright": "DPAD_RIGHT",
}
#: button actions: the ControlEvent values plus the held hand brake
ACTIONS = ("toggle_reverse", "restart_route", "pause", "quit_after_route", "hand_brake",
           "hand_back")


class MappingError(ValueError):
    """A mapping file or value is wrong; the message is one actionable line."""


def _check_fraction(owner: str, name: str, value: float, lo: float, hi: float,
                    hi_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value) and lo <= value and (
        value < hi if hi_open else value <= hi)
    if not ok:
        bracket = ")" if hi_open else "]"
        raise MappingError(f"{owner}.{name} must be a number in [{lo}, {hi}{bracket}, got {value!r}")


@dataclass(frozen=True)
class ButtonMap:
    """Which button does what; ``None`` leaves an action unmapped."""

    toggle_reverse: str | int | None = "a"
    restart_route: str | int | None = "y"
    pause: str | int | None = "start"
    quit_after_route: str | int | None = "back"
    hand_brake: str | int | None = "leftshoulder"  # held, not an event
    hand_back: str | int | None = None  # --takeover: hand the car back (pads: "x")

    def pairs(self) -> list[tuple[str, str | int]]:
        return [(a, getattr(self, a)) for a in ACTIONS if getattr(self, a) is not None]

    def check(self, owner: str, numeric: bool) -> None:
        seen: dict[Any, str] = {}
        for action, button in self.pairs():
            if numeric:
                if not isinstance(button, int) or isinstance(button, bool) or button < 0:
                    raise MappingError(f"{owner}.{action}: joystick buttons are numbers >= 0, "
                                       f"got {button!r}")
            elif button not in BUTTONS:
                raise MappingError(f"{owner}.{action}: unknown button {button!r} "
                                   f"(known: {', '.join(BUTTONS)})")
            if button in seen:
                raise MappingError(f"{owner}: button {button!r} is mapped to both "
                                   f"{seen[button]} and {action}")
            seen[button] = action


@dataclass(frozen=True)
class GamepadConfig:
    """SDL game-controller mapping (XBOX layout by default)."""

    stick_dead_zone: float = 0.1  # fraction of stick travel read as 0, rest rescaled
    trigger_dead_zone: float = 0.1  # fraction of trigger travel read as 0
    throttle_axis: str = "righttrigger"
    brake_axis: str = "lefttrigger"
    steer_axis: str = "leftx"  # stick left (negative x) = steer left = positive steer
    throttle_scale: float = 0.5  # throttle at full trigger travel (the grid's maximum)
    brake_scale: float = 1.0  # brake at full trigger travel
    steer_scale: float = 0.7  # |steer| at full stick travel (the grid's maximum)
    buttons: ButtonMap = ButtonMap(hand_back="x")
    rumble: bool = True  # pulses on collision / parked / discarded (controls/rumble.py)

    def __post_init__(self) -> None:
        if not isinstance(self.rumble, bool):
            raise MappingError(f"gamepad.rumble must be true or false, got {self.rumble!r}")
        for name in ("stick_dead_zone", "trigger_dead_zone"):
            _check_fraction("gamepad", name, getattr(self, name), 0.0, 1.0, hi_open=True)
        for name in ("throttle_scale", "brake_scale", "steer_scale"):
            _check_fraction("gamepad", name, getattr(self, name), 0.0, 1.0)
        for name in ("throttle_axis", "brake_axis"):
            if getattr(self, name) not in TRIGGER_AXES:
                raise MappingError(f"gamepad.{name} must be a trigger "
                                   f"({', '.join(TRIGGER_AXES)}), got {getattr(self, name)!r}")
        if self.throttle_axis == self.brake_axis:
            raise MappingError("gamepad: throttle_axis and brake_axis must differ")
        if self.steer_axis not in STICK_AXES:
            raise MappingError(f"gamepad.steer_axis must be a stick axis "
                               f"({', '.join(STICK_AXES)}), got {self.steer_axis!r}")
        self.buttons.check("gamepad.buttons", numeric=False)


@dataclass(frozen=True)
class AxisCalibration:
    """Raw joystick readings (pygame units, -1..1) at rest and at full travel."""

    rest: float
    full: float  # for the steer axis: the reading at full LEFT

    def __post_init__(self) -> None:
        for name in ("rest", "full"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and -1.0 <= v <= 1.0):
                raise MappingError(f"calibration.{name} must be a number in [-1, 1], got {v!r}")
        if abs(self.full - self.rest) < 1e-3:
            raise MappingError(f"calibration: full ({self.full}) must differ from rest "
                               f"({self.rest}); calibrate the axis again")


@dataclass(frozen=True)
class JoystickProfile:
    """Raw-joystick fallback for devices SDL has no controller mapping for (wheels, pedals).

    The defaults match an XBOX pad seen through Linux's raw joystick driver (triggers rest
    at -1): a device without a profile of its own still drives sensibly.
    """

    name: str = "*"  # device name as SDL reports it; "*" matches any device
    steer_axis: int = 0
    throttle_axis: int = 5
    brake_axis: int = 2
    steer: AxisCalibration = AxisCalibration(rest=0.0, full=-1.0)
    throttle: AxisCalibration = AxisCalibration(rest=-1.0, full=1.0)
    brake: AxisCalibration = AxisCalibration(rest=-1.0, full=1.0)
    dead_zone: float = 0.05  # fraction of calibrated travel read as 0
    throttle_scale: float = 0.5
    brake_scale: float = 1.0
    steer_scale: float = 0.7
    buttons: ButtonMap = ButtonMap(toggle_reverse=0, restart_route=3, pause=7,
                                   quit_after_route=6, hand_brake=4, hand_back=2)

    def __post_init__(self) -> None:
        owner = f"joystick[{self.name!r}]"
        axes = (self.steer_axis, self.throttle_axis, self.brake_axis)
        if any(not isinstance(a, int) or isinstance(a, bool) or a < 0 for a in axes):
            raise MappingError(f"{owner}: axis numbers must be integers >= 0, got {axes}")
        if len(set(axes)) != 3:
            raise MappingError(f"{owner}: steer, throttle and brake need three different axes, "
                               f"got {axes}")
        _check_fraction(owner, "dead_zone", self.dead_zone, 0.0, 1.0, hi_open=True)
        for name in ("throttle_scale", "brake_scale", "steer_scale"):
            _check_fraction(owner, name, getattr(self, name), 0.0, 1.0)
        self.buttons.check(f"{owner}.buttons", numeric=True)


DEFAULT_PROFILE = JoystickProfile()


def select_profile(profiles: list[JoystickProfile] | tuple[JoystickProfile, ...],
                   device_name: str) -> JoystickProfile:
    """The profile named exactly like the device, else a "*" profile, else the default."""
    for p in profiles:
        if p.name == device_name:
            return p
    for p in profiles:
        if p.name == "*":
            return p
    return replace(DEFAULT_PROFILE, name=device_name)


# -- TOML -------------------------------------------------------------------------------

def _read_toml(path: Path | str) -> dict[str, Any]:
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise MappingError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise MappingError(f"{path}: not a text file in UTF-8 (TOML is UTF-8)") from None
    except tomllib.TOMLDecodeError as e:
        raise MappingError(f"{path}: not valid TOML ({e})") from None


def _only(table: dict[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise MappingError(f"{where}: unknown key {extra[0]!r} (known: {', '.join(sorted(allowed))})")


def _buttons(table: Any, where: str, default: ButtonMap) -> ButtonMap:
    if table is None:
        return default
    if not isinstance(table, dict):
        raise MappingError(f"{where} must be a table")
    _only(table, set(ACTIONS), where)
    # "" or "none" unmaps an action (TOML has no null)
    vals = {k: (None if v in ("", "none") else v) for k, v in table.items()}
    return replace(default, **vals)


def gamepad_config_from_dict(data: dict[str, Any], where: str = "gamepad") -> GamepadConfig:
    allowed = {f.name for f in fields(GamepadConfig)}
    _only(data, allowed, where)
    values = {k: v for k, v in data.items() if k != "buttons"}
    buttons = _buttons(data.get("buttons"), f"{where}.buttons", ButtonMap(hand_back="x"))
    try:
        return GamepadConfig(**values, buttons=buttons)
    except MappingError as e:
        raise MappingError(f"{where}: {e}") from None


def load_gamepad_config(path: Path | str) -> GamepadConfig:
    """Read the ``[gamepad]`` table of a TOML file (missing keys keep their defaults)."""
    data = _read_toml(path)
    _only(data, {"gamepad", "joystick"}, str(path))
    table = data.get("gamepad", {})
    if not isinstance(table, dict):
        raise MappingError(f"{path}: [gamepad] must be a table")
    return gamepad_config_from_dict(table, f"{path}: [gamepad]")


def _profile_from_dict(data: dict[str, Any], where: str) -> JoystickProfile:
    if not isinstance(data, dict):
        raise MappingError(f"{where} must be a table")
    _only(data, {"name", "axes", "calibration", "buttons", "dead_zone", "throttle_scale",
                 "brake_scale", "steer_scale"}, where)
    kw: dict[str, Any] = {k: data[k] for k in ("name", "dead_zone", "throttle_scale",
                                                "brake_scale", "steer_scale") if k in data}
    axes = data.get("axes", {})
    _only(axes, {"steer", "throttle", "brake"}, f"{where}.axes")
    for k, v in axes.items():
        kw[f"{k}_axis"] = v
    cal = data.get("calibration", {})
    _only(cal, {"steer", "throttle", "brake"}, f"{where}.calibration")
    try:
        for k, v in cal.items():
            if not isinstance(v, dict) or set(v) != {"rest", "full"}:
                raise MappingError(f"calibration.{k} needs exactly rest and full")
            kw[k] = AxisCalibration(rest=v["rest"], full=v["full"])
        kw["buttons"] = _buttons(data.get("buttons"), "buttons", DEFAULT_PROFILE.buttons)
        return JoystickProfile(**kw)
    except MappingError as e:
        raise MappingError(f"{where}: {e}") from None


def load_profiles(path: Path | str) -> list[JoystickProfile]:
    """Read the ``[[joystick]]`` array of a TOML file."""
    data = _read_toml(path)
    _only(data, {"gamepad", "joystick"}, str(path))
    items = data.get("joystick", [])
    if not isinstance(items, list):
        raise MappingError(f"{path}: use [[joystick]] (an array of tables)")
    return [_profile_from_dict(d, f"{path}: joystick #{i + 1}") for i, d in enumerate(items)]


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def dumps_profiles(profiles: list[JoystickProfile]) -> str:
    """TOML text that :func:`load_profiles` reads back to the same profiles."""
    out: list[str] = []
    for p in profiles:
        out += ["[[joystick]]", f"name = {_toml_value(p.name)}",
                f"dead_zone = {_toml_value(float(p.dead_zone))}",
                f"throttle_scale = {_toml_value(float(p.throttle_scale))}",
                f"brake_scale = {_toml_value(float(p.brake_scale))}",
                f"steer_scale = {_toml_value(float(p.steer_scale))}",
                "[joystick.axes]",
                f"steer = {p.steer_axis}", f"throttle = {p.throttle_axis}",
                f"brake = {p.brake_axis}",
                "[joystick.calibration]"]
        for k in ("steer", "throttle", "brake"):
            c = getattr(p, k)
            out.append(f"{k} = {{ rest = {_toml_value(float(c.rest))}, "
                       f"full = {_toml_value(float(c.full))} }}")
        out.append("[joystick.buttons]")
        for a in ACTIONS:
            b = getattr(p.buttons, a)
            out.append(f"{a} = {_toml_value(b if b is not None else 'none')}")
        out.append("")
    return "\n".join(out)
