"""The one goal-distance function and the success / failure windows (docs/original-pipeline.md,
"Closed-loop test").

The collector's recording rule, the expert's stop test, the env's termination and the
evaluator's metrics all use these, so "parked" means the same everywhere.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from scenarios.core import lot


@dataclass(frozen=True)
class ParkingError:
    longitudinal: float  # m, along the slot's long axis (|dx|)
    lateral: float  # m, across the slot (|dy|)
    yaw: float  # rad, unsigned axis-angle error (0..pi/2)
    distance: float  # m, centre to slot centre (APE)

    @property
    def yaw_deg(self) -> float:
        return math.degrees(self.yaw)


@dataclass(frozen=True)
class Window:
    longitudinal: float  # m
    lateral: float  # m
    yaw_deg: float  # deg

    def contains(self, e: ParkingError) -> bool:
        return (e.longitudinal <= self.longitudinal and e.lateral <= self.lateral
                and e.yaw_deg <= self.yaw_deg)


SUCCESS_WINDOW = Window(1.0, 0.6, 10.0)
FAILURE_WINDOW = Window(2.0, 1.2, 20.0)
# A parallel bay (6.5 m x 2.5 m) leaves the ego 0.9 m of play along it and 0.33 m across:
# the success window keeps the whole car inside the paint (0.75 m, 0.35 m: a wheel may touch
# the lane-side line) and nearly straight (8 deg: the corners move 0.3 m); the failure
# window doubles it as the paper's does (2 x along, 2 x across, 2 x yaw).
PARALLEL_SUCCESS_WINDOW = Window(0.75, 0.35, 8.0)
PARALLEL_FAILURE_WINDOW = Window(1.5, 0.7, 16.0)
# parking kind -> (success, failure). Nose-in is judged with the paper's windows: the slot
# and the car are the same, only the heading (and the final gear) differ. The keys are str
# enums: a kind's name ("parallel reverse-in") finds its windows too.
WINDOWS = {
    lot.ParkingKind.REVERSE_IN: (SUCCESS_WINDOW, FAILURE_WINDOW),
    lot.ParkingKind.NOSE_IN: (SUCCESS_WINDOW, FAILURE_WINDOW),
    lot.ParkingKind.PARALLEL: (PARALLEL_SUCCESS_WINDOW, PARALLEL_FAILURE_WINDOW),
}


def windows(slot_id: str, manoeuvre: str = lot.REVERSE_IN) -> tuple[Window, Window]:
    """(success, failure) windows of a slot's kind and a manoeuvre."""
    return WINDOWS[lot.ParkingKind.for_slot(slot_id, manoeuvre)]
HOLD_TIME_S = 2.0  # a window must hold for more than this while stopped
STOPPED_SPEED_KMH = 0.1


def parking_error(x: float, y: float, yaw: float, slot_id: str) -> ParkingError:
    s = lot.slot(slot_id)
    # slots' long axis is the world x axis (yaw 0: the errors below are exactly |dx|, |dy|)
    return pose_error(x, y, yaw, s.x, s.y, 0.0)


def pose_error(x: float, y: float, yaw: float, tx: float, ty: float,
               tyaw: float) -> ParkingError:
    """The ego's error to a target pose, along / across the target's axis (yaw: either way)."""
    dx, dy = x - tx, y - ty
    c, s = math.cos(tyaw), math.sin(tyaw)
    return ParkingError(abs(c * dx + s * dy), abs(-s * dx + c * dy),
                        lot.axis_angle_error(yaw, tyaw), math.hypot(dx, dy))


def closest_free_slot(x: float, y: float, free_slots) -> str:
    best = min(free_slots, key=lambda sid: (lot.slot(sid).x - x) ** 2 + (lot.slot(sid).y - y) ** 2)
    return lot.slot(best).id


def is_stopped(speed_kmh: float, throttle: float, reverse: bool, gear: int = -1) -> bool:
    """The paper's 'stopped' test for goal checks: no throttle, ~zero speed, reverse gear
    (``gear`` -1, the paper's); a nose-in route's ends in forward gear (``gear`` +1)."""
    return throttle == 0.0 and speed_kmh < STOPPED_SPEED_KMH and bool(reverse) == (gear < 0)


