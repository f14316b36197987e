"""parking-eval and parking-collect --driver model under hostile and broken checkpoints,
on a folder that holds a test, on signals and on a full disk."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from reliability_helpers import (BAD_KINDS, CORRUPT, REFUSED, assert_one_line, fill, popen,
                                 problem_lines, run, small_tmpfs, snapshot, temporaries,
                                 write_bad, write_evil)

TASKS = ("--slots", "3-9", "--starts", "1", "--renderer", "tiny", "--time-limit", "20")


def test_a_checkpoint_that_would_run_code_is_refused(tmp_path):
    marker = tmp_path / "MARKER"
    evil = write_evil(tmp_path / "model.pt", marker)
    p = run("parking-eval", "--checkpoint", evil, "--out", tmp_path / "ev", *TASKS)
    assert_one_line(p, 1, REFUSED)
    assert not marker.exists() and not (tmp_path / "ev").exists()


def test_the_model_driver_refuses_it_too(tmp_path):
    marker = tmp_path / "MARKER"
    evil = write_evil(tmp_path / "model.pt", marker)
    p = run("parking-collect", "--scenario", "gen2b", "--driver", "model", "--checkpoint",
            evil, "--headless", "--no-tui", "--limit", "1", "--image-size", "32x24",
            "--out", tmp_path / "data")
    assert_one_line(p, 2 if p.returncode == 2 else 1, REFUSED)
    assert not marker.exists()
    assert not list((tmp_path / "data").rglob("*.h5")) if (tmp_path / "data").exists() else True


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_a_broken_checkpoint_is_one_line_before_anything_is_written(tmp_path, kind):
    bad = write_bad(tmp_path / "model.pt", kind)
    out = tmp_path / "ev"
    out.mkdir()
    (out / "tasks.jsonl").write_text("")  # a test killed before its first task
    (out / "run.json").write_text('{"driver": null}\n')
    before = snapshot(out)
    p = run("parking-eval", "--checkpoint", bad, "--out", out, *TASKS)
    assert_one_line(p, 1, f"{bad} {CORRUPT}")
    assert snapshot(out) == before


def _finished_test(out: Path) -> dict[str, bytes]:
    """A folder as a finished test leaves it (its bytes do not matter to the refusal)."""
    out.mkdir(parents=True)
    (out / "tasks.jsonl").write_text('{"route_id": "test-e0-s000-3-9", "outcome": "TSR"}\n')
    (out / "run.json").write_text('{"driver": "expert", "status": "finished"}\n')
    (out / "summary.json").write_text('{"TSR": 100.0}\n')
    (out / "report.md").write_text("# Closed-loop test\n")
    return snapshot(out)


def test_a_finished_test_is_not_overwritten(tmp_path):
    out = tmp_path / "ev"
    before = _finished_test(out)
    p = run("parking-eval", "--driver", "expert", "--out", out, *TASKS)
    assert_one_line(p, 2, "holds a test already: add --resume to continue it, --overwrite")
    assert snapshot(out) == before


@pytest.mark.slow
def test_overwrite_discards_the_old_test(tmp_path):
    out = tmp_path / "ev"
    _finished_test(out)
    p = run("parking-eval", "--driver", "expert", "--out", out, "--overwrite", *TASKS)
    assert p.returncode == 0, p.stderr[-2000:]
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "finished" and rec["driver"] == "expert" and rec["wall_s"] > 0
    assert json.loads((out / "summary.json").read_text())["run"]["tasks"] == 1


def _children(pid: int) -> set[int]:
    kids = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.add(int(d.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


SIGNAL_TEST = ("--driver", "expert", "--slots", "3-9,2-1", "--starts", "3", "--workers", "2",
               "--renderer", "tiny")


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The uninterrupted test that an interrupted and resumed one must equal."""
    out = tmp_path_factory.mktemp("whole") / "ev"
    p = run("parking-eval", *SIGNAL_TEST, "--out", out)
    assert p.returncode == 0, p.stderr[-2000:]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_test_its_workers_and_records_it(tmp_path, sig, whole):
    from test_eval_speed import _report

    out = tmp_path / "ev"
    proc = popen("parking-eval", *SIGNAL_TEST, "--out", out)
    log = out / "tasks.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline and not (log.exists() and log.stat().st_size > 0):
        time.sleep(0.1)
    workers = _children(proc.pid)
    assert workers, "the pool's workers"
    t = time.time()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    while time.time() - t < 5 and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), "workers still running 5 s after the signal"
    assert proc.returncode == 128 + sig and "Traceback" not in err, err[-3000:]
    lines = [ln for ln in problem_lines(err) if "interrupted" in ln]
    assert len(lines) == 1 and f"interrupted by {signal.Signals(sig).name}" in lines[0]
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "interrupted" and rec["wall_s"] > 0
    assert rec["signal"] == signal.Signals(sig).name
    assert log.read_text() and not (out / "summary.json").exists()
    p = run("parking-eval", *SIGNAL_TEST, "--out", out, "--resume")  # resumed: the same report
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads((out / "run.json").read_text())["status"] == "finished"
    assert _report(out) == _report(whole)


@pytest.mark.slow
def test_a_full_disk_under_out_is_one_line_and_leaves_no_temporary(tmp_path):
    with small_tmpfs(tmp_path / "disk", "1m") as disk:
        out = disk / "ev"
        out.mkdir()
        fill(disk, 6 * 1024)  # the run record fits, the task lines and reports do not
        p = run("parking-eval", "--driver", "expert", "--out", out, *TASKS)
        assert_one_line(p, 1, "No space left on device")
        assert temporaries(out) == [] and not (out / "summary.json").exists()
        os.unlink(disk / "filler")


def test_the_recipe_refuses_it_too(tmp_path):
    """A pipeline folder whose training stage left a checkpoint that would run code (a folder
    shared by someone else): the pipeline's test stage refuses it in one line."""
    marker = tmp_path / "MARKER"
    out = tmp_path / "pipe"
    (out / "run-0").mkdir(parents=True)
    write_evil(out / "run-0" / "last.pt", marker)
    recipe = {"scenario": "gen2b", "schedule": None, "config": "cpu", "rounds": 0,
              "dagger_mode": "finetune", "image_size": "400x300"}
    done = {"status": "done", "wall_s": 1.0, "runs": 1}
    (out / "pipeline.json").write_text(json.dumps(
        {"recipe": recipe, "stages": {"collect": done, "train-0": done}}))
    p = run("parking-pipeline", "--scenario", "gen2b", "--out", out, "--eval-slots", "3-9",
            "--eval-starts", "1", "--renderer", "tiny")
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert REFUSED in p.stderr, p.stderr
    assert not marker.exists()
