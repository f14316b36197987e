"""Sensors at the model's view (scenarios/render/profiles.py, issue 35), at a tiny size.

- a model-view render equals the crop + resize of a full render within the documented
  tolerance (docs/collecting.md, "Sensors at the model's view");
- the training cache reads a model-view route as it is (no second crop) and trains the
  config it was recorded for, and refuses a config that crops another field of view;
- a drive-only route rendered later gives the same sensors as one rendered at once;
- ``parking-collect --sensors`` records the profile; a bad name is one line, exit 2.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from collector.dataset.rerender import render_route
from collector.dataset.routefile import CAMERA_NAMES
from collector.dataset.schemacheck import validate_route_file
from scenarios.render.profiles import (FULL, PROFILES, ProfileError, get_profile, model_view,
                                profile_of, reduce_bev)
from trainer.training.config import CPU, MODEL_PRESETS, ModelConfig
from trainer.training.observation import (bev_target, depth_bins, resize_images,
                                          view_profile)

# a tiny model: crops the centre 120 px of the full rig, feeds 24 px, BEV 50 x 0.4 m
TINY = dataclasses.replace(CPU, image_crop=120, image_size=24)
TINY_VIEW = model_view(120, 24, 50, 0.4, supersample=2)
MAD_LIMIT = 6.0  # mean |difference| in 0..255 levels, over the four cameras
DEPTH_BIN_WITHIN_ONE = 0.95  # share of depth-cell labels within one bin (cpu: 99 %)


def _frames(path: Path, field: str) -> np.ndarray:
    with h5py.File(path) as h:
        return np.stack([h["sensors"][c][field][()] for c in CAMERA_NAMES], axis=1)


@pytest.fixture(scope="module")
def renders(recorded_routes, tmp_path_factory):
    """One short real route (17 frames) rendered at the full rig and at the tiny view."""
    tmp = tmp_path_factory.mktemp("profiles")
    src = recorded_routes.short
    full, view = tmp / "full.h5", tmp / "view.h5"
    shutil.copyfile(src, full)
    shutil.copyfile(src, view)
    render_route(full, profile=FULL)
    render_route(view, profile=TINY_VIEW)
    return full, view


def test_the_presets_views_match_the_trainer_configs():
    for name in ("cpu", "paper"):
        cfg, prof = MODEL_PRESETS[name], PROFILES[name]
        assert (prof.crop, prof.width, prof.bev_size, prof.bev_res) == (
            cfg.image_crop, cfg.image_size, cfg.bev_size, cfg.bev_res)
        assert view_profile(cfg) is prof
    assert view_profile(TINY).crop == 120


def test_a_model_view_render_is_the_crop_and_resize_of_a_full_one(renders):
    full, view = renders
    with h5py.File(view) as h:
        assert h.attrs["sensor_profile"] == TINY_VIEW.name
        assert h.attrs["image_size"] == "24x24"
        assert h["sensors"]["bev"].shape[1:] == (50, 50)
        assert h["sensors"].attrs["bev_res_m"] == pytest.approx(0.4)
    assert validate_route_file(view) == []
    rgb_full, rgb_view = _frames(full, "rgb"), _frames(view, "rgb")
    assert rgb_full.shape[2:4] == (300, 400) and rgb_view.shape[2:4] == (24, 24)
    expect = resize_images(rgb_full, TINY)[0].numpy()  # (n, 4, 3, 24, 24)
    got = rgb_view.transpose(0, 1, 4, 2, 3)
    mad = np.abs(expect.astype(int) - got.astype(int)).mean()
    assert mad < MAD_LIMIT, mad
    # the depth labels the model learns from: the same cells, mostly the same bins
    d_full = depth_bins(_frames(full, "depth"), TINY)
    d_view = depth_bins(_frames(view, "depth"), TINY)
    assert d_full.shape == d_view.shape
    assert (np.abs(d_full - d_view) <= 1).mean() > DEPTH_BIN_WITHIN_ONE
    # the BEV: the block maximum of the full one, exactly
    with h5py.File(full) as a, h5py.File(view) as b:
        assert np.array_equal(bev_target(a["sensors"]["bev"][()], TINY),
                              b["sensors"]["bev"][()])


def test_the_cache_takes_a_model_view_route_as_it_is(renders, tmp_path):
    from trainer.training.cache import build_entry

    _, view = renders
    n = build_entry(view, TINY, tmp_path / "entry")
    images = np.load(tmp_path / "entry" / "images.npy")
    assert images.shape == (n, 4, 3, 24, 24)
    with h5py.File(view) as h:
        rgb = h["sensors"]["front"]["rgb"][()]
    import json

    frames = json.loads((tmp_path / "entry" / "meta.json").read_text())["frames"]
    # no second crop or resize: the cached pixels are the recorded ones
    assert np.array_equal(images[:, 0].transpose(0, 2, 3, 1), rgb[frames])
    k = np.load(tmp_path / "entry" / "intrinsics.npy")
    want = TINY_VIEW.cameras()[0].intrinsics()
    assert np.allclose(k[0], want, atol=1e-4)


def test_a_model_view_route_refuses_a_config_of_another_view(renders):
    from trainer.training.data import RouteDataset

    _, view = renders
    with pytest.raises(ValueError, match="crops 256 px"):
        RouteDataset([view], CPU)
    bigger = dataclasses.replace(TINY, image_size=32)
    with pytest.raises(ValueError, match="fewer than"):
        RouteDataset([view], bigger)


def test_a_drive_only_route_renders_later_to_the_same_sensors(recorded_routes, tmp_path):
    """The collector renders a drive-only file with its render worker; parking-data
    render --profile renders it later: the sensors are the same bytes."""
    src = recorded_routes.short
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    shutil.copyfile(src, a)
    render_route(a, profile=TINY_VIEW)  # at once, as the render worker does
    shutil.copyfile(src, b)
    from collector.render_queue import RenderQueue

    q = RenderQueue(0, profile=TINY_VIEW)  # later, through the queue's kept world
    q.submit(b)
    q.drain()
    assert not q.failed
    for field in ("rgb", "depth", "classes"):
        assert np.array_equal(_frames(a, field), _frames(b, field)), field
    with h5py.File(a) as x, h5py.File(b) as y:
        assert np.array_equal(x["sensors"]["bev"][()], y["sensors"]["bev"][()])


def test_profile_names_and_bad_ones():
    assert get_profile("cpu").supersample == 2
    p = get_profile("view120-24px-bev50x0.4m-ss3")
    assert (p.crop, p.width, p.supersample) == (120, 24, 3)
    with pytest.raises(ProfileError, match="unknown"):
        get_profile("tiny")
    with pytest.raises(ProfileError, match="cover 20 m"):
        model_view(120, 24, 40, 0.4)
    assert profile_of({"image_size": "64x48"}).width == 64
    bev = np.zeros((200, 200), np.uint8)
    bev[7, 3] = 2
    assert reduce_bev(bev, 50)[1, 0] == 2


def test_parking_collect_sensors_option(tmp_path):
    bad = subprocess.run([sys.executable, "-m", "collector.cli", "--scenario", "gen2b",
                          "--driver", "expert", "--headless", "--no-tui", "--sensors", "huge",
                          "--out", str(tmp_path)], capture_output=True, text=True)
    assert bad.returncode == 2
    assert "--sensors" in bad.stderr and "unknown" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    both = subprocess.run([sys.executable, "-m", "collector.cli", "--scenario", "gen2b",
                           "--driver", "expert", "--headless", "--no-tui", "--sensors", "cpu",
                           "--image-size", "200x150", "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert both.returncode == 2 and "drop one of them" in both.stderr
    assert not any(tmp_path.iterdir())


def test_a_collection_records_at_the_profile_or_drives_only(tmp_path):
    from collector_helpers import write_schedule

    from collector.collect import Collection, CollectionConfig
    from controls.expert.driver import ExpertDriver
    from scenarios.tasks.custom import load_custom_schedule

    sched = load_custom_schedule(write_schedule(tmp_path))
    for name, prof in (("view", TINY_VIEW), ("none", None)):
        cfg = CollectionConfig(out=tmp_path / name, driver_name="auto", paced=False, limit=1,
                               render_workers=0, renderer="auto", profile=prof)
        c = Collection(sched, cfg)
        c.prepare()
        c.run(ExpertDriver())
        files = sorted((tmp_path / name).rglob("*.h5"))
        assert len(files) == 1
        with h5py.File(files[0]) as h:
            if prof is None:
                assert h.attrs["status"] == "drive_only" and "sensors" not in h
            else:
                assert h.attrs["status"] == "complete"
                assert h.attrs["sensor_profile"] == TINY_VIEW.name
                assert h["sensors"]["front"]["rgb"].shape[1:] == (24, 24, 3)
