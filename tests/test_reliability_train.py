"""parking-train under hostile and broken input, on an existing run, on signals and on a
full disk: one line, the right exit code, no traceback, nothing that was there changed."""

from __future__ import annotations

import json
import shutil
import signal
import time

import pytest

from reliability_helpers import (BAD_KINDS, CORRUPT, REFUSED, assert_one_line, fill, popen,
                                 problem_lines, run, small_tmpfs, snapshot, temporaries,
                                 write_bad, write_evil)
from synthroutes import make_dataset, make_route, write_tiny_config


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("data"), n_train=1, n_val=1, n_frames=16,
                        h=48, w=64)


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    return write_tiny_config(tmp_path_factory.mktemp("cfg"))


@pytest.fixture(scope="module")
def finished(data, cfg, tmp_path_factory):
    """A finished one-epoch run."""
    out = tmp_path_factory.mktemp("finished") / "run"
    p = run("parking-train", "--data", data, "--config", cfg, "--epochs", 1, "--out", out)
    assert p.returncode == 0, p.stderr[-2000:]
    return out


def train(data, cfg, out, *extra, epochs: int = 1):
    return run("parking-train", "--data", data, "--config", cfg, "--epochs", epochs,
               "--out", out, *extra)


def test_resume_from_a_checkpoint_that_would_run_code_is_refused(data, cfg, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    marker = tmp_path / "MARKER"
    write_evil(out / "last.pt", marker)
    before = snapshot(out)
    p = train(data, cfg, out, "--resume")
    assert_one_line(p, 1, REFUSED)
    assert not marker.exists() and snapshot(out) == before


def test_weights_that_would_run_code_are_refused(data, cfg, tmp_path):
    marker = tmp_path / "MARKER"
    evil = write_evil(tmp_path / "effnet.pth", marker)
    p = train(data, cfg, tmp_path / "run", "--weights", evil)
    assert_one_line(p, 1, REFUSED)
    assert not marker.exists() and not (tmp_path / "run").exists()


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_resume_from_a_broken_checkpoint_is_one_line(data, cfg, tmp_path, kind):
    out = tmp_path / "run"
    out.mkdir()
    write_bad(out / "last.pt", kind)
    before = snapshot(out)
    p = train(data, cfg, out, "--resume")
    assert_one_line(p, 1, f"{out / 'last.pt'} {CORRUPT}")
    assert snapshot(out) == before


@pytest.mark.slow
def test_an_existing_run_is_not_overwritten(data, cfg, finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    before = snapshot(out)
    p = train(data, cfg, out)
    assert_one_line(p, 2, "holds a run already: add --resume")
    assert snapshot(out) == before
    p = train(data, cfg, out, "--overwrite")  # the explicit way to start it again
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"


@pytest.mark.slow
def test_an_unreadable_route_stops_training_unless_skip_bad(cfg, tmp_path):
    data = tmp_path / "data"
    make_route(data / "good.h5", 16, seed=1, h=48, w=64)
    bad = data / "cut.h5"
    make_route(bad, 16, seed=2, h=48, w=64)
    bad.write_bytes(bad.read_bytes()[:3000])  # truncated
    p = train(data, cfg, tmp_path / "run")
    line = assert_one_line(p, 1, "1 route file(s)")
    assert str(bad) in line and "--skip-bad" in line
    assert not (tmp_path / "run" / "last.pt").exists()
    p = train(data, cfg, tmp_path / "run2", "--skip-bad")
    assert p.returncode == 0, p.stderr[-2000:]
    assert f"skipping 1 unreadable route file(s) (--skip-bad): {bad}" in p.stderr


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_training_with_an_interrupted_record(data, cfg, tmp_path, sig):
    out = tmp_path / "run"
    proc = popen("parking-train", "--data", data, "--config", cfg, "--epochs", 500,
                 "--out", out)
    deadline = time.time() + 240
    while time.time() < deadline and not (out / "last.pt").exists():
        time.sleep(0.05)
    assert (out / "last.pt").exists()
    t = time.time()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert time.time() - t < 10  # the process is gone (5 s asked of the workers; a loaded box)
    assert proc.returncode == 128 + sig and "Traceback" not in err, err[-2000:]
    lines = [ln for ln in problem_lines(err) if "interrupted" in ln]
    assert len(lines) == 1 and f"interrupted by {signal.Signals(sig).name}" in lines[0]
    rec = json.loads((out / "summary.json").read_text())
    assert rec["status"] == "interrupted" and rec["wall_s"] > 0 and rec["epoch"] >= 1
    p = train(data, cfg, out, "--resume", epochs=rec["epoch"] + 1)  # and it resumes
    assert p.returncode == 0, p.stderr[-2000:]


@pytest.mark.slow
def test_a_full_disk_under_out_is_one_line_and_leaves_no_temporary(data, cfg, tmp_path):
    with small_tmpfs(tmp_path / "disk", "2m") as disk:
        out = disk / "run"
        out.mkdir()
        fill(disk, 64 * 1024)  # room for the config and the CSV, not for a checkpoint
        p = train(data, cfg, out)
        line = assert_one_line(p, 1, "No space left on device")
        assert "checkpoint" in line or "cannot write" in line
        assert temporaries(out) == [] and not (out / "last.pt").exists()
