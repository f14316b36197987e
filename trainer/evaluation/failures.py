"""Failures become the next schedule: the tasks a closed-loop test failed, as a custom
schedule that ``parking-collect --schedule`` accepts.

``parking-eval`` writes ``failures.toml`` beside its reports when any task ended in
anything but TSR. Each distinct failed task (slot, start, weather) becomes routes on the
**training slots beside it** (same row, same start: the paper's split, scenarios/tasks/split.py),
each **on a fresh scene seed**: the test's slots, seeds and scenes never reach training (the
honest-generalisation rule of docs/evaluation.md). A failure in the streetlight's shadow
(3-9 under weather 0) becomes routes on 3-8 and 3-10 under the weathers that put the shadow
there (2 and 1), as the paper's Gen 1C did. Fresh seeds count up from ``seed_offset``
(default 1000, far above the protocol's seeds), step over the held-out range 9000-9999 and
skip any (seed, slot) that is a test scene. The paper moved its data
towards the failures by hand over five dataset generations; this does it in one command::

    parking-eval --checkpoint runs/cpu/last.pt --out eval_cpu
    parking-collect --schedule eval_cpu/failures.toml --driver expert --headless
"""

from __future__ import annotations

import re
from pathlib import Path

from scenarios.tools.cliutil import atomic_write
from scenarios.core.goal import Outcome

FAILURES_NAME = "failures.toml"
SCHEDULE_NAME = "failures"  # the route-id prefix of the collected routes
DEFAULT_SEED_OFFSET = 1000

_WEATHER = re.compile(r"-w(\d+)-")


def _condition_of(route_id: str) -> str:
    """The condition a test route id names after its weather (none: noon)."""
    from scenarios.core.conditions import NAMES

    m = re.search(r"-w\d+-([a-z]+)-", route_id)
    return m.group(1) if m and m.group(1) in NAMES else "noon"


def manoeuvre_of(result: dict) -> str:
    """A task's manoeuvre: its record's, else the tail its route id carries (nose-in routes
    end in "-nose-in", scenarios.tasks.taskspec.make_route_id), else reverse-in."""
    from scenarios.core import lot

    m = result.get("manoeuvre")
    if m in lot.MANOEUVRES:
        return m
    tail = [m for m in lot.MANOEUVRES if m != lot.REVERSE_IN
            and str(result["route_id"]).endswith(f"-{m}")]
    return tail[0] if tail else lot.REVERSE_IN


_AGENTS = re.compile(r"-a(\d+)$")


def agents_of(route_id: str) -> int:
    """A task's moving agents: the ``-a<N>`` tail of its route id (none: 0)."""
    m = _AGENTS.search(str(route_id))
    return int(m.group(1)) if m else 0


def failed_tasks(results: list[dict], manoeuvres: list[str] | None = None
                 ) -> list[tuple[str, str, int, int, str]]:
    """Distinct (slot, start, weather, test seed, outcome) of the non-TSR tasks, in order
    (the manoeuvre: :func:`manoeuvre_of`; a task is the same task only in the same one; each
    task's is appended to ``manoeuvres`` when given)."""
    seen, out = set(), []
    manoeuvres = [] if manoeuvres is None else manoeuvres
    for r in results:
        if r["outcome"] == Outcome.TSR:
            continue
        m = _WEATHER.search(r["route_id"])
        weather = int(m.group(1)) if m else 0
        key = (r["slot"], r["start"], weather, manoeuvre_of(r))
        if key in seen:  # the same task failed in another epoch
            continue
        seen.add(key)
        out.append((r["slot"], r["start"], weather, int(r["seed"]), r["outcome"]))
        manoeuvres.append(key[3])
    return out


def failure_schedule(results: list[dict], seed_offset: int = DEFAULT_SEED_OFFSET,
                     test_scenes: set[tuple[int, str]] | None = None) -> str | None:
    """The TOML text of the failures' schedule, or None when every task parked.

    Each failed task becomes one route per training slot beside it (the paper's split:
    never the test slot itself), with the same start and a fresh seed each;
    a failure in the streetlight's shadow (3-9 under weather 0) becomes routes on 3-8 and
    3-10 under the weathers that put the shadow there (scenarios.tasks.split.training_targets).
    Fresh seeds count up from ``seed_offset``, skip the held-out range
    (scenarios.tasks.split.HELD_OUT_SEEDS) and any (seed, slot) in ``test_scenes``."""
    from scenarios.tasks.split import fresh_seed, training_targets

    manoeuvres: list[str] = []
    tasks = failed_tasks(results, manoeuvres)
    if not tasks:
        return None
    test_scenes = test_scenes or set()
    lines = [f'name = "{SCHEDULE_NAME}"',
             "# Written by parking-eval: the tasks it failed, each moved onto the training "
             "slots beside it", "# (same row, same start), each on a fresh scene seed "
             "(never a test scene or a held-out seed).", ""]
    seed = fresh_seed(seed_offset)
    failed_ids = [r["route_id"] for r in results if r["outcome"] != Outcome.TSR]
    cond = _condition_of(failed_ids[0]) if failed_ids else "noon"  # one test, one condition
    cond_line = [] if cond == "noon" else [f'condition = "{cond}"']
    n_agents = agents_of(failed_ids[0]) if failed_ids else 0  # one test, one agent count
    cond_line += [f"agents = {n_agents}"] if n_agents else []
    for (slot, start, weather, test_seed, outcome), manoeuvre in zip(tasks, manoeuvres):
        kind_lines = _kind_lines(slot, manoeuvre)
        targets = training_targets(slot, weather)
        if not targets:  # a slot with no training slot beside it (rows 1 and 4)
            lines += [f"# failed: slot {slot}, start {start}, weather {weather}: no training "
                      "slot beside it, not collected", ""]
            continue
        for t_slot, t_weather in targets:
            while (seed, t_slot) in test_scenes:
                seed = fresh_seed(seed + 1)
            lines += ["[[block]]", f'group = "{outcome}"',
                      f"# failed: slot {slot}, start {start}, weather {weather}, test seed "
                      f"{test_seed}", f'slots = ["{t_slot}"]', f"seeds = [{seed}]",
                      f"weathers = [{t_weather}]", *cond_line, *kind_lines,
                      f'train = ["{start}"]', ""]
            seed = fresh_seed(seed + 1)
    return "\n".join(lines)


def _kind_lines(slot: str, manoeuvre: str | None) -> list[str]:
    """A block's kind and manoeuvre lines: a parallel slot's kind, a nose-in's manoeuvre
    (reverse-in into a perpendicular slot, the default, writes none: old files read alike)."""
    from scenarios.core import lot

    out = [f'kind = "{lot.PARALLEL}"'] if lot.slot_kind(slot) == lot.PARALLEL else []
    if manoeuvre and manoeuvre != lot.REVERSE_IN:
        out.append(f'manoeuvre = "{manoeuvre}"')
    return out


def write_failure_schedule(out: str | Path, results: list[dict],
                           seed_offset: int = DEFAULT_SEED_OFFSET) -> Path | None:
    """Write ``out/failures.toml`` (or remove a stale one when nothing failed)."""
    from scenarios.tasks.presets import test_protocol

    path = Path(out) / FAILURES_NAME
    scenes = {(r.seed, r.target_slot) for r in test_protocol(epochs=1).routes}
    scenes |= {(int(r["seed"]), r["slot"]) for r in results}  # this run's own scenes
    text = failure_schedule(results, seed_offset, scenes)
    if text is None:
        path.unlink(missing_ok=True)
        return None
    atomic_write(path, text)
    return path
