"""Pure maths from raw device values to normalised pedal / stick positions.

No pygame here: everything is a plain function of floats, so it is property-tested on its
own (tests/test_controls_curves.py). The device modules compose these with the quantiser.

Units: SDL's GameController API reports sticks as int16 (-32768..32767, negative = left /
up) and triggers as 0..32767; pygame's raw joystick API reports axes as floats -1..1.
"""

from __future__ import annotations

import math

STICK_MIN = -32768  # SDL int16 stick range
AXIS_MAX = 32767  # stick and trigger full travel
TRIGGER_MIN = 0


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def normalise_stick(value: float) -> float:
    """SDL stick int16 -> -1..1. Both ends reach exactly +/-1 (the range is asymmetric)."""
    v = _finite(float(value))
    if v < 0:
        return clamp(v / -STICK_MIN, -1.0, 0.0)
    return clamp(v / AXIS_MAX, 0.0, 1.0)


def normalise_trigger(value: float) -> float:
    """SDL trigger 0..32767 -> 0..1 (anything below 0 is rest)."""
    return clamp(_finite(float(value)) / AXIS_MAX, 0.0, 1.0)


def dead_zone(x: float, zone: float) -> float:
    """Symmetric dead zone with rescaling: |x| <= zone -> 0, and the rest of the travel
    is stretched so that full travel is still +/-1 (no jump at the edge of the zone)."""
    if not 0.0 <= zone < 1.0:
        raise ValueError(f"dead zone must be in [0, 1), got {zone}")
    x = clamp(_finite(x), -1.0, 1.0)
    mag = abs(x)
    if mag <= zone:
        return 0.0
    return math.copysign(min((mag - zone) / (1.0 - zone), 1.0), x)


def calibrated(value: float, rest: float, full: float, *, signed: bool = False) -> float:
    """Raw joystick reading -> normalised travel using a recorded calibration.

    ``rest`` is the reading with the control released, ``full`` the reading at full travel
    (for a signed axis such as a wheel: at full *left*, so the result is positive to the
    left, matching our steer sign). Pedals give 0..1, signed axes -1..1 (the other side is
    assumed symmetric about ``rest``).
    """
    if rest == full:
        raise ValueError("calibration needs rest != full")
    t = (_finite(float(value)) - rest) / (full - rest)
    return clamp(t, -1.0, 1.0) if signed else clamp(t, 0.0, 1.0)


def pedal(travel: float, zone: float, scale: float) -> float:
    """Trigger / pedal travel 0..1 -> command value 0..scale after the dead zone."""
    return scale * max(dead_zone(travel, zone), 0.0)


def steer_from_stick(x: float, zone: float, scale: float) -> float:
    """Stick x -1..1 (negative = left) -> steer, positive = left (CCW) in our world."""
    return -scale * dead_zone(x, zone) + 0.0
