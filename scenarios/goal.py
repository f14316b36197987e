"""The one goal-distance function and the success / failure windows (docs/original-pipeline.md,
"Closed-loop test").

The collector's recording rule, the expert's stop test, the env's termination and the
evaluator's metrics all use these, so "parked" means the same everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scenarios import lot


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


def is_stopped(speed_kmh: float, throttle: float, reverse: bool) -> bool:
    """The paper's 'stopped' test for goal checks: no throttle, ~zero speed, reverse gear."""
    return throttle == 0.0 and speed_kmh < STOPPED_SPEED_KMH and bool(reverse)


# --------------------------------------------------------------------------- episode judge
OUTCOMES = ("TSR", "TFR", "NTSR", "NTFR", "CR", "OR", "TR")
OUTCOME_WORDS = {"TSR": "parked", "TFR": "stopped in the target's failure window",
                 "NTSR": "parked in the wrong slot", "NTFR": "stopped near the wrong slot",
                 "CR": "collision", "OR": "out of the lot", "TR": "time limit"}
EPISODE_TIME_LIMIT_S = 30.0
OUT_OF_LOT_LIMIT_S = 10.0


@dataclass(frozen=True)
class Verdict:
    outcome: str  # one of OUTCOMES
    time_s: float  # episode time when decided
    slot: str = ""  # the slot judged (goal outcomes)
    error: ParkingError | None = None
    settled_s: float | None = None  # when the car came to rest in the window (start of hold)
    collided_with: str = ""


class EpisodeJudge:
    """The closed-loop test's termination rules (docs/original-pipeline.md, "Closed-loop
    test"), fed once per tick.

    Checked in this order: collision -> CR; time > limit -> TR; centre outside the lot for
    more than 10 s -> OR; then, only while stopped (no throttle, ~0 speed, reverse gear),
    against the closest free slot: success window held > 2 s -> TSR (target) / NTSR, else
    failure window (and not success) held > 2 s -> TFR / NTFR.
    """

    def __init__(self, target_slot: str, free_slots, time_limit_s: float = EPISODE_TIME_LIMIT_S,
                 out_of_lot_s: float = OUT_OF_LOT_LIMIT_S, hold_s: float = HOLD_TIME_S,
                 failure_window: bool = True) -> None:
        self.target = lot.slot(target_slot).id
        self.free = [lot.slot(s).id for s in free_slots]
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

    @property
    def holding(self) -> tuple[str, str, float] | None:
        """(window kind "success" | "failure", slot, since s) while a hold runs, else None."""
        return self._hold

    def update(self, t: float, x: float, y: float, yaw: float, speed_kmh: float,
               throttle: float, reverse: bool, collisions=(), in_lot: bool = True
               ) -> Verdict | None:
        if collisions:
            first = collisions[0]
            return Verdict("CR", t, collided_with=getattr(first, "name", str(first)))
        if t > self.time_limit_s:
            return Verdict("TR", t)
        if not in_lot:
            self._outside_since = t if self._outside_since is None else self._outside_since
            if t - self._outside_since > self.out_of_lot_s:
                return Verdict("OR", t)
        else:
            self._outside_since = None
        if not is_stopped(speed_kmh, throttle, reverse):
            self._hold = None
            return None
        sid = closest_free_slot(x, y, self.free)
        err = parking_error(x, y, yaw, sid)
        kind = ("success" if SUCCESS_WINDOW.contains(err)
                else "failure" if self.failure_window and FAILURE_WINDOW.contains(err)
                else None)
        if kind is None:
            self._hold = None
            return None
        if self._hold is None or self._hold[:2] != (kind, sid):
            self._hold = (kind, sid, t)
        since = self._hold[2]
        if t - since > self.hold_s:
            on_target = sid == self.target
            outcome = {("success", True): "TSR", ("success", False): "NTSR",
                       ("failure", True): "TFR", ("failure", False): "NTFR"}[(kind, on_target)]
            return Verdict(outcome, t, sid, err, since)
        return None
