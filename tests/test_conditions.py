"""Light and sky conditions (scenarios/core/conditions.py) in the GL renderer, on real worlds:
RGB changes with the condition, depth and classes do not, same seed and pose = same pixels,
a night is dark outside the streetlights' pools."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

from scenarios.core import conditions, lot
from scenarios.render.cameras import CAMERAS, ego_to_world_matrix
from scenarios.core.scene import SceneSpec, generate_scene
from scenarios.core.vehicle import VehicleState
from scenarios.sim.world import GROUND, ROAD, TARGET_SLOT, ParkingWorld

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
gl = pytest.importorskip("scenarios.render.gl")
if not gl.gl_available():
    pytest.skip(f"no GL context here: {gl.gl_error()}", allow_module_level=True)

from scenarios.render.sensors import CameraRig  # noqa: E402

SEED, SLOT = 3, "3-9"
POSE = lot.Pose2D(lot.AISLE_X, 222.0, -1.5708)  # down the aisle, between streetlights


def _render(world, name, pose=POSE):
    world.set_condition(name)
    world.set_state(VehicleState(x=pose.x, y=pose.y, yaw=pose.yaw))
    return CameraRig(world, renderer="gl").render()


def _luma(rgb):
    return rgb.astype(np.float64) @ np.array([0.299, 0.587, 0.114])


@pytest.fixture(scope="module")
def world():
    with ParkingWorld(generate_scene(SEED, SLOT, 0), renderer="gl") as w:
        yield w


@pytest.fixture(scope="module")
def noon(world):
    return _render(world, "noon")


def test_the_names_and_an_unknown_one():
    assert conditions.NAMES == ("noon", "dusk", "night", "overcast", "rain", "fog")
    with pytest.raises(conditions.UnknownConditionError) as e:
        conditions.condition("sunset")
    msg = str(e.value)
    assert "\n" not in msg and all(n in msg for n in conditions.NAMES)


@pytest.mark.parametrize("name", conditions.NAMES[1:])
def test_rgb_changes_depth_and_classes_do_not(world, noon, name):
    frames = _render(world, name)
    for cam in CAMERAS:
        a, b = noon[cam.name], frames[cam.name]
        assert np.array_equal(a.depth, b.depth), (name, cam.name)
        assert np.array_equal(a.classes, b.classes), (name, cam.name)
        diff = np.abs(a.rgb.astype(np.int16) - b.rgb.astype(np.int16)).mean()
        assert diff > 4.0, (name, cam.name, diff)


def test_rgb_only_gives_the_same_rgb(world):
    world.set_condition("rain")
    rig = CameraRig(world, renderer="gl")
    full, fast = rig.render(), rig.render(rgb_only=True)
    for cam in CAMERAS:
        assert np.array_equal(full[cam.name].rgb, fast[cam.name].rgb)


@pytest.mark.parametrize("name", ["rain", pytest.param("dusk", marks=pytest.mark.slow),
                                  pytest.param("night", marks=pytest.mark.slow)])
def test_same_seed_and_pose_same_pixels(world, name):
    """A second world of the same scene (its own meshes, maps and drop texture) draws the
    same pixels; rain's drops follow the seed, so another seed's drops differ."""
    a = _render(world, name)
    with ParkingWorld(generate_scene(SEED, SLOT, 0, name), renderer="gl") as w2:
        assert w2.condition == name
        b = CameraRig(w2, renderer="gl").render(VehicleState(x=POSE.x, y=POSE.y, yaw=POSE.yaw))
    for cam in CAMERAS:
        assert np.array_equal(a[cam.name].rgb, b[cam.name].rgb), (name, cam.name)


def test_lens_drops_follow_the_seed():
    a = conditions.lens_drops(3, 400, 300, 28, 0)
    assert a.shape == (300, 400, 4) and 0.01 < (a[..., 3] > 0.05).mean() < 0.5
    assert np.array_equal(a, conditions.lens_drops(3, 400, 300, 28, 0))
    assert not np.array_equal(a, conditions.lens_drops(4, 400, 300, 28, 0))
    assert not np.array_equal(a, conditions.lens_drops(3, 400, 300, 28, 1))


def _ground_xy(cam, frame, pose):
    """World (x, y) of every ground pixel of a frame (from its depth), and the mask."""
    K = cam.intrinsics()
    v, u = np.mgrid[0:cam.height, 0:cam.width] + 0.5
    z = frame.depth
    pts = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z,
                    np.ones_like(z)], axis=-1)
    T = ego_to_world_matrix(pose.x, pose.y, pose.yaw) @ cam.extrinsics()
    w = pts @ T.T
    ground = np.isin(frame.classes, (GROUND, ROAD, TARGET_SLOT)) & (z < 60.0)
    return w[..., 0], w[..., 1], ground


def test_a_night_is_dark_except_in_the_pools_of_light(world, noon):
    night = _render(world, "night")
    lamps = np.array([(s.x, s.y) for s in lot.STREETLIGHTS])
    inside, outside = [], []
    for cam in CAMERAS:
        x, y, ground = _ground_xy(cam, noon[cam.name], POSE)
        near_lamp = np.min(np.hypot(x[..., None] - lamps[:, 0], y[..., None] - lamps[:, 1]),
                           axis=-1)
        from_ego = np.hypot(x - POSE.x, y - POSE.y)  # the ego's own beams light its surround
        ratio = _luma(night[cam.name].rgb) / np.maximum(_luma(noon[cam.name].rgb), 1.0)
        inside.append(ratio[ground & (near_lamp < 3.0)])
        outside.append(ratio[ground & (near_lamp > 14.0) & (from_ego > 9.0)])
    inside, outside = np.concatenate(inside), np.concatenate(outside)
    assert inside.size > 200 and outside.size > 200, (inside.size, outside.size)
    assert np.median(outside) < 0.25, np.median(outside)
    assert np.median(inside) > 0.45, np.median(inside)
    for cam in CAMERAS:
        assert _luma(night[cam.name].rgb).mean() < 0.7 * _luma(noon[cam.name].rgb).mean()


def test_headlights_light_the_ground_ahead(world):
    night = _render(world, "night")["front"].rgb
    world.set_condition("noon")
    h = night.shape[0]
    ahead = _luma(night[int(h * 0.6):int(h * 0.8), 150:250]).mean()
    sky_row = _luma(night[5:20]).mean()
    assert ahead > 3 * sky_row and ahead > 40, (ahead, sky_row)


def test_fog_fades_with_distance(world, noon):
    fog = _render(world, "fog")["front"]
    base = noon["front"]
    grey = np.array(conditions.condition("fog").fog_rgb) * 255
    dist = np.abs(fog.rgb.astype(np.float64) - grey).sum(axis=-1)
    hit = base.classes != 0
    near, far = hit & (base.depth < 6.0), hit & (base.depth > 25.0)
    assert near.sum() > 100 and far.sum() > 100
    assert np.median(dist[far]) < 0.5 * np.median(dist[near])


def test_scene_spec_records_the_condition_only_when_not_noon():
    noon = generate_scene(SEED, SLOT, 0)
    assert "condition" not in noon.to_dict()
    night = generate_scene(SEED, SLOT, 0, "night")
    assert night.to_dict()["condition"] == "night" and night.parked == noon.parked
    assert SceneSpec.from_json(night.to_json()) == night
    assert SceneSpec.from_json(noon.to_json()).condition == "noon"
    with pytest.raises(ValueError, match="known conditions are noon, dusk"):
        generate_scene(SEED, SLOT, 0, "sunset")


def test_pybullet_renderer_keeps_noon_and_says_so_once():
    from scenarios.render import choice

    choice.forget_warnings()  # once a process: this test's process may have said it
    with ParkingWorld(generate_scene(SEED, SLOT, 0, "night"), renderer="tiny") as w:
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            rig = CameraRig(w, CAMERAS[:1], renderer="tiny")
            rig.render()
            rig.render()
    lines = [str(g.message) for g in got if "condition" in str(g.message)]
    assert len(lines) == 1 and "\n" not in lines[0] and "noon" in lines[0], lines
