"""Task specs: one task a driver must drive (a route to collect, or one closed-loop test task),
and schedules of them.

A task is a scene (seed bound to a target slot, under a weather) plus a start pose on the
main aisle, a parking style and a speed limit. The start layout of the paper, seen from
above along the aisle (docs/original-pipeline.md, "Parking lot", "Closed-loop test"
and "Dataset recipes"), in CARLA-y offsets from the goal:

    far-left -8 | middle-left -4.8 | near-left -1.6 | near-right +1.6 | middle-right +4.8
    | far-right +8

"Left" is the column-1 end of the lot, where the lot edge meets the road (world y = 241).
Left starts head towards the goal along -y (CARLA yaw +90), right starts along +y.

Start names: the six positions above; ``flexible`` (a random offset drawn from the route's
own seeded RNG, on the left half [-8, -1.6] or the right half [+1.6, +8]); ``edge`` (at the
column-1 lot edge: in the Gen 1 style the car's centre sits on the edge with half the car
on the road, in the Gen 2 style the whole car is inside, its rear bumper
``GEN2_EDGE_MARGIN`` metres from the edge). All these poses come from
:func:`scenarios.core.lot.start_pose`. One more start is not on the aisle line: ``aligned``, the
car in front of its slot, aligned with it, ``ALIGNED_DISTANCE_M`` from the goal, so a
straight reverse parks (practice of the last manoeuvre, and the window's keyboard test;
the expert plans only from aisle starts and gives such a route up).

Route ids are stable strings ``<origin>-s<seed>-<slot>-w<weather>[-<condition>]-<start token>``
(no condition for noon, so noon ids are what they always were), where the
origin is the preset that first records the route: a preset that inherits routes from another
(gen1b from gen1a, gen2b from gen2a) keeps their ids and poses, while its split may differ.
"""

from __future__ import annotations

import json
import math
import random
from collections import Counter
from dataclasses import asdict, dataclass, field, replace

from scenarios.core import lot
from scenarios.core.agents import check_count as check_agents
from scenarios.core.conditions import DEFAULT as DEFAULT_CONDITION
from scenarios.core.conditions import check as check_condition
from scenarios.core.weather import weather as get_weather
from scenarios.core.vehicle import VehicleParams

POSITIONS = ("far-left", "middle-left", "near-left", "near-right", "middle-right", "far-right")
POSITION_OFFSETS_CARLA = dict(zip(POSITIONS, lot.START_OFFSETS_CARLA))
# Parallel slots' starts: on the road lane (lot.PARALLEL_LANE_Y) heading -x, this far (m)
# along +x from the slot's centre: from behind the bay (the car drives past it and reverses
# in) to beside the car parked ahead of it (the classic start: reverse at once).
PARALLEL_POSITIONS = ("far-behind", "behind", "alongside", "ahead")
PARALLEL_OFFSETS = dict(zip(PARALLEL_POSITIONS, (14.0, 9.0, 0.0, -6.5)))
START_NAMES = POSITIONS + ("flexible", "edge", "aligned") + PARALLEL_POSITIONS
# Tokens a block may ask for: the names above, and a flexible start pinned to one half.
START_TOKENS = (POSITIONS + ("flexible", "flexible-left", "flexible-right", "edge", "aligned")
                + PARALLEL_POSITIONS)
ALIGNED_DISTANCE_M = 3.5  # m from the goal along the slot's axis, towards the aisle

SPLITS = ("train", "val", "test")
STYLES = ("gen1", "gen2")
DEFAULT_SPEED_LIMIT_KMH = 7.5  # paper's final setting, both directions

# Flexible starts: |offset| in [FLEX_MIN, FLEX_MAX] metres (CARLA y), the inner and outer
# positions of the six-position layout.
FLEX_MIN, FLEX_MAX = abs(lot.START_OFFSETS_CARLA[2]), abs(lot.START_OFFSETS_CARLA[0])
GEN2_EDGE_MARGIN = 0.2  # m between the rear bumper and the lot edge, Gen 2 edge start
FLEX_DECIMALS = 3  # flexible offsets rounded to the millimetre, so listings read cleanly


