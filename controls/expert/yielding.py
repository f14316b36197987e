"""Yielding to moving agents: the expert's observer, its corridor test and its hold.

Shared by the driving expert (``Expert.act``) and its label (``Expert.label``): both call
:meth:`Yielder.hold` after the tracker's command, at 10 Hz, with the world's agents.

**The observer** sees each visible agent's pose now and its velocity (``velocity_at``: what
two frames show) and predicts it at constant velocity over ``HORIZON_S`` (3 s, every
``STEP_S``). It does not read the agent's script ahead: the prediction is honest, so a
pedestrian who stops, or a car that turns, surprises it as it would a driver.

**The corridor** is the ego's footprint boxes along its current plan (the tracker's leg
from where the car is, then the following legs), every ``SAMPLE_M``, for the distance it
can cover in the horizon (at its cruise speed or its speed now, whichever is higher), each
grown by a margin: ``MARGIN_PEDESTRIAN`` (0.5 m) against a pedestrian, ``MARGIN_CAR``
(0.8 m) against a car. The test is in space and time: the agent's predicted box at time
``tau`` against the corridor boxes where the ego can be at ``tau`` if it goes on (the band
:meth:`Yielder.band`: from its speed now, speeding up at ``ACCEL_LO`` .. ``ACCEL_HI`` to
its cruise speed, the slow bound held at the leg's end; widened ``BAND_BEHIND_M`` behind
and ``BAND_M`` ahead). A car ahead that drives away at the ego's speed never meets it; a
pedestrian who crosses the ego's way just when it would get there does, and one who will
have crossed before it gets there does not.

**The hold**: from the conflicting boxes and the last predicted time the agent is in each,
a speed cap: the ego reaches none of them (less ``GAP_M``) before the agent has left it;
an agent still there at the horizon's end caps the speed at 0. A cap under ``CAP_STOP``,
or a conflict within the stopping distance, brakes fully (brake 1, the tracker's steer and
gear); above the cap it brakes just enough to come down to it by the conflict (at least
one brake step); near the cap it coasts; under it the tracker's command stands. A
**yield** is one stretch of held decisions (gaps under ``MERGE_S`` merged): ``yields``
counts them, ``yielded_to`` names the agent each was first for.

**Blocked**: the driver that holds while standing for ``BLOCKED_S`` (6 s) and whose
blockers stand still asks for a re-plan with their boxes (grown by the margin and
``REPLAN_EXTRA_M``) as obstacles (:meth:`Yielder.blockers`); a failed re-plan is tried again
``RETRY_S`` later. Without agents nothing here runs: the commands are the tracker's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controls.command import PAPER_GRID, Command, quantise
from scenarios.core.agents import PEDESTRIAN
from scenarios.core.geometry import boxes_overlap_pairs

HORIZON_S = 3.0  # s of agent motion predicted
STEP_S = 0.25  # s between predicted poses
SAMPLE_M = 0.4  # m between corridor boxes
MARGIN_PEDESTRIAN = 0.5  # m the corridor grows against a pedestrian
MARGIN_CAR = 0.8  # m against a car
ACCEL_LO, ACCEL_HI = 0.8, 2.0  # m/s^2 the ego may speed up at (the tracker's: about 1.5)
BAND_M = 0.6  # m the band of where the ego can be grows ahead of the fast bound
BAND_BEHIND_M = 0.3  # m it grows behind the slow bound
GAP_M = 1.0  # m short of the first conflicting box to stop
BLOCKED_S = 6.0  # s standing held before a re-plan around the standing blockers
RETRY_S = 3.0  # s before a failed re-plan is tried again
STANDING = 0.1  # m/s: below this the ego, or an agent, stands
CAP_STOP = 0.3  # m/s: a speed cap under this is a stop
CAP_BAND = 0.15  # m/s around the cap driven as a coast
MERGE_S = 1.0  # s: holds closer than this in time are one yield
REPLAN_EXTRA_M = 0.15  # m the blockers grow beyond the margin as re-plan obstacles
_TAUS = np.arange(0.0, HORIZON_S + 1e-9, STEP_S)


@dataclass(frozen=True)
class Conflict:
    agent: str  # the agent's name
    distance: float  # m along the corridor to the first box it meets
    cap: float  # m/s: the ego reaches no conflicting box before the agent has left it


def _margin(agent) -> float:
    return MARGIN_PEDESTRIAN if agent.kind == PEDESTRIAN else MARGIN_CAR


class Yielder:
    """One driver's observer and hold (the driving expert and its label have one each)."""

    def __init__(self, params, speeds) -> None:
        self.params = params
        self.speeds = speeds
        self.yields = 0
        self.yielded_to: list[str] = []  # the agents of each yield, in order (names)
        self.replans = 0  # plans made around agents that blocked the way
        self.held = False  # the last decision was held
        self._counted = False  # the current stretch of holds has counted its yield
        self._held_at = -math.inf  # when a decision was last held
        self.conflict: Conflict | None = None
        self._since: float | None = None  # when the current hold began (world time)
        self._standing_since: float | None = None
        self._retry_at = -math.inf
        self._poses: dict[int, tuple[object, np.ndarray]] = {}  # id(leg) -> (leg, poses)

    # ------------------------------------------------------------------ the corridor
    def _leg_poses(self, leg) -> np.ndarray:
        got = self._poses.get(id(leg))
        if got is None or got[0] is not leg:
            got = (leg, leg.car_poses(self.params))
            self._poses[id(leg)] = got
        return got[1]

    def corridor(self, state, tracker) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(M, 3) footprint poses along the plan from the car on, (M,) their distance along,
        the cruise speed (m/s) the time test drives at, and the distance to the current
        leg's end (where the car stops to change gear)."""
        leg = tracker.legs[tracker.leg_index]
        cruise = self.speeds.forward if leg.direction > 0 else max(self.speeds.turn,
                                                                  self.speeds.straight)
        length = max(abs(state.v), cruise) * HORIZON_S + BAND_M
        step = max(int(SAMPLE_M / (leg.s[1] - leg.s[0]) + 0.5), 1) if len(leg.s) > 1 else 1
        out, dist = [np.array([[state.x, state.y, state.yaw]])], [np.zeros(1)]
        covered = 0.0
        i0 = min(tracker._idx, len(leg.s) - 1)
        for k in range(tracker.leg_index, len(tracker.legs)):
            leg = tracker.legs[k]
            poses = self._leg_poses(leg)
            start = i0 if k == tracker.leg_index else 0
            idx = np.arange(start, len(leg.s), step)
            along = covered + leg.s[idx] - leg.s[start]
            keep = along <= length
            out.append(poses[idx[keep]])
            dist.append(along[keep])
            covered += leg.s[-1] - leg.s[start]
            if k == tracker.leg_index:
                leg_end = covered
            if covered >= length:
                break
        return np.concatenate(out), np.concatenate(dist), cruise, leg_end

    @staticmethod
    def band(v: float, cruise: float, leg_end: float) -> tuple[np.ndarray, np.ndarray]:
        """Where along the corridor the ego can be at each predicted time if it goes on:
        from ``v``, speeding up at ``ACCEL_LO`` .. ``ACCEL_HI`` to ``cruise`` (the slow
        bound stops at the leg's end), widened by ``BAND_BEHIND_M`` behind and ``BAND_M`` ahead."""
        def driven(a: float) -> np.ndarray:
            top = max(cruise, v)
            t_up = max(top - v, 0.0) / a
            up = np.minimum(_TAUS, t_up)
            return v * up + 0.5 * a * up ** 2 + top * (_TAUS - up)

        lo = np.minimum(driven(ACCEL_LO), leg_end) - BAND_BEHIND_M
        hi = driven(ACCEL_HI) + BAND_M
        return lo, hi

    # ------------------------------------------------------------------ the observer
    def conflicts(self, state, tracker, agents, t: float) -> list[Conflict]:
        """The agents predicted to enter the corridor (nearest box first per agent)."""
        if tracker is None or tracker.done or not agents:
            return []
        poses, dist, cruise, leg_end = self.corridor(state, tracker)
        lo, hi = self.band(abs(state.v), cruise, leg_end)
        hl, hw = self.params.length / 2, self.params.width / 2
        span = float(dist[-1]) + 2 * hl + 2.0
        found: list[Conflict] = []
        for a in agents:
            x, y, yaw, vis = a.pose_at(t)
            if not vis:
                continue
            vx, vy = a.velocity_at(t)
            far = span + math.hypot(vx, vy) * HORIZON_S + math.hypot(a.half_length,
                                                                     a.half_width)
            if math.hypot(x - state.x, y - state.y) > far:
                continue
            m = _margin(a)
            pred = np.stack([x + vx * _TAUS, y + vy * _TAUS, np.full_like(_TAUS, yaw),
                             np.full_like(_TAUS, a.half_length),
                             np.full_like(_TAUS, a.half_width)], axis=1)  # (K, 5)
            boxes = np.column_stack([poses, np.full(len(poses), hl + m),
                                     np.full(len(poses), hw + m)])  # (M, 5)
            hit = boxes_overlap_pairs(boxes[:, None, :], pred[None, :, :])  # (M, K)
            hit &= (dist[:, None] >= lo[None, :]) & (dist[:, None] <= hi[None, :])
            if hit.any():
                rows = np.flatnonzero(hit.any(axis=1))
                last = np.array([_TAUS[np.flatnonzero(hit[r])[-1]] for r in rows])
                last = np.where(last >= _TAUS[-1] - 1e-9, np.inf, last + STEP_S)
                room = dist[rows] - GAP_M
                cap = float(np.min(np.where(room > 0, room / last, 0.0)))
                found.append(Conflict(a.name, float(dist[rows[0]]), cap))
        return sorted(found, key=lambda c: c.cap)

    # ------------------------------------------------------------------ the hold
    def hold(self, state, tracker, cmd: Command, agents, t: float) -> Command:
        """``cmd`` (the tracker's), or slower: a brake or a coast while an agent will enter
        the corridor where the ego would meet it."""
        found = self.conflicts(state, tracker, agents, t)
        standing = abs(state.v) < STANDING
        if not found:
            self.held, self.conflict, self._standing_since = False, None, None
            if t - self._held_at > MERGE_S:
                self._counted = False  # the next hold is a new yield
            return cmd
        c = found[0]  # the tightest speed cap
        self.conflict = c
        out = self._slowed(state, cmd, c)
        self.held = out is not cmd
        if self.held:
            self._held_at = t
        if self.held and not self._counted:
            self._counted = True  # one yield per stretch of conflict with a held command
            self.yields += 1
            self.yielded_to.append(c.agent)
        if self.held and standing:
            self._standing_since = t if self._standing_since is None else self._standing_since
        else:
            self._standing_since = None
        return out

    def _slowed(self, state, cmd: Command, c: Conflict) -> Command:
        """The command under the conflict's speed cap: the tracker's while slower than it,
        a coast near it, a brake above it (full when the conflict is within reach)."""
        p = self.params
        v = abs(state.v)
        room = c.distance - GAP_M
        if c.cap < CAP_STOP or room <= p.stopping_distance(v) + 0.05 * v:
            if v < STANDING and cmd.brake >= 1.0:
                return cmd  # the tracker stands on the brake already
            brake = 1.0
        elif v <= c.cap - CAP_BAND:
            return cmd
        elif v <= c.cap + CAP_BAND:
            if cmd.throttle <= 0.0:
                return cmd
            return quantise(Command(steer=cmd.steer, reverse=cmd.reverse))  # coast
        else:
            need = (v * v - c.cap * c.cap) / (2 * max(room, 0.1))
            brake = min(1.0, need / p.max_brake_decel)
        if cmd.brake >= brake:
            return cmd
        return quantise(Command(throttle=0.0, brake=max(brake, PAPER_GRID.brake_step),
                                steer=cmd.steer, reverse=cmd.reverse))

    def blockers(self, agents, t: float) -> np.ndarray | None:
        """Obstacle boxes (N, 5) of the standing agents that have held the standing ego for
        ``BLOCKED_S``, when a re-plan is due; else None (then ``retry`` after a failure)."""
        if not self.held or self._standing_since is None or t < self._retry_at:
            return None
        if t - self._standing_since < BLOCKED_S:
            return None
        names = {self.conflict.agent} if self.conflict else set()
        rows = []
        for a in agents:
            x, y, yaw, vis = a.pose_at(t)
            vx, vy = a.velocity_at(t)
            if vis and a.name in names and math.hypot(vx, vy) < STANDING:
                g = _margin(a) + REPLAN_EXTRA_M
                rows.append([x, y, yaw, a.half_length + g, a.half_width + g])
        return np.array(rows, dtype=float).reshape(-1, 5) if rows else None

    def replanned(self, ok: bool, t: float) -> None:
        """After a re-plan: a new plan ends the hold's wait; a failure waits ``RETRY_S``."""
        self._retry_at = t + (0.0 if ok else RETRY_S)
        if ok:
            self._standing_since = None
            self.replans += 1
