"""A scene per seed: which slots hold which parked car, and the weather.

A scene is fully described by a small, serialisable :class:`SceneSpec`; the pybullet
world is built from it and nothing else. The same seed and target always give the same
spec (one ``random.Random`` per scene, docs/original-pipeline.md, "Scene"; the original's bug
of ignoring
the seed is not reproduced).
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import asdict, dataclass, field
from typing import Iterable

import numpy as np

from scenarios.core import lot
from scenarios.core.conditions import DEFAULT as DEFAULT_CONDITION
from scenarios.core.conditions import check as check_condition
from scenarios.core.weather import weather as get_weather


@dataclass(frozen=True)
class CarModel:
    """A box-built car: body, cabin and wheels. Sizes in metres."""

    name: str
    length: float
    width: float
    body_height: float  # top of the lower body above the ground
    cabin_height: float  # top of the cabin above the ground
    cabin_length: float  # fraction of the length
    cabin_offset: float  # cabin centre along x, fraction of the length (+ = forward)
    ground_clearance: float = 0.18

    @property
    def height(self) -> float:
        return self.cabin_height


CAR_MODELS = (
    CarModel("sedan", 4.70, 1.85, 0.95, 1.44, 0.48, -0.05),
    CarModel("hatchback", 4.05, 1.75, 0.95, 1.50, 0.55, -0.12),
    CarModel("suv", 4.80, 1.95, 1.10, 1.75, 0.62, -0.08),
    CarModel("van", 5.10, 2.00, 1.15, 2.05, 0.78, -0.06),
    CarModel("pickup", 5.30, 2.00, 1.10, 1.85, 0.30, 0.12),
    CarModel("coupe", 4.50, 1.85, 0.85, 1.28, 0.40, -0.10),
)
CAR_MODEL_BY_NAME = {m.name: m for m in CAR_MODELS}

# Ego: Tesla Model 3 size (docs/original-pipeline.md, "Scene").
EGO_MODEL = CarModel("model3", 4.69, 1.85, 0.95, 1.44, 0.48, -0.05)

CAR_COLOURS = (
    (0.80, 0.10, 0.10), (0.10, 0.25, 0.75), (0.92, 0.92, 0.92), (0.08, 0.08, 0.08),
    (0.55, 0.57, 0.60), (0.95, 0.75, 0.10), (0.10, 0.50, 0.20), (0.45, 0.25, 0.12),
    (0.95, 0.45, 0.05), (0.35, 0.10, 0.45),
)
EGO_COLOUR = (0.15, 0.55, 0.85)


@dataclass(frozen=True)
class ParkedCar:
    slot: str
    model: str
    yaw: float  # radians, world frame: 0 or pi (parallel bays: pi)
    colour: tuple[float, float, float]

    @property
    def car_model(self) -> CarModel:
        return CAR_MODEL_BY_NAME[self.model]

    @property
    def pose(self) -> lot.Pose2D:
        s = lot.slot(self.slot)
        return lot.Pose2D(s.x, s.y, self.yaw)


@dataclass(frozen=True)
class SceneSpec:
    seed: int
    weather: int
    target_slot: str
    parked: tuple[ParkedCar, ...] = field(default_factory=tuple)
    condition: str = DEFAULT_CONDITION  # light and sky (scenarios.core.conditions)

    def __post_init__(self) -> None:
        lot.parse_slot_id(self.target_slot)
        get_weather(self.weather)
        check_condition(self.condition)
        if any(p.slot == self.target_slot for p in self.parked):
            raise ValueError(f"target slot {self.target_slot} holds a parked car")

    @property
    def occupied(self) -> frozenset[str]:
        return frozenset(p.slot for p in self.parked)

    def free_slots(self) -> list[str]:
        """Free slots, perpendicular first, and the bays where the scene has them (the judge
        keeps its target's kind)."""
        occ = self.occupied
        slots = lot.EVERY_SLOT if lot.has_bays(self.target_slot) else lot.ALL_SLOTS
        return [s for s in slots if s not in occ]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["parked"] = [dict(p, colour=list(p["colour"])) for p in d["parked"]]
        if d["condition"] == DEFAULT_CONDITION:  # noon scenes serialise as they always did
            del d["condition"]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> "SceneSpec":
        parked = tuple(ParkedCar(p["slot"], p["model"], float(p["yaw"]), tuple(p["colour"]))
                       for p in d["parked"])
        return cls(int(d["seed"]), int(d["weather"]), str(d["target_slot"]), parked,
                   str(d.get("condition", DEFAULT_CONDITION)))

    @classmethod
    def from_json(cls, s: str) -> "SceneSpec":
        return cls.from_dict(json.loads(s))


PARALLEL_OCCUPANCY = 0.7  # chance that a parallel bay (not the target's neighbour) holds a car
# The kerb's cars: the models up to 4.8 m (vans and pickups park in the lot), so that a free
# 6.5 m bay between two of them is a gap of 8.2 m at least (1.75 ego lengths).
KERB_MODELS = tuple(m for m in CAR_MODELS if m.length <= 4.8)


def generate_scene(seed: int, target_slot: str, weather: int = 0,
                   condition: str = DEFAULT_CONDITION) -> SceneSpec:
    """The scene for ``seed``: N = randint(21, 63) parked cars over the shuffled free slots,
    then, in a parallel target's scene only (``lot.has_bays``), the bays' cars
    (:func:`kerb_cars`).

    The condition does not draw from the seed's random stream: the same seed parks the same
    cars under every condition."""
    target = lot.slot(target_slot).id
    get_weather(weather)
    parked = _lot_cars(int(seed), target)
    if lot.has_bays(target):
        parked += kerb_cars(int(seed), target)
    return SceneSpec(int(seed), int(weather), target, tuple(parked), check_condition(condition))


def kerb_cars(seed: int, target: str) -> list[ParkedCar]:
    """The parallel bays' cars, drawn from their own RNG (so the lot's cars of a seed are
    the ones they always were): each bay holds a car with probability PARALLEL_OCCUPANCY,
    always when it neighbours a parallel target (the manoeuvre is between two cars); a
    model of KERB_MODELS. All face -x, the far lane's way."""
    rng = random.Random(f"kerb:{int(seed)}")
    t = lot.slot(target)
    near = {f"P-{t.col + d}" for d in (-1, 1)} if t.kind == lot.PARALLEL else set()
    out = []
    for sid in lot.PARALLEL_SLOTS:
        draw = rng.random()
        model = rng.choice(KERB_MODELS).name
        colour = rng.choice(CAR_COLOURS)
        if sid != t.id and (sid in near or draw < PARALLEL_OCCUPANCY):
            out.append(ParkedCar(sid, model, math.pi, colour))
    return out


def _lot_cars(seed: int, target: str) -> list[ParkedCar]:
    rng = random.Random(int(seed))
    candidates = [s for s in lot.ALL_SLOTS if s != target]
    rng.shuffle(candidates)
    n = rng.randint(21, 63)
    parked = []
    for sid in sorted(candidates[:n], key=lot.ALL_SLOTS.index):
        model = rng.choice(CAR_MODELS).name
        yaw = rng.choice((0.0, math.pi))
        colour = rng.choice(CAR_COLOURS)
        parked.append(ParkedCar(sid, model, yaw, colour))
    return parked


@dataclass(frozen=True)
class Obstacle:
    """An oriented box on the ground, for collision checks and planning."""

    kind: str  # "vehicle", "pole", "kerb"
    name: str  # e.g. "car 2-5", "streetlight 0", "kerb 1"
    x: float
    y: float
    yaw: float
    half_length: float
    half_width: float
    height: float


def obstacles(spec: SceneSpec) -> list[Obstacle]:
    """The scene's obstacles: its parked cars, the streetlights' poles and the kerbs."""
    obs = []
    for p in spec.parked:
        m = p.car_model
        pose = p.pose
        obs.append(Obstacle("vehicle", f"car {p.slot}", pose.x, pose.y, pose.yaw,
                            m.length / 2, m.width / 2, m.height))
    for i, s in enumerate(lot.STREETLIGHTS):
        obs.append(Obstacle("pole", f"streetlight {i}", s.x, s.y, 0.0, s.pole_radius,
                            s.pole_radius, s.height))
    for i, (x0, y0, x1, y1) in enumerate(lot.kerb_segments(lot.has_bays(spec.target_slot))):
        length = math.hypot(x1 - x0, y1 - y0)
        obs.append(Obstacle("kerb", f"kerb {i}", (x0 + x1) / 2, (y0 + y1) / 2,
                            math.atan2(y1 - y0, x1 - x0), length / 2, lot.KERB_WIDTH / 2,
                            lot.KERB_HEIGHT))
    return obs


def obstacle_boxes(obs: Iterable[Obstacle]) -> np.ndarray:
    """(N, 5) [x, y, yaw, half_length, half_width] of obstacles, in their order: the box
    layout of :mod:`scenarios.core.geometry` (the kinematic world, the agents' scripts and
    the expert's planner all check against these)."""
    return np.array([[o.x, o.y, o.yaw, o.half_length, o.half_width] for o in obs],
                    dtype=float).reshape(-1, 5)
