"""The moderngl camera renderer (scenarios/render/gl/) against pybullet's, on real worlds."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scenarios.core import lot
from scenarios.render.cameras import CAMERAS
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleState
from scenarios.sim.world import SKY, ParkingWorld

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
gl = pytest.importorskip("scenarios.render.gl")
if not gl.gl_available():
    pytest.skip(f"no GL context here: {gl.gl_error()}", allow_module_level=True)
from scenarios.render import choice  # noqa: E402

from scenarios.render.sensors import CameraRig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# Per weather: the seed, the target and two ego poses (the aisle, reversing into a row-3
# slot, a row-2 approach): every camera sees cars, paint, the target slot, poles and sky.
POSES = {
    0: (3, "3-9", [lot.start_pose("3-9", -4.8), lot.Pose2D(281.0, 210.0, 0.3)]),
    1: (11, "2-4", [lot.start_pose("2-4", 8.0), lot.Pose2D(289.0, 226.0, 2.6)]),
    2: (5, "3-8", [lot.Pose2D(lot.AISLE_X, 236.0, -1.5708), lot.Pose2D(283.5, 213.5, -0.4)]),
}


def _frames(rig, world, pose):
    world.set_state(VehicleState(x=pose.x, y=pose.y, yaw=pose.yaw))
    return rig.render()


def _agreement(new, old, world, poses, cameras):
    """Per camera and pose: (share of pixels whose classes agree, median |depth difference|)."""
    out = []
    for pose in poses:
        a, b = _frames(new, world, pose), _frames(old, world, pose)
        for cam in cameras:
            fa, fb = a[cam.name], b[cam.name]
            assert fa.rgb.shape == fb.rgb.shape == (cam.height, cam.width, 3)
            assert fa.depth.dtype == np.float32 and fa.classes.dtype == np.uint8
            hit = (fa.classes != SKY) & (fb.classes != SKY)
            assert np.all(fa.depth[fa.classes == SKY] == np.float32(cam.far))
            out.append((float((fa.classes == fb.classes).mean()),
                        float(np.median(np.abs(fa.depth - fb.depth)[hit]))))
    return np.array(out)


@pytest.mark.parametrize("weather", [0, pytest.param(1, marks=pytest.mark.slow),
                                     pytest.param(2, marks=pytest.mark.slow)])
def test_gl_agrees_with_pybullet(weather):
    """Classes agree on >= 99 % of the pixels (over the poses and cameras; >= 98.5 % in each
    image), the median depth differs by <= 1 cm in each image.

    The remaining disagreement lies on paint and target-slot edges and kerb feet, where
    pybullet's path labels pixels from 5 cm label-map cells and GL from the surface itself.
    """
    seed, target, poses = POSES[weather]
    with ParkingWorld(generate_scene(seed, target, weather)) as w:
        old = CameraRig(w, renderer="egl" if w.use_egl else "tiny")
        new = CameraRig(w, renderer="gl")
        assert new.renderer == "gl"
        res = _agreement(new, old, w, poses, CAMERAS)
    assert res[:, 0].mean() >= 0.99, res
    assert res[:, 0].min() >= 0.985, res
    assert res[:, 1].max() <= 0.01, res


@pytest.mark.slow
def test_gl_agrees_at_the_models_resolution():
    """The same K and T at 112 x 112 and 64 x 48."""
    seed, target, poses = POSES[0]
    with ParkingWorld(generate_scene(seed, target, 0)) as w:
        for width, height in ((112, 112), (64, 48)):
            cams = tuple(replace(c, width=width, height=height) for c in CAMERAS)
            old = CameraRig(w, cams, renderer="egl" if w.use_egl else "tiny")
            res = _agreement(CameraRig(w, cams, renderer="gl"), old, w, poses[:1], cams)
            assert res[:, 0].mean() >= 0.99 and res[:, 0].min() >= 0.985, res
            assert res[:, 1].max() <= 0.01, res


def test_gl_is_deterministic():
    """The same seed and pose give identical pixels, in a fresh world and on re-render."""
    spec = generate_scene(7, "2-6", 1)
    pose = lot.Pose2D(286.0, 219.0, -1.2)
    outs = []
    for _ in range(2):
        with ParkingWorld(spec) as w:
            rig = CameraRig(w, renderer="gl")
            outs.append(_frames(rig, w, pose))
            again = _frames(rig, w, pose)
            for name in again:
                assert np.array_equal(again[name].rgb, outs[-1][name].rgb)
    for name in outs[0]:
        for field in ("rgb", "depth", "classes"):
            assert np.array_equal(getattr(outs[0][name], field), getattr(outs[1][name], field))


def test_pybullet_egl_coexists_with_gl():
    """A GL render between two pybullet EGL renders leaves pybullet's image unchanged."""
    with ParkingWorld(generate_scene(3, "3-9", 0), renderer="auto") as w:
        if not w.use_egl:
            pytest.skip("pybullet's EGL plugin did not load here")
        old = CameraRig(w, renderer="egl")
        before = old.render()["front"].rgb
        CameraRig(w, renderer="gl").render()
        after = old.render()["front"].rgb
        assert np.array_equal(before, after)


