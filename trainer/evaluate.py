"""parking-eval: the paper's closed-loop test with all eleven metrics, for a model or the expert.

Examples::

    parking-eval --driver expert --out eval_expert                 # 16 slots x 6 starts
    parking-eval --driver expert --epochs 4 --workers 2 --out eval_expert4
    parking-eval --checkpoint runs/cpu/last.pt --slots 2-1,3-9 --starts 2 --out eval_cpu
    parking-eval --checkpoint runs/cpu/last.pt --gt-target          # no online tracking

Writes to ``--out``: ``epoch_<k>.csv`` (original columns ``,TSR,TFR,NTSR,NTFR,CR,OR,TR,APE,
AOE,APT,AIT``: a row per slot and ``Avg``), ``mean.csv``, ``std.csv``, ``summary.json`` (the
``Avg`` values under those eleven names plus run info), ``report.md`` (a table like the
paper's), ``tasks.jsonl`` (one line per task: outcome, errors, 10 Hz trajectory) and
``trajectories.png`` (every trajectory on the lot's top view, coloured by outcome).
Episodes run in worker processes; results do not depend on ``--workers``.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

PROG = "parking-eval"
OUTCOME_COLOURS = {"TSR": (30, 200, 70), "TFR": (250, 200, 0), "NTSR": (0, 170, 255),
                   "NTFR": (120, 120, 255), "CR": (230, 30, 30), "OR": (255, 120, 0),
                   "TR": (200, 0, 200)}


@dataclass(frozen=True)
class EvalConfig:
    checkpoint: str | None = None
    driver: str | None = None  # "expert"
    epochs: int = 1
    slots: tuple[str, ...] | None = None
    starts: int = 6
    speed_limit_kmh: float | None = 7.5
    workers: int = 1
    out: str = "eval_out"
    initial_seed: int = 0
    track_target: bool = True
    time_limit_s: float = 30.0
    style: str = "gen2"  # expert parking style

    def __post_init__(self) -> None:
        if (self.checkpoint is None) == (self.driver is None):
            raise ValueError("give exactly one of --checkpoint PATH or --driver expert")
        if self.driver is not None and self.driver != "expert":
            raise ValueError(f"unknown driver {self.driver!r}: only 'expert'")
        if self.epochs < 1 or self.workers < 1 or not 1 <= self.starts <= 6:
            raise ValueError("--epochs and --workers must be >= 1, --starts 1..6")
        if self.speed_limit_kmh is not None and self.speed_limit_kmh <= 0:
            raise ValueError("--speed-limit must be positive (or 0 for none)")
        if not self.time_limit_s > 0:
            raise ValueError("--time-limit must be positive")


# ------------------------------------------------------------------ running tasks
def _make_driver(cfg: EvalConfig):
    if cfg.driver == "expert":
        from controls.drivers import ExpertDriver

        return ExpertDriver(cfg.style)
    import torch

    torch.set_num_threads(1)  # deterministic and fair when several workers share cores
    from trainer.episode import ModelDriver

    return ModelDriver(cfg.checkpoint, track_target=cfg.track_target)


def _run_group(args) -> list[dict]:
    """Worker: all tasks of one scene (one slot and epoch), reusing the world."""
    cfg, tasks_json = args
    from scenarios.routes import RouteSpec
    from trainer.episode import make_world, run_episode

    tasks = [RouteSpec.from_json(t) for t in tasks_json]
    driver = _make_driver(cfg)
    world = make_world(tasks[0])
    try:
        return [run_episode(t, driver, world, cfg.time_limit_s).to_dict() for t in tasks]
    finally:
        world.close()


def run_protocol(cfg: EvalConfig, progress=None) -> list[dict]:
    from scenarios.presets import test_protocol

    schedule = test_protocol(epochs=cfg.epochs, initial_seed=cfg.initial_seed,
                             slots=cfg.slots, starts=cfg.starts, style=cfg.style,
                             speed_limit_kmh=cfg.speed_limit_kmh)
    groups: dict[tuple, list[str]] = {}
    for t in schedule.routes:
        groups.setdefault((t.epoch, t.target_slot), []).append(t.to_json())
    jobs = [(cfg, tasks) for tasks in groups.values()]
    results: list[dict] = []
    if cfg.workers == 1:
        for job in jobs:
            results += _run_group(job)
            if progress:
                progress(len(results), len(schedule.routes))
    else:
        with mp.get_context("spawn").Pool(cfg.workers) as pool:
            for chunk in pool.imap(_run_group, jobs):
                results += chunk
                if progress:
                    progress(len(results), len(schedule.routes))
    order = {t.route_id: i for i, t in enumerate(schedule.routes)}
    return sorted(results, key=lambda r: order[r["route_id"]])


# ------------------------------------------------------------------ reports
def write_reports(cfg: EvalConfig, results: list[dict], wall_s: float) -> dict:
    from trainer.metrics import (COLUMNS, TaskResult, epoch_tables, format_csv,
                                 format_markdown, mean_std, non_target_rate)

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    slots = list(dict.fromkeys(r["slot"] for r in results))
    tasks = [TaskResult(r["epoch"], r["slot"], r["start"], r["outcome"], r["ape_m"],
                        r["aoe_deg"], r["apt_s"], r["ait_s"]) for r in results]
    tables = epoch_tables(tasks, slots)
    for k, table in enumerate(tables):
        (out / f"epoch_{k}.csv").write_text(format_csv(table))
    mean, std = mean_std(tables)
    (out / "mean.csv").write_text(format_csv(mean))
    (out / "std.csv").write_text(format_csv(std))
    avg = mean["Avg"]
    summary = {c: (None if math.isnan(avg[c]) else avg[c]) for c in COLUMNS}
    summary["NTR"] = non_target_rate(avg)
    summary["run"] = {
        "driver": cfg.driver or "model", "checkpoint": cfg.checkpoint, "epochs": cfg.epochs,
        "slots": slots, "starts": cfg.starts, "tasks": len(results),
        "speed_limit_kmh": cfg.speed_limit_kmh, "track_target": cfg.track_target,
        "wall_s": round(wall_s, 2), "workers": cfg.workers, "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    title = f"Closed-loop test: {cfg.driver or cfg.checkpoint}, {len(results)} tasks " \
            f"({cfg.epochs} epoch{'s' if cfg.epochs > 1 else ''}), speed limit " \
            f"{cfg.speed_limit_kmh} km/h"
    md = (f"# {title}\n\nRates in %, APE in m, AOE in deg, APT and AIT in s; mean over "
          f"epochs ± population std.\n\n" + format_markdown(mean, std if cfg.epochs > 1 else None))
    (out / "report.md").write_text(md)
    with open(out / "tasks.jsonl", "w") as f:
        for r in results:
            f.write(json.dumps(r) + "\n")
    plot_trajectories(results, out / "trajectories.png")
    return summary


def plot_trajectories(results: list[dict], path: Path) -> None:
    """Every task's path on the top view of the lot, coloured by outcome (end: open dot)."""
    from matplotlib.lines import Line2D

    from scenarios import lot
    from scenarios.plot import draw_lot, draw_trajectory, finish, pyplot

    fig, ax = pyplot().subplots(figsize=(8, 11))
    draw_lot(ax)
    colours = {k: tuple(c / 255 for c in rgb) for k, rgb in OUTCOME_COLOURS.items()}
    for r in results:
        tr = r["trajectory"]
        draw_trajectory(ax, [q[1] for q in tr], [q[2] for q in tr], colours[r["outcome"]],
                        end_dot=True)
    handles = [Line2D([], [], color=colours[k], lw=4,
                      label=f"{k} ({sum(r['outcome'] == k for r in results)})")
               for k in OUTCOME_COLOURS]
    finish(fig, ax, path, title=f"{len(results)} task(s) by outcome",
           xlim=(lot.LOT_X_MIN - 3, lot.LOT_X_MAX + 3), ylim=(lot.LOT_Y_MIN - 3, lot.LOT_Y_MAX + 3),
           legend={"handles": handles, "fontsize": 7, "loc": "upper right"})


