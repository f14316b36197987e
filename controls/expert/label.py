"""``Expert.label(state)``: the command the expert would give now, from any state.

The labeller keeps its own plan and its own :class:`~controls.expert.tracker.Tracker`
(separate from ``Expert.act``'s, so both can be called in the same tick). Per call:

1. On the first call it takes the expert's own plan (``Expert.plan()``, today's planner from
   the route's start) if there is one.
2. **Tube test** against the leg the tracker is on (rear axle, travel frame): the car has left
   the plan when its lateral distance from the leg exceeds ``TUBE_LATERAL`` (0.3 m), its travel
   heading differs from the leg's by more than ``TUBE_HEADING`` (10 deg), it is more than
   ``TUBE_ALONG`` (0.5 m) before the leg's start or past its end, it has slid back along the
   leg by more than that from where the tracker was, or it rolls against the leg's gear
   faster than ``TUBE_AGAINST`` (0.3 m/s).
3. Out of the tube **while moving** (|v| > 0.05 m/s): the label is a full stop (brake 1,
   wheels straight, the gear it rolls in). The expert re-plans only from a standing car: at
   parking speed that costs at most ~0.3 m (2 m/s stops in 0.25 m) and keeps the label cheap
   while somebody else drives off the plan.
4. Out of the tube **standing**: re-plan from the state
   (:class:`~controls.expert.search.Replanner`: today's manoeuvres where they apply, else
   the hybrid A* search) and track the new plan. If nothing is found the label holds the
   brake; the same pose is not searched twice.
5. Otherwise: the tracker's command for the state.

On the expert's own route the car never leaves the tube, so the labels are the commands
``act`` gives (tested). Costs: a tube test and a tracker step per call (~0.1 ms); a re-plan
is timed in ``replans``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from controls.command import Command, quantise
from controls.expert.planner import PlanningError, obstacle_array
from controls.expert.tracker import Tracker
from scenarios.lot import wrap_angle
from scenarios.scene import obstacles
from scenarios.vehicle import VehicleState

TUBE_LATERAL = 0.3  # m
TUBE_HEADING = math.radians(10.0)
TUBE_ALONG = 0.5  # m
TUBE_AGAINST = 0.3  # m/s
MOVING = 0.05  # m/s, above this a car off its plan is stopped before re-planning


@dataclass(frozen=True)
class Replan:
    seconds: float  # wall time of the re-plan
    source: str  # "fast", "search" or "failed"
    gear_changes: int
    x: float
    y: float
    yaw: float


class Labeller:
    def __init__(self, expert) -> None:
        self.expert = expert
        self.tracker: Tracker | None = None
        self.replanner = None
        self.replans: list[Replan] = []
        self._first = True
        self._failed_at: tuple[float, float, float] | None = None

    # ------------------------------------------------------------------ the tube
    def in_tube(self, st: VehicleState) -> bool:
        tr = self.tracker
        if tr is None:
            return False
        p = self.expert.params
        leg = tr.legs[tr.leg_index]
        rx = st.x - p.rear_axle_offset * math.cos(st.yaw)
        ry = st.y - p.rear_axle_offset * math.sin(st.yaw)
        d2 = (leg.xy[:, 0] - rx) ** 2 + (leg.xy[:, 1] - ry) ** 2
        i = int(np.argmin(d2))
        h = leg.heading[i]
        dx, dy = rx - leg.xy[i, 0], ry - leg.xy[i, 1]
        along = dx * math.cos(h) + dy * math.sin(h)
        lateral = -dx * math.sin(h) + dy * math.cos(h)
        if abs(lateral) > TUBE_LATERAL:
            return False
        if (i == 0 and along < -TUBE_ALONG) or (i == len(leg.s) - 1 and along > TUBE_ALONG):
            return False
        if leg.s[i] + along < leg.s[min(tr._idx, len(leg.s) - 1)] - TUBE_ALONG:
            return False
        travel_yaw = st.yaw if leg.direction > 0 else st.yaw + math.pi
        if abs(wrap_angle(travel_yaw - h)) > TUBE_HEADING:
            return False
        return st.v * leg.direction >= -TUBE_AGAINST

    # ------------------------------------------------------------------ the label
    def label(self, st: VehicleState) -> Command:
        ex = self.expert
        if self._first:
            self._first = False
            try:
                self.tracker = Tracker(list(ex.plan().legs), ex.params, ex.speeds, ex.config)
            except PlanningError:
                self.tracker = None
        if not self.in_tube(st):
            if abs(st.v) > MOVING:
                return quantise(Command(brake=1.0, steer=0.0, reverse=st.v < 0))
            self._replan(st)
            if self.tracker is None:
                return quantise(Command(brake=1.0, reverse=True))
        return self.tracker.command(st)

    def _replan(self, st: VehicleState) -> None:
        from controls.expert.search import Replanner

        pose = (st.x, st.y, st.yaw)
        if self._failed_at is not None and max(abs(a - b) for a, b in
                                               zip(pose, self._failed_at)) < 1e-2:
            return
        ex = self.expert
        t0 = time.perf_counter()
        if self.replanner is None:
            self.replanner = Replanner(obstacle_array(obstacles(ex.scene)), ex.slot.goal,
                                       ex.style, ex.params, ex.speeds, ex.config)
        try:
            route = self.replanner.plan(st)
        except PlanningError:
            self.tracker = None
            self._failed_at = pose
            self.replans.append(Replan(time.perf_counter() - t0, "failed", 0, *pose))
            return
        self._failed_at = None
        self.tracker = Tracker(list(route.legs), ex.params, ex.speeds, ex.config)
        self.route = route
        self.replans.append(Replan(time.perf_counter() - t0, route.source, route.gear_changes,
                                   *pose))

    @property
    def done(self) -> bool:
        return self.tracker is not None and self.tracker.done
