"""Takeover recording (issue 13): who drove each frame, the expert's label on every frame,
a virtual pad taking over from the expert and handing back, a model-driven route with
labels (a failed one kept), schema-1 files still read, and label training."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from collector.dataset.routefile import (DRIVER_CODES, TAKEOVER_END, TAKEOVER_START, RouteFile,
                                         list_routes)
from collector.dataset.schemacheck import validate_route_file
from collector.dataset.verify import verify_file as verify_path
from collector.pacing import PacingConfig
from collector.session import RouteEnd, RouteRules, RouteSession
from scenarios.core.goal import Outcome
from collector.status import Requests, StatusBoard
from controls.drivers import DriverConfig, DriverError, make_driver
from controls.expert.driver import ExpertDriver
from scenarios.tasks.custom import load_custom_schedule
from scenarios.core.scene import generate_scene
from collector_helpers import FAST_ARGS, write_schedule

# the pad brakes hard at 2 s (a takeover), lets go and presses X (hand back) at 3 s
TAKEOVER_SCRIPT = """name = "takeover"
[[step]]
t = 2.0
lefttrigger = 1.0
[[step]]
t = 3.0
lefttrigger = 0.0
tap = ["x"]
"""


def _session(tmp_path, driver, **rules):
    sched = load_custom_schedule(write_schedule(tmp_path))
    spec = sched.routes[0]
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather)
    meta = {"route_id": spec.route_id, "preset": "tiny", "split": "train", "driver": "auto"}
    return RouteSession(spec, scene, tmp_path / "r.h5", driver,
                        rules=RouteRules(time_limit_s=40, max_attempts=1, **rules),
                        loop=PacingConfig(30.0, paced=False), board=StatusBoard(),
                        requests=Requests(), meta=meta)


def test_expert_labels_equal_its_commands_on_its_own_route(tmp_path):
    res = _session(tmp_path, ExpertDriver()).run()
    assert res.end is RouteEnd.PARKED
    assert validate_route_file(res.path) == []
    with RouteFile(res.path) as rf:
        f = rf.load_frames()
    assert np.all(f["driver"] == DRIVER_CODES["expert"])
    assert not f["takeover"].any() and not f["takeover_event"].any()
    assert not np.isnan(f["label"]).any()
    assert np.array_equal(f["label"], f["command"])  # frame for frame, on the grid


def test_no_labels_records_nan(tmp_path):
    res = _session(tmp_path, ExpertDriver(), labels=False).run()
    with RouteFile(res.path) as rf:
        assert np.isnan(rf.load_frames()["label"]).all()
    assert validate_route_file(res.path) == []


def test_virtual_pad_takes_over_from_the_expert_and_hands_back(capsys, tmp_path):
    from collector.cli import main

    script = tmp_path / "pad.toml"
    script.write_text(TAKEOVER_SCRIPT)
    rc = main(["--schedule", str(write_schedule(tmp_path)), "--driver", "auto", "--takeover",
               "--takeover-device", "virtual", "--script", str(script), "--fast",
               "--limit", "1", "--render-workers", "0", "--out", str(tmp_path / "out"),
               *FAST_ARGS])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "1 takeover(s)" in out
    [path] = list_routes(tmp_path / "out" / "tiny")
    assert verify_path(path).ok
    with RouteFile(path) as rf:
        f = rf.load_frames()
        assert rf.attrs["driver"] == "auto+takeover" and rf.outcome == "TSR"
    human = f["driver"] == DRIVER_CODES["human"]
    expert = f["driver"] == DRIVER_CODES["expert"]
    assert human.sum() == 10 and expert.sum() == len(f["driver"]) - 10  # 1 s at 10 Hz
    assert np.array_equal(np.flatnonzero(human), np.arange(20, 30))  # 2 s .. 3 s
    assert np.array_equal(f["takeover"], human)
    starts = np.flatnonzero(f["takeover_event"] & TAKEOVER_START)
    ends = np.flatnonzero(f["takeover_event"] & TAKEOVER_END)
    assert starts.tolist() == [20] and ends.tolist() == [30]
    assert np.all(f["command"][human, 1] == 1.0)  # the pad's full brake was applied
    assert not np.isnan(f["label"]).any()
    # the expert wanted to drive on while the pad braked: the label is not the command
    assert np.any(f["label"][human, 0] > 0)
    # where the expert drives (label mode) the labelling expert agrees frame for frame
    assert np.array_equal(f["label"][expert], f["command"][expert])
    doc = json.loads((tmp_path / "out" / "tiny" / "manifest.json").read_text())
    assert doc["totals"]["failed"] == {}


def test_takeover_needs_a_driver_that_is_not_a_person():
    with pytest.raises(DriverError, match="not a person"):
        DriverConfig("keyboard", takeover="gamepad")
    with pytest.raises(DriverError, match="--checkpoint"):
        DriverConfig("auto", checkpoint="x.pt")
    d = make_driver(DriverConfig("auto", "forward_then_reverse", takeover="virtual"))
    assert d.driving == "expert" and d.base.label  # the expert re-plans after a hand-back


def test_schema_1_files_are_still_read(tmp_path):
    res = _session(tmp_path, ExpertDriver()).run()
    with h5py.File(res.path, "r+") as h5:  # make it a version-1 file
        for k in ("driver", "label", "takeover", "takeover_event"):
            del h5["frames"][k]
        h5.attrs["schema_version"] = 1
        del h5.attrs["outcome"]
    assert validate_route_file(res.path) == []
    assert list_routes(tmp_path, include_drive_only=True) == [res.path]
    with RouteFile(res.path) as rf:
        f = rf.load_frames()
        assert rf.version == 1 and rf.outcome == "TSR"
    assert np.all(f["driver"] == DRIVER_CODES["expert"]) and np.isnan(f["label"]).all()


@pytest.mark.slow
def test_model_route_with_labels_kept_when_it_fails_and_trained_on(capsys, tmp_path):
    """A tiny checkpoint drives (it never parks in 2.5 s): the failed route is kept with
    its labels, counted apart, verified, and read by label training only."""
    import torch

    from synthroutes import make_dataset, write_tiny_config
    from collector.cli import main
    from trainer.training.train import main as train_main

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = write_tiny_config(tmp_path)
        data = make_dataset(tmp_path / "syn", n_train=1, n_val=1, n_frames=20, h=60, w=80)
        run = tmp_path / "run"
        assert train_main(["--data", str(data), "--config", str(cfg), "--epochs", "1",
                           "--out", str(run), "--no-cache"]) == 0
        capsys.readouterr()
        out = tmp_path / "out"
        (tmp_path / "sched").mkdir()
        rc = main(["--schedule", str(write_schedule(tmp_path / "sched")), "--driver", "model",
                   "--checkpoint", str(run / "last.pt"), "--time-limit", "2.5", "--limit", "1",
                   "--render-workers", "0", "--out", str(out), *FAST_ARGS])
        o, err = capsys.readouterr()
        assert rc == 0, err
        assert "kept with its labels" in o and "1 failed route(s) kept" in o
        [path] = list_routes(out / "tiny")
        rep = verify_path(path)
        assert rep.ok, rep.problems
        with RouteFile(path) as rf:
            f = rf.load_frames()
            assert rf.failed and rf.outcome in ("CR", "TR") and rf.is_complete
            outcome = rf.outcome
        assert np.all(f["driver"] == DRIVER_CODES["model"]) and not f["takeover"].any()
        assert not np.isnan(f["label"]).any() and len(f["label"]) >= 20
        assert np.all(f["command"][:10] == 0)  # the closed-loop test's 1 s start hold
        doc = json.loads((out / "tiny" / "manifest.json").read_text())
        assert doc["totals"]["failed"] == {"train": 1}
        [entry] = doc["routes"].values()
        assert entry["outcome"] == outcome and entry["driver"] == "model"
        assert list_routes(out, include_failed=False) == []
        # command training skips failed routes; label training reads them
        assert train_main(["--data", str(out), "--config", str(cfg), "--epochs", "1",
                           "--out", str(tmp_path / "r2"), "--no-cache"]) != 0
        assert train_main(["--data", str(out), "--config", str(cfg), "--epochs", "1",
                           "--out", str(tmp_path / "r3"), "--no-cache",
                           "--targets", "label"]) == 0
    finally:
        torch.set_num_threads(threads)


def test_a_failed_drive_out_of_the_lot_is_kept_with_its_labels(tmp_path):
    """keep_failed keeps every failure verdict, not only CR / TR: a drive straight out of the
    lot (OR) is the kind of state DAgger needs the expert's labels for."""
    import os

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import pygame

    pygame.init()
    script = tmp_path / "ahead.toml"
    script.write_text('name = "ahead"\n[[step]]\nt = 0.0\nrighttrigger = 0.6\n')
    drv = make_driver(DriverConfig("virtual", str(script)))
    drv.connect()
    try:
        res = _session(tmp_path, drv, keep_failed=True).run()
    finally:
        drv.close()
    assert res.end is RouteEnd.KEPT_FAILED and res.failed_as is Outcome.OR
    assert validate_route_file(res.path) == []
    with RouteFile(res.path) as rf:
        assert rf.failed and rf.outcome == "OR"  # drive-only: the collection renders it
        f = rf.load_frames()
    assert not np.isnan(f["label"]).any()  # the expert labelled every frame
    assert list_routes(tmp_path, include_failed=False, include_drive_only=True) == []
