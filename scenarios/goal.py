"""The one goal-distance function and the success / failure windows (REFERENCE section 5).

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
    dx, dy = x - s.x, y - s.y
    # slots' long axis is the world x axis
    return ParkingError(abs(dx), abs(dy), lot.axis_angle_error(yaw, 0.0), math.hypot(dx, dy))


def closest_free_slot(x: float, y: float, free_slots) -> str:
    best = min(free_slots, key=lambda sid: (lot.slot(sid).x - x) ** 2 + (lot.slot(sid).y - y) ** 2)
    return lot.slot(best).id


def is_stopped(speed_kmh: float, throttle: float, reverse: bool) -> bool:
    """The paper's 'stopped' test for goal checks: no throttle, ~zero speed, reverse gear."""
    return throttle == 0.0 and speed_kmh < STOPPED_SPEED_KMH and bool(reverse)
