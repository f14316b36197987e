"""The Town04-style parking lot: slots, aisle, bounds, kerbs, road and streetlights.

World frame (used everywhere in the project, written once here):
    right-handed, metres, x and y on the ground, z up, yaw in radians counter-clockwise
    seen from above (0 = facing +x). It is the CARLA Town04 frame mirrored in y:
    ``y_ours = -y_carla``, ``yaw_ours = -yaw_carla`` (see :func:`from_carla`).

Slot ids are "R-C": row R (1..4), column C (1..16). A slot's long axis is along x
(5.5 m), its width along y (3.1 m). Row 2 lies on the +x side of the main aisle,
row 3 on the -x side; rows 1 and 4 only hold parked cars.

Two slot kinds (docs/scenarios.md, "Slot kinds"): the 64 **perpendicular** slots above, and
a row of 8 **parallel** slots "P-1" ... "P-8" along the road's far kerb (kerb-side bays of
6.5 m x 2.5 m, long axis along x, P-1 at the smallest x). Every slot is (kind, centre pose,
size); a route's goal pose is its slot's centre with the heading its manoeuvre asks for
(:func:`goal_pose`): reversed in (the paper's, nose to the aisle; in a parallel bay facing
-x) or nose-in (a perpendicular slot entered forwards: the same pose, heading flipped).

The slot's kind and the manoeuvre together are one value, a :class:`ParkingKind`
(perpendicular reverse-in, perpendicular nose-in, parallel reverse-in), checked once here
and read by the judge, the presets, the routes and the expert.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

# --- original coordinates (CARLA frame), docs/original-pipeline.md, "Parking lot" ---------
ROW_X = {1: 298.5, 2: 290.9, 3: 280.0, 4: 272.5}
COL_Y_CARLA = (
    -235.73, -232.73, -229.53, -226.43, -223.43, -220.23, -217.23, -214.03,
    -210.73, -207.30, -204.23, -201.03, -198.03, -194.90, -191.53, -188.20,
)
SLOT_Z = 0.3  # CARLA slot-centre height; our ground is z = 0
LOT_X_MIN, LOT_X_MAX = 264.0, 304.0
LOT_Y_MIN_CARLA, LOT_Y_MAX_CARLA = -241.0, -178.0

SLOT_LENGTH = 5.5  # m, along x
SLOT_WIDTH = 3.1  # m, along y
AISLE_X = 285.6  # ego start line (aisle between rows 2 and 3)

ROWS = (1, 2, 3, 4)
PERPENDICULAR, PARALLEL = "perpendicular", "parallel"
SLOT_KINDS = (PERPENDICULAR, PARALLEL)
REVERSE_IN, NOSE_IN = "reverse-in", "nose-in"
MANOEUVRES = (REVERSE_IN, NOSE_IN)
COLUMNS = tuple(range(1, 17))

# --- our frame ----------------------------------------------------------------------------
LOT_Y_MIN, LOT_Y_MAX = -LOT_Y_MAX_CARLA, -LOT_Y_MIN_CARLA  # 178.0, 241.0
COL_Y = tuple(-y for y in COL_Y_CARLA)  # column 1 at y = 235.73 ... column 16 at 188.20

# The aisle between rows 2 and 3 (free of parked cars), x range in metres.
AISLE_X_MIN = ROW_X[3] + SLOT_LENGTH / 2  # 282.75
AISLE_X_MAX = ROW_X[2] - SLOT_LENGTH / 2  # 288.15

# Road beside the lot, beyond the column-1 end (y > LOT_Y_MAX), running along x.
ROAD_Y_MIN, ROAD_Y_MAX = LOT_Y_MAX, LOT_Y_MAX + 9.0
ROAD_X_MIN, ROAD_X_MAX = LOT_X_MIN - 16.0, LOT_X_MAX + 16.0

KERB_HEIGHT = 0.15  # m
KERB_WIDTH = 0.3  # m

TRAIN_SLOTS = tuple(f"{r}-{c}" for r in (2, 3) for c in range(2, 17, 2))
TEST_SLOTS = tuple(f"{r}-{c}" for r in (2, 3) for c in range(1, 16, 2))
ALL_SLOTS = tuple(f"{r}-{c}" for r in ROWS for c in COLUMNS)  # the perpendicular slots

# --- the parallel slots: kerb-side bays along the road's far edge -----------------------
# Kerb-side parallel bays are commonly marked 6.0-6.7 m long and 2.0-2.5 m wide; ours are
# 6.5 m x 2.5 m: 1.8 m longer and 0.65 m wider than the ego. The far kerb is a kerb like the
# lot's; the road lane left between the bays and the lot edge is 6.35 m wide.
PARALLEL_SLOT_LENGTH = 6.5  # m, along x
PARALLEL_SLOT_WIDTH = 2.5  # m, along y
PARALLEL_COUNT = 8
FAR_KERB_Y = ROAD_Y_MAX  # kerb centre line along the road's far edge (y = 250)
PARALLEL_Y = FAR_KERB_Y - KERB_WIDTH / 2 - PARALLEL_SLOT_WIDTH / 2  # 248.6
PARALLEL_X_MIN = 259.0  # the -x end of bay P-1
PARALLEL_X = tuple(PARALLEL_X_MIN + (i + 0.5) * PARALLEL_SLOT_LENGTH
                   for i in range(PARALLEL_COUNT))  # 262.25 ... 307.75
PARALLEL_SLOTS = tuple(f"P-{c}" for c in range(1, PARALLEL_COUNT + 1))
PARALLEL_TRAIN_SLOTS = tuple(f"P-{c}" for c in range(2, PARALLEL_COUNT + 1, 2))
PARALLEL_TEST_SLOTS = tuple(f"P-{c}" for c in range(1, PARALLEL_COUNT + 1, 2))
# The road lane's centre line for parallel starts: 1.3 m beside a parked 2.0 m wide car.
PARALLEL_LANE_Y = PARALLEL_Y - PARALLEL_SLOT_WIDTH / 2 - 2.2  # 245.15
EVERY_SLOT = ALL_SLOTS + PARALLEL_SLOTS


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the world frame: x, y in metres, yaw in radians."""

    x: float
    y: float
    yaw: float

    def to_list(self) -> list[float]:
        return [float(self.x), float(self.y), float(self.yaw)]


