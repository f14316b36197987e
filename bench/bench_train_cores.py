"""A `cpu` training epoch on this machine's cores, by way of training: one thread (the
baseline), two threads, two processes (torch.distributed, gloo, one thread each: what
torchrun --nproc_per_node=2 runs), torch.compile, and the model's channels-last layout
against the plain one. All in one run, the same batch shape (16 samples at the `cpu`
model's view: 4 cameras x 48 x 48, BEV 50 x 50).

    python bench/bench_train_cores.py [--steps 30] [--samples 34086] [--skip-compile]

Prints samples/s, ms per sample and the epoch time of ``--samples`` samples (gen2b's 248
training routes: 34,086), each against the one-thread baseline. Random inputs of the real
shapes: a step's cost does not depend on the pixel values.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

from trainer.training import tokens as tk  # noqa: E402
from trainer.training.config import CPU  # noqa: E402
from trainer.training.model import build_model, compute_loss  # noqa: E402

BATCH = 16


def make_batch(cfg=CPU, b: int = BATCH, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    s, f, n = cfg.image_size, cfg.feature_size, cfg.bev_size
    k = torch.tensor([[s / 2, 0, s / 2], [0, s / 2, s / 2], [0, 0, 1]], dtype=torch.float32)
    seq = torch.randint(0, tk.N_VALUES, (b, tk.SEQ_LEN), generator=g)
    seq[:, 0], seq[:, -1] = tk.BOS, tk.EOS
    return {"images": torch.randn(b, 4, 3, s, s, generator=g),
            "intrinsics": k.expand(b, 4, 3, 3).contiguous(),
            "extrinsics": torch.eye(4).expand(b, 4, 4, 4).contiguous(),
            "target": torch.randn(b, 3, generator=g), "ego_motion": torch.randn(b, 3, generator=g),
            "depth": torch.randint(-1, cfg.n_depth, (b, 4, f, f), generator=g),
            "seg": torch.randint(0, cfg.seg_classes, (b, n, n), generator=g),
            "control_seq": seq}


def _steps(model, step_fn, batch, steps: int) -> float:
    """Seconds per step, the median of ``steps`` after two warm-up steps."""
    times = []
    for i in range(steps + 2):
        t0 = time.perf_counter()
        step_fn(batch)
        if i >= 2:
            times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def _trainer(model, cfg=CPU):
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)

    def step(b):
        loss = compute_loss(model(b), b, cfg)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    return step


def in_process(threads: int, steps: int, compile_: bool = False,
               channels_last: bool = True) -> float:
    """Samples/s of one process at ``threads``."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = build_model(CPU).train()
    if not channels_last:
        model.camera.to(memory_format=torch.contiguous_format)
        model.bev.to(memory_format=torch.contiguous_format)
    if compile_:
        model = torch.compile(model)
    return BATCH / _steps(model, _trainer(model), make_batch(), steps)


def _ddp_worker(rank: int, world: int, steps: int, port: int, q) -> None:
    import torch.distributed as dist
    from torch.nn.parallel import DistributedDataParallel as DDP

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world)
    torch.manual_seed(0)
    model = DDP(build_model(CPU).train())
    step = _trainer(model)
    s = _steps(model, step, make_batch(seed=rank), steps)
    dist.barrier()
    if rank == 0:
        q.put(world * BATCH / s)
    dist.destroy_process_group()


def two_processes(steps: int) -> float:
    """Aggregate samples/s of 2 gloo processes, one thread each, 16 samples each a step."""
    import torch.multiprocessing as mp

    ctx = mp.get_context("spawn")
    q = ctx.SimpleQueue()
    port = 29500 + os.getpid() % 1000
    procs = [ctx.Process(target=_ddp_worker, args=(r, 2, steps, port, q)) for r in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    return q.get()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--samples", type=int, default=34086)
    ap.add_argument("--skip-compile", action="store_true")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, torch {torch.__version__}; batch {BATCH}, "
          f"`cpu` config, {a.steps} steps each (median)")
    rows = [("1 thread (baseline)", in_process(1, a.steps))]
    rows.append(("2 threads", in_process(2, a.steps)))
    rows.append(("2 processes (gloo, 1 thread each)", two_processes(a.steps)))
    rows.append(("1 thread, no channels-last", in_process(1, a.steps, channels_last=False)))
    if not a.skip_compile:
        try:
            rows.append(("1 thread, torch.compile", in_process(1, a.steps, compile_=True)))
        except Exception as e:  # noqa: BLE001 - a compiler that cannot run here
            print(f"torch.compile: failed here ({type(e).__name__}: {str(e)[:120]})")
    base = rows[0][1]
    print(f"{'mode':36s} {'samples/s':>10s} {'ms/sample':>10s} {'epoch min':>10s} "
          f"{'x baseline':>10s}")
    for name, sps in rows:
        print(f"{name:36s} {sps:10.1f} {1000 / sps:10.2f} {a.samples / sps / 60:10.2f} "
              f"{sps / base:10.2f}")


if __name__ == "__main__":
    main()
