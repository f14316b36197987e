"""parking-data render: re-render a real route at another camera configuration."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from collector.dataset.cli import main
from collector.dataset.rerender import CameraConfigError, parse_cameras
from collector.dataset.routefile import RouteFile
from collector.dataset.verify import verify_dataset
from scenarios.render.cameras import CAMERAS

CAMS_TOML = """
[defaults]
width = 40
height = 30
hfov_deg = 90.0

[cameras.rear]
x = -2.4
z = 1.2
pitch_deg = 25.0
"""


@pytest.fixture(scope="module")
def route(tmp_path_factory, recorded_routes):
    """A dataset folder holding the session's short route (17 frames, tests/conftest.py)."""
    root = tmp_path_factory.mktemp("render") / "ds"
    (root / "train").mkdir(parents=True)
    shutil.copyfile(recorded_routes.short, root / "train" / "r.h5")
    return root


def test_parse_cameras():
    cams = parse_cameras(CAMS_TOML)
    assert [c.name for c in cams] == [c.name for c in CAMERAS]
    assert all((c.width, c.height, c.hfov_deg) == (40, 30, 90.0) for c in cams)
    rear = cams[3]
    assert (rear.x, rear.z, rear.pitch_deg) == (-2.4, 1.2, 25.0)
    assert rear.yaw_deg == CAMERAS[3].yaw_deg  # untouched keys keep the standard rig
    assert cams[0].x == CAMERAS[0].x


@pytest.mark.parametrize("text, msg", [
    ("[cameras.top]\nx = 1", "camera 'top' unknown"),
    ("[defaults]\nfov = 90", "unknown key 'fov'"),
    ("[defaults]\nwidth = 0", "positive integer"),
    ("[defaults]\nhfov_deg = 190.0", "hfov_deg must be in (0, 180)"),
    ("[cameras.rear]\nwidth = 64", "same width and height"),
    ("[defaults\n", "not valid TOML"),
    ("[lights]\n", "unknown table [lights]"),
])
def test_parse_cameras_errors(text, msg):
    with pytest.raises(CameraConfigError, match=None) as e:
        parse_cameras(text)
    assert msg in str(e.value)


def test_render_to_new_folder(route, tmp_path):
    toml = tmp_path / "cams.toml"
    toml.write_text(CAMS_TOML)
    out = tmp_path / "out"
    src_file = route / "train" / "r.h5"
    before = src_file.read_bytes()
    assert main(["render", str(route), "--cameras", str(toml), "--out", str(out)]) == 0
    assert src_file.read_bytes() == before  # the source is untouched
    new = out / "train" / "r.h5"
    assert verify_dataset(out).ok
    with RouteFile(src_file) as a, RouteFile(new) as b:
        fa, fb = a.load_frames(), b.load_frames()
        for k in fa:
            assert np.array_equal(fa[k], fb[k], equal_nan=fa[k].dtype.kind == "f"), k  # not re-driven
        assert b.camera("front").rgb.shape == (17, 30, 40, 3)
        assert b.attrs["image_size"] == "40x30"  # the root says the size rendered (Smaller)
        assert b.intrinsics[0, 0, 0] == pytest.approx(40 / (2 * math.tan(math.radians(45))))
        assert b.extrinsics[3, 0, 3] == pytest.approx(-2.4)
        assert np.array_equal(a.bev[()], b.bev[()])  # BEV does not depend on the cameras
        rgb = b.camera("left").rgb[()]
        assert rgb.std() > 5 and not np.array_equal(rgb[0], rgb[-1])  # poses replayed
        assert b.status == "complete"


def test_render_in_place(route, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(route, ds)
    toml = tmp_path / "cams.toml"
    toml.write_text("[defaults]\nwidth = 32\nheight = 24\n")
    assert main(["render", str(ds), "--cameras", str(toml), "--in-place"]) == 0
    with RouteFile(ds / "train" / "r.h5") as rf:
        assert rf.camera("rear").depth.shape == (17, 24, 32)
        assert rf.attrs["image_size"] == "32x24"
    assert not list(ds.rglob("*.rendering"))
    assert verify_dataset(ds).ok


def test_render_usage_errors(route, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[defaults]\nwidth = -3\n")
    assert main(["render", str(route), "--cameras", str(bad)]) == 2
    assert "positive integer" in capsys.readouterr().err
    assert main(["render", str(route), "--cameras", str(tmp_path / "none.toml")]) == 2
    good = tmp_path / "good.toml"
    good.write_text(CAMS_TOML)
    assert main(["render", str(route), "--cameras", str(good), "--out", str(route)]) == 2
    assert "use --in-place" in capsys.readouterr().err
