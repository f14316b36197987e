"""Trainer speed: loader samples/s (0 and 2 workers), train step time, inference time (AIT).

    python bench/bench_trainer.py [--threads 2] [--skip-paper] [--device cpu|cuda]

Data: synthetic complete routes at the world's camera size (4 x 300x400, lzf chunks,
written through collector.dataset.routefile). Baselines in the same run: the 0-worker loader for
the 2-worker one; the `cpu` config's step and AIT for the `paper` config's. Targets from
issue 7: `cpu` AIT <= 30 ms on this machine, loader >= 500 samples/s.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from synthroutes import extrinsics, intrinsics, make_route  # noqa: E402
from trainer.config import CPU, PAPER  # noqa: E402
from trainer.data import EpochSampler, RouteDataset  # noqa: E402
from trainer.model import build_model, compute_loss, count_parameters  # noqa: E402
from trainer.predict import Policy  # noqa: E402


def loader_rate(ds, workers: int, batch: int = 16, seconds: float = 8.0) -> float:
    sampler = EpochSampler(len(ds), True, 0)
    dl = DataLoader(ds, batch_size=batch, sampler=sampler, num_workers=workers,
                    persistent_workers=workers > 0)
    it = iter(dl)
    next(it)  # warm-up: worker start, file open
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        try:
            b = next(it)
        except StopIteration:
            sampler.set_epoch(sampler.epoch + 1)
            it = iter(dl)
            continue
        n += b["images"].shape[0]
    return n / (time.perf_counter() - t0)


def step_time(cfg, ds, batch: int, device, reps: int) -> float:
    model = build_model(cfg).to(device).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    samples = [ds[(i % len(ds), 0)] for i in range(batch)]
    b = {k: torch.stack([s[k] for s in samples]).to(device) for k in samples[0]}
    times = []
    for i in range(reps + 1):
        t0 = time.perf_counter()
        loss = compute_loss(model(b), b, cfg)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        if i:
            times.append(time.perf_counter() - t0)
    return float(np.median(times))


def ait(cfg, tmp: Path, device: str, reps: int) -> float:
    model = build_model(cfg)
    ck = tmp / f"{cfg.trunk}-{cfg.image_size}.pt"
    torch.save({"model": model.state_dict(), "model_config": cfg.to_dict(), "step": 0}, ck)
    pol = Policy(ck, device=device)
    rng = np.random.default_rng(0)
    obs = {"images": rng.integers(0, 255, (4, 300, 400, 3), dtype=np.uint8),
           "intrinsics": intrinsics(300, 400), "extrinsics": extrinsics(),
           "target_ego": np.array([4.0, -2.0, 1.57]), "ego_motion": np.array([3.0, 0.1, 0.0])}
    for _ in range(2):
        pol.predict(obs)
    pol.ait_s.clear()
    for _ in range(reps):
        pol.predict(obs)
    return float(np.median(pol.ait_s))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--skip-paper", action="store_true")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    print(f"torch {torch.__version__}, {args.threads} threads, device {device}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        paths = [make_route(tmp / f"r{i}.h5", n_frames=40, seed=i, h=300, w=400)
                 for i in range(2)]
        ds = RouteDataset(paths, CPU, train=True)
        r0 = loader_rate(ds, 0)
        r2 = loader_rate(ds, 2)
        print(f"loader cpu config: 0 workers {r0:.0f} samples/s, 2 workers {r2:.0f} samples/s "
              f"(x{r2 / r0:.2f}; target 500)")
        configs = [("cpu", CPU, 16)] + ([] if args.skip_paper else [("paper", PAPER, 2)])
        base_step = base_ait = None
        for name, cfg, batch in configs:
            dsc = ds if cfg is CPU else RouteDataset(paths, cfg, train=True)
            reps = 3 if name == "cpu" or device.type == "cuda" else 1
            st = step_time(cfg, dsc, batch, device, reps)
            a = ait(cfg, tmp, args.device, 10 if name == "cpu" else 3)
            per = st / batch
            base_step, base_ait = base_step or per, base_ait or a
            print(f"{name:5s}: {count_parameters(build_model(cfg)) / 1e6:.2f} M params, train "
                  f"step {st * 1000:.0f} ms at batch {batch} ({per * 1000:.0f} ms/sample, "
                  f"x{per / base_step:.1f} of cpu); AIT {a * 1000:.1f} ms "
                  f"(x{a / base_ait:.1f} of cpu{'; target 30 ms' if name == 'cpu' else ''})")


if __name__ == "__main__":
    main()
