"""Labels beside the drive loop (collector/labels.py): the worker process labels a route
frame for frame as the labeller inside the loop does, for a person's keys (a parallel park:
the labels re-plan), a model and the noisy expert; a route is finalised with all of them."""
import tomllib

import numpy as np
import pytest

from collector.dataset.routefile import RouteFile
from collector.dataset.verify import validate_route_file
from collector.labels import BesideLabels, InlineLabels
from collector.pacing import PacingConfig
from collector.session import RouteEnd, RouteRules, RouteSession
from collector.status import Requests, StatusBoard
from controls.expert import ExpertDriver
from controls.noise import NoiseSpec, NoisyDriver
from scenarios.tasks.custom import load_custom_schedule, parse_custom_schedule
from scenarios.core.scene import generate_scene
from tests.collector_helpers import write_schedule
from tests.keytimeline import PARALLEL_PARK, PARALLEL_PARK_SCHEDULE, _Timed
from tests.test_noise import ONE_ROUTE


def _labels(tmp_path, spec, make_driver, beside: bool, name: str, **rules):
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather)
    meta = {"route_id": spec.route_id, "preset": "t", "split": "train", "driver": "auto"}
    board = StatusBoard()
    pending = []
    session = RouteSession(spec, scene, tmp_path / f"{name}.h5", make_driver(),
                           rules=RouteRules(max_attempts=1, labels_beside=beside, **rules),
                           loop=PacingConfig(30.0, paced=False), board=board,
                           requests=Requests(), meta=meta,
                           on_frame=lambda f: pending.append(board.get().route.labels_pending))
    res = session.run()
    assert res.path is not None, res.reasons
    assert isinstance(session.labels, BesideLabels if beside else InlineLabels)
    assert validate_route_file(res.path) == []
    with RouteFile(res.path) as rf:
        return res, rf.load_frames()["label"], pending


def _same_labels(tmp_path, spec, make_driver, **rules):
    res_in, inside, _ = _labels(tmp_path, spec, make_driver, False, "inside", **rules)
    res_by, beside, pending = _labels(tmp_path, spec, make_driver, True, "beside", **rules)
    assert res_by.end is res_in.end and res_by.n_frames == res_in.n_frames
    assert not np.isnan(inside).any() and not np.isnan(beside).any()
    assert np.array_equal(inside, beside)  # frame for frame
    return res_in, inside, pending


@pytest.mark.slow  # about 60 s: the labels re-plan the parallel bay, twice
def test_keyboard_parallel_park_labels_beside_the_loop_equal_the_loops(tmp_path):
    import pygame

    pygame.display.init()  # the keyboard's event types live in the video subsystem
    spec = parse_custom_schedule(tomllib.loads(PARALLEL_PARK_SCHEDULE)).routes[0]

    def keys():
        d = _Timed(PARALLEL_PARK)
        d.inner.device.connect()
        return d

    res, labels, pending = _same_labels(tmp_path, spec, keys, time_limit_s=40)
    assert res.end is RouteEnd.PARKED
    assert max(pending) > 0  # the flat-out loop ran ahead of its labels (re-plans)
    assert (labels[:, 3] > 0.5).any()  # the labels are the expert's, not a constant


def test_noisy_expert_labels_beside_the_loop_equal_the_loops(tmp_path):
    spec = load_custom_schedule(write_schedule(tmp_path, ONE_ROUTE)).routes[0]
    _same_labels(tmp_path, spec,
                 lambda: NoisyDriver(ExpertDriver(label=True), NoiseSpec.parse("medium")),
                 time_limit_s=60)


@pytest.mark.slow
def test_model_route_labels_beside_the_loop_equal_the_loops(tmp_path):
    from pathlib import Path

    from controls.drivers import DriverConfig, make_driver

    ckpt = Path(__file__).resolve().parents[1] / "docs" / "runs" / "gen2b-gear" / "model.pt"
    spec = load_custom_schedule(write_schedule(tmp_path, ONE_ROUTE)).routes[0]
    _same_labels(tmp_path, spec, lambda: make_driver(DriverConfig("model", checkpoint=str(ckpt))),
                 time_limit_s=30, keep_failed=True)


def test_window_and_dashboard_count_the_frames_still_to_label():
    import pygame

    from collector.dashboard import route_text
    from collector.status import RouteStatus, Status
    from collector.window import DriverWindow
    from scenarios.core import lot
    from scenarios.sim.world import ParkingWorld

    def status(n):
        return Status(route=RouteStatus(route_id="r", target_slot="2-10", labels_pending=n))

    assert "labels: 37 frames to label" in route_text(status(37))
    assert "to label" not in route_text(status(0))
    with ParkingWorld(generate_scene(4, "2-10", 0), renderer="tiny") as world:
        world.reset(lot.start_pose("2-10", -4.8))
        with DriverWindow(size=(1280, 720), view="chase") as win:
            x, y, w, h = win.layout.hud
            shots = []
            for n in (0, 37):
                win.draw(world, status(n))
                shots.append(pygame.surfarray.array3d(win.screen)[x:x + 280, y + h - 28:y + h])
            assert (shots[0] != shots[1]).any()  # the HUD's count
