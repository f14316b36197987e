"""Re-planning from any pose (controls.expert.search, reeds_shepp) and Expert.label.

Episodes are driven in the kinematic model (the world's own mover) and judged by the
closed-loop test's EpisodeJudge (controls.expert.recovery.simulate_from_state).
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from controls.command import Command, quantise
from controls.expert import Expert, PlanningError, simulate_route
from controls.expert import reeds_shepp as rs
from controls.expert.label import TUBE_POSITION
from controls.expert.recovery import simulate_from_state
from controls.expert.search import Replanner
from controls.expert.tracker import Tracker
from scenarios.core import lot
from scenarios.core.goal import Outcome
from scenarios.core.scene import generate_scene, obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleParams, VehicleState, step

P = VehicleParams()


def _scene(slot_id: str, weather: int = 0):
    return generate_scene(lot.TEST_SLOTS.index(slot_id), slot_id, weather)


def _route_expert(spec, slot_id: str, offset: float = -8.0, style: str = "gen2") -> Expert:
    return Expert(spec, slot_id, lot.start_pose(slot_id, offset), style)


def _parks(res, limit_kmh: float = 7.5) -> None:
    assert res.outcome is Outcome.TSR, (res.outcome, res.collided_with)
    assert res.max_speed_kmh <= limit_kmh
    assert all(c == quantise(c) for c in res.commands)


# --- Reeds-Shepp -------------------------------------------------------------------------
def test_reeds_shepp_words_end_on_their_target():
    rng = random.Random(0)
    for _ in range(300):
        x, y, phi = rng.uniform(-6, 6), rng.uniform(-6, 6), rng.uniform(-math.pi, math.pi)
        paths = rs.candidates(x, y, phi)
        assert paths, (x, y, phi)
        for p in paths:
            ex, ey, ephi = rs.end_pose(p)
            assert abs(ex - x) < 1e-6 and abs(ey - y) < 1e-6
            assert abs(rs.mod2pi(ephi - phi)) < 1e-6
    # straight ahead and straight back: the shortest word is the straight line
    assert min(rs.length(p) for p in rs.candidates(3.0, 0.0, 0.0)) == pytest.approx(3.0)
    assert min(rs.length(p) for p in rs.candidates(-2.0, 0.0, 0.0)) == pytest.approx(2.0)
    assert rs.shortest_length(3.0, 0.0, 0.0) == pytest.approx(3.0)


# --- recovery from poses today's planner cannot start from --------------------------------
def test_multi_point_turn_from_across_the_aisle():
    spec, s = _scene("2-5"), lot.slot("2-5")
    st = VehicleState(lot.AISLE_X, s.y + 3.0, math.pi)  # standing across the aisle
    with pytest.raises(PlanningError):
        Expert(spec, "2-5", lot.Pose2D(st.x, st.y, st.yaw)).plan()  # today's planner
    res, ex, plan_s = simulate_from_state(spec, "2-5", st, expert=_route_expert(spec, "2-5"))
    _parks(res)
    first = ex.replans[0]
    assert first.source == "search" and first.gear_changes >= 2  # a three-point turn or more
    gears = {c.reverse for c in res.commands}
    assert gears == {True, False}


def test_pose_past_the_slot_rolling_backwards():
    spec, s = _scene("3-9"), lot.slot("3-9")
    # 4.5 m past the slot, heading on, rolling back at 1.5 m/s with the wheels turned
    st = VehicleState(lot.AISLE_X + 0.6, s.y - 4.5, -math.pi / 2 + 0.3, -1.5, 0.3)
    ex = _route_expert(spec, "3-9", 8.0)
    first = ex.label(st)  # issue 24: a fresh plan from the rolling car, not a stop first
    assert len(ex.replans) == 1 and ex.replans[0].source != "failed"
    fresh = Tracker(list(ex._labeller.tracker.legs), ex.params, ex.speeds, ex.config)
    assert first == fresh.command(st)  # the new plan's first command
    assert first != quantise(Command(brake=1.0, steer=0.0, reverse=True))
    res, ex, _ = simulate_from_state(spec, "3-9", st, expert=_route_expert(spec, "3-9", 8.0))
    _parks(res)
    assert len(ex.replans) == 1


def test_half_inside_the_slot_skewed_and_the_wrong_way_round():
    spec, s = _scene("2-5"), lot.slot("2-5")
    half_in = VehicleState(s.x - 2.3, s.y + 0.5, s.goal_yaw + math.radians(25))
    nose_in = VehicleState(s.x - 1.5, s.y, s.goal_yaw + math.pi)  # drove in forwards
    for st in (half_in, nose_in):
        res, ex, _ = simulate_from_state(spec, "2-5", st, expert=_route_expert(spec, "2-5"))
        _parks(res)
    assert ex.replans[0].gear_changes >= 2  # out, turn, back in


def test_boxed_in_across_the_aisle_is_a_clear_planning_error():
    # parked cars at both ends 0.55 m away: no turn fits with the planner's margin
    spec, s = _scene("3-9"), lot.slot("3-9")
    st = VehicleState(lot.AISLE_X, s.y - 3.0, 0.0)
    rp = Replanner(obstacle_boxes(obstacles(spec)), s.goal, _route_expert(spec, "3-9").style,
                   P, _route_expert(spec, "3-9").speeds)
    with pytest.raises(PlanningError, match="no recovery from") as e:
        rp.plan(st)
    assert "\n" not in str(e.value)
    ex = _route_expert(spec, "3-9")
    assert ex.label(st).brake == 1.0 and ex.label(st).throttle == 0.0


# --- labels -----------------------------------------------------------------------------
@pytest.mark.parametrize("slot_id,offset,style", [("2-5", -8.0, "gen2"), ("3-13", 4.8, "gen1"),
                                                  ("3-1", -8.0, "gen2")])
def test_labels_equal_commands_on_the_unperturbed_route(slot_id, offset, style):
    spec = _scene(slot_id)
    start = lot.start_pose(slot_id, offset)
    res = simulate_route(spec, slot_id, start, style)
    assert res.parked
    ex = Expert(spec, slot_id, start, style)
    st = VehicleState(start.x, start.y, start.yaw)
    for cmd in res.commands:
        assert ex.label(st) == cmd
        for _ in range(3):
            st = step(P, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse, cmd.hand_brake)
    assert ex.replans == []
    # act is not disturbed by label: the same expert still drives its own route
    res2 = simulate_route(spec, slot_id, start, style, expert=ex)
    assert res2.commands == res.commands


def test_label_replans_only_off_the_tube():
    spec = _scene("2-7")
    start = lot.start_pose("2-7", -8.0)
    res = simulate_route(spec, "2-7", start)
    t, x, y, yaw, v = res.trajectory[90]  # 3 s in, driving along the aisle
    ex = Expert(spec, "2-7", start)
    ex.label(VehicleState(start.x, start.y, start.yaw))
    ex.label(VehicleState(x + 0.1, y, yaw, v))  # 0.1 m off: inside the tube
    assert ex.replans == []
    off = VehicleState(x + TUBE_POSITION + 0.3, y, yaw, 0.0)  # standing 0.6 m off
    ex.label(off)
    assert len(ex.replans) == 1 and ex.replans[0].source in ("fast", "search")
    ex.label(off)  # on the new plan now
    assert len(ex.replans) == 1


def test_label_off_the_tube_while_rolling_is_a_fresh_plans_first_command():
    """Issue 24: a car off its plan and rolling gets the first command of a plan made from
    where it is (speed included), not a stop; a stop only while no plan exists."""
    spec = _scene("2-7")
    start = lot.start_pose("2-7", -8.0)
    res = simulate_route(spec, "2-7", start)
    t, x, y, yaw, v = res.trajectory[90]  # 3 s in, driving along the aisle
    assert abs(v) > 0.5
    ex = Expert(spec, "2-7", start)
    ex.label(VehicleState(start.x, start.y, start.yaw))
    off = VehicleState(x + TUBE_POSITION + 0.3, y, yaw, v)  # rolling 0.6 m off
    cmd = ex.label(off)
    assert len(ex.replans) == 1 and ex.replans[0].source in ("fast", "search")
    route = Replanner(obstacle_boxes(obstacles(spec)), lot.slot("2-7").goal, ex.style, P,
                      ex.speeds).plan(off)
    assert route.presteer == ()  # a rolling car's wheels are not turned with the brake held
    assert cmd == Tracker(list(route.legs), P, ex.speeds).command(off)
    assert cmd != quantise(Command(brake=1.0, steer=0.0, reverse=v < 0))
    ex.label(off)  # the same state again: on the new plan, no second search
    assert len(ex.replans) == 1


def test_recovery_is_deterministic():
    spec, s = _scene("3-3"), lot.slot("3-3")
    st = VehicleState(s.x + 2.2, s.y + 0.3, s.goal_yaw - math.radians(20), 0.0)
    runs = [simulate_from_state(spec, "3-3", st, expert=_route_expert(spec, "3-3"))
            for _ in range(2)]
    (a, ea, _), (b, eb, _) = runs
    _parks(a)
    assert ea.replans[0].source == "search"
    assert a.commands == b.commands
    assert np.array_equal(a.trajectory, b.trajectory)
    la, lb = ea._labeller.tracker.legs, eb._labeller.tracker.legs
    assert len(la) == len(lb) and all(np.array_equal(p.xy, q.xy) for p, q in zip(la, lb))
