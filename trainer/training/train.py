"""parking-train: train the E2E parking model on a folder of route files.

    parking-train --data data/gen2b --config cpu --threads 1 --out runs/cpu1
    parking-train --data data/gen2b --config paper --out runs/paper --weights effnet-b4.pth
    parking-train --data data/gen2b --out runs/cpu1 --resume        # continue exactly
    torchrun --nproc_per_node=4 -m trainer.training.train --data data/gen2b --config paper --out runs/p4

Batch and LR semantics: ``--batch-size`` is per process, so the effective batch is
batch-size x world size; the LR is used as given (no automatic scaling). The cosine
schedule runs over epochs x steps-per-epoch optimiser steps. Under torchrun each rank
reads its own shard of a per-epoch permutation; rank 0 alone writes checkpoints, the CSV,
TensorBoard events and the console.

Outputs in RUN/: last.pt, best-eEEE-<val>.pt (the best k by validation loss),
metrics.csv, tb/ (TensorBoard), summary.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import torch
import torch.distributed as dist
from torch.utils.data import DataLoader

from scenarios.tools import runfolder
from scenarios.tools.cliutil import Parser, UsageError, atomic_write
from scenarios.tools.runfolder import FolderKindError
from trainer.training.checkpoint import (RESUME_KEYS, CheckpointError, corrupt,
                                         load_checkpoint, load_weights)
from trainer.training.config import ModelConfig, TrainConfig, load_config
from trainer.training.config import get_lr as config_lr
from trainer.training.data import EpochSampler, RouteDataset, split_problems, split_routes
from trainer.training.model import build_model, compute_loss
from trainer.training.runlog import (LOSS_KEYS, Dist, RunLog, all_mean, save_checkpoints,
                                     setup_dist, write_summary)



class TrainingError(RuntimeError):
    """A failure to report as one line with exit code 1."""


@dataclass(frozen=True)
class TrainRunConfig:
    data: str
    out: str
    config: str = "cpu"
    weights: str | None = None
    resume: bool = False
    device: str = "auto"  # auto | cpu | cuda
    cache: bool = True  # read samples from the training cache (trainer/training/cache.py)
    cache_dir: str | None = None  # None = trainer.training.cache.default_cache_dir()
    targets: str | None = "command"  # learn the applied "command" or the expert's "label";
    #                           label training also reads the failed routes kept for their
    #                           labels; None: the resumed checkpoint's (a new run: command)
    skip_bad: bool = False  # train on without the route files that cannot be read


# --------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------
def to_device(batch: dict, device: torch.device) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def make_loader(ds, sampler, tcfg: TrainConfig, device: torch.device) -> DataLoader:
    return DataLoader(ds, batch_size=tcfg.batch_size, sampler=sampler,
                      num_workers=tcfg.workers, persistent_workers=tcfg.workers > 0,
                      pin_memory=device.type == "cuda", drop_last=False)


@torch.no_grad()
def validation_loss(model, loader, mcfg, device, d: Dist) -> float:
    """Mean loss per sample over the validation loader (all ranks together)."""
    model.eval()
    sums = torch.zeros(2, dtype=torch.float64)
    for batch in loader:
        batch = to_device(batch, device)
        loss = compute_loss(model(batch), batch, mcfg)["loss"]
        n = batch["images"].shape[0]
        sums += torch.tensor([float(loss) * n, n], dtype=torch.float64)
    if d.world > 1:
        dist.all_reduce(sums)
    model.train()
    return float(sums[0] / max(1.0, float(sums[1])))


def make_datasets(train_paths, val_paths, mcfg: ModelConfig, tcfg: TrainConfig,
                  rcfg: TrainRunConfig, d: Dist):
    """(train, val or None) datasets: from the training cache unless ``rcfg.cache`` is off.
    Under torchrun rank 0 builds missing cache entries while the others wait."""
    if not rcfg.cache:
        return (RouteDataset(train_paths, mcfg, train=True, seed=tcfg.seed,
                             targets=rcfg.targets, augment=tcfg.augment,
                             hold_keep=tcfg.hold_keep),
                RouteDataset(val_paths, mcfg, train=False, targets=rcfg.targets)
                if val_paths else None)
    from trainer.training.cache import CachedDataset

    log = sys.stderr if d.main else None
    if d.world > 1 and not d.main:
        dist.barrier()  # wait for rank 0's build
    try:
        train_ds = CachedDataset(train_paths, mcfg, True, tcfg.seed, rcfg.cache_dir, log,
                                 targets=rcfg.targets, augment=tcfg.augment,
                                 hold_keep=tcfg.hold_keep)
        val_ds = (CachedDataset(val_paths, mcfg, False, 0, rcfg.cache_dir, log,
                                targets=rcfg.targets)
                  if val_paths else None)
    except OSError as exc:
        raise TrainingError(f"training cache: {exc} (choose another --cache-dir, or "
                            "--no-cache)") from None
    if d.world > 1 and d.main:
        dist.barrier()
    return train_ds, val_ds


def train(rcfg: TrainRunConfig, mcfg: ModelConfig, tcfg: TrainConfig, d: Dist,
          record: dict | None = None) -> dict:
    """Train for ``tcfg.epochs`` epochs (from the checkpoint with ``rcfg.resume``).
    ``record`` (optional) is kept at the last checkpoint's step and epoch, for the
    ``interrupted`` summary that :func:`main` writes on a signal."""
    # --- setup: configs, device, data, model, optimiser (resumed), DDP, logging
    state, mcfg, tcfg = load_resume(rcfg, mcfg, tcfg)
    device = pick_device(rcfg.device, d)
    data = TrainData(rcfg, mcfg, tcfg, d)
    torch.manual_seed(tcfg.seed)
    model = build_model(mcfg, rcfg.weights if state is None else None).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    step, start_epoch, best = 0, 0, []
    if state is not None:
        try:
            model.load_state_dict(state["model"])
            opt.load_state_dict(state["optimizer"])
            step, start_epoch = int(state["step"]), int(state["epoch"])
            best = list(state["best"])
        except (RuntimeError, ValueError, TypeError, KeyError):
            raise corrupt(Path(rcfg.out) / "last.pt") from None
    if record is not None:
        record.update(step=step, epoch=start_epoch)
    net = wrap_ddp(model, device, d)
    data.make_loaders(tcfg, device)
    total = len(data.loader) * tcfg.epochs

    def get_lr(step: int) -> float:  # the cosine schedule over all optimiser steps
        return config_lr(step, total, tcfg)

    log = RunLog(Path(rcfg.out), d, tcfg, step, resumed=state is not None)
    log.start(mcfg, rcfg, data, device)
    val_loss = None
    try:
        for epoch in range(start_epoch, tcfg.epochs):
            data.sampler.set_epoch(epoch)
            torch.manual_seed(tcfg.seed * 7919 + epoch * 104729 + d.rank)  # dropout etc.
            net.train()
            log.start_epoch()
            for batch in data.loader:
                lr = get_lr(step)
                for g in opt.param_groups:
                    g["lr"] = lr
                batch = to_device(batch, device)
                losses = compute_loss(net(batch), batch, mcfg)
                opt.zero_grad(set_to_none=True)
                losses["loss"].backward()
                if tcfg.grad_clip:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), tcfg.grad_clip)
                opt.step()
                step += 1
                vals = all_mean(torch.stack([losses[k].detach().float().cpu()
                                             for k in LOSS_KEYS]), d)
                check_finite(vals, step, epoch)
                log.train_step(step, epoch, vals, lr, batch["images"].shape[0] * d.world)
            val_loss = (validation_loss(net, data.val_loader, mcfg, device, d)
                        if data.val_ds else None)
            log.end_epoch(step, epoch, get_lr(step), val_loss)
            if d.main:
                best = save_checkpoints(Path(rcfg.out), model, opt, mcfg, tcfg, rcfg, step,
                                        epoch, best, val_loss)
            if record is not None:
                record.update(step=step, epoch=epoch + 1)
        return write_summary(Path(rcfg.out), model, step, tcfg, val_loss, d)
    finally:
        log.close()
        data.train_ds.close()


# --------------------------------------------------------------------------------------
# the helpers of train(), in the order it calls them
# --------------------------------------------------------------------------------------
def load_resume(rcfg: TrainRunConfig, mcfg: ModelConfig, tcfg: TrainConfig):
    """(checkpoint state or None, model config, train config): a resumed run takes both
    configs from RUN/last.pt (only the number of epochs from the command line: ``tcfg.epochs``,
    which :func:`_check_run` sets to the checkpoint's own when --epochs is not given)."""
    if not rcfg.resume:
        return None, mcfg, tcfg
    ckpt_path = Path(rcfg.out) / "last.pt"
    if not ckpt_path.is_file():
        raise TrainingError(f"--resume: no checkpoint {ckpt_path}")
    state = load_checkpoint(ckpt_path, RESUME_KEYS)  # data only; CheckpointError otherwise
    mcfg = ModelConfig.from_dict(state["model_config"])  # the architecture comes from it
    try:
        tcfg = replace(TrainConfig(**state["train_config"]), epochs=tcfg.epochs)
    except (TypeError, ValueError):
        raise corrupt(ckpt_path) from None
    return state, mcfg, tcfg


def pick_device(kind: str, d: Dist) -> torch.device:
    use_cuda = kind == "cuda" or (kind == "auto" and torch.cuda.is_available())
    device = torch.device(f"cuda:{d.local_rank}" if use_cuda else "cpu")
    if use_cuda:
        torch.cuda.set_device(device)
    return device


class TrainData:
    """The training and validation datasets, this rank's samplers and their loaders."""

    def __init__(self, rcfg: TrainRunConfig, mcfg: ModelConfig, tcfg: TrainConfig,
                 d: Dist) -> None:
        root = rcfg.data
        bad: list = []
        train_paths, val_paths = split_routes(root, include_failed=rcfg.targets == "label",
                                              unreadable=bad)
        if bad:
            names = ", ".join(str(p) for p, _ in bad[:3]) + (", ..." if len(bad) > 3 else "")
            if not rcfg.skip_bad:
                raise TrainingError(
                    f"{len(bad)} route file(s) under {root} cannot be read ({names}): "
                    "delete them (parking-data delete), or train on without them with "
                    "--skip-bad")
            if d.main:
                print(f"parking-train: skipping {len(bad)} unreadable route file(s) "
                      f"(--skip-bad): {names}", file=sys.stderr)
        if not train_paths:
            raise TrainingError(f"no complete training routes under {root}")
        if not val_paths and d.main:
            warnings.warn(f"no validation routes under {root}: training on without "
                          "validation (no best-k checkpoints)", stacklevel=1)
        self.train_ds, self.val_ds = make_datasets(train_paths, val_paths, mcfg, tcfg, rcfg, d)
        if len(self.train_ds) == 0:
            raise TrainingError(f"routes under {root} are too short for a sample "
                                "(need more than 14 frames)")
        if d.main:  # the paper's split: 0 under parking-pipeline, which enforces it
            print(split_line(train_paths + val_paths), file=sys.stderr)
        self.sampler = EpochSampler(len(self.train_ds), True, tcfg.seed, d.rank, d.world)
        self.val_sampler = (EpochSampler(len(self.val_ds), False, 0, d.rank, d.world)
                            if self.val_ds else None)
        self.loader = self.val_loader = None

    def make_loaders(self, tcfg: TrainConfig, device: torch.device) -> None:
        self.loader = make_loader(self.train_ds, self.sampler, tcfg, device)
        if self.val_ds:
            self.val_loader = make_loader(self.val_ds, self.val_sampler,
                                          replace(tcfg, workers=min(tcfg.workers, 1)), device)


def split_line(paths) -> str:
    """One line: how many of the routes read target a test slot (or a held-out seed); 0
    under the paper's split, which parking-pipeline enforces (scenarios/tasks/split.py)."""
    from scenarios.tasks.split import name_some

    bad = split_problems(paths)
    line = (f"parking-train: {len(bad)} of {len(paths)} routes target test slots or held-out "
            "seeds")
    if bad:
        line += (": " + name_some([f"{p.stem} ({why})" for p, why in bad])
                 + " (the paper trains on the even slots only)")
    return line


def wrap_ddp(model, device: torch.device, d: Dist):
    """The module the loop calls: DistributedDataParallel under torchrun, else the model."""
    if d.world <= 1:
        return model
    return torch.nn.parallel.DistributedDataParallel(
        model, device_ids=[device.index] if device.type == "cuda" else None)


def check_finite(vals: torch.Tensor, step: int, epoch: int) -> None:
    if not torch.isfinite(vals).all():
        raise TrainingError(
            f"loss became {vals[0].item()} at step {step} (epoch {epoch + 1}); "
            "stopping. Lower --lr or check the data (run parking-data verify)")


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog="parking-train", description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog=__doc__.split("\n", 2)[2])
    ap.add_argument("--data", required=True, help="folder of route files (searched recursively)")
    ap.add_argument("--config", default="cpu", help="cpu, paper or a .toml file (default cpu)")
    ap.add_argument("--epochs", type=int, help="epochs (default from the config)")
    ap.add_argument("--out", default=None, help="run folder (default runs/<time>)")
    ap.add_argument("--resume", action="store_true", help="continue RUN/last.pt exactly")
    ap.add_argument("--overwrite", action="store_true",
                    help="start again in an --out that holds a run (its checkpoints, "
                         "metrics and summary are replaced)")
    ap.add_argument("--skip-bad", action="store_true",
                    help="train on without route files that cannot be read (default: stop)")
    ap.add_argument("--weights", help="local efficientnet-pytorch state dict for the trunk")
    ap.add_argument("--batch-size", type=int, help="per-process batch (default 16)")
    ap.add_argument("--lr", type=float, help="initial learning rate")
    ap.add_argument("--workers", type=int, help="loader worker processes per rank")
    ap.add_argument("--seed", type=int)
    ap.add_argument("--log-every", type=int)
    ap.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    ap.add_argument("--threads", type=int, help="torch intra-op threads per process (default: "
                    "torch's; 1 is fastest for the cpu preset on a shared 2-core machine)")
    ap.add_argument("--cache-dir", help="training cache folder (default "
                    "$XDG_CACHE_HOME/e2e-parking/train-cache, else ~/.cache/...)")
    ap.add_argument("--targets", choices=("command", "label"), default=None,
                    help="learn the applied commands (default) or the expert's labels "
                         "(label: also the failed routes kept for their labels); --resume "
                         "without it: what the run learnt")
    ap.add_argument("--no-cache", action="store_true",
                    help="read and preprocess the route files at every sample instead")
    return ap


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        print(f"parking-train: {exc}", file=sys.stderr)
        return 2
    over = {k: v for k, v in (("epochs", args.epochs), ("batch_size", args.batch_size),
                              ("lr", args.lr), ("workers", args.workers),
                              ("seed", args.seed), ("log_every", args.log_every))
            if v is not None}
    out = args.out or time.strftime("runs/%Y%m%d-%H%M%S")
    rcfg = TrainRunConfig(args.data, out, args.config, args.weights, args.resume, args.device,
                          not args.no_cache, args.cache_dir, args.targets, args.skip_bad)
    return run(rcfg, over, args.threads, overwrite=args.overwrite)