# --------------------------------------------------------------------------- episode judge
class Outcome(str, enum.Enum):
    """The closed-loop test's verdict on an episode, the one set of outcome names.

    A ``str`` enum whose value is its name: ``Outcome.TSR == "TSR"``, and JSON, HDF5
    attributes, CSVs and f-strings write the bare name, so stored strings compare equal and
    every file reads and writes as before.
    """

    TSR = "TSR"  # target success: parked in the target slot's success window
    TFR = "TFR"  # target failure: stopped in the target's failure window
    NTSR = "NTSR"  # non-target success: parked in another free slot
    NTFR = "NTFR"  # non-target failure: stopped in another slot's failure window
    CR = "CR"  # collision
    OR = "OR"  # outside the lot for too long
    TR = "TR"  # time limit

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @property
    def words(self) -> str:
        """The outcome in plain words ("parked", "collision", ...)."""
        return OUTCOME_WORDS[self]

    @property
    def parked(self) -> bool:
        """Parked in the target slot: the one outcome the collector keeps as a route."""
        return self is Outcome.TSR

    @property
    def at_rest_in_window(self) -> bool:
        """Stopped in some slot's success window (TSR, NTSR): the errors are measured."""
        return self in (Outcome.TSR, Outcome.NTSR)

    @property
    def kept_failed(self) -> bool:
        """Every verdict but TSR: what a kept failed route (a DAgger route) may end in."""
        return self is not Outcome.TSR


OUTCOME_WORDS = {Outcome.TSR: "parked", Outcome.TFR: "stopped in the target's failure window",
                 Outcome.NTSR: "parked in the wrong slot",
                 Outcome.NTFR: "stopped near the wrong slot", Outcome.CR: "collision",
                 Outcome.OR: "out of the lot", Outcome.TR: "time limit"}
EPISODE_TIME_LIMIT_S = 30.0
OUT_OF_LOT_LIMIT_S = 10.0


@dataclass(frozen=True)
class EpisodeResult:
    """One episode's verdict and figures, the judge's answer and every caller's: the
    closed-loop test, the expert check, the collector. The errors and the park time are
    measured for the goal outcomes (TSR, TFR, NTSR, NTFR; NaN otherwise), against the judged
    slot; the test's APE, AOE and APT are these figures of its TSR episodes."""

    outcome: Outcome
    time_s: float  # episode time when decided (goal outcomes: park_time_s plus the hold)
    slot: str = ""  # the slot judged (goal outcomes)
    position_error_m: float = math.nan  # centre to the judged slot's centre (APE)
    orientation_error_deg: float = math.nan  # unsigned axis angle error (AOE)
    park_time_s: float = math.nan  # start -> at rest in the window, the hold's start (APT)
    collided_with: str = ""


STANDING_SPEED_KMH = 0.36  # 0.1 m/s: below it the ego stands (a moving agent's contact rule)


