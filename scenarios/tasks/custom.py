"""Custom TOML schedules: a user's file of ``[[block]]`` tables -> the same blocks as a preset.

The format is in docs/scenarios.md ("Custom schedules"). Every bad field is one line naming
the file, the field and the value (:class:`~scenarios.tasks.presets.ScheduleError`); the
blocks become :class:`~scenarios.tasks.presets.Block` rows and one
:func:`~scenarios.tasks.presets.build_schedule` expands them, as it expands the presets.

    >>> from scenarios.tasks.custom import parse_custom_schedule
    >>> s = parse_custom_schedule({"block": [{"slots": ["2-4"], "seeds": [1], "train": 2}]})
    >>> [r.start for r in s]
    ['flexible-left', 'flexible-right']
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

from scenarios.core import lot
from scenarios.core.agents import MAX_AGENTS
from scenarios.core.conditions import DEFAULT as DEFAULT_CONDITION
from scenarios.core.conditions import NAMES as CONDITION_NAMES
from scenarios.core.conditions import known as known_conditions
from scenarios.core.weather import WEATHERS
from scenarios.tasks.presets import (SCHEDULE_NAMES, Block, ScheduleError, build_schedule,
                                     held_out_message)
from scenarios.tasks.taskspec import (DEFAULT_SPEED_LIMIT_KMH, START_TOKENS, STYLES,
                                    TaskSpecError, Schedule)
from scenarios.tasks.split import HELD_OUT_SEEDS

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    tomllib = None

_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_.]*(?:-[a-z0-9_.]+)*$")
_TOP_KEYS = {"name", "style", "speed_limit_kmh", "block"}
_BLOCK_KEYS = {"group", "slots", "seeds", "weathers", "train", "val", "style", "condition",
               "kind", "manoeuvre", "agents"}


def load_custom_schedule(path) -> Schedule:
    """Build a schedule from a TOML file (format in docs/scenarios.md).

    Raises :class:`ScheduleError` with one line naming the file, the field and the value.
    """
    path = Path(path)
    where = str(path)
    if tomllib is None:  # pragma: no cover
        raise ScheduleError("custom schedules need Python 3.11 (tomllib)")
    try:
        with path.open("rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise ScheduleError(f"{where}: no such file") from None
    except OSError as e:
        raise ScheduleError(f"{where}: cannot read: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScheduleError(f"{where}: not valid TOML: {e}") from None
    except UnicodeDecodeError:
        raise ScheduleError(f"{where}: not a text file in UTF-8 (TOML is UTF-8)") from None
    return parse_custom_schedule(doc, where=where, default_name=path.stem)


def parse_custom_schedule(doc: dict, where: str = "schedule",
                          default_name: str = "custom") -> Schedule:
    """The TOML document (already parsed) -> Schedule; see :func:`load_custom_schedule`."""
    def fail(field: str, msg: str):
        raise ScheduleError(f"{where}: {field}: {msg}")

    for k in doc:
        if k not in _TOP_KEYS:
            fail(k, f"unknown field (known: {', '.join(sorted(_TOP_KEYS))})")
    name = doc.get("name", default_name)
    if not isinstance(name, str) or not _NAME_RE.match(name):
        fail("name", f"{name!r} must be lower-case letters, digits, '-', '_' or '.'")
    if name in SCHEDULE_NAMES:
        fail("name", f"{name!r} is a built-in scenario; pick another name")
    style = doc.get("style", "gen2")
    if style not in STYLES:
        fail("style", f"{style!r} unknown: use one of {', '.join(STYLES)}")
    limit = doc.get("speed_limit_kmh", DEFAULT_SPEED_LIMIT_KMH)
    if limit is False:
        limit = None
    elif isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0:
        fail("speed_limit_kmh", f"{limit!r} must be a positive number (km/h) or false")
    tables = doc.get("block")
    if not isinstance(tables, list) or not tables:
        fail("block", "add at least one [[block]] table")

    blocks = []
    for i, b in enumerate(tables):
        blocks += _parse_block(b, i, name, style, limit, fail)
    try:
        return build_schedule(name, tuple(blocks), speed_limit_kmh=limit)
    except TaskSpecError as e:
        if "appears twice" in str(e):
            raise ScheduleError(f"{where}: block: {e} (two blocks ask for the same route)") \
                from None
        raise ScheduleError(f"{where}: {e}") from None


def _parse_block(b, i: int, name: str, style: str, limit, fail) -> list[Block]:
    """One ``[[block]]`` table -> its blocks (one per condition and weather)."""
    at = f"block[{i}]"
    if not isinstance(b, dict):
        fail(at, "must be a table")
    for k in b:
        if k not in _BLOCK_KEYS:
            fail(f"{at}.{k}", f"unknown field (known: {', '.join(sorted(_BLOCK_KEYS))})")
    b_style = b.get("style", style)
    if b_style not in STYLES:
        fail(f"{at}.style", f"{b_style!r} unknown: use one of {', '.join(STYLES)}")
    seed_list = _parse_seeds(b.get("seeds"), f"{at}.seeds", fail)
    parking = _parse_parking_kind(b, at, fail)
    slots = b.get("slots")
    if slots is not None:
        if not isinstance(slots, list) or not slots:
            fail(f"{at}.slots", "must be a non-empty list of slot ids like \"2-4\"")
        try:
            slots = tuple(lot.slot(s).id for s in slots)
        except ValueError as e:
            fail(f"{at}.slots", str(e))
    weathers = b.get("weathers", [0])
    if not isinstance(weathers, list) or not weathers:
        fail(f"{at}.weathers", "must be a non-empty list of weather ids")
    for w in weathers:
        if isinstance(w, bool) or not isinstance(w, int) or w not in WEATHERS:
            fail(f"{at}.weathers", f"weather {w!r} unknown: known weathers are "
                 + ", ".join(str(k) for k in WEATHERS))
    train = _parse_starts(b.get("train", []), f"{at}.train", fail)
    val = _parse_starts(b.get("val", []), f"{at}.val", fail)
    if not train and not val:
        fail(at, "asks for no routes: give train and/or val starts")
    group = b.get("group", f"block {i}")
    if not isinstance(group, str):
        fail(f"{at}.group", "must be a string")
    names = _parse_conditions(b.get("condition", DEFAULT_CONDITION), f"{at}.condition", fail)
    n_agents = _parse_agents(b.get("agents", 0), f"{at}.agents", fail)
    blocks = []
    for c in names:
        for w in weathers:
            try:
                blocks.append(Block(name, b_style, group, seed_list, w, train, val,
                                      slots=slots, condition=c, parking=parking,
                                      agents=n_agents))
            except ScheduleError as e:
                fail(at, str(e))
            try:  # the block's own routes: a start its slots cannot take names the block
                build_schedule(name, (blocks[-1],), speed_limit_kmh=limit)
            except TaskSpecError as e:
                fail(at, str(e))
    return blocks


def _parse_parking_kind(b: dict, at: str, fail) -> lot.ParkingKind:
    """A block's parking kind: its ``kind`` (default: its slots', else perpendicular) and
    its ``manoeuvre`` (default reverse-in)."""
    kind = b.get("kind")
    slots = b.get("slots")
    if kind is None:
        first = slots[0] if isinstance(slots, list) and slots else None
        kind = (lot.PARALLEL if isinstance(first, str) and first.strip().upper()[:2] == "P-"
                else lot.PERPENDICULAR)
    try:
        return lot.ParkingKind.of(kind, b.get("manoeuvre", lot.REVERSE_IN))
    except lot.ParkingKindError as e:
        fail(f"{at}.{e.field}", e.detail)
        raise  # fail raised already


def _parse_seeds(v, field: str, fail) -> tuple[int, ...]:
    """A list of seeds, or {first = a, last = b} (inclusive)."""
    if isinstance(v, dict):
        if set(v) != {"first", "last"}:
            fail(field, "a seed range is {first = N, last = M}")
        a, b = v["first"], v["last"]
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in (a, b)) or a > b:
            fail(field, f"range {a!r}..{b!r} must be integers with first <= last")
        v = list(range(a, b + 1))
    if not isinstance(v, list) or not v:
        fail(field, "must be a non-empty list of seeds or {first = N, last = M}")
    for s in v:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            fail(field, f"seed {s!r} must be a non-negative integer")
    dup = [s for s, n in Counter(v).items() if n > 1]
    if dup:
        fail(field, f"seed {dup[0]} is listed twice")
    held = [s for s in v if s in HELD_OUT_SEEDS]
    if held:
        fail(field, held_out_message(held))
    return tuple(v)


def _parse_conditions(v, field: str, fail) -> tuple[str, ...]:
    """A condition name, or a list of them (the block's routes under each)."""
    names = [v] if isinstance(v, str) else v
    if not isinstance(names, list) or not names:
        fail(field, f"must be a condition name or a list of them ({known_conditions()})")
    for c in names:
        if c not in CONDITION_NAMES:
            fail(field, f"condition {c!r} unknown: known conditions are {known_conditions()}")
    if len(set(names)) != len(names):
        fail(field, "a condition is listed twice")
    return tuple(names)


def _parse_agents(v, field: str, fail) -> int:
    """A block's count of moving agents per route, 0..MAX_AGENTS."""
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_AGENTS:
        fail(field, f"{v!r} must be a count of moving agents, 0..{MAX_AGENTS}")
    return v


def _parse_starts(v, field: str, fail) -> tuple[str, ...]:
    """Start names, or an integer n = n flexible starts alternating left and right."""
    if isinstance(v, int) and not isinstance(v, bool):
        if v < 0:
            fail(field, f"count {v} must be >= 0")
        return tuple(("flexible-left", "flexible-right")[i % 2] for i in range(v))
    if not isinstance(v, list):
        fail(field, "must be a list of start names or a count of flexible starts")
    for t in v:
        if t not in START_TOKENS:
            fail(field, f"start {t!r} unknown: use one of {', '.join(START_TOKENS)}")
    return tuple(v)