class _Refused(Exception):
    """A run that cannot start: its one line and its exit code."""

    def __init__(self, code: int, line: str) -> None:
        super().__init__(line)
        self.code = code


def _check_run(rcfg: TrainRunConfig, overrides: dict | None, threads: int | None,
               overwrite: bool) -> tuple[ModelConfig, TrainConfig, TrainRunConfig]:
    """The configs of a run, after every check that needs nothing written: the options
    (exit 2), the checkpoint and the weights read as data (exit 1); a resumed run's epochs
    and targets, when not given, are the checkpoint's. Raises _Refused."""
    try:
        mcfg, tcfg = load_config(rcfg.config)
        tcfg = replace(tcfg, **(overrides or {}))
    except (ValueError, TypeError) as exc:
        raise _Refused(2, str(exc)) from None
    if not Path(rcfg.data).is_dir():
        raise _Refused(2, f"--data {rcfg.data} is not a folder")
    if rcfg.weights and not Path(rcfg.weights).is_file():
        raise _Refused(2, f"--weights {rcfg.weights} does not exist")
    if threads is not None and threads < 1:
        raise _Refused(2, "--threads must be >= 1")
    if rcfg.device == "cuda" and not torch.cuda.is_available():
        raise _Refused(2, "--device cuda but no CUDA device is available")
    try:  # another kind's folder, --resume with --overwrite, a run neither continues
        runfolder.check_start(rcfg.out, "train", resume=rcfg.resume, overwrite=overwrite)
    except FolderKindError as exc:
        raise _Refused(2, str(exc)) from None
    try:  # the checkpoint and the weights are read (as data) before anything is written
        if rcfg.weights:
            load_weights(rcfg.weights)
        state, _, _ = load_resume(rcfg, mcfg, tcfg)
    except (TrainingError, CheckpointError) as exc:
        raise _Refused(1, str(exc)) from None
    if state is not None and "epochs" not in (overrides or {}):
        try:  # resume takes the epochs recorded in the checkpoint, not the config's default
            tcfg = replace(tcfg, epochs=int(state["train_config"]["epochs"]))
        except (KeyError, TypeError, ValueError):
            raise _Refused(1, str(corrupt(Path(rcfg.out) / "last.pt"))) from None
    if rcfg.targets is None:  # not given: a resumed run learns what it learnt
        recorded = state.get("run_config") if state is not None else None
        targets = recorded.get("targets") if isinstance(recorded, dict) else None
        rcfg = replace(rcfg, targets=targets if targets in ("command", "label") else "command")
    return mcfg, tcfg, rcfg