class EpisodeJudge:
    """The closed-loop test's termination rules (docs/original-pipeline.md, "Closed-loop
    test"), fed once per tick.

    Checked in this order: collision -> CR; time > limit -> TR; centre outside the lot for
    more than 10 s -> OR; then, only while stopped (no throttle, ~0 speed, reverse gear),
    against the closest free slot: success window held > 2 s -> TSR (target) / NTSR, else
    failure window (and not success) held > 2 s -> TFR / NTFR.

    A moving agent (scenarios.core.agents) that touches the ego is a collision only when the
    contact begins while the ego moves; one that walks into a standing ego is excused
    (``excused`` lists them) and the episode goes on.

    The target's :class:`scenarios.core.lot.ParkingKind` (its slot's kind and ``manoeuvre``)
    sets the rest. Nose-in: stopped means in forward gear. A parallel target: the free slots
    judged are the parallel ones among ``free_slots``, the windows are the parallel ones
    (:data:`WINDOWS`), and the road counts as inside the lot.
    """

    def __init__(self, target_slot: str, free_slots, time_limit_s: float = EPISODE_TIME_LIMIT_S,
                 out_of_lot_s: float = OUT_OF_LOT_LIMIT_S, hold_s: float = HOLD_TIME_S,
                 failure_window: bool = True, manoeuvre: str = lot.REVERSE_IN) -> None:
        self.parking = lot.ParkingKind.for_slot(target_slot, manoeuvre)  # ValueError if none
        self.target = lot.slot(target_slot).id
        self.gear = self.parking.final_gear
        self.success_window, self.failure_window_ = WINDOWS[self.parking]
        self.free = [lot.slot(s).id for s in free_slots
                     if lot.slot_kind(s) == self.parking.slot_kind]
        if self.target not in self.free:
            self.free.append(self.target)
        self.time_limit_s = time_limit_s
        self.out_of_lot_s = out_of_lot_s
        self.hold_s = hold_s
        # False: a stop in the failure window does not end the episode (a human driver
        # collecting data corrects and goes on; the closed-loop test keeps True)
        self.failure_window = failure_window
        self._outside_since: float | None = None
        self._hold: tuple[str, str, float] | None = None  # (kind, slot, since)
        # moving agents touching the ego now, and whether each contact began while the ego
        # stood (then it is the agent's, not the driver's: no CR while it lasts)
        self._contacts: dict[str, bool] = {}
        self.excused: list[tuple[float, str]] = []  # (t, agent) of every excused contact

    def _judge_agent_contacts(self, t: float, speed_kmh: float, collisions) -> list:
        """The collisions that count. A moving agent's contact that begins while the ego
        stands (speed below ``STANDING_SPEED_KMH``) is excused for as long as it lasts: the
        agent walked or drove into a standing car. One that begins while the ego moves
        counts (CR), whoever moved more."""
        counted, now = [], {}
        for c in collisions:
            if not getattr(c, "moving", False):
                counted.append(c)
                continue
            excused = self._contacts.get(c.name)
            if excused is None:
                excused = abs(speed_kmh) < STANDING_SPEED_KMH
                if excused:
                    self.excused.append((round(t, 3), c.name))
            now[c.name] = excused
            if not excused:
                counted.append(c)
        self._contacts = now
        return counted

    @property
    def holding(self) -> tuple[str, str, float] | None:
        """(window kind "success" | "failure", slot, since s) while a hold runs, else None."""
        return self._hold

    def update(self, t: float, x: float, y: float, yaw: float, speed_kmh: float,
               throttle: float, reverse: bool, collisions=(), in_lot: bool = True
               ) -> EpisodeResult | None:
        collisions = self._judge_agent_contacts(t, speed_kmh, collisions)
        if collisions:
            first = collisions[0]
            return EpisodeResult(Outcome.CR, t,
                                 collided_with=getattr(first, "name", str(first)))
        if t > self.time_limit_s:
            return EpisodeResult(Outcome.TR, t)
        if not in_lot and self.parking.is_parallel and lot.on_road(x, y):
            in_lot = True
        if not in_lot:
            self._outside_since = t if self._outside_since is None else self._outside_since
            if t - self._outside_since > self.out_of_lot_s:
                return EpisodeResult(Outcome.OR, t)
        else:
            self._outside_since = None
        if not is_stopped(speed_kmh, throttle, reverse, self.gear):
            self._hold = None
            return None
        sid = closest_free_slot(x, y, self.free)
        err = parking_error(x, y, yaw, sid)
        kind = ("success" if self.success_window.contains(err)
                else "failure" if self.failure_window and self.failure_window_.contains(err)
                else None)
        if kind is None:
            self._hold = None
            return None
        if self._hold is None or self._hold[:2] != (kind, sid):
            self._hold = (kind, sid, t)
        since = self._hold[2]
        if t - since > self.hold_s:
            on_target = sid == self.target
            outcome = {("success", True): Outcome.TSR, ("success", False): Outcome.NTSR,
                       ("failure", True): Outcome.TFR,
                       ("failure", False): Outcome.NTFR}[(kind, on_target)]
            return EpisodeResult(outcome, t, sid, err.distance, err.yaw_deg, since)
        return None
