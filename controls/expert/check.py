"""The check of a re-plan: its legs driven the way they will be driven (a fresh tracker in
``scenarios.core.vehicle.step`` from the true state), every tick's footprint against the obstacle
boxes with the planner's margin; the standing car's pre-steer; the cheap reference screen
before a check. See controls/expert/search.py for where they are used.
"""

from __future__ import annotations

import math

import numpy as np

from controls.command import PAPER_GRID, Command, QuantGrid, quantise
from controls.expert.collision import _near, overlap_grown
from controls.expert.path import Leg
from controls.expert.planner import SAFETY_MARGIN
from controls.expert.tracker import DECISION_DT, Speeds, Tracker, TrackerConfig
from scenarios.core import goal as goal_rules
from scenarios.core import lot
from scenarios.core.geometry import boxes_overlap_many
from scenarios.core.vehicle import VehicleParams, VehicleState, step

# A start closer to an obstacle than the margin: for the first PLATEAU metres the rear axle
# drives, the car must keep the start's clearance (the search) or a quarter of it (the check: room
# for the tracker's errors); then the margin grows with the distance up to the full one.
PLATEAU = 3.0  # m
CHECK_GROWTH = 0.05  # m of margin per m driven, check
START_SLACK = 0.25
PRESTEER_DEG = 5.0  # wheel-angle error of a standing start that is steered out first
PRESTEER_STANDING = 0.05  # m/s: a car faster than this is rolling (its wheels turn on the go)
PARK_TOL = (0.25, 0.15, math.radians(3.0))  # |dx|, |dy|, yaw of a checked end pose
MAX_CHECK_TIME = 60.0  # s of driving in the check


def presteer(legs: list[Leg], state: VehicleState, params: VehicleParams,
             grid: QuantGrid = PAPER_GRID) -> tuple[Command, ...]:
    """Commands that turn the wheels of a standing car to the first leg's starting angle
    (brake held), when they are more than PRESTEER_DEG off: a car that stopped with the
    wheels turned would otherwise start on the wrong curve, close to whatever it stands by.
    A rolling car gets none: holding the brake there would be a stop, and the check drives
    the wheels' slew from the true state anyway."""
    if abs(state.v) > PRESTEER_STANDING:
        return ()
    leg = legs[0]
    k0 = float(leg.curvature[min(5, len(leg.curvature) - 1)])
    wheel = math.atan(leg.direction * params.wheelbase * k0)
    q = quantise(Command(steer=max(min(wheel / params.max_steer_angle, grid.steer_max),
                                   -grid.steer_max)), grid).steer
    off = abs(state.wheel_angle - q * params.max_steer_angle)
    if off < math.radians(PRESTEER_DEG):
        return ()
    n = int(math.ceil(off / (params.steer_rate * DECISION_DT)))
    return (quantise(Command(brake=1.0, steer=q, reverse=leg.direction < 0), grid),) * n


def check_drive(legs: list[Leg], state: VehicleState, goal: lot.Pose2D, obstacles: np.ndarray,
                params: VehicleParams, speeds: Speeds, config: TrackerConfig,
                margin: float = SAFETY_MARGIN, start_clearance: float | None = None,
                pre: tuple[Command, ...] = ()) -> tuple[np.ndarray | None, str]:
    """Drive ``pre`` then ``legs`` from ``state`` with a fresh tracker; (poses, "") when
    parked without touching the margin, else (None, reason). The sweep is tested every
    second of driving, so a colliding candidate is dropped early."""
    tracker = Tracker(list(legs), params, speeds, config)
    st = state
    ticks = max(int(round(DECISION_DT / params.dt)), 1)
    hl, hw = params.length / 2, params.width / 2
    c0 = margin if start_clearance is None else min(margin, START_SLACK * start_clearance)
    reach = math.hypot(hl, hw) + margin
    off = params.rear_axle_offset
    poses = [(st.x, st.y, st.yaw)]
    for cmd in pre:
        for _ in range(ticks):
            st = step(params, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse,
                      cmd.hand_brake)
            poses.append((st.x, st.y, st.yaw))
    checked = 0
    travelled = 0.0
    prev_axle = (st.x - off * math.cos(st.yaw), st.y - off * math.sin(st.yaw))
    n_dec = int(MAX_CHECK_TIME / DECISION_DT)
    for k in range(n_dec + 1):
        done = k == n_dec
        if not done:
            cmd = tracker.command(st)
            done = tracker.done
            if not done:
                for _ in range(ticks):
                    st = step(params, st, cmd.throttle, cmd.brake, cmd.steer, cmd.reverse,
                              cmd.hand_brake)
                    poses.append((st.x, st.y, st.yaw))
        if len(poses) > checked and (done or len(poses) - checked >= 30):
            chunk = np.array(poses[checked:])
            ax = chunk[:, 0] - off * np.cos(chunk[:, 2])
            ay = chunk[:, 1] - off * np.sin(chunk[:, 2])
            seg = np.hypot(np.diff(np.concatenate([[prev_axle[0]], ax])),
                           np.diff(np.concatenate([[prev_axle[1]], ay])))
            trav = travelled + np.cumsum(seg)
            travelled, prev_axle = float(trav[-1]), (float(ax[-1]), float(ay[-1]))
            near = _near(obstacles, chunk, reach)
            if c0 >= margin or trav[0] >= PLATEAU + (margin - c0) / CHECK_GROWTH:
                hit = boxes_overlap_many(chunk, hl + margin, hw + margin, near).any()
            else:  # the margin grows from a close start
                need = np.minimum(margin, c0 + CHECK_GROWTH * np.maximum(trav - PLATEAU, 0.0))
                hit = overlap_grown(chunk, need, params, near).any()
            if hit:
                return None, "collision"
            checked = len(poses)
        if done:
            break
    if not tracker.done:
        return None, "not parked"
    # every slot's long axis is the world x axis: the error along / across it (as
    # goal_rules.parking_error measures it), to the goal pose of either kind or manoeuvre
    err = goal_rules.pose_error(st.x, st.y, st.yaw, goal.x, goal.y, 0.0)
    if not (err.longitudinal <= PARK_TOL[0] and err.lateral <= PARK_TOL[1]
            and err.yaw <= PARK_TOL[2]):
        return None, "off the goal"
    return np.array(poses), ""


def reference_collides(legs: list[Leg], obstacles: np.ndarray, params: VehicleParams,
                       margin: float, skip: float = 1.0) -> bool:
    """Cheap screen before a check: the reference footprints (every ~0.2 m, from ``skip`` m
    on, where a close start's own margin rule no longer matters) against the boxes."""
    poses = []
    for leg in legs:
        poses.append(leg.car_poses(params)[::10])
    arr = np.concatenate(poses)
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(arr[:, :2], axis=0).T))])
    arr = arr[travelled >= skip]
    if len(arr) == 0:
        return False
    return bool(boxes_overlap_many(arr, params.length / 2 + margin, params.width / 2 + margin,
                                   obstacles).any())


_SLOT_BY_GOAL: dict = {}
