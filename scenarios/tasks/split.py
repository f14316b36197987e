"""The honest test's two rules: the paper's slot split, and the held-out scene seeds.

**The split.** The paper trains only on the even slots of rows 2 and 3 (``lot.TRAIN_SLOTS``,
2-2 ... 3-16) and tests only on the odd ones (``lot.TEST_SLOTS``). A route that targets a
test slot teaches the model the test's slot positions, so the pipeline refuses a dataset
with one (``trainer/loop/pipeline.py``), ``parking-train`` counts them, and the failures of
a test become routes on the training slots beside them (:func:`training_targets`).

**The held-out scenes.** The seeds :data:`HELD_OUT_SEEDS` (9000-9999) are reserved for
testing on scenes no model has seen: ``parking-eval --initial-seed 9000`` puts the test's
16 slots on seeds 9000-9015. No preset, custom schedule, failure schedule or DAgger round
may draw from the range: :func:`scenarios.tasks.presets.build_schedule` refuses one that does,
and :func:`fresh_seed` steps over it. The test protocol itself is the one schedule allowed
on these seeds.

Imports nothing but the lot and the weathers, so every package may use it.
"""

from __future__ import annotations

from scenarios.core import lot
from scenarios.core.weather import WEATHERS

HELD_OUT_SEEDS = range(9000, 10000)  # reserved: only the test (parking-eval) draws from it
HELD_OUT_TEXT = f"{HELD_OUT_SEEDS.start}-{HELD_OUT_SEEDS.stop - 1}"


def is_held_out(seed: int) -> bool:
    return int(seed) in HELD_OUT_SEEDS


def fresh_seed(seed: int) -> int:
    """``seed`` itself, or the first seed after the held-out range when it falls inside."""
    return HELD_OUT_SEEDS.stop if is_held_out(seed) else int(seed)


def is_test_slot(slot_id: str) -> bool:
    """A slot of the paper's test, or a parallel test bay (the odd ones, P-1 ... P-7)."""
    return lot.slot(slot_id).id in lot.TEST_SLOTS + lot.PARALLEL_TEST_SLOTS


def training_neighbours(slot_id: str) -> tuple[str, ...]:
    """The training slots beside ``slot_id`` in its row (one or two); the slot itself when
    it is a training slot; none for a slot with no training slot beside it (rows 1, 4)."""
    s = lot.slot(slot_id)
    train = lot.PARALLEL_TRAIN_SLOTS if s.kind == lot.PARALLEL else lot.TRAIN_SLOTS
    if s.id in train:
        return (s.id,)
    row = "P" if s.kind == lot.PARALLEL else s.row
    side = (f"{row}-{s.col + d}" for d in (-1, 1))
    return tuple(n for n in side if n in train)


def training_targets(slot_id: str, weather: int) -> tuple[tuple[str, int], ...]:
    """Where a failed test task on ``slot_id`` under ``weather`` is trained: (slot, weather)
    pairs on the training slots beside it.

    When the failed slot lies in its weather's streetlight shadow (3-9 under weather 0), the
    neighbours are driven under the weathers that put the shadow on *them* (3-8 under
    weather 2, 3-10 under weather 1), as the paper's Gen 1C did: the model sees the dark band
    on a slot it may train on. Otherwise the weather stays."""
    slot_id = lot.slot(slot_id).id
    shaded = WEATHERS[int(weather)].shadow_slot == slot_id
    out = []
    for n in training_neighbours(slot_id):
        w = int(weather)
        if shaded and n != slot_id:
            w = next((k for k, v in WEATHERS.items() if v.shadow_slot == n), w)
        out.append((n, w))
    return tuple(out)


def split_problem(seed: int | None, slot_id: str | None,
                  test_scenes=frozenset()) -> str | None:
    """Why a route on (seed, slot) may not be trained on, or None: a test slot, a held-out
    seed, or one of the (seed, slot) ``test_scenes`` (None: not recorded, no objection)."""
    if slot_id is not None and is_test_slot(slot_id):
        return f"test slot {slot_id}"
    if seed is not None and is_held_out(seed):
        return f"held-out seed {seed}"
    if (seed, slot_id) in test_scenes:
        return f"test-protocol scene seed {seed}, slot {slot_id}"
    return None


def name_some(names: list[str], first: int = 3) -> str:
    """``a, b, c and 4 more``: the first few of a list for a one-line message."""
    shown = ", ".join(names[:first])
    return shown + (f" and {len(names) - first} more" if len(names) > first else "")