class TaskSpecError(ValueError):
    """A task spec field has a bad value, or a serialised spec is malformed."""


@dataclass(frozen=True)
class TaskSpec:
    route_id: str  # stable, unique within a schedule
    preset: str  # the schedule this spec belongs to ("gen2b", "test", a custom name)
    split: str  # "train" | "val" | "test"
    seed: int  # scene seed (parked cars)
    target_slot: str  # slot id "R-C"
    weather: int  # weather setting id (scenarios.core.weather.WEATHERS)
    start: str  # one of START_NAMES
    start_pose: lot.Pose2D  # world frame: m, m, rad
    style: str = "gen2"  # parking style, "gen1" | "gen2"
    speed_limit_kmh: float | None = DEFAULT_SPEED_LIMIT_KMH  # km/h both ways; None = no governor
    index: int = 0  # position in the schedule
    origin: str = ""  # the preset that first records this route ("" = same as preset)
    group: str = ""  # the row of the paper's table (or custom block) it counts under
    epoch: int = 0  # closed-loop test epoch; 0 for collection routes
    condition: str = DEFAULT_CONDITION  # light and sky (scenarios.core.conditions)
    manoeuvre: str = lot.REVERSE_IN  # "reverse-in" | "nose-in" (files without it: reverse-in)
    agents: int = 0  # moving people and cars (scenarios.core.agents), 0..8; files without it: 0

    def __post_init__(self) -> None:
        if not isinstance(self.route_id, str) or not self.route_id:
            raise TaskSpecError("route_id must be a non-empty string")
        if self.split not in SPLITS:
            raise TaskSpecError(f"split {self.split!r} unknown: use one of {', '.join(SPLITS)}")
        if self.style not in STYLES:
            raise TaskSpecError(f"style {self.style!r} unknown: use one of {', '.join(STYLES)}")
        if self.start not in START_NAMES:
            raise TaskSpecError(
                f"start {self.start!r} unknown: use one of {', '.join(START_NAMES)}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise TaskSpecError(f"seed must be a non-negative integer, got {self.seed!r}")
        try:
            lot.slot(self.target_slot)
            get_weather(self.weather)
        except ValueError as e:
            raise TaskSpecError(str(e)) from None
        if self.speed_limit_kmh is not None and not self.speed_limit_kmh > 0:
            raise TaskSpecError("speed_limit_kmh must be positive or None")
        for name in ("index", "epoch"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise TaskSpecError(f"{name} must be a non-negative integer, got {v!r}")
        if isinstance(self.weather, bool):
            raise TaskSpecError(f"weather must be an integer id, got {self.weather!r}")
        try:
            check_condition(self.condition)
        except ValueError as e:
            raise TaskSpecError(str(e)) from None
        if not isinstance(self.start_pose, lot.Pose2D):
            raise TaskSpecError("start_pose must be a scenarios.core.lot.Pose2D")
        try:
            lot.ParkingKind.for_slot(self.target_slot, self.manoeuvre)
        except ValueError as e:
            raise TaskSpecError(str(e)) from None
        try:
            check_agents(self.agents)
        except ValueError as e:
            raise TaskSpecError(str(e)) from None

    @property
    def slot(self) -> lot.Slot:
        return lot.slot(self.target_slot)

    @property
    def slot_kind(self) -> str:
        return self.slot.kind

    @property
    def parking(self) -> lot.ParkingKind:
        """How the route parks: its slot's kind and its manoeuvre, one value."""
        return lot.ParkingKind.for_slot(self.target_slot, self.manoeuvre)

    @property
    def kind(self) -> str:
        """The route's kind for counts: "perpendicular reverse-in", "parallel reverse-in",
        "perpendicular nose-in" (its :attr:`parking`'s name)."""
        return self.parking.value

    @property
    def goal(self) -> lot.Pose2D:
        """The goal pose: the slot's centre, headed as the manoeuvre ends."""
        return self.slot.goal_for(self.manoeuvre)

    @property
    def start_offset_carla(self) -> float:
        """Start offset from the goal along CARLA y (m): negative = left of the goal."""
        return self.slot.y - self.start_pose.y

    # --- serialisation (the collector stores the JSON in HDF5 attributes) ---------------
    def to_dict(self) -> dict:
        d = asdict(self)
        d["start_pose"] = {"x": self.start_pose.x, "y": self.start_pose.y,
                           "yaw": self.start_pose.yaw}
        if d["condition"] == DEFAULT_CONDITION:  # noon routes serialise as they always did
            del d["condition"]
        if not d["agents"]:  # so do routes without agents
            del d["agents"]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> "TaskSpec":
        if not isinstance(d, dict):
            raise TaskSpecError("a task spec must be a JSON object")
        names = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(d) - names)
        if unknown:
            raise TaskSpecError(f"task spec has unknown field {unknown[0]!r}")
        missing = [f for f in ("route_id", "preset", "split", "seed", "target_slot",
                               "weather", "start", "start_pose") if f not in d]
        if missing:
            raise TaskSpecError(f"task spec lacks field {missing[0]!r}")
        p = d["start_pose"]
        try:
            pose = lot.Pose2D(float(p["x"]), float(p["y"]), float(p["yaw"]))
        except (TypeError, KeyError, ValueError):
            raise TaskSpecError("start_pose must be {x, y, yaw} numbers") from None
        return cls(**{**d, "start_pose": pose})

    @classmethod
    def from_json(cls, s: str) -> "TaskSpec":
        try:
            d = json.loads(s)
        except json.JSONDecodeError as e:
            raise TaskSpecError(f"task spec is not valid JSON: {e}") from None
        return cls.from_dict(d)


# --- start poses --------------------------------------------------------------------------
def flexible_offset(key: str, side: str | None = None) -> float:
    """Seeded random offset (CARLA y, m) for a flexible start; ``side`` None draws it too.

    ``random.Random`` seeded with a string is stable across runs and platforms (it hashes
    the string with SHA-512), so a route id always yields the same pose.
    """
    rng = random.Random(f"flexible:{key}")
    if side is None:
        side = rng.choice(("left", "right"))
    if side not in ("left", "right"):
        raise TaskSpecError(f"flexible side {side!r} must be left or right")
    magnitude = round(rng.uniform(FLEX_MIN, FLEX_MAX), FLEX_DECIMALS)
    return -magnitude if side == "left" else magnitude


def whole_car_offset_limits(slot_id: str) -> tuple[float, float]:
    """Offsets (CARLA y, m) between which a car on the aisle lies wholly inside the lot,
    bumpers ``GEN2_EDGE_MARGIN`` metres from either end edge."""
    s = lot.slot(slot_id)
    half = VehicleParams().length / 2 + GEN2_EDGE_MARGIN
    return lot.LOT_Y_MIN_CARLA + half + s.y, lot.LOT_Y_MAX_CARLA - half + s.y


def edge_offset(slot_id: str, style: str) -> float:
    """Offset (CARLA y, m) from the goal to the style's edge start at the column-1 lot edge.

    Gen 1: the car's centre on the edge (half the car on the road). Gen 2: near the edge
    with the whole car inside.
    """
    if style == "gen1":
        return lot.LOT_Y_MIN_CARLA + lot.slot(slot_id).y
    if style == "gen2":
        return whole_car_offset_limits(slot_id)[0]
    raise TaskSpecError(f"style {style!r} unknown: use one of {', '.join(STYLES)}")


def parallel_start(slot_id: str, position: str) -> lot.Pose2D:
    """A parallel slot's start: on the road lane heading -x, PARALLEL_OFFSETS[position] m
    along +x from the slot, clamped so the whole car stays on the road."""
    s = lot.slot(slot_id)
    if s.kind != lot.PARALLEL:
        raise TaskSpecError(f"start {position!r} is a parallel slot's; {slot_id} is not one")
    half = VehicleParams().length / 2 + GEN2_EDGE_MARGIN
    x = min(max(s.x + PARALLEL_OFFSETS[position], lot.ROAD_X_MIN + half), lot.ROAD_X_MAX - half)
    return lot.Pose2D(x, lot.PARALLEL_LANE_Y, math.pi)


def resolve_start(token: str, slot_id: str, style: str, key: str) -> tuple[str, lot.Pose2D]:
    """(start name, pose) for a start token; ``key`` seeds a flexible draw."""
    if token in PARALLEL_OFFSETS:
        return token, parallel_start(slot_id, token)
    if lot.slot(slot_id).kind == lot.PARALLEL and token != "aligned":
        raise TaskSpecError(f"start {token!r} is not a parallel slot's: use one of "
                             + ", ".join(PARALLEL_POSITIONS) + " or aligned")
    if token in POSITION_OFFSETS_CARLA:
        return token, lot.start_pose(slot_id, POSITION_OFFSETS_CARLA[token], edge_rule=True)
    if token.startswith("flexible"):
        side = token.removeprefix("flexible").removeprefix("-") or None
        return "flexible", lot.start_pose(slot_id, flexible_offset(key, side), edge_rule=True)
    if token == "edge":
        return "edge", lot.start_pose(slot_id, edge_offset(slot_id, style), edge_rule=True)
    if token == "aligned":  # a parallel bay's: in front of it, in its line (free before P-1)
        g = lot.slot(slot_id).goal
        d = ALIGNED_DISTANCE_M
        return "aligned", lot.Pose2D(g.x + d * math.cos(g.yaw), g.y + d * math.sin(g.yaw), g.yaw)
    raise TaskSpecError(f"start {token!r} unknown: use one of {', '.join(START_TOKENS)}")


def make_route_id(origin: str, seed: int, slot_id: str, weather: int, token: str,
                  condition: str = DEFAULT_CONDITION, manoeuvre: str = lot.REVERSE_IN,
                  agents: int = 0) -> str:
    """``<origin>-s<seed>-<slot>-w<weather>[-<condition>]-<token>[-<manoeuvre>][-a<N>]``:
    noon reverse-in routes without agents keep the ids they always had; another condition
    is named after the weather, a nose-in and the agent count at the end."""
    tag = "" if condition == DEFAULT_CONDITION else f"-{condition}"
    tail = "" if manoeuvre == lot.REVERSE_IN else f"-{manoeuvre}"
    tail += f"-a{agents}" if agents else ""
    return f"{origin}-s{seed:03d}-{slot_id}-w{weather}{tag}-{token}{tail}"


def with_condition(route: TaskSpec, condition: str) -> TaskSpec:
    """``route`` under another condition: the same scene and start pose, its id re-tagged
    (``-w<weather>-`` then the condition, none for noon) so both can share a dataset."""
    check_condition(condition)
    if route.condition == condition:
        return route
    rid, mark = route.route_id, f"-w{route.weather}"
    at = rid.find(mark + "-")
    if at < 0:  # an id of another shape: the condition goes at its end
        base = rid.removesuffix(f"-{route.condition}")
        new_id = base if condition == DEFAULT_CONDITION else f"{base}-{condition}"
    else:
        head, tail = rid[:at + len(mark)], rid[at + len(mark) + 1:]
        if route.condition != DEFAULT_CONDITION:
            tail = tail.removeprefix(f"{route.condition}-")
        tag = "" if condition == DEFAULT_CONDITION else f"-{condition}"
        new_id = f"{head}{tag}-{tail}"
    return replace(route, route_id=new_id, condition=condition)


def pose_in_lot_along_aisle(p: lot.Pose2D, tol: float = 1e-9) -> bool:
    """True when a start pose lies inside the lot bounds and heads along the aisle."""
    inside = (lot.LOT_X_MIN - tol <= p.x <= lot.LOT_X_MAX + tol
              and lot.LOT_Y_MIN - tol <= p.y <= lot.LOT_Y_MAX + tol)
    return inside and abs(abs(p.yaw) - math.pi / 2) <= 1e-9


# --- schedules ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Schedule:
    """An ordered list of routes with a name; ``routes[i].index == i`` for a full schedule."""

    name: str
    routes: tuple[TaskSpec, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        object.__setattr__(self, "routes", tuple(self.routes))
        ids = Counter(r.route_id for r in self.routes)
        dup = [i for i, n in ids.items() if n > 1]
        if dup:
            raise TaskSpecError(f"schedule {self.name!r}: route id {dup[0]!r} appears twice")

    def __len__(self) -> int:
        return len(self.routes)

    def __iter__(self):
        return iter(self.routes)

    def split(self, name: str) -> tuple[TaskSpec, ...]:
        if name not in SPLITS:
            raise TaskSpecError(f"split {name!r} unknown: use one of {', '.join(SPLITS)}")
        return tuple(r for r in self.routes if r.split == name)

    @property
    def train(self) -> tuple[TaskSpec, ...]:
        return self.split("train")

    @property
    def val(self) -> tuple[TaskSpec, ...]:
        return self.split("val")

    @property
    def test(self) -> tuple[TaskSpec, ...]:
        return self.split("test")

    def by_id(self, route_id: str) -> TaskSpec:
        for r in self.routes:
            if r.route_id == route_id:
                return r
        raise KeyError(route_id)

    def shard(self, k: int, n: int) -> "Schedule":
        """The k-th of n interleaved shares (1-based): routes[i] with i % n == k - 1.

        Shares are disjoint, cover the schedule, and keep each route's index, so n drivers
        can collect one preset in parallel and the files still name their place.
        """
        if not (isinstance(n, int) and isinstance(k, int) and n >= 1 and 1 <= k <= n):
            raise TaskSpecError(f"shard {k}/{n}: need integers with 1 <= k <= n")
        return Schedule(self.name, tuple(r for i, r in enumerate(self.routes) if i % n == k - 1))

    def counts_per_slot(self) -> dict[str, dict[str, int]]:
        """{slot: {split: routes}} in lot order of the slots present."""
        order = {s: i for i, s in enumerate(lot.EVERY_SLOT)}
        out: dict[str, dict[str, int]] = {}
        for r in sorted(self.routes, key=lambda r: order[r.target_slot]):
            c = out.setdefault(r.target_slot, {s: 0 for s in SPLITS})
            c[r.split] += 1
        return out

    def counts_per_group(self) -> dict[str, dict[str, int]]:
        """{group: {split: routes}} in order of first appearance."""
        out: dict[str, dict[str, int]] = {}
        for r in self.routes:
            c = out.setdefault(r.group, {s: 0 for s in SPLITS})
            c[r.split] += 1
        return out

    def counts_per_parking_kind(self) -> dict[str, int]:
        """{route kind: routes} ("perpendicular reverse-in", ...), in order of appearance."""
        return dict(Counter(r.kind for r in self.routes))

    def totals(self) -> dict[str, int]:
        c = Counter(r.split for r in self.routes)
        return {s: c.get(s, 0) for s in SPLITS}

    def reindexed(self) -> "Schedule":
        return Schedule(self.name, tuple(replace(r, index=i) for i, r in enumerate(self.routes)))

    def to_dict(self) -> dict:
        return {"name": self.name, "routes": [r.to_dict() for r in self.routes]}

    @classmethod
    def from_dict(cls, d: dict) -> "Schedule":
        try:
            return cls(str(d["name"]), tuple(TaskSpec.from_dict(r) for r in d["routes"]))
        except (KeyError, TypeError):
            raise TaskSpecError("a schedule must be {name, routes: [...]}") from None
