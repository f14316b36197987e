"""The route file schema: writer lifecycle, reader, validation, later sensor rendering."""

import json

import h5py
import numpy as np
import pytest

from collector.dataset import routefile as rfm
from collector.dataset.routefile import RouteFile, RouteFileError, list_routes
from collector.dataset.routewriter import RouteWriter, open_for_sensors
from collector.dataset.schemacheck import validate_route_file
from synthroutes import bev_label, drive_frames, extrinsics, intrinsics, make_route

META = {"route_id": "r1", "preset": "gen1a", "split": "train", "driver": "auto"}


def test_complete_route_roundtrip(tmp_path):
    p = make_route(tmp_path / "a.h5", n_frames=12, h=30, w=40)
    assert validate_route_file(p) == []
    frames = drive_frames(12)
    with RouteFile(p) as rf:
        assert rf.is_complete and rf.n_frames == 12
        a = rf.attrs
        assert a["schema_version"] == 2 and a["hz"] == 10 and a["split"] == "train"
        assert a["camera_names"] == ["front", "left", "right", "rear"]
        assert json.loads(a["scene_spec"])["target_slot"] == "2-4"
        f = rf.load_frames()
        np.testing.assert_allclose(f["pose"][5], frames[5]["pose"])
        np.testing.assert_allclose(f["command"][7], frames[7]["command"], atol=1e-6)
        assert f["gear"].dtype == np.int8 and f["collision"].dtype == bool
        assert rf.camera("rear").rgb.shape == (12, 30, 40, 3)
        assert rf.camera("left").depth.dtype == np.float16
        assert rf.bev.shape == (12, 200, 200)
        assert rf.intrinsics.shape == (4, 3, 3) and rf.extrinsics.shape == (4, 4, 4)
        assert rf.camera("front").rgb.chunks == (1, 30, 40, 3)
    assert not rfm.partial_path(p).exists()


def test_plain_h5py_can_read_it(tmp_path):
    p = make_route(tmp_path / "a.h5", n_frames=5, h=30, w=40)
    with h5py.File(p, "r") as h5:
        assert h5["frames/pose"].shape == (5, 6)
        assert h5["sensors/front/rgb"].compression == "lzf"
        assert h5.attrs["status"] == "complete"


def test_partial_until_finalize_and_discard_on_error(tmp_path):
    final = tmp_path / "r.h5"
    w = RouteWriter(final, "{}", "{}", META)
    for fr in drive_frames(3):
        w.add_frame(**fr)
    assert rfm.partial_path(final).exists() and not final.exists()
    assert list_routes(tmp_path, include_drive_only=True) == []
    with pytest.raises(RouteFileError):
        RouteFile(rfm.partial_path(final))
    w.finalize()
    assert final.exists() and not rfm.partial_path(final).exists()
    with RouteFile(final) as rf:
        assert rf.status == "drive_only" and rf.n_frames == 3

    final2 = tmp_path / "crash.h5"
    with pytest.raises(RuntimeError):
        with RouteWriter(final2, "{}", "{}", META) as w2:
            w2.add_frame(**drive_frames(1)[0])
            raise RuntimeError("driver crashed")
    assert not final2.exists() and not rfm.partial_path(final2).exists()


def test_add_frame_rejects_bad_fields(tmp_path):
    with RouteWriter(tmp_path / "r.h5", "{}", "{}", META) as w:
        fr = drive_frames(1)[0]
        with pytest.raises(RouteFileError, match="missing"):
            w.add_frame(**{k: v for k, v in fr.items() if k != "gear"})
        with pytest.raises(RouteFileError, match="shape"):
            w.add_frame(**{**fr, "pose": [0, 0, 0]})
        w.add_frame(**fr)
    with pytest.raises(RouteFileError, match="route_id"):
        RouteWriter(tmp_path / "x.h5", "{}", "{}", {"preset": "p"})


def test_open_for_sensors_completes_drive_only_route(tmp_path):
    p = make_route(tmp_path / "d.h5", n_frames=6, sensors=False)
    assert validate_route_file(p) == []
    assert list_routes(tmp_path) == [] and list_routes(tmp_path, include_drive_only=True) == [p]
    with RouteFile(p) as rf:
        te = rf.load_frames()["target_ego"]
        before = rf.load_frames()["pose"]
    rng = np.random.default_rng(0)
    with open_for_sensors(p) as sw:
        assert rfm.rendering_path(p).exists()
        sw.write_camera_params(intrinsics(20, 24), extrinsics())
        sw.write_sensors(None, rgb=rng.integers(0, 255, (6, 4, 20, 24, 3), dtype=np.uint8),
                         depth=rng.uniform(0, 150, (6, 4, 20, 24)),
                         classes=np.zeros((6, 4, 20, 24), np.uint8),
                         bev=np.stack([bev_label(t) for t in te]))
    assert not rfm.rendering_path(p).exists()
    assert validate_route_file(p) == []
    with RouteFile(p) as rf:
        assert rf.is_complete
        np.testing.assert_array_equal(rf.load_frames()["pose"], before)
        d = rf.camera("front").depth[()]
        assert d.max() <= 100.0  # clipped at DEPTH_CLIP_M
    assert list_routes(tmp_path) == [p]


def test_renderer_crash_leaves_drive_intact(tmp_path):
    p = make_route(tmp_path / "d.h5", n_frames=4, sensors=False)
    data = p.read_bytes()
    with pytest.raises(RuntimeError):
        with open_for_sensors(p) as sw:
            sw.write_sensors(0, rgb=np.zeros((4, 8, 8, 3), np.uint8),
                             depth=np.zeros((4, 8, 8)), classes=np.zeros((4, 8, 8), np.uint8),
                             bev=np.zeros((200, 200), np.uint8))
            raise RuntimeError("renderer died")
    assert p.read_bytes() == data and not rfm.rendering_path(p).exists()
    # an incomplete render is refused, the file stays drive_only
    sw = open_for_sensors(p)
    sw.write_sensors(0, rgb=np.zeros((4, 8, 8, 3), np.uint8), depth=np.zeros((4, 8, 8)),
                     classes=np.zeros((4, 8, 8), np.uint8), bev=np.zeros((200, 200), np.uint8))
    with pytest.raises(RouteFileError, match="missing"):
        sw.finalize()
    assert p.read_bytes() == data


def test_validate_finds_problems(tmp_path):
    p = make_route(tmp_path / "a.h5", n_frames=5, h=20, w=24)
    with h5py.File(p, "r+") as h5:
        h5["frames/target_ego"][2] = [50.0, 0.0, 0.0]
        del h5["sensors/bev"]
        h5.attrs["status"] = "complete"
    problems = validate_route_file(p)
    assert any("target_ego" in s for s in problems)
    assert any("bev" in s for s in problems)
    assert validate_route_file(tmp_path / "nope.h5") == ["file does not exist"]
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    assert "HDF5" in validate_route_file(tmp_path / "junk.h5")[0]
    assert list_routes(tmp_path) == [p]  # junk skipped, listing is by status only


def test_list_routes_recursive_and_sorted(tmp_path):
    b = make_route(tmp_path / "x" / "b.h5", n_frames=3, h=10, w=12)
    a = make_route(tmp_path / "y" / "z" / "a.h5", n_frames=3, h=10, w=12)
    assert list_routes(tmp_path) == sorted([a, b])