def test_sun_shadows_only_darken():
    with ParkingWorld(generate_scene(3, "3-9", 2)) as w:
        w.set_state(VehicleState(x=281.0, y=210.0, yaw=0.3))
        lit = CameraRig(w, renderer="gl", sun_shadows=True).render()
        flat = CameraRig(w, renderer="gl", sun_shadows=False).render()
        changed = 0
        for name in lit:
            a = lit[name].rgb.astype(int).sum(axis=2)
            b = flat[name].rgb.astype(int).sum(axis=2)
            assert np.all(a <= b + 3)  # shadows never brighten
            changed += int((a < b - 20).sum())
            assert np.array_equal(lit[name].classes, flat[name].classes)
        assert changed > 500  # cars cast visible shadows


def test_driver_view_rgb():
    from scenarios.render.cameras import CameraSpec

    chase = CameraSpec("chase", x=-6.5, y=0.0, z=5.0, pitch_deg=30.0, yaw_deg=0.0,
                       width=160, height=120, hfov_deg=75.0, near=0.1, far=80.0)
    with ParkingWorld(generate_scene(3, "3-9", 0)) as w:
        w.reset(lot.start_pose("3-9", -4.8))
        rgb = choice.driver_view_rgb(w, chase, renderer="gl")
        assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8
        assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 20
        eye = [lot.AISLE_X, 230.0, 20.0]
        top = choice.render_view(w, eye, [lot.AISLE_X, 225.0, 0.0], [0, 0, 1], 64, 48, 60.0)
        assert top.shape == (48, 64, 3)


def test_pybullet_renderers_never_load_gl_and_auto_falls_back_once():
    """'tiny' / 'egl' never import moderngl; 'auto' without moderngl warns once and uses
    pybullet's renderer."""
    code = (
        "import sys, warnings\n"
        "warnings.simplefilter('always')\n"
        "block = sys.argv[1] == 'block'\n"
        "if block: sys.modules['moderngl'] = None\n"
        "from scenarios.core.scene import generate_scene\n"
        "from scenarios.sim.world import ParkingWorld\n"
        "from scenarios.render.sensors import CameraRig\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    with ParkingWorld(generate_scene(3, '3-9', 0), renderer=sys.argv[2]) as w:\n"
        "        rigs = [CameraRig(w), CameraRig(w)]\n"
        "gl_warnings = [c for c in caught if 'GL camera renderer' in str(c.message)]\n"
        "print('RESULT', rigs[0].renderer, len(gl_warnings), 'moderngl' in sys.modules "
        "and sys.modules['moderngl'] is not None)\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), EGL_PLATFORM="surfaceless")
    results = {}
    for mode, renderer in (("free", "tiny"), ("block", "auto")):
        out = subprocess.run([sys.executable, "-c", code, mode, renderer], env=env,
                             capture_output=True, text=True, timeout=120)
        line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT")]
        assert line, out.stderr[-2000:]
        results[mode] = line[0].split()[1:]
    assert results["free"] == ["tiny", "0", "False"]
    assert results["block"][0] in ("egl", "tiny") and results["block"][1] == "1"
