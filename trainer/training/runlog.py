"""What a training run keeps of itself: the ranks (:class:`Dist`), the checkpoints (written
atomically: the old file or the new, never half of one), the progress line, and the run's
log (metrics.csv, TensorBoard events, the best-k checkpoints, summary.json), for
trainer/training/train.py."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
import torch
import torch.distributed as dist

from scenarios.tools.cliutil import atomic_write
from trainer.training.config import ModelConfig, TrainConfig

LOSS_KEYS = ("loss", "control", "seg", "depth")  # what metrics.csv logs per step


# --------------------------------------------------------------------------------------
# distributed helpers
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup_dist(device_kind: str) -> Dist:
    if "WORLD_SIZE" not in os.environ or int(os.environ["WORLD_SIZE"]) <= 1:
        return Dist()
    backend = "nccl" if device_kind == "cuda" else "gloo"
    dist.init_process_group(backend)
    return Dist(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", 0)))


def all_mean(values: torch.Tensor, d: Dist) -> torch.Tensor:
    if d.world > 1:
        values = values.clone()
        dist.all_reduce(values)
        values /= d.world
    return values


def param_digest(model: torch.nn.Module) -> str:
    h = hashlib.sha256()
    for name, p in sorted(model.state_dict(keep_vars=True).items()):
        if isinstance(p, torch.nn.Parameter):
            h.update(name.encode())
            h.update(p.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------------------
# checkpoints
# --------------------------------------------------------------------------------------
def save_atomic(obj: dict, path: Path) -> None:
    """The checkpoint, or the old file: never a half-written one, never a temporary left
    (a full disk included: the error is raised, the temporary removed)."""
    import io

    buf = io.BytesIO()  # serialised in memory: a full disk is then an OSError (ENOSPC) of
    torch.save(obj, buf)  # the write, not torch's own cryptic writer error
    atomic_write(path, buf.getbuffer())


def checkpoint(model, opt, mcfg: ModelConfig, tcfg: TrainConfig, rcfg,
               step: int, epoch: int, best: list, val_loss: float | None) -> dict:
    return {"model": model.state_dict(), "optimizer": opt.state_dict(),
            "model_config": mcfg.to_dict(), "train_config": tcfg.to_dict(),
            "run_config": asdict(rcfg), "step": step, "epoch": epoch, "best": best,
            "val_loss": val_loss}


# --------------------------------------------------------------------------------------
# progress
# --------------------------------------------------------------------------------------
class Progress:
    """One-line bar with ETA on a terminal; a plain line every ``every`` steps otherwise."""

    def __init__(self, total_steps: int, start_step: int, every: int, stream=sys.stderr):
        self.total, self.start, self.every, self.stream = total_steps, start_step, every, stream
        self.t0 = time.perf_counter()
        self.tty = stream.isatty()

    def update(self, step: int, epoch: int, epochs: int, loss: float) -> None:
        done = step - self.start
        if not self.tty and step % self.every and step != self.total:
            return
        rate = done / max(1e-9, time.perf_counter() - self.t0)
        eta = (self.total - step) / rate if rate > 0 else float("inf")
        eta_s = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "?"
        frac = step / max(1, self.total)
        bar = "#" * int(24 * frac) + "." * (24 - int(24 * frac))
        line = (f"epoch {epoch + 1}/{epochs} [{bar}] step {step}/{self.total} "
                f"loss {loss:.4f} {rate:.2f} it/s eta {eta_s}")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


class RunLog:
    """Rank 0's console line, metrics.csv and TensorBoard; the other ranks' calls do nothing."""

    def __init__(self, out: Path, d: Dist, tcfg: TrainConfig, step: int, resumed: bool):
        self.out, self.d, self.tcfg, self.step0, self.resumed = out, d, tcfg, step, resumed
        self.writer = self.csv_file = self.rows = self.progress = None
        self.sums, self.count = torch.zeros(len(LOSS_KEYS)), 0

    def start(self, mcfg: ModelConfig, rcfg, data, device: torch.device) -> None:
        """``rcfg``: the run's TrainRunConfig, ``data``: its TrainData (train.py)."""
        d, tcfg, out, step = self.d, self.tcfg, self.out, self.step0
        steps_per_epoch = len(data.loader)
        if d.main:
            out.mkdir(parents=True, exist_ok=True)
            from torch.utils.tensorboard import SummaryWriter
            self.writer = SummaryWriter(str(out / "tb"), purge_step=step if step else None)
            new_csv = not (out / "metrics.csv").exists() or not self.resumed
            if not new_csv:  # drop rows a killed run logged after its last checkpoint
                _truncate_csv(out / "metrics.csv", step)
            self.csv_file = open(out / "metrics.csv", "w" if new_csv else "a", newline="")
            self.rows = csv.writer(self.csv_file)
            if new_csv:
                self.rows.writerow(["step", "epoch", "split", *LOSS_KEYS, "lr", "samples_per_s"])
            atomic_write(out / "config.json", json.dumps(
                {"model": mcfg.to_dict(), "train": tcfg.to_dict(), "run": asdict(rcfg),
                 "world_size": d.world}, indent=1))
            print(f"parking-train: {len(data.train_ds)} train / "
                  f"{len(data.val_ds) if data.val_ds else 0} val "
                  f"samples, {steps_per_epoch} steps/epoch x {tcfg.epochs} epochs, world "
                  f"{d.world}, device {device}", file=sys.stderr)
            self.progress = Progress(steps_per_epoch * tcfg.epochs, step, tcfg.log_every)

    def start_epoch(self) -> None:
        self.t_epoch, self.sums, self.count = time.perf_counter(), torch.zeros(len(LOSS_KEYS)), 0
        self.t_log, self.n_log = time.perf_counter(), 0

    def train_step(self, step: int, epoch: int, vals: torch.Tensor, lr: float,
                   samples: int) -> None:
        self.sums += vals
        self.count += 1
        self.n_log += samples
        if not self.d.main:
            return
        self.progress.update(step, epoch, self.tcfg.epochs, float(vals[0]))
        if step % self.tcfg.log_every == 0:
            sps = self.n_log / max(1e-9, time.perf_counter() - self.t_log)
            self.rows.writerow([step, epoch, "train", *[f"{float(v):.6f}" for v in vals],
                                f"{lr:.3e}", f"{sps:.1f}"])
            for k, v in zip(LOSS_KEYS, vals):
                self.writer.add_scalar(f"train/{k}", float(v), step)
            self.writer.add_scalar("train/lr", lr, step)
            self.writer.add_scalar("train/samples_per_s", sps, step)
            self.t_log, self.n_log = time.perf_counter(), 0

    def end_epoch(self, step: int, epoch: int, lr: float, val_loss: float | None) -> None:
        if not self.d.main:
            return
        train_mean = (self.sums / max(1, self.count)).tolist()
        sps = self.count * self.tcfg.batch_size * self.d.world / (time.perf_counter()
                                                                  - self.t_epoch)
        self.rows.writerow([step, epoch, "epoch_train", *[f"{v:.6f}" for v in train_mean],
                            f"{lr:.3e}", f"{sps:.1f}"])
        if val_loss is not None:
            self.rows.writerow([step, epoch, "val", f"{val_loss:.6f}", "", "", "", "", ""])
            self.writer.add_scalar("val/loss", val_loss, step)
        self.csv_file.flush()
        self.writer.flush()

    def close(self) -> None:
        if self.progress:
            self.progress.close()
        if self.writer:
            self.writer.close()
        if self.csv_file:
            self.csv_file.close()


