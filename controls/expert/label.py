"""``Expert.label(state)``: the command the expert would give now, from any state.

The labeller keeps its own plan and its own :class:`~controls.expert.tracker.Tracker`
(separate from ``Expert.act``'s, so both can be called in the same tick). Per call:

1. On the first call it takes the expert's own plan (``Expert.plan()``, today's planner from
   the route's start) if there is one.
2. **Tube test** against the trajectory the plan's check predicted (30 Hz footprint poses;
   in the kinematic model, and in the world, which moves the ego with the same model, an
   undisturbed car drives exactly that): the car has left the plan when its footprint centre
   is more than ``TUBE_POSITION`` (0.3 m) from the nearest predicted pose (searched from 1 s
   behind to 3 s ahead of its progress so far), its yaw differs from that pose's by more
   than ``TUBE_HEADING`` (10 deg), or it rolls against the current leg's gear faster than
   ``TUBE_AGAINST`` (0.3 m/s) and by that much more than the plan predicted at that pose (a
   plan made from a rolling car predicts the roll it first brakes out of).
3. Out of the tube, **moving or standing**: re-plan from the true state, speed and wheel
   angle included (:class:`~controls.expert.search.Replanner`: today's manoeuvres where
   they apply, else the hybrid A* search; its check drives the plan from that state) and
   the label is the first command of the new plan: what teaches recovery (issue 24). A car
   standing with its wheels more than 5 deg off the plan's first steer gets them turned
   first (brake held, one or two decisions, part of the checked plan); a rolling car does
   not. If nothing is found the label is a stop (brake 1, wheels straight; the gear it
   rolls in, reverse when it stands): the only stop label off the plan. A standing pose is
   not searched twice; a rolling car that found no plan is searched again after
   ``RETRY_CALLS`` calls (1 s), so a failing search costs at most one per second.
   (Before issue 24 a moving car off its plan got a stop label and the re-plan waited for
   it to stand: a policy trained on those learns to stop and wait.)
4. Otherwise: the tracker's command for the state.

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
from controls.expert.planner import PlanningError
from controls.expert.tracker import Tracker
from scenarios.core.lot import wrap_angle
from scenarios.core.scene import obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleState

TUBE_POSITION = 0.3  # m, footprint centre from the nearest predicted pose
TUBE_HEADING = math.radians(10.0)  # from that pose's yaw
TUBE_BACK, TUBE_AHEAD = 30, 90  # predicted ticks (30 Hz) searched behind / ahead of progress
TUBE_AGAINST = 0.3  # m/s rolling against the current leg's gear
MOVING = 0.05  # m/s, above this a car is rolling (the stop label keeps its gear)
RETRY_CALLS = 10  # label calls (1 s) before a rolling car that found no plan is searched again


@dataclass(frozen=True)
class Replan:
    seconds: float  # wall time of the re-plan
    source: str  # "fast", "search" or "failed"
    gear_changes: int
    x: float
    y: float
    yaw: float


def predicted_speed(poses: np.ndarray, dt: float) -> np.ndarray:
    """Signed speed (m/s, + forward) of the car along predicted 30 Hz footprint poses: the
    step to the next pose along the heading, over ``dt`` (the last pose repeats)."""
    if len(poses) < 2:
        return np.zeros(len(poses))
    d = np.diff(poses[:, :2], axis=0)
    v = (d[:, 0] * np.cos(poses[:-1, 2]) + d[:, 1] * np.sin(poses[:-1, 2])) / dt
    return np.append(v, v[-1])


class Labeller:
    def __init__(self, expert) -> None:
        self.expert = expert
        self.tracker: Tracker | None = None
        self.predicted: np.ndarray | None = None  # (T, 3) poses the check predicted, 30 Hz
        self._j = 0
        self._presteer: list[Command] = []
        self.replanner = None
        self.replans: list[Replan] = []
        self.initial_plan_s = 0.0  # wall time of Expert.plan() on the first call
        self._first = True
        self._failed_at: tuple[float, float, float] | None = None
        self._retry_in = 0  # calls left before a rolling car is searched again
        self._pv: np.ndarray | None = None  # (T,) signed speed the check predicted, m/s
        self.yielder = None  # controls.expert.yielding.Yielder, once agents are seen

    # ------------------------------------------------------------------ the tube
    def in_tube(self, st: VehicleState) -> bool:
        tr, pred = self.tracker, self.predicted
        if tr is None or pred is None:
            return False
        lo = max(self._j - TUBE_BACK, 0)
        hi = min(self._j + TUBE_AHEAD, len(pred))
        d2 = (pred[lo:hi, 0] - st.x) ** 2 + (pred[lo:hi, 1] - st.y) ** 2
        k = int(np.argmin(d2))
        if d2[k] > TUBE_POSITION ** 2:
            return False
        if abs(wrap_angle(st.yaw - pred[lo + k, 2])) > TUBE_HEADING:
            return False
        leg = tr.legs[tr.leg_index]
        against = st.v * leg.direction
        if against < -TUBE_AGAINST and against - self._pv[lo + k] * leg.direction < -TUBE_AGAINST:
            return False
        self._j = lo + k
        return True

    # ------------------------------------------------------------------ the label
    def label(self, st: VehicleState, world=None) -> Command:
        cmd = self._label(st)
        agents = getattr(world, "agents", ()) if world is not None else ()
        if not agents or self.tracker is None:
            return cmd
        return self._yield(st, cmd, agents, world.time)

    def _yield(self, st: VehicleState, cmd: Command, agents, t: float) -> Command:
        """The expert's yield on top of the label (controls/expert/yielding.py), and its
        re-plan around agents that block the standing car for long."""
        ex = self.expert
        if self.yielder is None:
            from controls.expert.yielding import Yielder

            self.yielder = Yielder(ex.params, ex.speeds)
        cmd = self.yielder.hold(st, self.tracker, cmd, agents, t)
        t0 = time.perf_counter()
        route = ex.replan_around(self.yielder, st, agents, t)
        if route is not None:
            self._follow(route.legs, route.trajectory)
            self._presteer = list(route.presteer)
            self.replans.append(Replan(time.perf_counter() - t0, "agents",
                                       route.gear_changes, st.x, st.y, st.yaw))
        return cmd

    def _label(self, st: VehicleState) -> Command:
        ex = self.expert
        if self._first:
            self._first = False
            t0 = time.perf_counter()
            try:
                plan = ex.plan()
            except PlanningError:
                plan = None
            self.initial_plan_s = time.perf_counter() - t0
            if plan is not None:
                self._follow(plan.legs, plan.trajectory)
                self._presteer = list(plan.presteer)  # a searched start plan's (nose-in)
        if self._retry_in > 0:
            self._retry_in -= 1
        if not self.in_tube(st):
            self._replan(st)
            if self.tracker is None:  # no plan from here: the one stop label
                moving = abs(st.v) > MOVING
                return quantise(Command(brake=1.0, steer=0.0,
                                        reverse=st.v < 0 if moving else True))
        if self._presteer:
            return self._presteer.pop(0)
        return self.tracker.command(st)

    def _replan(self, st: VehicleState) -> None:
        from controls.expert.search import Replanner

        pose = (st.x, st.y, st.yaw)
        if self._failed_at is not None and (self._retry_in > 0 or max(
                abs(a - b) for a, b in zip(pose, self._failed_at)) < 1e-2):
            return
        ex = self.expert
        t0 = time.perf_counter()
        if self.replanner is None:
            self.replanner = Replanner(obstacle_boxes(obstacles(ex.scene)), ex.goal,
                                       ex.style, ex.params, ex.speeds, ex.config,
                                       ex.parking)
        try:
            route = self.replanner.plan(st)
        except PlanningError:
            self.tracker = self.predicted = None
            self._failed_at = pose
            self._retry_in = RETRY_CALLS if abs(st.v) > MOVING else 0
            self.replans.append(Replan(time.perf_counter() - t0, "failed", 0, *pose))
            return
        self._failed_at = None
        self._follow(route.legs, route.trajectory)
        self._presteer = list(route.presteer)
        self.replans.append(Replan(time.perf_counter() - t0, route.source, route.gear_changes,
                                   *pose))

    def _follow(self, legs, predicted: np.ndarray) -> None:
        ex = self.expert
        self.tracker = Tracker(list(legs), ex.params, ex.speeds, ex.config)
        self.predicted = np.asarray(predicted)
        self._pv = predicted_speed(self.predicted, ex.params.dt)
        self._j = 0
        self._presteer: list[Command] = []

    @property
    def done(self) -> bool:
        return self.tracker is not None and self.tracker.done
