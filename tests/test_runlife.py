"""A run's life cycle, written once (scenarios/tools/runfolder.py): overwrite discards only its own
kind's files, resume takes the recorded settings, signals become 130 / 143 and the record's
state, a failed run's record says failed with its line. Real folders, real signals, the real
commands."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import time

import pytest
import torch
from reliability_helpers import SHIPPED, assert_one_line, run, snapshot
from scenarios.tools import runfolder

EXPERT = ("--driver", "expert", "--slots", "2-5", "--workers", "1")


def test_overwrite_discards_only_what_its_kind_wrote(tmp_path):
    out = tmp_path / "ev"
    out.mkdir()
    for name in ("summary.json", "report.md", "epoch_0.csv", "failures.toml"):
        (out / name).write_text("{}")
    (out / "tasks.jsonl").write_text('{"route_id": "x"}\n')
    (out / "notes.txt").write_text("mine")
    (out / "tb").mkdir()
    (out / "tb" / "keep").write_text("not a test's")
    keep = {k: v for k, v in snapshot(out).items() if k in ("notes.txt", "tb/keep")}
    assert runfolder.holds_results(out, "eval")
    gone = runfolder.discard(out, "eval")
    assert sorted(p.name for p in gone) == ["epoch_0.csv", "failures.toml", "report.md",
                                            "summary.json"]
    left = snapshot(out)
    assert {k: left[k] for k in keep} == keep and "tasks.jsonl" in left


def test_check_start_refuses_in_one_line(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "last.pt").write_bytes(b"x")
    with pytest.raises(runfolder.FolderKindError, match="holds a run already: add --resume"):
        runfolder.check_start(out, "train", resume=False, overwrite=False)
    with pytest.raises(runfolder.FolderKindError, match="--overwrite discards it: give one"):
        runfolder.check_start(out, "train", resume=True, overwrite=True)
    with pytest.raises(runfolder.FolderKindError, match="a training run"):
        runfolder.check_start(out, "eval", resume=False, overwrite=True)
    assert runfolder.check_start(out, "train", resume=True, overwrite=False) == "train"


def test_given_options_reads_abbreviations_and_equals():
    from scenarios.tools.cliutil import Parser

    ap = Parser(prog="x")
    ap.add_argument("--camera-view", dest="view")
    ap.add_argument("--starts", type=int)
    ap.add_argument("--out")
    assert runfolder.given_options(ap, ["--camera=full", "--out", "o"]) == {"view", "out"}
    assert runfolder.given_options(ap, ["--starts", "2"]) == {"starts"}


def test_resume_of_a_test_takes_the_recorded_settings(tmp_path):
    """Item 6: --resume without --camera-view (or --starts) keeps the recorded ones."""
    out = tmp_path / "ev"
    p = run("parking-eval", *EXPERT, "--starts", "2", "--camera-view", "full",
            "--max-tasks", "1", "--out", out, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    first = (out / "tasks.jsonl").read_bytes()
    p = run("parking-eval", *EXPERT, "--resume", "--out", out, timeout=300)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-3000:]
    assert "resuming: 1/2 tasks done" in p.stderr
    rec = json.loads((out / "run.json").read_text())
    assert rec["view"] == "full" and rec["starts"] == 2 and rec["status"] == "finished"
    assert (out / "tasks.jsonl").read_bytes().startswith(first)
    # a setting given on the command line is the user's: another one is refused, as before
    before = snapshot(out)
    p = run("parking-eval", *EXPERT, "--resume", "--camera-view", "agent", "--out", out)
    assert_one_line(p, 2, "holds a test with other settings (view)")
    assert snapshot(out) == before


def test_a_failed_test_records_failed_with_its_line(tmp_path):
    """A checkpoint that reads as data but whose weights do not fit its model fails in the
    worker: one line, exit 1, and run.json says failed with that line (not running)."""
    ck = torch.load(SHIPPED, map_location="cpu", weights_only=False)
    k = next(k for k, v in ck["model"].items() if k.endswith("weight") and v.ndim == 4)
    ck["model"][k] = ck["model"][k][:1]
    bad = tmp_path / "bad.pt"
    torch.save(ck, bad)
    out = tmp_path / "ev"
    p = run("parking-eval", "--checkpoint", bad, "--slots", "2-5", "--starts", "1",
            "--workers", "1", "--out", out, timeout=300)
    line = assert_one_line(p, 1, "evaluation failed: CheckpointError")
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "failed" and rec["error"] in line


def test_graceful_sigint_then_interrupted_and_the_handler_comes_back():
    calls = []
    old = signal.getsignal(signal.SIGINT)
    with pytest.raises(runfolder.Interrupted) as e:
        with runfolder.graceful_sigint(lambda signum: calls.append(signum)):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert calls == [signal.SIGINT]
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
    assert e.value.exit_code == 130 and signal.getsignal(signal.SIGINT) is old


def _sleep_forever(ready):
    ready.set()
    time.sleep(60)


def test_a_forked_child_dies_of_the_signal_and_the_parent_gets_interrupted():
    """A loader or render worker forked under the handlers dies of SIGTERM as it would have
    without them; the parent's SIGTERM is Interrupted (143), and its record is written."""
    ctx = multiprocessing.get_context("fork")
    with runfolder.signals():
        ready = ctx.Event()
        child = ctx.Process(target=_sleep_forever, args=(ready,))
        child.start()
        assert ready.wait(10)
        os.kill(child.pid, signal.SIGTERM)
        child.join(10)
        assert child.exitcode == -signal.SIGTERM
        states = []
        with pytest.raises(runfolder.Interrupted) as e:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
    assert e.value.exit_code == 143 and runfolder.caught() == signal.SIGTERM
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:  # the way out ignores what comes next: this test process gets its handlers back
        code = runfolder.interrupted(e.value, "prog", lambda s, **k: states.append((s, k)),
                                     "now")
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    assert code == 143 and states == [("interrupted", {"signal": "SIGTERM"})]


