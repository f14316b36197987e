"""The automatic expert: path maths, tracker quantisation, planner, and representative routes.

Routes are driven in the kinematic model (scenarios.core.vehicle.step, the world's own mover) and
scored with the paper's success rule (scenarios.core.goal) by controls.expert.simulate_route.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controls.command import Command, quantise
from controls.expert import Expert, PlanningError, UnknownStyleError, simulate_route
from controls.expert.path import DS, integrate, make_leg
from controls.expert.planner import build_legs, drive, plan_route, rear_axle
from controls.expert.styles import GEN1, GEN2, TurnShape
from controls.expert.tracker import Speeds, Tracker
from scenarios.core import lot
from scenarios.tasks import taskspec
from scenarios.core.geometry import boxes_overlap_many
from scenarios.core.goal import Outcome
from scenarios.core.scene import generate_scene, obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleParams, VehicleState, step

P = VehicleParams()
SPEEDS = Speeds(2.0, 1.3, 1.8, 0.3)


# --- pure path maths ---------------------------------------------------------------------
def test_constant_curvature_integrates_to_a_circle():
    kappa = 0.4
    xy, h = integrate(0.0, 0.0, 0.0, np.full(400, kappa))
    centre = np.array([0.0, 1 / kappa])
    r = np.hypot(*(xy - centre).T)
    assert np.allclose(r, 1 / kappa, atol=1e-9)
    assert h[-1] == pytest.approx(399 * DS * kappa)


@pytest.mark.parametrize("slot_id,offset", [("2-5", -4.8), ("2-5", 8.0), ("3-12", -1.6),
                                            ("3-12", 4.8)])
@pytest.mark.parametrize("shape", [GEN1.shapes[0], GEN2.shapes[0]])
def test_planned_legs_end_exactly_on_the_goal(slot_id, offset, shape):
    start = lot.start_pose(slot_id, offset)
    goal = lot.slot(slot_id).goal
    legs = build_legs(start, goal, shape, P)
    assert legs is not None and legs[-1].direction == -1
    end = legs[-1].car_poses(P)[-1]
    assert end[:2] == pytest.approx([goal.x, goal.y], abs=1e-6)
    assert lot.axis_angle_error(end[2], goal.yaw) < 1e-9
    # the forward leg starts at the start pose; legs join without a jump
    first = legs[0].car_poses(P)[0]
    assert first == pytest.approx([start.x, start.y, start.yaw], abs=1e-4)
    if len(legs) == 2:
        assert np.hypot(*(legs[0].xy[-1] - legs[1].xy[0])) < 1e-6


def test_gen1_stops_farther_past_the_slot_than_gen2():
    start = lot.start_pose("2-7", -8.0)
    goal = lot.slot("2-7").goal
    fwd = {s.name: build_legs(start, goal, s.shapes[0], P)[0] for s in (GEN1, GEN2)}
    past = {k: abs(leg.xy[-1, 1] - goal.y) for k, leg in fwd.items()}
    assert past["gen1"] > past["gen2"] + 1.0


def test_goal_behind_the_car_starts_in_reverse():
    # heading away from the goal: the whole manoeuvre is one reverse leg
    s = lot.slot("2-8")
    start = lot.Pose2D(lot.AISLE_X, s.y + 6.0, -math.pi / 2 + math.pi)  # heading +y, goal behind
    legs = build_legs(start, s.goal, GEN2.shapes[0], P)
    assert [leg.direction for leg in legs] == [-1]


def test_start_across_the_aisle_is_a_clear_planning_error():
    spec = generate_scene(3, "2-5")
    start = lot.Pose2D(lot.AISLE_X, lot.slot("2-5").y, 0.0)
    with pytest.raises(PlanningError, match="does not head along the aisle"):
        Expert(spec, "2-5", start).plan()


def test_unknown_style_is_a_clear_error():
    with pytest.raises(UnknownStyleError, match="gen1, gen2"):
        Expert(generate_scene(0, "2-3"), "2-3", lot.start_pose("2-3", 4.8), style="gen3")


def test_turn_shape_validates():
    with pytest.raises(ValueError):
        TurnShape(0.9, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError):
        TurnShape(0.5, -1.0, 0.0, 1.0)


# --- tracker -----------------------------------------------------------------------------
def test_sigma_delta_mean_steer_matches_an_off_grid_curvature():
    """A circle needing steer 0.34 (between grid steps) is followed: the mean applied steer
    is the continuous one and the car stays on the circle."""
    want = 0.34
    kappa = math.tan(want * P.max_steer_angle) / P.wheelbase
    leg = make_leg(+1, 0.0, 0.0, 0.0, np.full(int(6.0 / DS), kappa))
    tracker = Tracker([leg], P, Speeds(1.0, 1.0, 1.0, 0.3))
    st = VehicleState(P.rear_axle_offset, 0.0, 0.0)
    steers, errs = [], []
    for _ in range(80):
        cmd = tracker.command(st)
        assert cmd == quantise(cmd)
        if st.v > 0.5:
            steers.append(cmd.steer)
            rx, ry = rear_axle(st.x, st.y, st.yaw, P)
            errs.append(abs(math.hypot(rx, ry - 1 / kappa) - 1 / kappa))
        for _ in range(3):
            st = step(P, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse)
        if tracker.done:
            break
    assert set(steers) >= {0.3, 0.4}  # it dithers between the two neighbours
    assert np.mean(steers) == pytest.approx(want, abs=0.02)
    assert max(errs) < 0.05


def test_tracker_holds_brake_in_reverse_once_done():
    spec = generate_scene(4, "3-5")
    ex = Expert(spec, "3-5", lot.start_pose("3-5", 1.6))
    res = simulate_route(spec, "3-5", lot.start_pose("3-5", 1.6), expert=ex)
    assert res.parked and ex.done
    last = VehicleState(*res.trajectory[-1, 1:4])
    assert ex.act(last, 99.0) == Command(throttle=0.0, brake=1.0, steer=0.0, reverse=True)


# --- planner -----------------------------------------------------------------------------
def test_planner_rejects_a_blocked_aisle():
    spec = generate_scene(2, "2-9")
    start = lot.start_pose("2-9", -8.0)
    obs = obstacle_boxes(obstacles(spec))
    s = lot.slot("2-9")
    # a pole on the aisle centre, level with the slot: every manoeuvre passes through it
    blocked = np.vstack([obs, [[lot.AISLE_X, s.y, 0.0, 0.3, 0.3]]])
    ex = Expert(spec, "2-9", start)
    plan_route(obs, start, s.goal, GEN2, P, ex.speeds)  # fine without it
    with pytest.raises(PlanningError, match="collision"):
        plan_route(blocked, start, s.goal, GEN2, P, ex.speeds)


def test_planner_check_sweep_is_the_driven_sweep():
    spec = generate_scene(5, "3-6")
    start = lot.start_pose("3-6", 4.8)
    ex = Expert(spec, "3-6", start)
    plan = ex.plan()
    poses, done = drive(list(plan.legs), start, P, ex.speeds)
    assert done and np.array_equal(poses, plan.trajectory)
    margin = plan.margin
    assert not boxes_overlap_many(poses, P.length / 2 + margin, P.width / 2 + margin,
                                  obstacle_boxes(obstacles(spec))).any()


def test_simulate_route_reports_a_collision_with_the_object_name():
    # plan in a scene where 2-4 is free, drive in one where a car stands in 2-4
    spec_a = generate_scene(0, "2-4")
    spec_b = next(generate_scene(seed, "2-6") for seed in range(100)
                  if "2-4" in generate_scene(seed, "2-6").occupied)
    start = lot.start_pose("2-4", -4.8)
    res = simulate_route(spec_b, "2-4", start, expert=Expert(spec_a, "2-4", start))
    assert res.outcome is Outcome.CR and res.collided_with == "car 2-4"


# --- driving: representative routes --------------------------------------------------------
def _check(res, style, limit=7.5):
    assert res.outcome is Outcome.TSR, (res.outcome, res.collided_with, res.message)
    assert res.position_error_m <= 0.10
    assert res.orientation_error_deg <= 0.05
    assert res.park_time_s <= (15.0 if style == "gen2" else 18.0)
    assert res.max_speed_kmh <= limit
    for c in res.commands:
        assert c == quantise(c)


@pytest.mark.parametrize("style", ["gen1", "gen2"])
@pytest.mark.parametrize("slot_id,weather", [("3-8", 2), ("3-9", 0), ("3-10", 1)])
@pytest.mark.parametrize("offset", [-4.8, 8.0])  # both headings
def test_shadow_slots_both_headings(style, slot_id, weather, offset):
    spec = generate_scene(11 + lot.TEST_SLOTS.count(slot_id), slot_id, weather)
    _check(simulate_route(spec, slot_id, lot.start_pose(slot_id, offset), style), style)


@pytest.mark.parametrize("style", ["gen1", "gen2"])
@pytest.mark.parametrize("slot_id", ["2-2", "3-2"])
def test_edge_slots_from_the_edge_start(style, slot_id):
    _, start = taskspec.resolve_start("edge", slot_id, style, f"edge-{slot_id}")
    spec = generate_scene(1 if slot_id == "2-2" else 9, slot_id, 0)
    _check(simulate_route(spec, slot_id, start, style), style)


@pytest.mark.parametrize("slot_id,offset", [("2-1", -8.0), ("3-1", -8.0), ("2-15", 8.0),
                                            ("3-15", 8.0)])
def test_test_protocol_edge_slots(slot_id, offset):
    k = lot.TEST_SLOTS.index(slot_id)
    spec = generate_scene(k, slot_id, 0)
    _check(simulate_route(spec, slot_id, lot.start_pose(slot_id, offset), "gen2"), "gen2")


def test_lower_speed_limit_is_respected():
    spec = generate_scene(6, "2-13")
    res = simulate_route(spec, "2-13", lot.start_pose("2-13", -8.0), "gen2",
                         speed_limit_kmh=4.0)
    assert res.parked and res.max_speed_kmh <= 4.0


def test_same_route_same_commands():
    spec = generate_scene(7, "3-13")
    start = lot.start_pose("3-13", -1.6)
    a = simulate_route(spec, "3-13", start, "gen1")
    b = simulate_route(spec, "3-13", start, "gen1")
    assert a.commands == b.commands and np.array_equal(a.trajectory, b.trajectory)


def test_styles_drive_differently():
    spec = generate_scene(8, "2-11")
    start = lot.start_pose("2-11", -8.0)
    first_reverse = {}
    for style in ("gen1", "gen2"):
        res = simulate_route(spec, "2-11", start, style)
        rev = [c for c in res.commands if c.reverse and c.throttle > 0]
        first_reverse[style] = [abs(c.steer) for c in rev[:4]]
    assert first_reverse["gen2"][0] == pytest.approx(0.7)  # full lock straight away
    assert first_reverse["gen1"][0] < 0.7  # steer builds up