def save_checkpoints(out: Path, model, opt, mcfg: ModelConfig, tcfg: TrainConfig,
                     rcfg, step: int, epoch: int, best: list,
                     val_loss: float | None) -> list:
    """RUN/last.pt after every epoch, and the best-k files; returns the new best list."""
    ck = checkpoint(model, opt, mcfg, tcfg, rcfg, step, epoch + 1, best, val_loss)
    if val_loss is not None and tcfg.keep_best:
        best = _update_best(out, ck, best, val_loss, epoch + 1, tcfg.keep_best)
        ck["best"] = best
    save_atomic(ck, out / "last.pt")
    return best


def write_summary(out: Path, model, step: int, tcfg: TrainConfig, val_loss: float | None,
                  d: Dist) -> dict:
    """The run's summary with every rank's parameter digest (RUN/summary.json on rank 0)."""
    summary = {"status": "finished", "step": step, "epochs": tcfg.epochs,
               "val_loss": val_loss, "world_size": d.world}
    digests = [param_digest(model)]
    if d.world > 1:
        digests = [None] * d.world
        dist.all_gather_object(digests, param_digest(model))
    summary["param_digests"] = digests
    if d.main:
        atomic_write(out / "summary.json", json.dumps(summary, indent=1))
    return summary


def _truncate_csv(path: Path, step: int) -> None:
    import io

    with open(path, newline="") as f:
        kept = [r for i, r in enumerate(csv.reader(f)) if i == 0 or (r and int(r[0]) <= step)]
    text = io.StringIO(newline="")
    csv.writer(text).writerows(kept)
    atomic_write(path, text.getvalue())  # the old rows or the kept ones, never fewer


def _update_best(out: Path, ck: dict, best: list, val: float, epoch: int, k: int) -> list:
    """Keep the k lowest validation losses as best-eEEE-<val>.pt files."""
    name = f"best-e{epoch:03d}-{val:.4f}.pt"
    best = sorted(best + [[val, name]])
    if name in [b[1] for b in best[:k]]:
        save_atomic({**ck, "best": best[:k]}, out / name)
    for _, old in best[k:]:
        (out / old).unlink(missing_ok=True)
    return best[:k]
