"""Calibrate a raw joystick (a wheel and pedals SDL has no controller mapping for).

Records, for steer, throttle and brake, which axis moves and its rest and full-travel
readings, and writes a ``[[joystick]]`` profile that :class:`~controls.gamepad.Gamepad`
uses for that device name::

    python -m controls.calibrate --out controls_profiles.toml          # device 0
    python -m controls.calibrate --index 1 --seconds 4 --out wheel.toml

The maths (:class:`Calibrator`) is pure; only :func:`main` talks to pygame and the terminal.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import replace
from pathlib import Path

from controls.mapping import (DEFAULT_PROFILE, AxisCalibration, JoystickProfile, MappingError,
                              dumps_profiles, load_profiles)

CONTROLS = ("steer", "throttle", "brake")
PROMPTS = {
    "steer": "turn the wheel (or stick) fully LEFT and hold it",
    "throttle": "press the throttle pedal (or trigger) fully and hold it",
    "brake": "press the brake pedal (or trigger) fully and hold it",
}
MIN_TRAVEL = 0.2  # a control that moves its axis less than this was not really pressed


class CalibrationError(ValueError):
    pass


class Calibrator:
    """Rest snapshot first, then one full-travel phase per control."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.rest: dict[int, float] = {}
        self.axes: dict[str, int] = {}
        self.full: dict[str, float] = {}

    def record_rest(self, snapshot: Mapping[int, float]) -> None:
        """Axis readings with every control released."""
        if not snapshot:
            raise CalibrationError("the device reports no axes")
        self.rest = {int(a): float(v) for a, v in snapshot.items()}

    def record_full(self, control: str, samples: Iterable[tuple[int, float]]) -> int:
        """Readings (axis, value) while ``control`` is moved to full travel: the axis that
        moved farthest from rest (and is not used yet) becomes the control's axis."""
        if control not in CONTROLS:
            raise CalibrationError(f"unknown control {control!r} (known: {', '.join(CONTROLS)})")
        if not self.rest:
            raise CalibrationError("record the rest position first")
        taken = {a for c, a in self.axes.items() if c != control}
        best: tuple[float, int, float] | None = None
        for axis, value in samples:
            if axis in taken or axis not in self.rest:
                continue
            d = abs(value - self.rest[axis])
            if best is None or d > best[0]:
                best = (d, axis, value)
        if best is None or best[0] < MIN_TRAVEL:
            raise CalibrationError(f"{control}: no axis moved (did you {PROMPTS[control]}?)")
        self.axes[control], self.full[control] = best[1], best[2]
        return best[1]

    def profile(self, base: JoystickProfile = DEFAULT_PROFILE) -> JoystickProfile:
        missing = [c for c in CONTROLS if c not in self.axes]
        if missing:
            raise CalibrationError(f"not calibrated yet: {', '.join(missing)}")
        cal = {c: AxisCalibration(rest=self.rest[self.axes[c]], full=self.full[c])
               for c in CONTROLS}
        return replace(base, name=self.name, steer_axis=self.axes["steer"],
                       throttle_axis=self.axes["throttle"], brake_axis=self.axes["brake"], **cal)


def save_profile(path: Path, profile: JoystickProfile) -> None:
    """Add ``profile`` to the file, replacing any profile of the same device name."""
    others = [p for p in load_profiles(path) if p.name != profile.name] if path.exists() else []
    path.write_text(dumps_profiles([*others, profile]))


def _sample(joy, seconds: float) -> list[tuple[int, float]]:
    import pygame

    out: list[tuple[int, float]] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pygame.event.pump()
        out += [(a, joy.get_axis(a)) for a in range(joy.get_numaxes())]
        time.sleep(0.01)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controls.calibrate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--index", type=int, default=0, help="joystick device index (default 0)")
    ap.add_argument("--out", type=Path, default=Path("controls_profiles.toml"),
                    help="TOML file to add the profile to")
    ap.add_argument("--seconds", type=float, default=3.0, help="sampling time per control")
    args = ap.parse_args(argv)
    if args.seconds <= 0:
        ap.error("--seconds must be > 0")
    import pygame

    pygame.display.init()
    pygame.joystick.init()
    try:
        if args.index >= pygame.joystick.get_count():
            print(f"error: no joystick at index {args.index} "
                  f"({pygame.joystick.get_count()} connected); plug it in and retry",
                  file=sys.stderr)
            return 1
        joy = pygame.joystick.Joystick(args.index)
        cal = Calibrator(joy.get_name())
        input(f"Calibrating {joy.get_name()!r}. Release every control, then press Enter.")
        pygame.event.pump()
        cal.record_rest({a: joy.get_axis(a) for a in range(joy.get_numaxes())})
        for control in CONTROLS:
            input(f"{PROMPTS[control]}, then press Enter ({args.seconds:g} s of sampling).")
            axis = cal.record_full(control, _sample(joy, args.seconds))
            print(f"  {control}: axis {axis}, rest {cal.rest[axis]:+.3f}, "
                  f"full {cal.full[control]:+.3f}")
        save_profile(args.out, cal.profile())
        print(f"saved profile for {joy.get_name()!r} to {args.out}")
        return 0
    except (CalibrationError, MappingError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except (EOFError, KeyboardInterrupt):
        print("calibration cancelled; nothing saved", file=sys.stderr)
        return 1
    finally:
        pygame.joystick.quit()  # the process ends anyway; leave pygame to its owner


if __name__ == "__main__":
    sys.exit(main())
