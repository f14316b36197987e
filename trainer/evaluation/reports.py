"""The closed-loop test's reports, from the task results of ``parking-eval``: summary.json,
report.md, epoch_<k>.csv, mean.csv, std.csv, failures.toml and trajectories.png (every
task's path on the lot's top view, coloured by outcome)."""

from __future__ import annotations

import json
import math
import os
import platform
from pathlib import Path
from scenarios.tools.cliutil import atomic_write

OUTCOME_COLOURS = {"TSR": (30, 200, 70), "TFR": (250, 200, 0), "NTSR": (0, 170, 255),
                   "NTFR": (120, 120, 255), "CR": (230, 30, 30), "OR": (255, 120, 0),
                   "TR": (200, 0, 200)}

def write_reports(cfg, results: list[dict], wall_s: float) -> dict:
    """The reports of a finished test in ``cfg.out`` (``cfg``: its EvalConfig, from
    trainer/evaluation/evaluate.py, which imports this module); returns the summary."""
    from trainer.evaluation.metrics import (COLUMNS, TaskResult, epoch_tables, format_csv,
                                 format_markdown, mean_std, non_target_rate)

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    slots = list(dict.fromkeys(r["slot"] for r in results))
    tasks = [TaskResult.from_record(r) for r in results]
    tables = epoch_tables(tasks, slots)
    for k, table in enumerate(tables):
        atomic_write(out / f"epoch_{k}.csv", format_csv(table))
    mean, std = mean_std(tables)
    atomic_write(out / "mean.csv", format_csv(mean))
    atomic_write(out / "std.csv", format_csv(std))
    avg = mean["Avg"]
    summary = {c: (None if math.isnan(avg[c]) else avg[c]) for c in COLUMNS}
    summary["NTR"] = non_target_rate(avg)
    summary["run"] = {
        "driver": cfg.driver or "model", "checkpoint": cfg.checkpoint, "epochs": cfg.epochs,
        "slots": slots, "starts": cfg.starts, "tasks": len(results),
        "speed_limit_kmh": cfg.speed_limit_kmh, "track_target": cfg.track_target,
        "renderer": cfg.renderer, "camera_view": cfg.view, "ensemble": cfg.ensemble,
        "track_gate": cfg.track_gate,
        "weather": cfg.weather,
        "condition": cfg.condition, "protocol": cfg.protocol,
        "wall_s": round(wall_s, 2), "workers": cfg.workers, "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }
    if cfg.ray is not None:  # where the tasks ran (not in the test's identity: same results)
        summary["run"]["ray"] = cfg.ray
    from trainer.evaluation.failures import write_failure_schedule

    failures = write_failure_schedule(out, results)  # the next collection's schedule
    summary["failure_schedule"] = failures.name if failures else None  # beside the reports
    moving = agent_summary(results)
    if moving is not None:
        summary["agents"] = moving
    from trainer.evaluation import timeouts

    stalls = timeouts.timeouts(results)
    summary["timeouts"] = timeouts.summary(stalls)
    atomic_write(out / "summary.json", json.dumps(summary, indent=2))
    proto = "" if cfg.protocol == "paper" else f" ({cfg.protocol} protocol)"
    title = f"Closed-loop test{proto}: {cfg.driver or cfg.checkpoint}, {len(results)} tasks " \
            f"({cfg.epochs} epoch{'s' if cfg.epochs > 1 else ''}), speed limit " \
            f"{cfg.speed_limit_kmh} km/h"
    md = (f"# {title}\n\nRates in %, APE in m, AOE in deg, APT and AIT in s; mean over "
          f"epochs ± population std.\n\n" + format_markdown(mean, std if cfg.epochs > 1 else None))
    if moving is not None:
        md += "\n" + agent_lines(moving)
    if stalls:
        md += "\n" + timeouts.markdown(stalls)
    atomic_write(out / "report.md", md)
    # the per-task log, now in schedule order
    atomic_write(out / "tasks.jsonl", "".join(json.dumps(r) + "\n" for r in results))
    plot_trajectories(results, out / "trajectories.png")
    return summary


def agent_summary(results: list[dict]) -> dict | None:
    """The moving agents' part of a test (tasks with agents only; None when it has none):
    how many episodes had a yield (a driver that counts them), the yields, CRs with an
    agent, excused contacts."""
    rows = [r for r in results if "agents" in r]
    if not rows:
        return None
    counted = [r for r in rows if r.get("yields") is not None]
    return {"episodes": len(rows), "counted": len(counted),
            "with_yield": sum(1 for r in counted if r["yields"] > 0),
            "yields": sum(r["yields"] for r in counted),
            "cr_agent": sum(1 for r in rows if r.get("collided_agent")),
            "excused": sum(len(r.get("excused") or ()) for r in rows)}


def agent_lines(m: dict) -> str:
    """The report's lines on moving agents."""
    if m["counted"]:
        pct = 100.0 * m["with_yield"] / m["counted"]
        yl = (f"{m['with_yield']} of {m['counted']} episodes had a yield ({pct:.1f} %), "
              f"{m['yields']} yields in all")
    else:
        yl = "yields not counted (the driver does not count them)"
    return (f"Moving agents: {m['episodes']} episodes with agents; {yl}; "
            f"{m['cr_agent']} collisions with an agent; {m['excused']} excused contacts "
            "(an agent walked into the standing ego).\n")


def plot_trajectories(results: list[dict], path: Path) -> None:
    """Every task's path on the top view of the lot, coloured by outcome (end: open dot).
    Drawn in memory and written atomically, like every report."""
    import io

    from matplotlib.lines import Line2D

    from scenarios.core import lot
    from scenarios.render.lotfigure import draw_lot, draw_trajectory, finish, pyplot

    fig, ax = pyplot().subplots(figsize=(8, 11))
    draw_lot(ax, bays=any(lot.has_bays(r["slot"]) for r in results))
    colours = {k: tuple(c / 255 for c in rgb) for k, rgb in OUTCOME_COLOURS.items()}
    for r in results:
        tr = r["trajectory"]
        draw_trajectory(ax, [q[1] for q in tr], [q[2] for q in tr], colours[r["outcome"]],
                        end_dot=True)
    handles = [Line2D([], [], color=colours[k], lw=4,
                      label=f"{k} ({sum(r['outcome'] == k for r in results)})")
               for k in OUTCOME_COLOURS]
    buf = io.BytesIO()
    finish(fig, ax, buf, title=f"{len(results)} task(s) by outcome",
           xlim=(lot.LOT_X_MIN - 3, lot.LOT_X_MAX + 3), ylim=(lot.LOT_Y_MIN - 3, lot.LOT_Y_MAX + 3),
           legend={"handles": handles, "fontsize": 7, "loc": "upper right"})
    atomic_write(path, buf.getvalue())


__all__ = ["OUTCOME_COLOURS", "agent_lines", "agent_summary", "plot_trajectories",
           "write_reports"]
