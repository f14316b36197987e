"""The keyboard's parallel park (tests.keytimeline.PARALLEL_PARK), checked without a window:
the key timeline through the real keyboard, vehicle model and judge parks bay P-4 from the
road lane, and still parks when every key edge moves by up to 0.15 s. The same keys drive
the real window in tests/test_window_x11.py."""
import math
import random
import tomllib

from scenarios.core import goal, lot
from scenarios.tasks.custom import parse_custom_schedule
from tests.keytimeline import (
    PARALLEL_PARK,
    PARALLEL_PARK_SCHEDULE,
    drive,
    edges,
    jittered,
)


def route():
    return parse_custom_schedule(tomllib.loads(PARALLEL_PARK_SCHEDULE)).routes[0]


def test_the_sequence_starts_in_the_lane_and_is_a_reverse_s():
    r = route()
    assert r.start_pose.y == lot.PARALLEL_LANE_Y and r.start_pose.x < lot.slot("P-4").x - 6
    keys = [k for _, act, k in edges(PARALLEL_PARK) if act == "down"]
    assert keys == ["q", "w", "d", "a", "s"]  # reverse, right lock, then left lock


def test_keyboard_timeline_parks_p4_with_margin():
    v, s = drive(route(), PARALLEL_PARK)
    assert v.outcome == goal.Outcome.TSR and v.slot == "P-4"
    e = goal.parking_error(s.x, s.y, s.yaw, "P-4")
    w = goal.PARALLEL_SUCCESS_WINDOW
    assert e.longitudinal < 0.7 * w.longitudinal and e.lateral < 0.7 * w.lateral
    assert e.yaw_deg < 0.7 * w.yaw_deg and abs(lot.wrap_angle(s.yaw - math.pi)) < 0.15


def test_keyboard_timeline_parks_with_every_edge_jittered_by_0_15_s():
    rng = random.Random(1)
    parked = sum(drive(route(), jittered(PARALLEL_PARK, rng, 0.15))[0].outcome
                 == goal.Outcome.TSR for _ in range(20))
    assert parked >= 18, f"{parked}/20 jittered sequences parked"
