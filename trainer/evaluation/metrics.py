"""The closed-loop test's metrics (docs/original-pipeline.md, "Closed-loop test"), pure
functions over task results.

Per slot: the rates of the judge's outcomes (:class:`scenarios.core.goal.Outcome`) TSR, TFR,
NTSR, NTFR, CR, OR, TR in % of the slot's tasks (they sum to 100); APE (m), AOE (deg) and
APT (s), the mean ``position_error_m``, ``orientation_error_deg`` and ``park_time_s`` of the
slot's target successes only (NaN when it has none); AIT (s) the mean wall time of one policy call. The ``Avg`` row averages
the slots; for APE / AOE / APT it skips slots with no success instead of turning NaN (the
original's bug). Over epochs: the mean, and the standard deviation dividing by the number
of epochs that have a value (population std; the original divided by a hard-coded sqrt 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios.core.goal import Outcome

RATES = tuple(o.value for o in Outcome)  # the rate columns: TSR, TFR, NTSR, NTFR, CR, OR, TR
ERRORS = ("APE", "AOE", "APT")
COLUMNS = RATES + ERRORS + ("AIT",)


@dataclass(frozen=True)
class TaskResult:
    """One task's verdict and figures, named as in :class:`scenarios.core.goal.EpisodeResult`."""

    epoch: int
    slot: str
    start: str
    outcome: Outcome
    position_error_m: float = math.nan  # m (target successes): APE
    orientation_error_deg: float = math.nan  # deg: AOE
    park_time_s: float = math.nan  # s: APT
    ait_s: float = math.nan  # s, mean wall time of a policy call in this task: AIT

    def __post_init__(self) -> None:
        if self.outcome not in set(Outcome):
            raise ValueError(f"unknown outcome {self.outcome!r}: one of {', '.join(RATES)}")
        object.__setattr__(self, "outcome", Outcome(self.outcome))

    @classmethod
    def from_record(cls, r: dict) -> "TaskResult":
        """From a line of the per-task log (``tasks.jsonl``, written by
        :meth:`trainer.evaluation.episode.TaskRecord.to_dict`; its figure keys are the
        paper's names: ape_m, aoe_deg, apt_s)."""
        return cls(r["epoch"], r["slot"], r["start"], r["outcome"], r["ape_m"], r["aoe_deg"],
                   r["apt_s"], r["ait_s"])


Table = dict[str, dict[str, float]]  # row (slot id or "Avg") -> column -> value


def _nanmean(values) -> float:
    v = [x for x in values if not math.isnan(x)]
    return float(np.mean(v)) if v else math.nan


def slot_table(results: list[TaskResult], slots: list[str] | None = None) -> Table:
    """One epoch's table: a row per slot (in ``slots`` order) and ``Avg``."""
    slots = slots or list(dict.fromkeys(r.slot for r in results))
    table: Table = {}
    for sid in slots:
        rs = [r for r in results if r.slot == sid]
        if not rs:
            continue
        row = {k: 100.0 * sum(r.outcome == k for r in rs) / len(rs) for k in RATES}
        wins = [r for r in rs if r.outcome is Outcome.TSR]
        row["APE"] = _nanmean([r.position_error_m for r in wins])
        row["AOE"] = _nanmean([r.orientation_error_deg for r in wins])
        row["APT"] = _nanmean([r.park_time_s for r in wins])
        row["AIT"] = _nanmean([r.ait_s for r in rs])
        table[sid] = row
    table["Avg"] = {k: _nanmean([row[k] for row in table.values()]) for k in COLUMNS}
    return table


def epoch_tables(results: list[TaskResult], slots: list[str] | None = None) -> list[Table]:
    epochs = sorted({r.epoch for r in results})
    return [slot_table([r for r in results if r.epoch == e], slots) for e in epochs]


def mean_std(tables: list[Table]) -> tuple[Table, Table]:
    """Cell-wise mean and population std over epochs, skipping NaN cells."""
    rows = list(tables[0])
    mean: Table = {}
    std: Table = {}
    for row in rows:
        mean[row], std[row] = {}, {}
        for col in COLUMNS:
            v = [t[row][col] for t in tables if row in t and not math.isnan(t[row][col])]
            mean[row][col] = float(np.mean(v)) if v else math.nan
            std[row][col] = float(np.sqrt(np.mean((np.array(v) - np.mean(v)) ** 2))) if v \
                else math.nan
    return mean, std


def non_target_rate(row: dict[str, float]) -> float:
    """NTR = NTSR + NTFR (the paper's grouping)."""
    return row["NTSR"] + row["NTFR"]


def format_csv(table: Table) -> str:
    """The original's CSV: header ``,TSR,...,AIT``, one row per slot, then ``Avg``."""
    lines = ["," + ",".join(COLUMNS)]
    for row, vals in table.items():
        lines.append(row + "," + ",".join(_fmt(vals[c]) for c in COLUMNS))
    return "\n".join(lines) + "\n"


def _fmt(v: float) -> str:
    return "nan" if math.isnan(v) else f"{v:.6g}"


def format_markdown(mean: Table, std: Table | None = None) -> str:
    """A table like the paper's: rates in %, APE m, AOE deg, APT s, AIT s (mean +- std)."""
    head = "| slot | " + " | ".join(COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for row, vals in mean.items():
        cells = []
        for c in COLUMNS:
            v = vals[c]
            digits = {"APT": 2, "AIT": 4}.get(c, 2 if c in RATES else 3)
            cell = "-" if math.isnan(v) else f"{v:.{digits}f}"
            if std is not None and not math.isnan(v) and len(std) and not math.isnan(std[row][c]) \
                    and std[row][c] > 0:
                cell += f" ± {std[row][c]:.{digits}f}"
            cells.append(cell)
        name = f"**{row}**" if row == "Avg" else row
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