# ------------------------------------------------------------------ CLI
def parse_config(argv=None) -> EvalConfig:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 1)[1])
    who = ap.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", metavar="PATH", help="trained model checkpoint (.pt)")
    who.add_argument("--driver", choices=("expert",), help="evaluate the automatic expert")
    ap.add_argument("--epochs", type=int, default=1, help="test epochs (paper: 4)")
    ap.add_argument("--slots", help="comma-separated test slots (default: the 16 test slots)")
    ap.add_argument("--starts", type=int, default=6, help="start positions per slot (1..6)")
    ap.add_argument("--speed-limit", type=float, default=7.5, dest="speed_limit_kmh",
                    help="km/h, both directions (0 = none; original: 12/10)")
    ap.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    ap.add_argument("--out", default="eval_out", help="report folder")
    ap.add_argument("--initial-seed", type=int, default=0)
    ap.add_argument("--gt-target", action="store_true",
                    help="model: ground-truth target every step instead of online tracking")
    ap.add_argument("--style", choices=("gen1", "gen2"), default="gen2",
                    help="expert parking style")
    ap.add_argument("--time-limit", type=float, default=30.0, dest="time_limit_s",
                    help="s per episode before a timeout (TR); the paper's is 30")
    a = ap.parse_args(argv)
    slots = None
    if a.slots:
        from scenarios.lot import UnknownSlotError, slot

        try:
            slots = tuple(slot(s).id for s in a.slots.split(",") if s.strip())
        except UnknownSlotError as e:
            raise ValueError(str(e)) from None
    return EvalConfig(a.checkpoint, a.driver, a.epochs, slots, a.starts,
                      a.speed_limit_kmh or None, a.workers, a.out, a.initial_seed,
                      not a.gt_target, a.time_limit_s, style=a.style)


def main(argv=None) -> int:
    try:
        cfg = parse_config(argv)
    except ValueError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    if cfg.checkpoint is not None and not Path(cfg.checkpoint).is_file():
        print(f"{PROG}: checkpoint {cfg.checkpoint} does not exist; train one with "
              "parking-train or pass --driver expert", file=sys.stderr)
        return 2
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        print(f"{PROG}: --out {out} exists and is not a folder", file=sys.stderr)
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        print(f"{PROG}: cannot write to --out {out}: {e.strerror}", file=sys.stderr)
        return 1
    from collector.dataset.lock import FolderLock, LockedError

    try:  # one test per --out
        lock = FolderLock(out, PROG).acquire()
    except LockedError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    try:
        return _evaluate(cfg, out)
    finally:
        lock.release()


def _evaluate(cfg: EvalConfig, out: Path) -> int:
    t0 = time.perf_counter()

    def progress(done, total):
        print(f"\r{done}/{total} tasks", end="", file=sys.stderr, flush=True)

    try:
        results = run_protocol(cfg, progress)
    except Exception as e:  # noqa: BLE001 - a broken checkpoint etc.: one line, exit 1
        print(f"\n{PROG}: evaluation failed: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print("", file=sys.stderr)
    summary = write_reports(cfg, results, time.perf_counter() - t0)
    print((out / "report.md").read_text())
    print(f"reports in {out}/  (TSR {summary['TSR']:.2f} %, {len(results)} tasks, "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["EvalConfig", "run_protocol", "write_reports", "main"]
