"""The paper's five dataset presets, the ones beyond it and the closed-loop test protocols.

Presets are data: each is a tuple of :class:`Block` rows (Python constants below), and one
builder turns any tuple of blocks into a :class:`~scenarios.tasks.taskspec.Schedule`. Custom TOML
schedules (:mod:`scenarios.tasks.custom`) parse into the same blocks. docs/scenarios.md
explains every row and how it maps onto the paper's tables ("tab:trajectories",
"tab:weather_settings").

    >>> from scenarios.tasks.presets import get_schedule, test_protocol
    >>> s = get_schedule("gen2b"); len(s.train), len(s.val)
    (248, 104)
    >>> len(test_protocol(epochs=4))
    384
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace

from scenarios.core import lot
from scenarios.core.agents import check_count as check_agents
from scenarios.core.conditions import DEFAULT as DEFAULT_CONDITION
from scenarios.core.conditions import check as check_condition
from scenarios.core.weather import weather as get_weather
from scenarios.tasks.taskspec import (DEFAULT_SPEED_LIMIT_KMH, PARALLEL_POSITIONS,
                                    POSITION_OFFSETS_CARLA, POSITIONS, START_TOKENS, STYLES,
                                    TaskSpec, Schedule, make_route_id, parallel_start,
                                    resolve_start, whole_car_offset_limits)
from scenarios.tasks.split import HELD_OUT_SEEDS, HELD_OUT_TEXT


class ScheduleError(ValueError):
    """A schedule cannot be built: unknown name, bad option, or a bad custom TOML field."""


class UnknownScheduleError(ScheduleError):
    pass


@dataclass(frozen=True)
class Block:
    """One block of a schedule: every seed, on its slot, under one weather, one route per start.

    ``slots`` None binds seed s to ``TRAIN_SLOTS[s % 16]`` (the paper's rule); otherwise
    each seed is used on each listed slot. ``edge`` lists (seed, position) pairs whose start
    is replaced by the style's edge start (the route id records which position it replaced).
    """

    origin: str  # the preset that first records these routes: the route-id prefix
    style: str  # "gen1" | "gen2"
    group: str  # the row of the paper's trajectory table these routes count under
    seeds: tuple[int, ...]
    weather: int = 0
    train: tuple[str, ...] = ()  # start tokens (routes.START_TOKENS)
    val: tuple[str, ...] = ()
    slots: tuple[str, ...] | None = None
    edge: tuple[tuple[int, str], ...] = ()
    condition: str = DEFAULT_CONDITION  # light and sky (scenarios.core.conditions)
    parking: lot.ParkingKind = lot.ParkingKind.REVERSE_IN  # its slot kind binds ``slots`` None
    agents: int = 0  # moving people and cars per route (scenarios.core.agents)

    def __post_init__(self) -> None:
        try:
            check_condition(self.condition)
            check_agents(self.agents)
        except ValueError as e:
            raise ScheduleError(str(e)) from None
        if self.style not in STYLES:
            raise ScheduleError(f"style {self.style!r} unknown: use one of {', '.join(STYLES)}")
        if not isinstance(self.parking, lot.ParkingKind):
            raise ScheduleError(f"parking {self.parking!r} is not a lot.ParkingKind")
        kind = self.parking.slot_kind
        for sid in self.slots or ():
            if lot.slot_kind(sid) != kind:
                raise ScheduleError(f"slot {sid} is not a {kind} slot (the block's kind)")
        for t in self.train + self.val:
            if t not in START_TOKENS:
                raise ScheduleError(
                    f"start {t!r} unknown: use one of {', '.join(START_TOKENS)}")
        for s, pos in self.edge:
            if s not in self.seeds or pos not in self.train + self.val:
                raise ScheduleError(f"edge start ({s}, {pos!r}) names no route of {self.group!r}")

    def slots_for(self, seed: int) -> tuple[str, ...]:
        if self.slots is None:
            pool = lot.PARALLEL_TRAIN_SLOTS if self.parking.is_parallel else lot.TRAIN_SLOTS
            return (pool[seed % len(pool)],)
        return self.slots


def seeds(first: int, last: int) -> tuple[int, ...]:
    """Seeds first..last inclusive, as the paper writes its ranges."""
    return tuple(range(first, last + 1))


def build_schedule(name: str, blocks: tuple[Block, ...],
                   speed_limit_kmh: float | None = DEFAULT_SPEED_LIMIT_KMH) -> Schedule:
    """Expand blocks in order: per block, per seed, per slot, train starts then val starts.

    A seed of the held-out range (scenarios.tasks.split.HELD_OUT_SEEDS) is refused: those scenes
    are kept for the test (``parking-eval --initial-seed 9000``), never for collection."""
    routes: list[TaskSpec] = []
    for rec in blocks:
        held = [s for s in rec.seeds if s in HELD_OUT_SEEDS]
        if held:
            raise ScheduleError(f"{name}: {rec.group}: {held_out_message(held)}")
        edge = set(rec.edge)
        for seed in rec.seeds:
            for slot_id in rec.slots_for(seed):
                used: Counter[str] = Counter()
                for split, tokens in (("train", rec.train), ("val", rec.val)):
                    for token in tokens:
                        is_edge = (seed, token) in edge
                        id_token = f"edge-{token}" if is_edge else token
                        used[id_token] += 1
                        if used[id_token] > 1:  # a start asked for twice: number the repeats
                            id_token = f"{id_token}-{used[id_token]}"
                        # the pose is drawn from the noon id: one pose under every condition
                        key = make_route_id(rec.origin, seed, slot_id, rec.weather, id_token)
                        route_id = make_route_id(rec.origin, seed, slot_id, rec.weather, id_token,
                                                 rec.condition, rec.parking.manoeuvre,
                                                 rec.agents)
                        start, pose = resolve_start("edge" if is_edge else token, slot_id,
                                                    rec.style, key=key)
                        routes.append(TaskSpec(
                            route_id=route_id, preset=name, split=split, seed=seed,
                            target_slot=slot_id, weather=rec.weather, start=start,
                            start_pose=pose, style=rec.style, speed_limit_kmh=speed_limit_kmh,
                            index=len(routes), origin=rec.origin, group=rec.group,
                            condition=rec.condition,
                            manoeuvre=rec.parking.manoeuvre, agents=rec.agents))
    return Schedule(name, tuple(routes))


# --- the paper's presets (docs/original-pipeline.md, "Dataset recipes") -------------------
SIX = POSITIONS  # the training layout: far-left .. far-right
FLEX2 = ("flexible-left", "flexible-right")  # the validation pair: one per half

# Edge starts. Gen 1 (10 routes, 2-2 and 3-2, the car's centre on the lot edge): the three
# left-hand training starts of the Gen 1A scenes (seeds 0, 8) and the two outer ones of the
# Gen 1B scenes (seeds 16, 24). Gen 2 (whole car inside, near the edge): the far-left start of
# every 2-2 / 3-2 scene that has one (seeds 0, 8 and 16, 24 in gen2a; 32, 40 added in gen2b).
_GEN1A_EDGE = tuple((s, p) for s in (0, 8) for p in ("far-left", "middle-left", "near-left"))
_GEN1B_EDGE = tuple((s, p) for s in (16, 24) for p in ("far-left", "middle-left"))

GEN1A = (
    Block("gen1a", "gen1", "seeds 0-15", seeds(0, 15), 0, SIX, FLEX2, edge=_GEN1A_EDGE),
)
GEN1B = GEN1A + (
    Block("gen1b", "gen1", "seeds 16-31", seeds(16, 31), 0, SIX, FLEX2, edge=_GEN1B_EDGE),
)
GEN1C = GEN1B + (
    Block("gen1c", "gen1", "shadow 3-8", (11, 27), 2, SIX, FLEX2, slots=("3-8",)),
    Block("gen1c", "gen1", "shadow 3-10", (12, 28), 1, SIX, FLEX2, slots=("3-10",)),
)

# Gen 2A, paper table "tab:weather_settings": one route per seed 16..143.
_G2A = "seeds 16-143"
GEN2A_BASE = Block("gen2a", "gen2", "seeds 0-15", seeds(0, 15), 0, SIX, FLEX2,
                    edge=((0, "far-left"), (8, "far-left")))
GEN2A_W1_FAR_LEFT = Block("gen2a", "gen2", _G2A, seeds(16, 31), 1, ("far-left",),
                           edge=((16, "far-left"), (24, "far-left")))
GEN2A_W1_MIDDLE_LEFT = Block("gen2a", "gen2", _G2A, seeds(32, 47), 1, ("middle-left",))
GEN2A = (
    GEN2A_BASE,
    GEN2A_W1_FAR_LEFT,
    GEN2A_W1_MIDDLE_LEFT,
    Block("gen2a", "gen2", _G2A, seeds(48, 63), 1, ("near-left",)),
    Block("gen2a", "gen2", _G2A, seeds(64, 79), 1, (), ("flexible",)),
    Block("gen2a", "gen2", _G2A, seeds(80, 95), 2, ("near-right",)),
    Block("gen2a", "gen2", _G2A, seeds(96, 111), 2, ("middle-right",)),
    Block("gen2a", "gen2", _G2A, seeds(112, 127), 2, ("far-right",)),
    Block("gen2a", "gen2", _G2A, seeds(128, 143), 2, (), ("flexible",)),
)

# Gen 2B keeps 160 gen2a routes (same ids and poses): all of seeds 0-15, the far-left routes
# of seeds 16-31 and the middle-left routes of seeds 32-47 (moved to validation, as the
# paper's footnote on seed 44 says). New routes fill the rest under weather 0.
GEN2B = (
    GEN2A_BASE,
    replace(GEN2A_W1_FAR_LEFT, group="seeds 16-31"),
    Block("gen2b", "gen2", "seeds 16-31", seeds(16, 31), 0, SIX[1:], FLEX2),
    replace(GEN2A_W1_MIDDLE_LEFT, group="seeds 32-47", train=(), val=("middle-left",)),
    Block("gen2b", "gen2", "seeds 32-47", seeds(32, 47), 0, ("far-left", "far-right"),
           ("middle-right",), edge=((32, "far-left"), (40, "far-left"))),
    Block("gen2b", "gen2", "shadow 3-8", (11, 27), 2, SIX, FLEX2, slots=("3-8",)),
    Block("gen2b", "gen2", "shadow 3-10", (12, 28), 1, SIX, FLEX2, slots=("3-10",)),
)

# Beyond the paper: gen2b's slots, seeds and starts spread over five conditions
# (scenarios.core.conditions), whole scenes at a time: seed s is driven under
# SPREAD_CONDITIONS[s % 5]. Noon routes keep gen2b's ids; the others add the condition to
# theirs and keep gen2b's start poses. Fog is left for the test (an unseen condition).
SPREAD_CONDITIONS = ("noon", "dusk", "night", "overcast", "rain")


def spread_over_conditions(blocks: tuple[Block, ...], names=SPREAD_CONDITIONS
                           ) -> tuple[Block, ...]:
    """Each block split by seed over ``names`` (seed s under names[s % len(names)])."""
    out = []
    for rec in blocks:
        for k, name in enumerate(names):
            mine = tuple(s for s in rec.seeds if s % len(names) == k)
            if mine:
                out.append(replace(rec, seeds=mine, condition=name,
                                   edge=tuple(e for e in rec.edge if e[0] in mine)))
    return tuple(out)


GEN2B_CONDITIONS = spread_over_conditions(GEN2B)


# Beyond the paper (docs/scenarios.md, "Slot kinds"): the training slots parked nose-in
# from the six aisle starts, and the parallel training bays (P-2, P-4, P-6, P-8) from the
# four road-lane starts; seed s on slot s mod 16 (mod 4), validation on seeds of its own.
NOSE_IN = (
    Block("nose-in", "gen2", "seeds 0-31", seeds(0, 31), 0, SIX, FLEX2,
           parking=lot.ParkingKind.NOSE_IN),
)
PARALLEL = (
    Block("parallel", "gen2", "seeds 0-23", seeds(0, 23), 0, PARALLEL_POSITIONS,
           parking=lot.ParkingKind.PARALLEL),
    Block("parallel", "gen2", "seeds 24-31", seeds(24, 31), 0, (), PARALLEL_POSITIONS,
           parking=lot.ParkingKind.PARALLEL),
)

# Moving agents (docs/scenarios.md, "Moving agents"): gen2b's seeds and starts with six
# agents per route, the same train/val split and origins (ids: gen2b's with -a6 at the end).
DYNAMIC_AGENTS = 6
DYNAMIC = tuple(replace(rec, agents=DYNAMIC_AGENTS) for rec in GEN2B)

PRESETS: dict[str, tuple[Block, ...]] = {
    "gen1a": GEN1A, "gen1b": GEN1B, "gen1c": GEN1C, "gen2a": GEN2A, "gen2b": GEN2B,
}
PRESET_NAMES = tuple(PRESETS)  # the paper's presets
# presets beyond the paper's (built and listed like them)
EXTRA_PRESETS: dict[str, tuple[Block, ...]] = {"gen2b-conditions": GEN2B_CONDITIONS,
                                                 "nose-in": NOSE_IN, "parallel": PARALLEL,
                                                 "dynamic": DYNAMIC}
TEST_NAME = "test"
SCHEDULE_NAMES = PRESET_NAMES + tuple(EXTRA_PRESETS) + (TEST_NAME,)


# --- the closed-loop test protocol (docs/original-pipeline.md, "Closed-loop test") --------
def test_protocol(epochs: int = 1, initial_seed: int = 0, slots=None, starts=6, *,
                  weather: int = 0, style: str = "gen2", condition: str = DEFAULT_CONDITION,
                  speed_limit_kmh: float | None = DEFAULT_SPEED_LIMIT_KMH,
                  whole_car_inside: bool = False, manoeuvre: str = lot.REVERSE_IN,
                  agents: int = 0) -> Schedule:
    """One task per (epoch, slot, start): slot k of ``slots`` gets seed initial_seed + k.

    Every epoch repeats the same scenes (the paper's 4 epochs = 384 tasks). ``starts`` is
    a count (the first n of the six positions) or a sequence of position names. Starts are
    clamped to the lot by the edge rule (centre on the lot edge at worst, as the original);
    ``whole_car_inside`` instead keeps the whole car inside, Gen 2's reading of its tests.
    ``manoeuvre`` nose-in: the same tasks parked forwards (route ids end in ``-nose-in``).
    ``agents``: moving people and cars per task (ids end in ``-a<N>``; the dynamic protocol).
    """
    try:
        check_agents(agents)
    except ValueError as e:
        raise ScheduleError(str(e)) from None
    try:
        parking = lot.ParkingKind.of(lot.PERPENDICULAR, manoeuvre)
    except ValueError as e:
        raise ScheduleError(str(e)) from None
    if not isinstance(epochs, int) or epochs < 1:
        raise ScheduleError(f"epochs must be a positive integer, got {epochs!r}")
    if not isinstance(initial_seed, int) or initial_seed < 0:
        raise ScheduleError(f"initial_seed must be a non-negative integer, got {initial_seed!r}")
    slot_ids = tuple(lot.TEST_SLOTS if slots is None else slots)
    try:
        slot_ids = tuple(lot.slot(s).id for s in slot_ids)
        get_weather(weather)
        check_condition(condition)
    except ValueError as e:
        raise ScheduleError(str(e)) from None
    if isinstance(starts, int):
        if not 1 <= starts <= len(POSITIONS):
            raise ScheduleError(f"starts must be 1..{len(POSITIONS)}, got {starts}")
        positions = POSITIONS[:starts]
    else:
        positions = tuple(starts)
        bad = [p for p in positions if p not in POSITIONS]
        if bad or not positions:
            raise ScheduleError(f"test start {bad[0] if bad else None!r} unknown: use one of "
                                + ", ".join(POSITIONS))
    routes = []
    for epoch in range(epochs):
        for k, slot_id in enumerate(slot_ids):
            seed = initial_seed + k
            for pos in positions:
                pose = _test_start(slot_id, POSITION_OFFSETS_CARLA[pos], whole_car_inside)
                tag = "" if condition == DEFAULT_CONDITION else f"-{condition}"
                tail = "" if parking is lot.ParkingKind.REVERSE_IN else f"-{manoeuvre}"
                tail += f"-a{agents}" if agents else ""
                routes.append(TaskSpec(
                    route_id=f"test-e{epoch}-s{seed:03d}-{slot_id}-w{weather}{tag}-{pos}{tail}",
                    preset=TEST_NAME, split="test", seed=seed, target_slot=slot_id,
                    weather=weather, start=pos, start_pose=pose, style=style,
                    speed_limit_kmh=speed_limit_kmh, index=len(routes), origin=TEST_NAME,
                    group=f"epoch {epoch}", epoch=epoch, condition=condition,
                    manoeuvre=manoeuvre, agents=agents))
    return Schedule(TEST_NAME, tuple(routes))


def parallel_protocol(epochs: int = 1, initial_seed: int = 0, slots=None, starts=4, *,
                      weather: int = 0, style: str = "gen2", condition: str = DEFAULT_CONDITION,
                      speed_limit_kmh: float | None = DEFAULT_SPEED_LIMIT_KMH) -> Schedule:
    """The parallel test: one task per (epoch, slot, start) on the parallel test slots
    (``lot.PARALLEL_TEST_SLOTS``, P-1, P-3, P-5, P-7; training takes the even ones), slot k
    on seed initial_seed + k, the four road-lane starts (``routes.PARALLEL_POSITIONS``)."""
    if not isinstance(epochs, int) or epochs < 1:
        raise ScheduleError(f"epochs must be a positive integer, got {epochs!r}")
    if not isinstance(initial_seed, int) or initial_seed < 0:
        raise ScheduleError(f"initial_seed must be a non-negative integer, got {initial_seed!r}")
    try:
        slot_ids = tuple(lot.slot(s).id for s in (slots or lot.PARALLEL_TEST_SLOTS))
        get_weather(weather)
    except ValueError as e:
        raise ScheduleError(str(e)) from None
    wrong = [s for s in slot_ids if lot.slot_kind(s) != lot.PARALLEL]
    if wrong:
        raise ScheduleError(f"slot {wrong[0]} is not a parallel slot (P-1..P-"
                            f"{lot.PARALLEL_COUNT}): the parallel test parks parallel slots")
    if isinstance(starts, int):
        if not 1 <= starts <= len(PARALLEL_POSITIONS):
            raise ScheduleError(f"parallel starts must be 1..{len(PARALLEL_POSITIONS)}, "
                                f"got {starts}")
        positions = PARALLEL_POSITIONS[:starts]
    else:
        positions = tuple(starts)
    routes = []
    tag = "" if condition == DEFAULT_CONDITION else f"-{condition}"
    for epoch in range(epochs):
        for k, slot_id in enumerate(slot_ids):
            seed = initial_seed + k
            for pos in positions:
                routes.append(TaskSpec(
                    route_id=f"test-e{epoch}-s{seed:03d}-{slot_id}-w{weather}{tag}-{pos}",
                    preset=TEST_NAME, split="test", seed=seed, target_slot=slot_id,
                    weather=weather, start=pos, start_pose=parallel_start(slot_id, pos),
                    style=style, speed_limit_kmh=speed_limit_kmh, index=len(routes),
                    origin=TEST_NAME, group=f"epoch {epoch}", epoch=epoch,
                    condition=condition))
    return Schedule(TEST_NAME, tuple(routes))


# The closed-loop test's protocols (parking-eval --protocol): the paper's, the same slots
# parked nose-in, the parallel slots, and the paper's tasks with six moving agents each.
DYNAMIC_PROTOCOL = "dynamic"
PROTOCOLS = ("paper", lot.NOSE_IN, lot.PARALLEL, DYNAMIC_PROTOCOL)


def protocol_schedule(protocol: str = "paper", **opts) -> Schedule:
    """The test schedule of a protocol: ``opts`` as :func:`test_protocol` takes them (the
    parallel one: slots, starts as a count up to 4)."""
    if protocol == "paper":
        return test_protocol(**opts)
    if protocol == lot.NOSE_IN:
        return test_protocol(**opts, manoeuvre=lot.NOSE_IN)
    if protocol == lot.PARALLEL:
        opts.pop("whole_car_inside", None)
        return parallel_protocol(**opts)
    if protocol == DYNAMIC_PROTOCOL:
        return test_protocol(**opts, agents=DYNAMIC_AGENTS)
    raise UnknownScheduleError(f"protocol {protocol!r} unknown: use one of "
                               + ", ".join(PROTOCOLS))


def _test_start(slot_id: str, offset_carla: float, whole_car_inside: bool) -> lot.Pose2D:
    if whole_car_inside:
        lo, hi = whole_car_offset_limits(slot_id)
        offset_carla = min(max(offset_carla, lo), hi)
    return lot.start_pose(slot_id, offset_carla, edge_rule=True)


# --- the public entry point ---------------------------------------------------------------
def get_schedule(name: str, **opts) -> Schedule:
    """The schedule of a preset (``speed_limit_kmh`` option) or of ``"test"`` (the options
    of :func:`test_protocol`). Raises :class:`UnknownScheduleError` for an unknown name."""
    key = str(name).strip().lower()
    if key == TEST_NAME:
        try:
            return test_protocol(**opts)
        except TypeError as e:
            raise ScheduleError(f"test protocol: {e}") from None
    blocks = PRESETS.get(key) or EXTRA_PRESETS.get(key)
    if blocks is None:
        raise UnknownScheduleError(
            f"unknown scenario {name!r}: known scenarios are {', '.join(SCHEDULE_NAMES)}")
    unknown = sorted(set(opts) - {"speed_limit_kmh"})
    if unknown:
        raise ScheduleError(f"preset {key}: unknown option {unknown[0]!r} (only speed_limit_kmh)")
    limit = opts.get("speed_limit_kmh", DEFAULT_SPEED_LIMIT_KMH)
    if limit is not None and not (isinstance(limit, (int, float)) and limit > 0):
        raise ScheduleError(f"speed_limit_kmh must be a positive number or None, got {limit!r}")
    return build_schedule(key, blocks, speed_limit_kmh=limit)


def held_out_message(held: list[int]) -> str:
    shown = ", ".join(str(s) for s in held[:3]) + (f" and {len(held) - 3} more"
                                                   if len(held) > 3 else "")
    return (f"seed{'s' if len(held) > 1 else ''} {shown} in the held-out range {HELD_OUT_TEXT}"
            " (reserved for the test: parking-eval --initial-seed 9000)")
