"""Readable listings of a schedule: a per-slot table, a per-group table, and a JSON object.

Used by ``parking-collect --scenario NAME --list [--json]``; pure string building.
"""

from __future__ import annotations

from collections import Counter

from scenarios.tasks.taskspec import SPLITS, Schedule


def compact_ints(values, min_run: int = 3) -> str:
    """Sorted distinct integers, runs of ``min_run`` or more folded: [0, 1, 2, 5] -> "0-2, 5"."""
    vals = sorted(set(values))
    parts: list[str] = []
    i = 0
    while i < len(vals):
        j = i
        while j + 1 < len(vals) and vals[j + 1] == vals[j] + 1:
            j += 1
        if j - i + 1 >= min_run:
            parts.append(f"{vals[i]}-{vals[j]}")
        else:
            parts.extend(str(v) for v in vals[i:j + 1])
        i = j + 1
    return ", ".join(parts)


def _splits_present(schedule: Schedule) -> tuple[str, ...]:
    present = {r.split for r in schedule.routes}
    return tuple(s for s in SPLITS if s in present) or ("train", "val")


def _render(header: list[str], rows: list[list[str]], right: set[int]) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]

    def fmt(cells):
        return "  ".join(c.rjust(w) if i in right else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return [fmt(header), fmt(["-" * w for w in widths]), *(fmt(r) for r in rows)]


def totals_line(schedule: Schedule) -> str:
    t = schedule.totals()
    splits = _splits_present(schedule)
    body = " / ".join(f"{t[s]} {s}" for s in splits)
    return f"total: {body} ({len(schedule)} routes)"


def schedule_table(schedule: Schedule) -> str:
    """Per slot: seeds, weathers and route counts per split; then per group; then totals."""
    splits = _splits_present(schedule)
    rows = []
    for slot_id, counts in schedule.counts_per_slot().items():
        rs = [r for r in schedule.routes if r.target_slot == slot_id]
        rows.append([slot_id, compact_ints(r.seed for r in rs),
                     compact_ints((r.weather for r in rs), min_run=4),
                     *(str(counts[s]) for s in splits)])
    n = len(splits)
    lines = [f"scenario {schedule.name}: {len(schedule)} routes", ""]
    lines += _render(["slot", "seeds", "weathers", *splits], rows,
                     right=set(range(3, 3 + n)))
    groups = schedule.counts_per_group()
    if len(groups) > 1:
        g_rows = [[g or "-", *(str(c[s]) for s in splits)] for g, c in groups.items()]
        lines += ["", *_render(["group", *splits], g_rows, right=set(range(1, 1 + n)))]
    kinds = schedule.counts_per_parking_kind()
    if set(kinds) - {"perpendicular reverse-in"}:  # the paper's presets: one kind, no line
        lines += ["", "kinds: " + ", ".join(f"{k} {n}" for k, n in kinds.items())]
    lines += ["", totals_line(schedule)]
    conds = Counter(r.condition for r in schedule.routes)
    if set(conds) != {"noon"}:  # schedules of the paper (all noon) list as they always did
        lines.append("conditions: " + ", ".join(f"{n} {c}" for c, n in conds.items()))
    agents = Counter(r.agents for r in schedule.routes)
    if set(agents) != {0}:  # schedules without moving agents list as they always did
        lines.append("moving agents: " + ", ".join(
            f"{n} routes with {k}" for k, n in sorted(agents.items())))
    return "\n".join(lines)


def schedule_json(schedule: Schedule) -> dict:
    """``{"scenario", "train", "val", "test", "groups", "slots", "routes"}``, JSON-ready."""
    t = schedule.totals()
    return {
        "scenario": schedule.name,
        "train": t["train"],
        "val": t["val"],
        "test": t["test"],
        "groups": schedule.counts_per_group(),
        "slots": schedule.counts_per_slot(),
        "kinds": schedule.counts_per_parking_kind(),
        "routes": [r.to_dict() for r in schedule.routes],
    }
