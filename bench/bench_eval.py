"""Closed-loop test throughput: the model's tasks/min before and after (issue 14), and the expert.

    python bench/bench_eval.py                      # model: before vs after, 2 workers
    python bench/bench_eval.py --expert             # also the expert's 96 tasks, 1 vs 2 workers

Model: a random-init `cpu` checkpoint (AIT and rendering do not depend on the weights). A
random policy rarely ends an episode, so both kinds of episode are timed as episodes that
run to a fixed episode time: ``--park-s`` (15 s: parking length, an expert parks in about
14 s; 140 policy calls after the 1 s start hold) and ``--limit-s`` (30 s: the protocol's time
limit, 290 policy calls). Every figure is wall time of ``run_protocol`` with 2 workers,
worker start-up (spawn, torch import, model load and trace) included.

- before: the path the issue measured: the whole 400 x 300 cameras with depth and classes,
  drawn by pybullet's EGL renderer (``--renderer egl --camera-view full``);
- GL full: the same cameras with the GL renderer (``--camera-view full``);
- after: the default: GL, each camera's 256 x 256 centre crop only, RGB only.

The ratio is against "before" in the same run, so load from other jobs roughly cancels.
CPU time (this process and its reaped workers, all threads) per task is printed too, with
the rate two free cores would give (2 x 60 / CPU s per task): the machine is shared, and
wall-clock figures carry the other jobs' load.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

import torch

from trainer.training.config import MODEL_PRESETS
from trainer.evaluation.evaluate import EvalConfig, run_protocol
from trainer.training.model import build_model

PATHS = {"before": {"renderer": "egl", "view": "full"}, "GL full": {"view": "full"},
         "after": {}}


def random_cpu_checkpoint(folder: Path) -> Path:
    cfg = MODEL_PRESETS["cpu"]
    torch.manual_seed(0)
    model = build_model(cfg)
    path = folder / "random_cpu.pt"
    torch.save({"model": model.state_dict(), "model_config": cfg.to_dict(), "step": 0}, path)
    return path


def _cpu() -> float:
    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def rate(cfg: EvalConfig) -> dict:
    t, c = time.perf_counter(), _cpu()
    results = run_protocol(cfg)  # the pool's workers are joined when it returns
    wall, cpu = time.perf_counter() - t, _cpu() - c
    sim = sum(r["time_s"] for r in results)
    steps = sum(max(0, round((r["time_s"] - 1.0) * 10)) for r in results)  # policy calls
    return {"tpm": len(results) / wall * 60, "sim": sim / wall, "n": len(results),
            "wall": wall, "ms_step": wall * cfg.workers / max(steps, 1) * 1e3,
            "outcomes": sorted({r["outcome"] for r in results}),
            "cpu_task": cpu / len(results), "ms_step_cpu": cpu / max(steps, 1) * 1e3}


def load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--park-s", type=float, default=15.0)
    ap.add_argument("--limit-s", type=float, default=30.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--slots", default="2-3,3-9",
                    help="GL paths: these slots x --starts tasks")
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--before-slots", default="2-3,3-9",
                    help="the slow path: fewer tasks (1 start each)")
    ap.add_argument("--skip-gl-full", action="store_true")
    ap.add_argument("--expert", action="store_true", help="also the expert, 1 vs 2 workers")
    a = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}, torch {torch.__version__}; load {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = str(random_cpu_checkpoint(Path(tmp)))
        for kind, limit in (("parking length", a.park_s), ("time limit", a.limit_s)):
            base = None
            for name, opts in PATHS.items():
                if name == "GL full" and (a.skip_gl_full or kind == "time limit"):
                    continue
                slots = a.before_slots if name == "before" else a.slots
                starts = 1 if name == "before" else a.starts
                cfg = EvalConfig(checkpoint=ckpt, slots=tuple(slots.split(",")),
                                 starts=starts, time_limit_s=limit, workers=a.workers,
                                 **opts)
                r = rate(cfg)
                base = base or r["tpm"]
                print(f"model {kind:14s} ({limit:4.1f} s) {name:8s} workers={a.workers}: "
                      f"{r['tpm']:6.1f} tasks/min ({r['n']} tasks in {r['wall']:5.1f} s, "
                      f"{r['ms_step']:5.1f} ms per policy step per worker, "
                      f"{'/'.join(r['outcomes'])}) ratio vs before {r['tpm'] / base:5.2f}; "
                      f"CPU {r['cpu_task']:5.2f} s/task = {r['ms_step_cpu']:5.1f} ms/step, "
                      f"2 free cores: {120 / r['cpu_task']:5.1f} tasks/min; load {load()}")
                sys.stdout.flush()
    if a.expert:
        base = None
        for workers in (1, 2):
            r = rate(EvalConfig(driver="expert", workers=workers))
            base = base or r["tpm"]
            print(f"expert 96 tasks workers={workers}: {r['tpm']:7.1f} tasks/min "
                  f"({r['sim']:5.2f} simulated s per wall s) ratio vs 1 worker "
                  f"{r['tpm'] / base:.2f}")


if __name__ == "__main__":
    main()
