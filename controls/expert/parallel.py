"""The parallel planner: a parallel bay from a road-lane start (controls/expert/search.py's
hybrid A* from staging poses beside the bay), used by ``Expert.plan`` for parallel slots."""

from __future__ import annotations

import math

from controls.expert.check import check_drive, presteer
from controls.expert.collision import clearance
from controls.expert.planner import SAFETY_MARGIN, Plan, PlanningError, rear_axle
from controls.expert.search import (MAX_EXPANSIONS, STEER_CHANGE_WEIGHT, Replanner,
                                    segments_to_legs)
from scenarios.core.vehicle import VehicleState

# Where the car stops beside the bay before reversing in: this far (m) past the goal along
# the lane, in order (the first is the classic: the rear axle about level with the front
# neighbour's), and the search's budget from there (the Reeds-Shepp shot usually lands at once).
PARALLEL_STAGING = (5.5, 6.5, 4.5, 7.5, 3.5)
STAGING_EXPANSIONS = 400
# a tight gap: the classic stagings again with the search's full budget (multi-point)
TIGHT_STAGING = (5.5, 6.5)
STAGING_MARGINS = (0.3, 0.25, SAFETY_MARGIN)
# the tight stagings search at the check's own margin only: every wider one has just failed
# from all five stagings (before issue 36 they were searched again at each, 6000 expansions)
TIGHT_MARGINS = (SAFETY_MARGIN,)


def plan_parallel(replanner: Replanner, state: VehicleState) -> Plan:
    """A parallel bay from a road-lane start: drive forwards along the lane to a staging
    pose beside the bay, then the search (reverse S-curve, and where the gap is tight the
    gear changes of a multi-point correction) into it; every candidate is checked as it will
    be driven. Falls back to the search from the start itself."""
    p = replanner.params
    goal = replanner.goal
    c0 = clearance((state.x, state.y, state.yaw), replanner.obs, p)
    if c0 < 0:
        raise PlanningError(f"the car at ({state.x:.2f}, {state.y:.2f}) overlaps an obstacle")
    ax = rear_axle(state.x, state.y, state.yaw, p)
    hx, hy = math.cos(state.yaw), math.sin(state.yaw)
    travel_goal = (goal.x - state.x) * hx + (goal.y - state.y) * hy  # goal ahead along lane
    reasons = []
    start_axle = (float(ax[0]), float(ax[1]), state.yaw)
    tries = ([(d, STAGING_EXPANSIONS) for d in PARALLEL_STAGING]
             + [(d, MAX_EXPANSIONS) for d in TIGHT_STAGING])
    fast = replanner.search.fast
    for d, budget in tries:
        fwd = travel_goal + d
        if fwd < 0.3:
            continue
        # to the micrometre: the starts along the lane share the staging's searches
        stage = (start_axle[0] + fwd * hx, start_axle[1] + fwd * hy, state.yaw)
        if fast:
            stage = (round(stage[0], 6), round(stage[1], 6), stage[2])
        margins = TIGHT_MARGINS if budget > STAGING_EXPANSIONS and fast else STAGING_MARGINS
        for margin in margins:
            try:
                segs, n = replanner.search.search(stage, margin, 1.0, STEER_CHANGE_WEIGHT,
                                                  budget)
            except PlanningError as e:
                reasons.append(f"staging {d} m, margin {margin}: {e}")
                continue
            legs = segments_to_legs(start_axle, [(1, 0.0, fwd)] + segs)
            pre = presteer(legs, state, p)
            poses, why = check_drive(legs, state, goal, replanner.obs, p, replanner.speeds,
                                     replanner.config, SAFETY_MARGIN, c0, pre)
            if poses is not None:
                return Plan(tuple(legs), poses, SAFETY_MARGIN, "parallel", expansions=n,
                            presteer=pre)
            reasons.append(f"staging {d} m, margin {margin}: {why}")
    try:
        return replanner.plan(state, fast_path=False)
    except PlanningError as e:
        reasons.append(str(e))
    raise PlanningError(f"no parallel manoeuvre into ({goal.x:.2f}, {goal.y:.2f}): "
                        + "; ".join(reasons))
