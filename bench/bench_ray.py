"""Closed-loop test throughput with ``--ray`` against the process pool, same run (issue 29).

    python bench/bench_ray.py                   # the expert's 96 tasks, 2 workers / 2 CPUs
    python bench/bench_ray.py --repeats 2       # pool, Ray, pool, Ray, ... (interleaved)
    python bench/bench_ray.py --checkpoint docs/runs/gen2b-gear/model.pt --slots 2-1 --starts 2

Three ways to run the same tasks, each timed as wall time of
:func:`trainer.evaluation.evaluate.run_protocol` (what ``parking-eval`` spends on tasks):

- pool (baseline): ``--workers N`` spawned worker processes, their start-up included;
- Ray, own instance: ``--ray`` alone: ``ray.init(num_cpus=N)`` and its shutdown included
  (what one ``parking-eval --ray`` costs on one machine);
- Ray, instance up: a Ray instance this process started beforehand (a cluster that is
  already running: ``--ray ADDRESS``); worker start-up included, the instance's not.

Each run's records are checked equal to the pool's (all fields but ait_s). The overhead is
``1 - tasks/min(Ray) / tasks/min(pool)``; the target is <= 15 %. On a shared machine the
order is interleaved so that load drifts hit both.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace

from trainer.evaluation.evaluate import EvalConfig, run_protocol


def _timed(cfg: EvalConfig) -> tuple[float, list[dict]]:
    t = time.perf_counter()
    results = run_protocol(cfg)
    return time.perf_counter() - t, results


def _key(results: list[dict]) -> list[str]:
    return [json.dumps({k: v for k, v in r.items() if k != "ait_s"}) for r in results]


def load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=2, help="pool workers = Ray CPUs")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--checkpoint", help="a model instead of the expert")
    ap.add_argument("--slots", help="comma-separated test slots (default: the 16)")
    ap.add_argument("--starts", type=int, default=6)
    a = ap.parse_args()
    import ray

    who = {"checkpoint": a.checkpoint} if a.checkpoint else {"driver": "expert"}
    base = EvalConfig(**who, workers=a.workers, starts=a.starts,
                      slots=tuple(a.slots.split(",")) if a.slots else None,
                      renderer="tiny" if a.checkpoint else "auto")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load {load()}")
    rows: dict[str, list[float]] = {"pool": [], "ray, own instance": [],
                                    "ray, instance up": []}
    n, ref = 0, None
    for rep in range(a.repeats):
        for name, rates in rows.items():
            if name == "ray, instance up":
                ray.init(num_cpus=a.workers, include_dashboard=False, log_to_driver=False,
                         object_store_memory=256 * 1024 * 1024)
            try:
                cfg = base if name == "pool" else replace(base, ray="local")
                wall, results = _timed(cfg)
            finally:
                if ray.is_initialized():
                    ray.shutdown()
            n = len(results)
            ref = ref or _key(results)
            assert _key(results) == ref, f"{name}: records differ from the pool's"
            rates.append(n / wall * 60)
            print(f"  run {rep + 1} {name:18s} {wall:7.1f} s  {n / wall * 60:7.1f} tasks/min  "
                  f"(load {load()})", flush=True)
    pool = sum(rows["pool"]) / len(rows["pool"])
    print(f"\n{n} tasks, {a.workers} workers / CPUs, records identical but ait_s\n")
    print("| backend | tasks/min | x pool | overhead |")
    print("|---|---|---|---|")
    for name, v in rows.items():
        tpm = sum(v) / len(v)
        print(f"| {name} | {tpm:.0f} | {tpm / pool:.2f} | {max(0.0, 1 - tpm / pool):.0%} |")


if __name__ == "__main__":
    main()
