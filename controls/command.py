"""The control command, the discrete event channel, and the quantiser to the paper's grid.

A :class:`Command` is CARLA-style: throttle 0..1, brake 0..1, steer -1..1 (positive = left,
counter-clockwise in the world frame), reverse gear, hand brake. Devices produce a raw
command; :func:`quantise` maps it onto the paper's grid (docs/original-pipeline.md, "Controls")
so that human and expert data share one resolution. Events (reverse toggle, restart, pause,
...) travel on their own channel, never inside a command.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    throttle: float = 0.0  # 0..1
    brake: float = 0.0  # 0..1
    steer: float = 0.0  # -1..1, positive turns left (CCW)
    reverse: bool = False
    hand_brake: bool = False

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (float(self.throttle), float(self.brake), float(self.steer),
                float(self.reverse), float(self.hand_brake))


FULL_BRAKE = Command(throttle=0.0, brake=1.0, steer=0.0)


def is_input(cmd: Command) -> bool:
    """The driver touched a control: a pedal, the steering (on the recorded grid: a stick
    resting inside its dead zone reads 0), reverse gear or the hand brake. A route's
    recorded frames start at a person's first input (docs/collecting.md)."""
    return bool(cmd.throttle > 0 or cmd.brake > 0 or cmd.steer != 0 or cmd.reverse
                or cmd.hand_brake)


class ControlEvent(enum.Enum):
    TOGGLE_REVERSE = "toggle_reverse"
    RESTART_ROUTE = "restart_route"  # discard this attempt, back to the start pose
    PAUSE = "pause"  # pause / resume toggle
    QUIT_AFTER_ROUTE = "quit_after_route"
    CONTROLLER_LOST = "controller_lost"
    CONTROLLER_BACK = "controller_back"
    HAND_BACK = "hand_back"  # --takeover: give the car back to the driver you took it from


@dataclass(frozen=True)
class QuantGrid:
    """Ranges and steps of the recorded command (paper's Table: range and resolution)."""

    throttle_max: float = 0.5
    throttle_step: float = 0.1
    brake_max: float = 1.0
    brake_step: float = 0.2
    steer_max: float = 0.7
    steer_step: float = 0.1

    def __post_init__(self) -> None:
        for name in ("throttle", "brake", "steer"):
            top, step = getattr(self, f"{name}_max"), getattr(self, f"{name}_step")
            if not (0 < step <= top <= 1):
                raise ValueError(f"{name}: need 0 < step <= max <= 1 (got {step}, {top})")
            n = top / step
            if abs(n - round(n)) > 1e-9:
                raise ValueError(f"{name}: max {top} is not a whole number of steps {step}")


PAPER_GRID = QuantGrid()


def _snap(value: float, top: float, step: float, lo: float) -> float:
    v = min(max(value, lo), top)
    # round half away from zero so +x and -x map symmetrically
    n = math.floor(abs(v) / step + 0.5 + 1e-9)
    out = math.copysign(n * step, v)
    return round(min(max(out, lo), top), 10) + 0.0


def quantise(cmd: Command, grid: QuantGrid = PAPER_GRID) -> Command:
    """Clamp and round a raw command onto ``grid``.

    Both pedals pressed: the brake wins (throttle is zeroed whenever the quantised brake is
    non-zero), so a recorded frame never asks for both.
    """
    brake = _snap(cmd.brake, grid.brake_max, grid.brake_step, 0.0)
    throttle = 0.0 if brake > 0 else _snap(cmd.throttle, grid.throttle_max, grid.throttle_step,
                                          0.0)
    steer = _snap(cmd.steer, grid.steer_max, grid.steer_step, -grid.steer_max)
    return Command(throttle, brake, steer, bool(cmd.reverse), bool(cmd.hand_brake))
