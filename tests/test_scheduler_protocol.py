"""The closed-loop test protocol as a schedule (docs/original-pipeline.md, "Closed-loop
test")."""

import math

import pytest

from scenarios.core import lot
from scenarios.tasks.presets import ScheduleError, get_schedule, test_protocol as make_protocol
from scenarios.tasks.taskspec import GEN2_EDGE_MARGIN, POSITIONS, pose_in_lot_along_aisle
from scenarios.core.vehicle import VehicleParams


def task(r):
    return (r.seed, r.target_slot, r.weather, r.start_pose)


def test_96_distinct_tasks_per_epoch():
    s = make_protocol()
    assert len(s) == len(s.test) == 96
    assert len({task(r) for r in s}) == 96
    assert {r.target_slot for r in s} == set(lot.TEST_SLOTS)
    assert all(r.target_slot.split("-")[1] in {str(c) for c in range(1, 16, 2)} for r in s)


def test_epochs_repeat_the_same_scenes():
    s = make_protocol(epochs=4)
    assert len(s) == 384 and len({r.route_id for r in s}) == 384
    per_epoch = [[task(r) for r in s if r.epoch == e] for e in range(4)]
    assert all(len(p) == 96 for p in per_epoch)
    assert per_epoch[1] == per_epoch[0] and per_epoch[3] == per_epoch[0]
    assert [r.index for r in s] == list(range(384))


@pytest.mark.parametrize("initial_seed", [0, 100])
def test_seed_is_initial_seed_plus_slot_index(initial_seed):
    s = make_protocol(initial_seed=initial_seed)
    for r in s:
        assert r.seed == initial_seed + lot.TEST_SLOTS.index(r.target_slot)


def test_start_offsets_and_edge_rule():
    for r in make_protocol():
        p, goal = r.start_pose, r.slot
        assert pose_in_lot_along_aisle(p)
        y_carla = -goal.y + dict(zip(POSITIONS, lot.START_OFFSETS_CARLA))[r.start]
        clamped = min(max(y_carla, lot.LOT_Y_MIN_CARLA), lot.LOT_Y_MAX_CARLA)
        assert -p.y == pytest.approx(clamped)
        left = r.start.endswith("left")
        # CARLA yaw +90 for the left starts = our -pi/2 (towards the goal along -y)
        assert p.yaw == pytest.approx(-math.pi / 2 if left else math.pi / 2)
    # only the far-left starts of column-1 slots reach the edge, centre on it
    at_edge = {(r.target_slot, r.start) for r in make_protocol()
               if r.start_pose.y == pytest.approx(lot.LOT_Y_MAX)}
    assert at_edge == {("2-1", "far-left"), ("3-1", "far-left")}


def test_whole_car_inside_option_pulls_edge_starts_in():
    half = VehicleParams().length / 2
    plain = {r.route_id: r for r in make_protocol()}
    inside = make_protocol(whole_car_inside=True)
    moved = set()
    for r in inside:
        assert lot.LOT_Y_MIN <= r.start_pose.y - half and r.start_pose.y + half <= lot.LOT_Y_MAX
        if r.start_pose != plain[r.route_id].start_pose:
            moved.add((r.target_slot, r.start))
    overhanging = {(r.target_slot, r.start) for r in plain.values()
                   if r.start_pose.y + half + GEN2_EDGE_MARGIN > lot.LOT_Y_MAX}
    assert moved == overhanging
    assert moved == {(s, p) for s in ("2-1", "3-1") for p in ("far-left", "middle-left")}


def test_slots_starts_and_options():
    s = make_protocol(slots=["2-5", "3-1"], starts=("far-left", "far-right"), epochs=2,
                      weather=1, speed_limit_kmh=None)
    assert len(s) == 8
    assert [r.seed for r in s if r.epoch == 0] == [0, 0, 1, 1]
    assert {r.weather for r in s} == {1} and {r.speed_limit_kmh for r in s} == {None}
    assert len(make_protocol(starts=3)) == 48
    assert len(get_schedule("test", epochs=4)) == 384


@pytest.mark.parametrize("kwargs,msg", [
    ({"epochs": 0}, "epochs"), ({"initial_seed": -1}, "initial_seed"),
    ({"slots": ["9-9"]}, "does not exist"), ({"starts": 7}, "starts must be 1..6"),
    ({"starts": ("far-left", "flexible")}, "test start 'flexible' unknown"),
    ({"weather": 3}, "unknown weather 3"),
])
def test_protocol_errors(kwargs, msg):
    with pytest.raises(ScheduleError, match=msg):
        make_protocol(**kwargs)


def test_get_schedule_test_rejects_unknown_options():
    with pytest.raises(ScheduleError, match="test protocol"):
        get_schedule("test", colour="red")