def test_the_recipe_is_a_checked_frozen_config(tmp_path):
    """parking-pipeline's options become a PipelineConfig: the aliases resolved, paths made
    absolute, the targets and the sensors chosen; a mistake is a UsageError (one line)."""
    import dataclasses

    from scenarios.tools.cliutil import UsageError
    from trainer.loop.pipeline import build_parser
    from trainer.loop.pipeline_config import PipelineConfig, make_config

    cfg = make_config(build_parser().parse_args(
        ["--scenario", "gen2b", "--out", str(tmp_path / "p"), "--stop-after", "train",
         "--noise", "low", "--eval-slots", "2-5"]))
    assert isinstance(cfg, PipelineConfig) and cfg.stop_after == "train-0"
    assert cfg.targets == "label" and cfg.sensors == "cpu" and cfg.extra == ()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.rounds = 2
    with pytest.raises(UsageError, match="--stop-after train-3: not a stage"):
        make_config(build_parser().parse_args(
            ["--scenario", "gen2b", "--out", str(tmp_path / "p"), "--stop-after", "train-3"]))


def test_the_collector_is_called_through_its_typed_api(capsys):
    from collector import cli, command

    assert cli.run is command.run and cli.CollectConfig is command.CollectConfig
    assert command.run(command.CollectConfig(scenario="gen2b", list_only=True)) == 0
    assert "352 routes" in capsys.readouterr().out


def test_train_resume_takes_the_recorded_targets_and_epochs(tmp_path):
    """parking-train --resume without --targets (or --epochs) goes on learning what the run
    learnt, for as many epochs as it was given: the checkpoint's run config, not today's
    defaults (command, the config's epochs)."""
    from synthroutes import make_dataset, write_tiny_config

    from trainer.training.checkpoint import load_data

    data = make_dataset(tmp_path / "data", n_train=1, n_val=1, n_frames=16, h=48, w=64)
    cfg = write_tiny_config(tmp_path)
    out = tmp_path / "run"
    p = run("parking-train", "--data", data, "--config", cfg, "--epochs", 1, "--targets",
            "label", "--out", out, "--cache-dir", tmp_path / "cache")
    assert p.returncode == 0, p.stderr[-2000:]
    p = run("parking-train", "--data", data, "--config", cfg, "--epochs", 2, "--out", out,
            "--resume", "--cache-dir", tmp_path / "cache")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-2000:]
    state = load_data(out / "last.pt")
    assert state["run_config"]["targets"] == "label" and state["epoch"] == 2