@dataclass(frozen=True)
class Slot:
    """A slot: kind, centre, size (its long axis is the world x axis for both kinds)."""

    id: str
    row: int  # 1..4; 0 for a parallel slot
    col: int  # 1..16; 1..8 for a parallel slot
    x: float
    y: float
    kind: str = PERPENDICULAR
    length: float = SLOT_LENGTH  # m, along x
    width: float = SLOT_WIDTH  # m, along y

    @property
    def centre(self) -> tuple[float, float]:
        return (self.x, self.y)

    @property
    def goal_yaw(self) -> float:
        """Yaw of a car reversed in: nose to the main aisle (perpendicular), or facing -x
        along the far kerb (parallel, the way a car reversing in from the road lane ends)."""
        if self.kind == PARALLEL:
            return math.pi
        return math.pi if self.x > AISLE_X else 0.0

    @property
    def goal(self) -> Pose2D:
        return Pose2D(self.x, self.y, self.goal_yaw)

    def goal_for(self, manoeuvre: str = REVERSE_IN) -> Pose2D:
        """The goal pose of a manoeuvre: reverse-in's, or nose-in's with the heading flipped."""
        if ParkingKind.for_slot(self.id, manoeuvre).manoeuvre == NOSE_IN:
            return Pose2D(self.x, self.y, wrap_angle(self.goal_yaw + math.pi))
        return self.goal


class UnknownSlotError(ValueError):
    pass


class ParkingKindError(UnknownSlotError):
    """A slot kind and a manoeuvre that make no :class:`ParkingKind` (one line why);
    ``field`` names the wrong one, "kind" or "manoeuvre", and ``detail`` says what is wrong
    with it (for a message that names the field itself: a schedule's ``block[0].kind``)."""

    def __init__(self, field: str, message: str, detail: str = "") -> None:
        super().__init__(message)
        self.field = field
        self.detail = detail or message


