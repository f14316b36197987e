"""parking-train end to end on synthetic route files: epoch, overfit, resume, DDP, errors."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from collector.dataset.checksum import seal
from trainer.training.predict import Policy
from trainer.training.train import main
from synthroutes import (extrinsics, intrinsics, make_dataset, make_route,
                         write_tiny_config)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def one_thread():
    """In-process training on one intra-op thread: on a shared 2-core box two threads
    contend with each other and with the loader (several times slower)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def rows(run: Path, split: str) -> list[dict]:
    with open(run / "metrics.csv") as f:
        return [r for r in csv.DictReader(f) if r["split"] == split]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("data"), n_train=2, n_val=1, n_frames=20,
                        h=60, w=80)


def test_one_epoch_writes_checkpoint_metrics_and_events(data, tmp_path, capsys):
    cfg = write_tiny_config(tmp_path)
    run = tmp_path / "run"
    rc = main(["--data", str(data), "--config", str(cfg), "--epochs", "1", "--out", str(run)])
    assert rc == 0
    assert "parking-train: 0 of 3 routes target test slots" in capsys.readouterr().err
    ck = torch.load(run / "last.pt", weights_only=False)
    assert {"model", "optimizer", "model_config", "train_config", "run_config", "step",
            "epoch"} <= ck.keys()
    assert ck["step"] == 3 and ck["epoch"] == 1  # 12 samples / batch 4
    assert ck["model_config"]["image_size"] == 64
    assert len(rows(run, "train")) == 3 and len(rows(run, "val")) == 1
    assert list(run.glob("best-e001-*.pt"))
    assert list((run / "tb").glob("events.out.tfevents.*"))
    pol = Policy(run / "last.pt")
    obs = {"images": np.zeros((4, 300, 400, 3), np.uint8), "intrinsics": intrinsics(300, 400),
           "extrinsics": extrinsics(), "target_ego": np.array([4.0, -2.0, 1.57]),
           "ego_motion": np.zeros(3)}
    cmds, bev = pol.predict(obs)
    assert cmds.shape == (4, 4) and bev.shape == (ck["model_config"]["bev_size"],) * 2 and bev.dtype == np.uint8
    assert ((cmds[:, 0] >= 0) & (cmds[:, 0] <= 1)).all() and pol.last_ait_s > 0


def test_overfitting_one_route_drives_loss_down_5x(tmp_path):
    d = tmp_path / "one"
    make_route(d / "r.h5", n_frames=20, h=60, w=80)  # 6 samples, one step an epoch
    cfg = write_tiny_config(tmp_path, model="target_jitter = 0\ndropout = 0.0\n")
    run = tmp_path / "run"
    with pytest.warns(UserWarning, match="no validation"):
        rc = main(["--data", str(d), "--config", str(cfg), "--epochs", "70", "--out", str(run),
                   "--lr", "2e-3", "--batch-size", "8"])
    assert rc == 0
    r = rows(run, "train")
    first, last = float(r[0]["loss"]), min(float(x["loss"]) for x in r[-5:])
    assert last * 5 <= first, (first, last)


def _train_cmd(data, cfg, run, epochs):
    return [sys.executable, "-m", "trainer.training.train", "--data", str(data), "--config", str(cfg),
            "--epochs", str(epochs), "--out", str(run)]


