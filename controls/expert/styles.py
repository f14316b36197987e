"""The paper's two parking styles as data (docs/original-pipeline.md, "Dataset recipes", paper
section "Gen 1" / "Gen 2").

Gen 1: after the straight drive the car stops a little farther past the slot, then steer
builds up gradually while reversing, reaches full lock once the rear wheels cross the
slot's extended boundary, and unwinds while the nose comes into line.
Gen 2: the car stops closer, reverses at full lock straight away, then straightens.

Both then fine-tune the heading on the final straight and brake fully at the slot centre.
A style lists the turning manoeuvres the planner may try, best first; the planner keeps
the first whose closed-loop sweep is collision free.
"""

from __future__ import annotations

from dataclasses import dataclass

from scenarios.tasks.taskspec import STYLES as STYLE_NAMES  # the one list of style names

STEER_LOCK = 0.7  # the paper grid's largest |steer| (49 deg of wheel)


@dataclass(frozen=True)
class TurnShape:
    """One reverse turn: straight, steer ramp in, constant arc, ramp out, final straight."""

    steer: float  # |steer| command of the constant arc (0 < steer <= 0.7)
    pre_straight: float  # m of straight reverse before steering starts (stop farther past)
    ramp_in: float  # m of reverse travel over which the steer builds up to ``steer``
    ramp_out: float  # m over which it unwinds to 0
    lane_shift: float = 0.0  # m, forward lane moved away from (+) / towards (-) the target row

    def __post_init__(self) -> None:
        if not 0 < self.steer <= STEER_LOCK:
            raise ValueError(f"steer must be in (0, {STEER_LOCK}], got {self.steer}")
        for name in ("pre_straight", "ramp_in", "ramp_out"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0 m")


@dataclass(frozen=True)
class ExpertStyle:
    name: str
    shapes: tuple[TurnShape, ...]  # tried in order
    forward_speed_kmh: float  # cruise along the aisle (capped by the route's limit)
    turn_speed_kmh: float  # while the steer is off centre in reverse
    straight_speed_kmh: float  # final straight in reverse
    creep_speed_kmh: float  # last metres before the stop, for the fine heading alignment

    def __post_init__(self) -> None:
        if not self.shapes:
            raise ValueError("a style needs at least one turn shape")
        for name in ("forward_speed_kmh", "turn_speed_kmh", "straight_speed_kmh",
                     "creep_speed_kmh"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")


# Full-lock fallbacks shared by both styles: the tightest turn, then with the lane moved
# towards the far row to give the rear more room.
_LOCK_FALLBACKS = (
    TurnShape(STEER_LOCK, 0.0, 0.0, 1.0),
    TurnShape(STEER_LOCK, 0.0, 0.0, 0.6, lane_shift=0.4),
    TurnShape(STEER_LOCK, 0.0, 0.0, 0.6, lane_shift=-0.3),
)

GEN1 = ExpertStyle(
    "gen1",
    shapes=(
        TurnShape(STEER_LOCK, 0.6, 2.2, 1.4, lane_shift=0.5),
        TurnShape(STEER_LOCK, 0.6, 1.8, 1.2, lane_shift=0.3),
        TurnShape(STEER_LOCK, 0.4, 1.4, 1.2),
        *_LOCK_FALLBACKS,
    ),
    forward_speed_kmh=7.2, turn_speed_kmh=4.3, straight_speed_kmh=6.0, creep_speed_kmh=1.1,
)

GEN2 = ExpertStyle(
    "gen2",
    shapes=(
        TurnShape(STEER_LOCK, 0.0, 0.0, 1.4),
        *_LOCK_FALLBACKS,
    ),
    forward_speed_kmh=7.2, turn_speed_kmh=4.7, straight_speed_kmh=6.5, creep_speed_kmh=1.1,
)

STYLES = {s.name: s for s in (GEN1, GEN2)}
if tuple(STYLES) != STYLE_NAMES:  # a style named in scenarios.tasks.taskspec must be defined here
    raise ImportError(f"expert styles {tuple(STYLES)} differ from scenarios.tasks.taskspec.STYLES "
                      f"{STYLE_NAMES}")


class UnknownStyleError(ValueError):
    pass


def get_style(name: str) -> ExpertStyle:
    try:
        return STYLES[name]
    except KeyError:
        raise UnknownStyleError(
            f"parking style {name!r} unknown: use one of {', '.join(STYLES)}") from None