class ParkingKind(str, enum.Enum):
    """How a route parks: the slot's kind and the manoeuvre, as one value.

    A ``str`` enum whose value is the route's kind as counts and manifests write it
    (``ParkingKind.NOSE_IN == "perpendicular nose-in"``). Route files, schedules and task
    logs keep the slot and the manoeuvre as they always did ("reverse-in", "nose-in");
    :meth:`of` and :meth:`for_slot` read them, and are the one check of the pair.
    """

    REVERSE_IN = "perpendicular reverse-in"  # the paper's: reversed in, nose to the aisle
    NOSE_IN = "perpendicular nose-in"  # the same slot entered forwards
    PARALLEL = "parallel reverse-in"  # a kerb-side bay, reversed in from the road lane

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    # the manoeuvre's default is written out: in this class body REVERSE_IN is the member
    @classmethod
    def of(cls, slot_kind: str = PERPENDICULAR, manoeuvre: str = "reverse-in") -> "ParkingKind":
        """The kind of (slot kind, manoeuvre); :class:`ParkingKindError` when there is none."""
        if slot_kind not in SLOT_KINDS:
            detail = f"{slot_kind!r} unknown: use one of {', '.join(SLOT_KINDS)}"
            raise ParkingKindError("kind", f"slot kind {detail}", detail)
        if manoeuvre not in MANOEUVRES:
            detail = f"{manoeuvre!r} unknown: use one of {', '.join(MANOEUVRES)}"
            raise ParkingKindError("manoeuvre", f"manoeuvre {detail}", detail)
        for k in cls:
            if k.slot_kind == slot_kind and k.manoeuvre == manoeuvre:
                return k
        allowed = ", ".join(k.manoeuvre for k in cls if k.slot_kind == slot_kind)
        raise ParkingKindError("manoeuvre", f"a {slot_kind} slot is parked {allowed}, "
                               f"not {manoeuvre}")

    @classmethod
    def for_slot(cls, slot_id: str, manoeuvre: str = "reverse-in") -> "ParkingKind":
        """The kind of a manoeuvre into slot ``slot_id`` (an unknown slot: UnknownSlotError)."""
        kind = slot(slot_id).kind
        try:
            return cls.of(kind, manoeuvre)
        except ParkingKindError as e:
            if e.field == "kind" or manoeuvre not in MANOEUVRES:
                raise
            raise ParkingKindError(e.field, f"slot {slot_id}: {e}") from None

    @property
    def slot_kind(self) -> str:
        """PERPENDICULAR or PARALLEL."""
        return self.value.split(" ")[0]

    @property
    def manoeuvre(self) -> str:
        """REVERSE_IN or NOSE_IN: the name route files and schedules store."""
        return self.value.split(" ")[1]

    @property
    def final_gear(self) -> int:
        """The gear the car is parked in at the end: -1 reverse, +1 forward (nose-in)."""
        return 1 if self.manoeuvre == NOSE_IN else -1

    @property
    def is_parallel(self) -> bool:
        return self.slot_kind == PARALLEL


def goal_pose(slot_id: str, manoeuvre: str = REVERSE_IN) -> Pose2D:
    return slot(slot_id).goal_for(manoeuvre)


def parse_slot_id(slot_id: str) -> tuple[int, int]:
    text = str(slot_id).strip()
    if text[:2].upper() == "P-":
        try:
            col = int(text[2:])
        except ValueError:
            col = -1
        if not 1 <= col <= PARALLEL_COUNT:
            raise UnknownSlotError(f"slot {slot_id!r} does not exist: parallel slots are "
                                   f"P-1..P-{PARALLEL_COUNT}")
        return 0, col
    try:
        r_s, c_s = str(slot_id).strip().split("-")
        row, col = int(r_s), int(c_s)
    except ValueError:
        raise UnknownSlotError(f"slot id {slot_id!r} is not of the form R-C (e.g. 2-4)") from None
    if row not in ROWS or col not in COLUMNS:
        raise UnknownSlotError(f"slot {slot_id!r} does not exist: rows are 1..4, columns 1..16"
                               f" (or a parallel slot P-1..P-{PARALLEL_COUNT})")
    return row, col


