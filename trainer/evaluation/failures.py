"""Failures become the next schedule: the tasks a closed-loop test failed, as a custom
schedule that ``parking-collect --schedule`` accepts.

``parking-eval`` writes ``failures.toml`` beside its reports when any task ended in
anything but TSR. Each distinct failed task (slot, start, weather) becomes one route of the
schedule, **on a fresh scene seed**: the test protocol's own seeds and starts never reach
training (the honest-generalisation rule of docs/evaluation.md). Fresh seeds count up from
``seed_offset`` (default 1000, far above the protocol's seeds) and :func:`failure_schedule`
checks that none of its (seed, slot) scenes is a test scene. The paper moved its data
towards the failures by hand over five dataset generations; this does it in one command::

    parking-eval --checkpoint runs/cpu/last.pt --out eval_cpu
    parking-collect --schedule eval_cpu/failures.toml --driver auto --headless
"""

from __future__ import annotations

import re
from pathlib import Path

from scenarios.goal import Outcome

FAILURES_NAME = "failures.toml"
SCHEDULE_NAME = "failures"  # the route-id prefix of the collected routes
DEFAULT_SEED_OFFSET = 1000

_WEATHER = re.compile(r"-w(\d+)-")


def failed_tasks(results: list[dict]) -> list[tuple[str, str, int, int, str]]:
    """Distinct (slot, start, weather, test seed, outcome) of the non-TSR tasks, in order."""
    seen, out = set(), []
    for r in results:
        if r["outcome"] == Outcome.TSR:
            continue
        m = _WEATHER.search(r["route_id"])
        weather = int(m.group(1)) if m else 0
        key = (r["slot"], r["start"], weather)
        if key in seen:  # the same task failed in another epoch
            continue
        seen.add(key)
        out.append((r["slot"], r["start"], weather, int(r["seed"]), r["outcome"]))
    return out


def failure_schedule(results: list[dict], seed_offset: int = DEFAULT_SEED_OFFSET,
                     test_scenes: set[tuple[int, str]] | None = None) -> str | None:
    """The TOML text of the failures' schedule, or None when every task parked.

    ``test_scenes``: the (seed, slot) pairs of the test protocol; a fresh seed that would
    reuse one is skipped (never a test scene in the training data)."""
    tasks = failed_tasks(results)
    if not tasks:
        return None
    test_scenes = test_scenes or set()
    lines = [f'name = "{SCHEDULE_NAME}"',
             "# Written by parking-eval: the tasks it failed, each on a fresh scene seed "
             "(never a test scene).", ""]
    seed = seed_offset
    for slot, start, weather, test_seed, outcome in tasks:
        while (seed, slot) in test_scenes:
            seed += 1
        lines += ["[[block]]", f'group = "{outcome}"',
                  f"# failed: slot {slot}, start {start}, weather {weather}, test seed "
                  f"{test_seed}", f'slots = ["{slot}"]', f"seeds = [{seed}]",
                  f"weathers = [{weather}]", f'train = ["{start}"]', ""]
        seed += 1
    return "\n".join(lines)


def write_failure_schedule(out: str | Path, results: list[dict],
                           seed_offset: int = DEFAULT_SEED_OFFSET) -> Path | None:
    """Write ``out/failures.toml`` (or remove a stale one when nothing failed)."""
    from scenarios.presets import test_protocol

    path = Path(out) / FAILURES_NAME
    scenes = {(r.seed, r.target_slot) for r in test_protocol(epochs=1).routes}
    scenes |= {(int(r["seed"]), r["slot"]) for r in results}  # this run's own scenes
    text = failure_schedule(results, seed_offset, scenes)
    if text is None:
        path.unlink(missing_ok=True)
        return None
    tmp = path.with_suffix(".toml.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
