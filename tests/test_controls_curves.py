"""Property tests of the pure control maths: curves, dead zones, calibration, quantiser."""
import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from controls import PAPER_GRID, Command, QuantGrid, quantise
from controls import curves
from controls.command import FULL_BRAKE

STICK = st.integers(curves.STICK_MIN, curves.AXIS_MAX)
TRIGGER = st.integers(0, curves.AXIS_MAX)
UNIT = st.floats(-1, 1, allow_nan=False)
ZONE = st.floats(0, 0.5, allow_nan=False)
ANY = st.floats(allow_nan=True, allow_infinity=True)


def on_grid(v: float, step: float) -> bool:
    return abs(v / step - round(v / step)) < 1e-9


def trigger_to_throttle(raw: int, zone: float = 0.1) -> float:
    """Gamepad pipeline for throttle: SDL int -> command -> grid (what Gamepad does)."""
    t = curves.pedal(curves.normalise_trigger(raw), zone, 0.5)
    return quantise(Command(throttle=t)).throttle


def stick_to_steer(raw: int, zone: float = 0.1) -> float:
    s = curves.steer_from_stick(curves.normalise_stick(raw), zone, 0.7)
    return quantise(Command(steer=s)).steer


# -- normalisation --------------------------------------------------------------------
def test_normalise_ends_and_rest():
    assert curves.normalise_stick(curves.STICK_MIN) == -1.0
    assert curves.normalise_stick(curves.AXIS_MAX) == 1.0
    assert curves.normalise_stick(0) == 0.0
    assert curves.normalise_trigger(0) == 0.0
    assert curves.normalise_trigger(curves.AXIS_MAX) == 1.0


@given(STICK, STICK)
def test_normalise_stick_monotone_in_range(a, b):
    lo, hi = sorted((a, b))
    assert -1.0 <= curves.normalise_stick(lo) <= curves.normalise_stick(hi) <= 1.0


@given(ANY)
def test_normalise_total_on_any_float(x):
    assert -1.0 <= curves.normalise_stick(x) <= 1.0
    assert 0.0 <= curves.normalise_trigger(x) <= 1.0


# -- dead zone --------------------------------------------------------------------------
@given(UNIT, ZONE)
def test_dead_zone_range_odd_and_zero_inside(x, zone):
    y = curves.dead_zone(x, zone)
    assert -1.0 <= y <= 1.0
    assert curves.dead_zone(-x, zone) == -y
    if abs(x) <= zone:
        assert y == 0.0
    else:
        assert math.copysign(1, y) == math.copysign(1, x)


@given(UNIT, UNIT, ZONE)
def test_dead_zone_monotone(a, b, zone):
    lo, hi = sorted((a, b))
    assert curves.dead_zone(lo, zone) <= curves.dead_zone(hi, zone)


@given(ZONE)
def test_dead_zone_full_travel_and_no_jump(zone):
    assert curves.dead_zone(1.0, zone) == 1.0
    assert curves.dead_zone(-1.0, zone) == -1.0
    # rescaled: just outside the zone is just above 0, not a step to `zone`
    assert curves.dead_zone(zone + 1e-6, zone) < 1e-5


@pytest.mark.parametrize("zone", [-0.1, 1.0, 2.0])
def test_dead_zone_rejects_bad_zone(zone):
    with pytest.raises(ValueError):
        curves.dead_zone(0.5, zone)


# -- calibration ------------------------------------------------------------------------
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
def test_calibrated_rest_full_monotone(rest, full, a, b):
    assume(abs(full - rest) > 1e-3)
    assert curves.calibrated(rest, rest, full) == 0.0
    assert curves.calibrated(full, rest, full) == pytest.approx(1.0)
    assert curves.calibrated(full, rest, full, signed=True) == pytest.approx(1.0)
    # monotone along the direction rest -> full, and in range
    lo, hi = sorted((a, b), reverse=full < rest)
    for signed, bottom in ((False, 0.0), (True, -1.0)):
        ylo = curves.calibrated(lo, rest, full, signed=signed)
        yhi = curves.calibrated(hi, rest, full, signed=signed)
        assert bottom <= ylo <= yhi <= 1.0


