"""Perpendicular reverse-in parking planner with a closed-loop swept-collision check.

The manoeuvre (world frame, rear-axle reference): drive forward along the aisle past the
slot (optionally drifting sideways by ``lane_shift``), stop, then reverse through a turn of
90 degrees built from a curvature profile (straight, ramp in, arc, ramp out) and a final
straight that ends exactly on the slot's goal pose. For a turn shape the geometry fixes
everything: the turn's displacement gives the final straight's length and where the forward
drive must stop. If the goal is behind the car the manoeuvre starts in reverse.

Each candidate is checked the way it will be driven: the tracker drives it in the kinematic
model (same 30 Hz physics, 10 Hz quantised commands) and every tick's footprint, grown by a
safety margin, is tested against the scene's obstacle boxes. The first collision-free
candidate of the style's list wins. The fallback when none fits is a wider approach: the
forward drive swerves farther towards the far row (``WIDE_LANE_REACH``) before the reverse
turn. (This planner makes no three-point turn: no route of the test protocol, gen2b or
gen1c needs even the wide fallback. Re-planning from other poses, multi-point turns
included, is controls/expert/search.py, used by ``Expert.label``; see docs/expert.md.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controls.command import Command
from controls.expert.path import (DS, Leg, integrate, lane_change_profile, offset_line_leg,
                                  turn_profile)
from controls.expert.styles import ExpertStyle, TurnShape
from controls.expert.tracker import DECISION_DT, Speeds, Tracker, TrackerConfig
from scenarios.core import lot
from scenarios.core.geometry import boxes_overlap_many
from scenarios.core.vehicle import VehicleParams, VehicleState, step

MIN_FINAL_STRAIGHT = 1.2  # m of straight reverse the heading needs to settle in the slot
MIN_LANE_CHANGE = 2.5  # m of forward drive needed to drift sideways
MAX_START_SKEW = math.radians(30.0)  # start heading must be this close to the aisle
SAFETY_MARGIN = 0.2  # m added around the ego footprint in the check
MAX_DRIVE_TIME = 40.0  # s, a candidate that has not parked by then is dropped
WIDE_LANE_REACH = (1.0, 1.6)  # m, extra lane shifts towards the far row for the fallback


class PlanningError(RuntimeError):
    """No collision-free manoeuvre into the slot was found."""


@dataclass(frozen=True)
class Plan:
    """A checked manoeuvre: the start plan (:func:`plan_route`) or a recovery re-plan from
    wherever the car is (controls/expert/search.py, ``Replanner.plan``)."""

    legs: tuple[Leg, ...]
    trajectory: np.ndarray  # (T, 3) footprint poses of the closed-loop check, 30 Hz
    margin: float  # m, the safety margin the sweep check passed with
    source: str = "start"  # "start" (plan_route), a re-plan's "fast" or "search"
    shape: TurnShape | None = None  # the start plan's turn shape
    candidate: int = -1  # start plan: index in the tried candidates (0 = the style's first)
    expansions: int = 0  # a re-plan's search nodes expanded (0 for the fast path)
    presteer: tuple[Command, ...] = ()  # a re-plan's: standing, wheels to the first leg's
    #                                     angle, first

    @property
    def directions(self) -> tuple[int, ...]:
        return tuple(leg.direction for leg in self.legs)

    @property
    def gear_changes(self) -> int:
        return len(self.legs) - 1

    def reference_poses(self, params: VehicleParams) -> np.ndarray:
        return np.concatenate([leg.car_poses(params) for leg in self.legs])


def rear_axle(x: float, y: float, yaw: float, params: VehicleParams) -> np.ndarray:
    return np.array([x - params.rear_axle_offset * math.cos(yaw),
                     y - params.rear_axle_offset * math.sin(yaw)])


def turn_curvature(kappa: float, shape: TurnShape) -> np.ndarray | None:
    """Curvature samples of the turn part (ramp in, arc, ramp out), scaled so the heading
    changes by exactly 90 degrees; None if the ramps alone turn more than that."""
    arc = math.pi / (2 * abs(kappa)) - shape.ramp_in / 2 - shape.ramp_out / 2
    if arc < 0:
        return None
    k = turn_profile(abs(kappa), 0.0, shape.ramp_in, arc, shape.ramp_out, 0.0)
    k *= (math.pi / 2) / (k[:-1].sum() * DS)
    return k if kappa > 0 else -k


def _straight(p0: np.ndarray, heading: float, length: float) -> np.ndarray:
    if length <= 1e-9:
        return np.asarray(p0, dtype=float)[None]
    n = max(int(math.ceil(length / DS)), 1)
    s = np.linspace(0.0, length, n + 1)
    return p0 + s[:, None] * np.array([math.cos(heading), math.sin(heading)])


def reverse_leg(p0: np.ndarray, heading: float, pre: float, k_turn: np.ndarray,
                final: float) -> Leg:
    """Straight ``pre``, the turn, straight ``final``: exact lengths, one polyline."""
    a = _straight(p0, heading, pre)
    b, hb = integrate(float(a[-1, 0]), float(a[-1, 1]), heading, k_turn)
    c = _straight(b[-1], float(hb[-1]), final)
    xy = np.concatenate([a, b[1:], c[1:]])
    head = np.concatenate([np.full(len(a), heading), hb[1:], np.full(len(c) - 1, hb[-1])])
    curv = np.concatenate([np.zeros(len(a)), k_turn[1:], np.zeros(len(c) - 1)])
    seg = np.hypot(*np.diff(xy, axis=0).T)
    return Leg(-1, xy, head, curv, np.concatenate([[0.0], np.cumsum(seg)]))


def build_legs(start: lot.Pose2D, goal: lot.Pose2D, shape: TurnShape,
               params: VehicleParams) -> list[Leg] | None:
    """Legs of one candidate, or None when its geometry cannot reach the goal."""
    if abs(math.cos(start.yaw)) > math.sin(MAX_START_SKEW):
        raise PlanningError(
            f"start yaw {math.degrees(start.yaw):.1f} deg does not head along the aisle "
            "(+-90 deg): the expert starts from an aisle pose (scenarios.core.lot.start_pose)")
    p_s = rear_axle(start.x, start.y, start.yaw, params)
    lane_heading = math.copysign(math.pi / 2, math.sin(start.yaw))
    h = np.array([math.cos(lane_heading), math.sin(lane_heading)])
    g = rear_axle(goal.x, goal.y, goal.yaw, params)
    ug = -np.array([math.cos(goal.yaw), math.sin(goal.yaw)])  # reversing into the slot
    u0 = -h
    left = u0[0] * ug[1] - u0[1] * ug[0] > 0

    kappa = math.tan(shape.steer * params.max_steer_angle) / params.wheelbase
    k_turn = turn_curvature(kappa if left else -kappa, shape)
    if k_turn is None:
        return None
    xy, _ = integrate(0.0, 0.0, math.atan2(u0[1], u0[0]), k_turn)
    disp = xy[-1]
    along, lateral = float(disp @ u0), float(disp @ ug)
    p_lane = p_s - shape.lane_shift * ug
    final = float((g - p_lane) @ ug) - lateral
    if final < MIN_FINAL_STRAIGHT:
        return None
    t = float((g - p_s) @ h) + shape.pre_straight + along
    legs: list[Leg] = []
    pre = shape.pre_straight
    if t >= 0.05:
        if shape.lane_shift != 0 and t < MIN_LANE_CHANGE:
            return None
        shift_offset = float((-shape.lane_shift * ug) @ np.array([-h[1], h[0]]))
        s_fwd, offsets = lane_change_profile(shift_offset, t, min(4.0, t - 0.4))
        fwd = offset_line_leg(+1, float(p_s[0]), float(p_s[1]), lane_heading, s_fwd, offsets)
        legs.append(fwd)
        # the reverse leg starts where the geometry wants it (exact, not the sampled end)
        rev_start = p_lane + t * h
    else:
        if shape.lane_shift != 0:
            return None
        pre = pre - t
        rev_start = p_s
    legs.append(reverse_leg(rev_start, math.atan2(u0[1], u0[0]), pre, k_turn, final))
    return legs


def drive(legs: list[Leg], start: lot.Pose2D, params: VehicleParams, speeds: Speeds,
          config: TrackerConfig = TrackerConfig(), max_time: float = MAX_DRIVE_TIME):
    """Drive ``legs`` with a fresh tracker in the kinematic model from ``start`` (at rest).

    Returns (poses (T, 3) at every physics tick incl. the start, done flag)."""
    tracker = Tracker(list(legs), params, speeds, config)
    st = VehicleState(start.x, start.y, start.yaw)
    ticks_per_decision = max(int(round(DECISION_DT / params.dt)), 1)
    poses = [(st.x, st.y, st.yaw)]
    n_dec = int(max_time / DECISION_DT)
    for _ in range(n_dec):
        cmd = tracker.command(st)
        if tracker.done:
            break
        for _ in range(ticks_per_decision):
            st = step(params, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse,
                      cmd.hand_brake)
            poses.append((st.x, st.y, st.yaw))
    return np.array(poses), tracker.done


def candidates(style: ExpertStyle):
    """The style's shapes in order, then its first shape on wider lanes (the fallback)."""
    yield from style.shapes
    base = style.shapes[0]
    for reach in WIDE_LANE_REACH:
        yield TurnShape(base.steer, base.pre_straight, base.ramp_in, base.ramp_out,
                        lane_shift=base.lane_shift + reach)


def plan_route(obstacles: np.ndarray, start: lot.Pose2D, goal: lot.Pose2D, style: ExpertStyle,
               params: VehicleParams, speeds: Speeds, config: TrackerConfig = TrackerConfig(),
               margin: float = SAFETY_MARGIN) -> Plan:
    hl, hw = params.length / 2 + margin, params.width / 2 + margin
    reasons = []
    for i, shape in enumerate(candidates(style)):
        legs = build_legs(start, goal, shape, params)
        if legs is None:
            reasons.append("geometry")
            continue
        poses, done = drive(legs, start, params, speeds, config)
        if not done:
            reasons.append("not parked")
            continue
        if boxes_overlap_many(poses, hl, hw, obstacles).any():
            reasons.append("collision")
            continue
        return Plan(tuple(legs), poses, margin, shape=shape, candidate=i)
    raise PlanningError(
        f"no collision-free manoeuvre from ({start.x:.2f}, {start.y:.2f}, "
        f"{math.degrees(start.yaw):.0f} deg) into ({goal.x:.2f}, {goal.y:.2f}): tried "
        f"{len(reasons)} candidates ({', '.join(reasons)})")