def slot(slot_id: str) -> Slot:
    row, col = parse_slot_id(slot_id)
    if row == 0:
        return Slot(f"P-{col}", 0, col, PARALLEL_X[col - 1], PARALLEL_Y, PARALLEL,
                    PARALLEL_SLOT_LENGTH, PARALLEL_SLOT_WIDTH)
    return Slot(f"{row}-{col}", row, col, ROW_X[row], COL_Y[col - 1])


def slot_kind(slot_id: str) -> str:
    return slot(slot_id).kind


def all_slots(kind: str = PERPENDICULAR) -> list[Slot]:
    return [slot(s) for s in (ALL_SLOTS if kind == PERPENDICULAR else PARALLEL_SLOTS)]


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def axis_angle_error(yaw: float, slot_yaw: float) -> float:
    """Unsigned angle (radians, 0..pi/2) between a car's axis and a slot's axis.

    A slot is symmetric, so facing either way along it counts as aligned.
    """
    d = abs(wrap_angle(yaw - slot_yaw))
    return min(d, math.pi - d)


def in_lot(x: float, y: float) -> bool:
    return LOT_X_MIN <= x <= LOT_X_MAX and LOT_Y_MIN <= y <= LOT_Y_MAX


def on_road(x: float, y: float) -> bool:
    """On the road beside the lot (where the parallel slots are)."""
    return ROAD_X_MIN <= x <= ROAD_X_MAX and ROAD_Y_MIN <= y <= ROAD_Y_MAX


# --- the one CARLA conversion -------------------------------------------------------------
def from_carla(x: float, y: float, z: float = 0.0, roll: float = 0.0, pitch: float = 0.0,
               yaw: float = 0.0) -> tuple[float, float, float, float, float, float]:
    """CARLA world/vehicle frame (left-handed, angles in degrees) -> ours (right-handed, radians).

    Mirroring y flips the sense of rotations about x and z; CARLA's pitch is positive
    nose-up while our roll-pitch-yaw is the standard right-handed one (positive pitch =
    nose down), so every angle changes sign.
    """
    return (float(x), -float(y), float(z), -math.radians(roll), -math.radians(pitch),
            -math.radians(yaw))


def to_carla(x: float, y: float, z: float = 0.0, roll: float = 0.0, pitch: float = 0.0,
             yaw: float = 0.0) -> tuple[float, float, float, float, float, float]:
    """Inverse of :func:`from_carla`: ours (radians) -> CARLA (degrees)."""
    return (float(x), -float(y), float(z), -math.degrees(roll), -math.degrees(pitch),
            -math.degrees(yaw))


# --- start poses (docs/original-pipeline.md, "Closed-loop test") --------------------------
# Offsets of the start from the goal along the aisle, in the CARLA frame, as the original
# protocol writes them: negative offsets start with heading +90 (CARLA), positive with -90.
START_OFFSETS_CARLA = (-8.0, -4.8, -1.6, 1.6, 4.8, 8.0)


def start_pose(slot_id: str, offset_carla: float, edge_rule: bool = True) -> Pose2D:
    """Ego start on the aisle centre line, ``offset_carla`` metres from the goal along CARLA y.

    Heads along the aisle towards the goal. With ``edge_rule`` the start is clamped to the
    lot so the car never starts outside it (the original's column-1/2 rule applied to all).
    """
    s = slot(slot_id)
    y_carla = -s.y + offset_carla
    if edge_rule:
        y_carla = min(max(y_carla, LOT_Y_MIN_CARLA), LOT_Y_MAX_CARLA)
    yaw_carla = 90.0 if y_carla < -s.y else -90.0
    x, y, _, _, _, yaw = from_carla(AISLE_X, y_carla, 0.0, 0.0, 0.0, yaw_carla)
    return Pose2D(x, y, yaw)


def closest_slot(x: float, y: float, slots: list[Slot] | None = None) -> Slot:
    slots = all_slots() if slots is None else slots
    return min(slots, key=lambda s: (s.x - x) ** 2 + (s.y - y) ** 2)