def test_calibrated_inverted_pedal():
    # a pedal that rests at +1 and reads -1 when floored (common on wheels)
    assert curves.calibrated(1.0, 1.0, -1.0) == 0.0
    assert curves.calibrated(0.0, 1.0, -1.0) == 0.5
    assert curves.calibrated(-1.0, 1.0, -1.0) == 1.0
    with pytest.raises(ValueError):
        curves.calibrated(0.0, 0.5, 0.5)


# -- full pipeline: SDL int -> grid -----------------------------------------------------
@given(TRIGGER, TRIGGER, ZONE)
def test_trigger_pipeline_on_grid_monotone(a, b, zone):
    lo, hi = sorted((a, b))
    tlo, thi = trigger_to_throttle(lo, zone), trigger_to_throttle(hi, zone)
    for t in (tlo, thi):
        assert 0.0 <= t <= PAPER_GRID.throttle_max and on_grid(t, PAPER_GRID.throttle_step)
    assert tlo <= thi


@given(STICK, STICK, ZONE)
def test_stick_pipeline_on_grid_monotone_and_sign(a, b, zone):
    lo, hi = sorted((a, b))
    slo, shi = stick_to_steer(lo, zone), stick_to_steer(hi, zone)
    for s in (slo, shi):
        assert -PAPER_GRID.steer_max <= s <= PAPER_GRID.steer_max
        assert on_grid(s, PAPER_GRID.steer_step)
    assert slo >= shi  # stick further right -> steer less to the left
    if lo < 0 and stick_to_steer(lo, zone) != 0:
        assert stick_to_steer(lo, zone) > 0  # stick left = positive steer = turn left


@given(st.integers(0, int(0.1 * curves.AXIS_MAX)),
       st.integers(int(-0.1 * curves.AXIS_MAX), int(0.1 * curves.AXIS_MAX)))
def test_rest_and_dead_zone_read_zero(trig, stick):
    assert trigger_to_throttle(trig) == 0.0
    assert stick_to_steer(stick) == 0.0


def test_full_travel_reaches_range_end():
    assert trigger_to_throttle(curves.AXIS_MAX) == PAPER_GRID.throttle_max
    b = curves.pedal(curves.normalise_trigger(curves.AXIS_MAX), 0.1, 1.0)
    assert quantise(Command(brake=b)).brake == PAPER_GRID.brake_max
    assert stick_to_steer(curves.STICK_MIN) == PAPER_GRID.steer_max
    assert stick_to_steer(curves.AXIS_MAX) == -PAPER_GRID.steer_max


# -- quantiser --------------------------------------------------------------------------
CMD = st.builds(Command, st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2),
                st.booleans(), st.booleans())


@given(CMD)
def test_quantise_in_range_on_grid_brake_wins_idempotent(c):
    q = quantise(c)
    g = PAPER_GRID
    assert 0 <= q.throttle <= g.throttle_max and on_grid(q.throttle, g.throttle_step)
    assert 0 <= q.brake <= g.brake_max and on_grid(q.brake, g.brake_step)
    assert -g.steer_max <= q.steer <= g.steer_max and on_grid(q.steer, g.steer_step)
    assert not (q.throttle > 0 and q.brake > 0)  # brake wins
    assert (q.reverse, q.hand_brake) == (c.reverse, c.hand_brake)
    assert quantise(q) == q


@given(st.floats(-2, 2), st.floats(-2, 2))
def test_quantise_monotone(a, b):
    lo, hi = sorted((a, b))
    assert quantise(Command(throttle=lo)).throttle <= quantise(Command(throttle=hi)).throttle
    assert quantise(Command(brake=lo)).brake <= quantise(Command(brake=hi)).brake
    assert quantise(Command(steer=lo)).steer <= quantise(Command(steer=hi)).steer


def test_quantise_fixed_points():
    assert quantise(Command()) == Command()
    assert quantise(FULL_BRAKE) == FULL_BRAKE
    assert quantise(Command(throttle=0.5, brake=0.3)).throttle == 0.0


def test_grid_validation():
    with pytest.raises(ValueError):
        QuantGrid(throttle_step=0.3)  # 0.5 is not a whole number of 0.3 steps
    with pytest.raises(ValueError):
        QuantGrid(steer_max=1.5)
