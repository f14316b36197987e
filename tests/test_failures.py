"""parking-eval's failures become the next collection's schedule, on fresh scene seeds."""

import subprocess
import sys

from scenarios.presets import load_custom_schedule
from scenarios.presets import test_protocol as protocol_schedule
from trainer.evaluation.failures import failed_tasks, failure_schedule, write_failure_schedule


def result(epoch, seed, slot, weather, start, outcome):
    return {"route_id": f"test-e{epoch}-s{seed:03d}-{slot}-w{weather}-{start}", "slot": slot,
            "start": start, "seed": seed, "outcome": outcome}


RESULTS = [result(0, 0, "2-1", 0, "far-left", "TR"),
           result(1, 0, "2-1", 0, "far-left", "CR"),  # the same task, another epoch
           result(0, 1, "2-3", 2, "near-right", "TSR"),
           result(0, 1, "2-3", 2, "middle-right", "NTSR"),
           result(0, 7, "3-9", 1, "far-right", "OR")]


def test_distinct_failed_tasks_in_order():
    assert failed_tasks(RESULTS) == [("2-1", "far-left", 0, 0, "TR"),
                                     ("2-3", "middle-right", 2, 1, "NTSR"),
                                     ("3-9", "far-right", 1, 7, "OR")]


def test_nothing_failed_means_no_schedule(tmp_path):
    ok = [r | {"outcome": "TSR"} for r in RESULTS]
    assert failure_schedule(ok) is None
    (tmp_path / "failures.toml").write_text("stale")
    assert write_failure_schedule(tmp_path, ok) is None
    assert not (tmp_path / "failures.toml").exists()


def test_the_schedule_loads_and_never_holds_a_test_scene(tmp_path):
    path = write_failure_schedule(tmp_path, RESULTS)
    sched = load_custom_schedule(path)
    got = [(r.target_slot, r.start, r.weather) for r in sched.routes]
    assert got == [("2-1", "far-left", 0), ("2-3", "middle-right", 2), ("3-9", "far-right", 1)]
    test_scenes = {(r.seed, r.target_slot) for r in protocol_schedule(epochs=4).routes}
    assert not {(r.seed, r.target_slot) for r in sched.routes} & test_scenes
    assert len({r.seed for r in sched.routes}) == 3 and all(r.split == "train"
                                                            for r in sched.routes)


def test_parking_collect_drives_the_failures(tmp_path):
    path = write_failure_schedule(tmp_path, RESULTS[:1])
    cmd = [sys.executable, "-m", "collector.cli", "--schedule", str(path)]
    p = subprocess.run(cmd + ["--list"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "2-1" in p.stdout, p.stderr
    p = subprocess.run(cmd + ["--driver", "auto", "--headless", "--no-tui", "--limit", "1",
                              "--image-size", "32x24", "--out", str(tmp_path / "data")],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "failures-s1000-2-1-w0-far-left: parked" in p.stdout
    assert (tmp_path / "data" / "failures" / "failures-s1000-2-1-w0-far-left.h5").exists()