def test_resume_after_kill_matches_uninterrupted_run(data, tmp_path):
    cfg = write_tiny_config(tmp_path)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    full = tmp_path / "full"
    subprocess.run(_train_cmd(data, cfg, full, 4), check=True, env=env, cwd=ROOT,
                   capture_output=True, timeout=300)
    run = tmp_path / "killed"
    proc = subprocess.Popen(_train_cmd(data, cfg, run, 4), env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline:  # kill as soon as the first epoch's checkpoint is saved
        if (run / "last.pt").exists():
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    killed_at = torch.load(run / "last.pt", weights_only=False)["epoch"]
    assert killed_at < 4
    subprocess.run(_train_cmd(data, cfg, run, 4) + ["--resume"], check=True, env=env, cwd=ROOT,
                   capture_output=True, timeout=300)
    a = torch.load(full / "last.pt", weights_only=False)
    b = torch.load(run / "last.pt", weights_only=False)
    assert a["step"] == b["step"] == 12
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    steps = [int(r["step"]) for r in rows(run, "train")]
    assert steps == sorted(steps) == list(range(1, 13))  # no rows left over from the kill
    sa, sb = (json.loads((r / "summary.json").read_text()) for r in (full, run))
    assert sa["param_digests"] == sb["param_digests"]


def test_torchrun_two_ranks_gloo_identical_parameters(data, tmp_path):
    torchrun = shutil.which("torchrun")
    cmd = ([torchrun] if torchrun else [sys.executable, "-m", "torch.distributed.run"]) + [
        "--nproc_per_node=2", "--master_port=29731", "-m", "trainer.training.train", "--data", str(data),
        "--config", str(write_tiny_config(tmp_path)), "--epochs", "1", "--out",
        str(tmp_path / "ddp"), "--device", "cpu"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    p = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    s = json.loads((tmp_path / "ddp" / "summary.json").read_text())
    assert s["world_size"] == 2 and len(s["param_digests"]) == 2
    assert s["param_digests"][0] == s["param_digests"][1]
    assert s["step"] == 2  # 12 samples, 6 per rank, batch 4 -> 2 steps
    assert p.stderr.count("parking-train: done") == 1  # rank 0 alone reports and writes


def test_the_split_line_counts_routes_on_test_slots(tmp_path):
    """parking-train says in one line how many of its routes target test slots (the paper
    trains on the even ones only) or held-out seeds, naming the first few."""
    from trainer.training.train import split_line

    paths = [make_route(tmp_path / "a.h5", 16, seed=1, slot_id="2-3", h=24, w=32),
             make_route(tmp_path / "b.h5", 16, seed=2, slot_id="2-4", h=24, w=32),
             make_route(tmp_path / "c.h5", 16, seed=9001, slot_id="3-8", h=24, w=32)]
    line = split_line(paths)
    assert line.startswith("parking-train: 2 of 3 routes target test slots or held-out seeds")
    assert "a (test slot 2-3)" in line and "c (held-out seed 9001)" in line
    assert "\n" not in line


def test_nan_loss_stops_with_a_clear_message(tmp_path, capsys):
    d = tmp_path / "bad"
    p = make_route(d / "r.h5", n_frames=16, h=60, w=80)
    with h5py.File(p, "r+") as h5:  # written so (sealed), not damaged after: the cache reads it
        h5["frames/speed_kmh"][:] = float("inf")
        seal(h5)
    with pytest.warns(UserWarning):
        rc = main(["--data", str(d), "--config", str(write_tiny_config(tmp_path)), "--epochs",
                   "1", "--out", str(tmp_path / "run")])
    assert rc == 1
    err = capsys.readouterr().err
    assert "loss became nan" in err and "Traceback" not in err


@pytest.mark.parametrize("args, code, text", [
    (["--config", "nope"], 2, "unknown config"),
    (["--data", "/does/not/exist"], 2, "not a folder"),
    (["--weights", "/no/such.pth"], 2, "does not exist"),
    (["--threads", "0"], 2, "--threads must be >= 1"),
    (["--cache-dir", "/proc/no-cache-here"], 1, "training cache:"),
])
def test_usage_errors_are_one_line(data, tmp_path, capsys, args, code, text):
    argv = ["--data", str(data), "--out", str(tmp_path / "r"), "--epochs", "1"] + args
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert text in err and len(err.splitlines()) == 1


def test_empty_dataset_is_a_failure_not_a_traceback(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["--data", str(tmp_path / "empty"), "--out", str(tmp_path / "r")]) == 1
    assert "no complete training routes" in capsys.readouterr().err
