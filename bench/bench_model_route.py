"""A model-driven labelled route against the same task in the closed-loop test (issue 24).

    python bench/bench_model_route.py                 # the shipped checkpoint, one task
    python bench/bench_model_route.py --threads 0     # torch's default threads (before)

Both sides drive the first task of the paper's test (slot 2-1, scene seed 0, the first
start, weather 0) with ``docs/runs/gen2b-gear/model.pt``, each as a fresh process, so each
figure includes the process start, the torch import, the model load and its trace:

- **collect**: ``parking-collect --scenario test --limit 1 --driver model`` with labels on
  (the labelling expert at every frame), the test's 30 s time limit, sensors rendered
  inline after the route (``--render-workers 0``), into a temporary folder;
- **eval**: ``parking-eval --slots 2-1 --starts 1 --workers 1`` (its one task).

CPU seconds (the child and its reaped children, all threads) are printed beside the wall
time: on a shared machine they carry less of the other jobs' load.
The collector drives at most the same 30 s under the same start hold and stall boost, and a
failed route is kept for its labels, so both sides drive the same episode. The ratio
collect / eval is printed (issue 24's target: <= 2). ``--threads`` sets
``PARKING_TORCH_THREADS`` for both children (default: unset, one thread). Wall times
carry the load of whatever else runs on the machine; the load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT = ROOT / "docs" / "runs" / "gen2b-gear" / "model.pt"


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(cmd: list[str], env: dict) -> tuple[float, float, str]:
    """(wall s, CPU s of the child and its reaped children, output)."""
    t0, c0 = time.perf_counter(), _children_cpu()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if p.returncode != 0:
        sys.exit(f"{cmd[0]} failed ({p.returncode}): {(p.stderr or p.stdout).strip()[-400:]}")
    return wall, cpu, p.stdout + p.stderr


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=str(CHECKPOINT))
    ap.add_argument("--threads", help="PARKING_TORCH_THREADS for both (default: unset = 1)")
    ap.add_argument("--renderer", default="auto", choices=("auto", "gl", "egl", "tiny"))
    ap.add_argument("--sensors", default="full",
                    help="the collected route's sensor profile: full (400 x 300) or the "
                         "model's view (cpu, paper, view...); issue 35's target: <= 1.5x "
                         "at the model's view")
    args = ap.parse_args(argv)
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", str(ROOT))
    for k in ("EGL_PLATFORM", "SDL_VIDEODRIVER", "SDL_AUDIODRIVER"):
        env.setdefault(k, {"EGL_PLATFORM": "surfaceless"}.get(k, "dummy"))
    env.pop("OMP_NUM_THREADS", None)  # the driver's own setting is what is measured
    if args.threads is not None:
        env["PARKING_TORCH_THREADS"] = args.threads
    else:
        env.pop("PARKING_TORCH_THREADS", None)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        from scenarios.tasks.presets import get_schedule

        first = get_schedule("test").routes[0]
        one = get_schedule("test", slots=(first.target_slot,), starts=1).routes[0]
        assert (first.seed, first.start) == (one.seed, one.start), "not the same task"
        slot = first.target_slot
        collect = [sys.executable, "-m", "collector.cli", "--scenario", "test", "--limit", "1",
                   "--driver", "model", "--checkpoint", args.checkpoint,
                   "--headless", "--no-tui", "--out", str(tmp / "data"),
                   "--time-limit", "30", "--max-attempts", "1", "--render-workers", "0",
                   "--renderer", args.renderer, "--sensors", args.sensors]
        c_wall, c_cpu, c_out = _run(collect, env)
        evaluate = [sys.executable, "-m", "trainer.evaluation.evaluate", "--checkpoint",
                    args.checkpoint, "--slots", slot, "--starts", "1", "--workers", "1",
                    "--out", str(tmp / "eval"), "--renderer", args.renderer]
        e_wall, e_cpu, e_out = _run(evaluate, env)
        tasks = [json.loads(line) for line in
                 (tmp / "eval" / "tasks.jsonl").read_text().splitlines() if line.strip()]
        files = sorted((tmp / "data").rglob("*.h5"))
        frames = outcome = ""
        if files:
            import h5py

            with h5py.File(files[0], "r") as h5:
                frames, outcome = int(h5.attrs["n_frames"]), str(h5.attrs.get("outcome", ""))
    load1 = os.getloadavg()
    t = tasks[0] if tasks else {}
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, load average "
          f"{load0[0]:.2f} before, {load1[0]:.2f} after; PARKING_TORCH_THREADS="
          f"{args.threads if args.threads is not None else '(unset: 1)'}")
    print(f"task: slot {slot}, seed {first.seed}, start {first.start}; eval outcome "
          f"{t.get('outcome', '?')} after {t.get('time_s', float('nan')):.1f} s, AIT "
          f"{1e3 * t.get('ait_s', float('nan')):.1f} ms")
    m = re.search(r"sensors rendered \((\d+) frames, ([\d.]+) frames/s\)", c_out)
    render_s = int(m.group(1)) / float(m.group(2)) if m and float(m.group(2)) > 0 else math.nan
    print(f"collect (labels on, inline render, sensors {args.sensors}): {c_wall:6.1f} s wall, {c_cpu:6.1f} s CPU, "
          f"route {outcome or 'TSR'}, {frames} frames; of the wall, the sensors' render "
          f"{render_s:.1f} s")
    print(f"eval (one task, 1 worker):          {e_wall:6.1f} s wall, {e_cpu:6.1f} s CPU")
    print(f"ratio collect / eval: {c_wall / e_wall:.2f}x wall, {c_cpu / e_cpu:.2f}x CPU "
          "(target <= 2x full size, <= 1.5x at the model's view)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