def has_bays(target_slot: str | None) -> bool:
    """Whether a scene with this target has the parallel bays (their paint, kerb and cars).

    Only a parallel target's scene has them: the paper's scenes stay exactly the lot they
    always were (the same pixels, the same route files, the same model inputs)."""
    return target_slot is not None and slot(target_slot).kind == PARALLEL


def slot_lines(bays: bool = False) -> list[tuple[float, float, float, float]]:
    """Painted slot lines as (x0, y0, x1, y1) segments in the world frame.

    Per row: a separating line between neighbouring columns (at the midpoint of their
    centres), the two end lines, and the back line at the row's far side from its aisle.
    """
    segs: list[tuple[float, float, float, float]] = []
    ys = COL_Y
    bounds = [ys[0] + SLOT_WIDTH / 2]
    bounds += [(ys[i] + ys[i + 1]) / 2 for i in range(len(ys) - 1)]
    bounds += [ys[-1] - SLOT_WIDTH / 2]
    for row, rx in ROW_X.items():
        x0, x1 = rx - SLOT_LENGTH / 2, rx + SLOT_LENGTH / 2
        for by in bounds:
            segs.append((x0, by, x1, by))
        back_x = x1 if row in (1, 2) else x0
        segs.append((back_x, bounds[0], back_x, bounds[-1]))
    return segs + (parallel_slot_lines() if bays else [])


def parallel_slot_lines() -> list[tuple[float, float, float, float]]:
    """The parallel bays' paint: the ends of each bay across it, and the lane-side line."""
    y0 = PARALLEL_Y - PARALLEL_SLOT_WIDTH / 2
    y1 = PARALLEL_Y + PARALLEL_SLOT_WIDTH / 2
    xs = [PARALLEL_X_MIN + i * PARALLEL_SLOT_LENGTH for i in range(PARALLEL_COUNT + 1)]
    return [(x, y0, x, y1) for x in xs] + [(xs[0], y0, xs[-1], y0)]


@dataclass(frozen=True)
class Streetlight:
    x: float
    y: float
    height: float = 12.0  # m, pole top
    pole_radius: float = 0.15
    head_size: tuple[float, float, float] = (1.4, 0.9, 0.3)  # lamp head box, m (x, y, z)


# The one whose shadow the paper studies stands in the median behind row 3, level with
# column 9; the weathers move its shadow onto 3-9 / 3-10 / 3-8. The others stand in the
# median between rows 1 and 2 and along the long lot edges, where their shadows fall on
# rows that only hold parked cars or on the edge lane.
MEDIAN_34_X = (ROW_X[3] - SLOT_LENGTH / 2 + ROW_X[4] + SLOT_LENGTH / 2) / 2  # 276.25
MEDIAN_12_X = (ROW_X[2] + SLOT_LENGTH / 2 + ROW_X[1] - SLOT_LENGTH / 2) / 2  # 294.7
STREETLIGHTS = (
    Streetlight(MEDIAN_34_X - 0.3, COL_Y[8]),
    *(Streetlight(MEDIAN_12_X, COL_Y[c]) for c in (1, 5, 9, 13)),
    *(Streetlight(LOT_X_MIN + 0.6, y) for y in (184.0, 200.0, 216.0, 232.0)),
)


def kerb_segments(bays: bool = False) -> list[tuple[float, float, float, float]]:
    """Kerb centre lines (x0, y0, x1, y1): both long sides, and both ends except the aisle;
    with ``bays``, the parallel bays' kerb along the road's far edge too."""
    segs = [
        (LOT_X_MIN, LOT_Y_MIN, LOT_X_MIN, LOT_Y_MAX),
        (LOT_X_MAX, LOT_Y_MIN, LOT_X_MAX, LOT_Y_MAX),
    ]
    for y in (LOT_Y_MIN, LOT_Y_MAX):
        segs.append((LOT_X_MIN, y, AISLE_X_MIN, y))
        segs.append((AISLE_X_MAX, y, LOT_X_MAX, y))
    if bays:
        segs.append((ROAD_X_MIN, FAR_KERB_Y, ROAD_X_MAX, FAR_KERB_Y))
    return segs