def _record(out: Path, record: dict, wall: float, d: Dist):
    """The summary of a run a signal stopped (rank 0 writes it)."""
    def write(status: str, **extra) -> None:
        atomic_write(out / "summary.json", json.dumps(
            {"status": status, **extra, "wall_s": wall, **record, "world_size": d.world},
            indent=1))
    return write


def _interrupted(exc: KeyboardInterrupt, out: Path, record: dict, wall: float, d: Dist,
                 restore) -> int:
    """One line, the summary marked ``interrupted``; the exit code 128 + signal."""
    exc = runfolder.as_interrupted(exc)
    line = (f"after {wall:.1f} s; the last checkpoint (epoch {record.get('epoch', 0)}) is "
            "kept: continue with --resume")
    if d.main:
        code = runfolder.interrupted(exc, "parking-train", _record(out, record, wall, d), line)
    else:  # rank 0 says it
        runfolder.ignore_signals()
        code = exc.exit_code
    outer = restore(exc.signum)
    if outer is not None:  # called in-process (parking-pipeline): its handler decides
        outer(exc.signum, None)
    return code


def run(rcfg: TrainRunConfig, overrides: dict | None = None, threads: int | None = None,
        overwrite: bool = False) -> int:
    """The command for a config built in Python (parking-pipeline's way in): ``overrides``
    replace fields of the named config's TrainConfig (epochs, lr, ...), ``threads`` sets
    torch's threads, ``overwrite`` starts again in an ``out`` that holds a run. A mistake
    or a failure is one line on stderr; returns the exit code."""
    try:
        mcfg, tcfg, rcfg = _check_run(rcfg, overrides, threads, overwrite)
    except _Refused as exc:
        print(f"parking-train: {exc}", file=sys.stderr)
        return exc.code
    if threads is not None:
        torch.set_num_threads(threads)
    out = rcfg.out
    d = setup_dist("cuda" if rcfg.device != "cpu" and torch.cuda.is_available() else "cpu")
    lock = None
    if d.main:  # one training per --out (rank 0 holds it for all ranks)
        from collector.dataset.lock import FolderLock, LockedError

        try:
            lock = FolderLock(out, "parking-train").acquire()
        except LockedError as exc:
            print(f"parking-train: {exc}", file=sys.stderr)
            return 1
    record: dict = {}
    t0 = time.perf_counter()
    restore = runfolder.catch_signals()
    try:
        if d.main:
            runfolder.mark(out, "train")
        if overwrite and d.main and runfolder.discard(out, "train"):
            print(f"parking-train: --overwrite: the earlier run's checkpoints, metrics and "
                  f"summary in {out} are discarded (nothing else there)", file=sys.stderr)
        summary = train(rcfg, mcfg, tcfg, d, record)
    except KeyboardInterrupt as exc:
        return _interrupted(exc, Path(out), record, round(time.perf_counter() - t0, 2), d,
                            restore)
    except (TrainingError, ValueError) as exc:  # the files there stay as they were
        print(f"parking-train: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a full disk, a folder gone: the old files stay as they were
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"parking-train: cannot write the run in {out}: {exc.strerror or exc}{where}; "
              "the files already there are as they were", file=sys.stderr)
        return 1
    finally:
        restore()
        if d.world > 1 and dist.is_initialized():
            dist.destroy_process_group()
        if lock is not None:
            lock.release()
    if d.main:
        print(f"parking-train: done, {summary['step']} steps, last checkpoint "
              f"{Path(out) / 'last.pt'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
