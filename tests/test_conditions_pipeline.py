"""Conditions through the pipeline: a TOML block names one, parking-collect records it (the
HDF5 attribute, the scene and task specs, the manifest), parking-data inspect counts routes
by it, --condition sets it for a whole run; an unknown name is one line and exit 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from collector_helpers import write_schedule

from collector.cli import main
from collector.dataset.inspect import inspect_dataset
from collector.dataset.routefile import RouteFile, list_routes
from scenarios.tasks.presets import ScheduleError, get_schedule
from scenarios.tasks.custom import parse_custom_schedule
from scenarios.tasks.taskspec import TaskSpec, with_condition

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

NIGHT_AND_NOON = """\
name = "dark"
[[block]]
slots = ["2-4"]
seeds = [1]
condition = "night"
train = ["near-left"]
[[block]]
slots = ["2-4"]
seeds = [1]
train = ["near-left"]
"""
ARGS = ["--driver", "expert", "--headless", "--no-tui", "--image-size", "48x36",
        "--render-workers", "0"]


def _gl_or_skip():
    from scenarios.render import gl

    if not gl.gl_available():
        pytest.skip(f"no GL context here: {gl.gl_error()}")


def test_a_block_with_a_condition_is_collected_and_recorded(capsys, tmp_path):
    _gl_or_skip()
    sched = write_schedule(tmp_path, NIGHT_AND_NOON, "dark.toml")
    rc = main(["--schedule", str(sched), "--out", str(tmp_path / "out"), "--renderer", "gl",
               *ARGS])
    out, err = capsys.readouterr()
    assert rc == 0, err
    folder = tmp_path / "out" / "dark"
    files = {p.stem: p for p in list_routes(folder)}
    night_id, noon_id = "dark-s001-2-4-w0-night-near-left", "dark-s001-2-4-w0-near-left"
    assert set(files) == {night_id, noon_id}
    luma = {}
    for rid, want in ((night_id, "night"), (noon_id, "noon")):
        with RouteFile(files[rid]) as rf:
            assert rf.condition == want
            assert rf.attrs["condition"] == want
            assert rf.route_spec.get("condition", "noon") == want
            assert rf.scene_spec.get("condition", "noon") == want
            assert rf.route_spec["start_pose"] == RouteFile(files[noon_id]).route_spec[
                "start_pose"]  # one pose under every condition
            front = rf.camera("front")
            luma[want] = float(front.rgb[: rf.n_frames].mean())
            if want == "night":
                classes_night, depth_night = front.classes[0], front.depth[0]
            else:
                assert np.array_equal(front.classes[0], classes_night)
                assert np.array_equal(front.depth[0], depth_night)
    assert luma["night"] < 0.6 * luma["noon"], luma
    m = json.loads((folder / "manifest.json").read_text())
    assert m["routes"][night_id]["condition"] == "night"
    assert "condition" not in m["routes"][noon_id]  # noon entries read as before
    s = inspect_dataset(folder)
    assert s["conditions"] == {"night": 1, "noon": 1}
    assert "night" in out  # the progress line names it


def test_condition_for_a_whole_run_and_unknown_names(capsys, tmp_path):
    sched = write_schedule(tmp_path, NIGHT_AND_NOON, "dark.toml")
    rc = main(["--schedule", str(sched), "--out", str(tmp_path / "out"), "--renderer", "tiny",
               "--condition", "rain", "--list", "--json"])
    out, _ = capsys.readouterr()
    assert rc == 0
    ids = [r["route_id"] for r in json.loads(out)["routes"]]
    # both blocks now ask for the same route: it is driven once
    assert ids == ["dark-s001-2-4-w0-rain-near-left"]
    for argv in (["--schedule", str(sched), "--condition", "sunset"],):
        rc = main([*argv, "--out", str(tmp_path / "o"), *ARGS])
        _, err = capsys.readouterr()
        assert rc == 2 and err.count("\n") == 1
        assert "unknown condition 'sunset'" in err and "noon, dusk, night, overcast" in err
    bad = NIGHT_AND_NOON.replace('condition = "night"', 'condition = "dawn"')
    with pytest.raises(ScheduleError) as e:
        parse_custom_schedule(__import__("tomllib").loads(bad), where="dark.toml")
    assert "block[0].condition" in str(e.value) and "\n" not in str(e.value)
    for prog in ("scenarios.cli", "trainer.evaluation.evaluate"):
        argv = ["--seed", "3", "--slot", "3-9"] if prog == "scenarios.cli" else \
            ["--driver", "expert"]
        p = subprocess.run([sys.executable, "-m", prog, *argv, "--condition", "sunset",
                            "--out", str(tmp_path / "x")], capture_output=True, text=True,
                           timeout=120, check=False)
        assert p.returncode == 2, (prog, p.stderr)
        lines = [ln for ln in p.stderr.splitlines() if "pybullet build" not in ln]
        assert len(lines) == 1 and "known conditions are noon, dusk" in lines[0], p.stderr


def test_routes_under_a_condition_keep_their_scene_and_pose():
    noon = get_schedule("gen2b")
    spread = get_schedule("gen2b-conditions")
    assert len(spread) == len(noon)
    by_id = {r.route_id: r for r in noon}
    counts = {}
    for r in spread:
        counts[r.condition] = counts.get(r.condition, 0) + 1
        base = with_condition(r, "noon")
        assert base.route_id in by_id and by_id[base.route_id].start_pose == r.start_pose
        assert TaskSpec.from_json(r.to_json()) == r
    assert set(counts) == {"noon", "dusk", "night", "overcast", "rain"}
    assert min(counts.values()) >= 50
    assert "condition" not in noon.routes[0].to_dict()  # noon routes serialise as before
    t = get_schedule("test", condition="fog")
    assert t.routes[0].route_id == "test-e0-s000-2-1-w0-fog-far-left"
    assert t.routes[0].start_pose == get_schedule("test").routes[0].start_pose


def test_a_failed_night_test_gives_a_night_failure_schedule():
    from trainer.evaluation.failures import failure_schedule

    results = [{"route_id": "test-e0-s000-2-3-w0-night-far-left", "outcome": "TR",
                "slot": "2-3", "start": "far-left", "seed": 1}]
    text = failure_schedule(results)
    sched = parse_custom_schedule(__import__("tomllib").loads(text), where="failures.toml")
    assert sched.routes and {r.condition for r in sched.routes} == {"night"}
