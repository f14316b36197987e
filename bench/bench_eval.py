"""Closed-loop test throughput: tasks per minute with 1 and 2 workers, expert and cpu model.

    python bench/bench_eval.py [--slots 2-3,3-9,2-11,3-5] [--model-time-limit 6]

Expert: the whole 96-task protocol, full episodes (it parks in ~14 s of simulated time). Model: a random-init `cpu`
checkpoint (AIT and rendering do not depend on the weights); a random policy rarely ends an
episode, so its episodes are capped at ``--model-time-limit`` seconds of simulated time and
the figure is reported per simulated second too. Baseline = 1 worker, same run.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import torch

from trainer.config import MODEL_PRESETS
from trainer.evaluate import EvalConfig, run_protocol
from trainer.model import build_model


def random_cpu_checkpoint(folder: Path) -> Path:
    cfg = MODEL_PRESETS["cpu"]
    torch.manual_seed(0)
    model = build_model(cfg)
    path = folder / "random_cpu.pt"
    torch.save({"model": model.state_dict(), "model_config": cfg.to_dict(), "step": 0}, path)
    return path


def rate(cfg: EvalConfig) -> tuple[float, float, int]:
    t = time.perf_counter()
    results = run_protocol(cfg)
    wall = time.perf_counter() - t
    sim = sum(r["time_s"] for r in results)
    return len(results) / wall * 60, sim / wall, len(results)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--slots", default="2-3,3-9,2-11,3-5")
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--model-time-limit", type=float, default=6.0)
    a = ap.parse_args()
    slots = tuple(a.slots.split(","))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}, torch {torch.__version__}")
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = random_cpu_checkpoint(Path(tmp))
        # the expert: the whole protocol (96 tasks), so worker start-up is amortised
        for name, kw in (("expert", dict(driver="expert")),
                         ("cpu model", dict(checkpoint=str(ckpt), slots=slots, starts=a.starts,
                                            time_limit_s=a.model_time_limit))):
            base = None
            for workers in (1, 2):
                tpm, sim_rate, n = rate(EvalConfig(**kw, workers=workers))
                base = base or tpm
                print(f"{name:9s} workers={workers}: {tpm:7.1f} tasks/min "
                      f"({sim_rate:5.2f} simulated s per wall s, {n} tasks) "
                      f"ratio vs 1 worker {tpm / base:.2f}")
                sys.stdout.flush()


if __name__ == "__main__":
    main()
