"""parking-data verify: real route files driven in the pybullet world, then damaged."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from collector.dataset.cli import main
from collector.dataset.verify import command_problems, verify_dataset, verify_file


@pytest.fixture(scope="module")
def good(recorded_routes):
    """A whole parked route as parking-collect wrote it (the session's, tests/conftest.py)."""
    return recorded_routes.parked


@pytest.fixture(scope="module")
def n_frames(good):
    with h5py.File(good, "r") as h5:
        return len(h5["frames/time"])


@pytest.fixture
def copy(good, tmp_path):
    p = tmp_path / "ds" / "route.h5"
    p.parent.mkdir()
    shutil.copyfile(good, p)
    return p


def run_verify(path, capsys):
    rc = main(["verify", str(path)])
    return rc, capsys.readouterr().out


def test_good_route_passes(copy, capsys):
    rc, out = run_verify(copy.parent, capsys)
    assert rc == 0, out
    assert "OK" in out and "all good" in out


def test_truncated_file(copy, capsys):
    data = copy.read_bytes()
    copy.write_bytes(data[: len(data) // 2])
    rc, out = run_verify(copy, capsys)
    assert rc == 1
    assert "truncated or corrupt" in out


def test_wrong_dtype(copy, capsys):
    with h5py.File(copy, "r+") as h5:
        v = h5["frames/speed_kmh"][()]
        del h5["frames/speed_kmh"]
        h5["frames"].create_dataset("speed_kmh", data=v.astype("f8"))
    rc, out = run_verify(copy, capsys)
    assert rc == 1
    assert "/frames/speed_kmh dtype float64 != f4" in out


def test_nan(copy, capsys):
    with h5py.File(copy, "r+") as h5:
        h5["frames/accel"][4, 1] = np.nan
    rc, out = run_verify(copy, capsys)
    assert rc == 1
    assert "/frames/accel holds NaN or inf" in out


def test_off_grid_command(copy, capsys):
    with h5py.File(copy, "r+") as h5:
        h5["frames/command"][6, 2] = 0.25
    rc, out = run_verify(copy, capsys)
    assert rc == 1
    assert "steer off the grid" in out and "first frame 6: 0.25" in out


def test_missing_sensor_frame(copy, capsys):
    with h5py.File(copy, "r+") as h5:
        ds = h5["sensors/left/depth"]
        data, shape, chunks = ds[()], ds.shape, ds.chunks
        del h5["sensors/left/depth"]
        new = h5["sensors/left"].create_dataset("depth", shape, "f2", chunks=chunks,
                                                maxshape=(None, *shape[1:]))
        for i in range(shape[0]):
            if i != 5:
                new[i] = data[i]
    rc, out = run_verify(copy, capsys)
    assert rc == 1
    assert "/sensors/left/depth: sensor frame missing (never written) at frame(s) 5" in out


def test_missing_frames_of_a_camera(copy, n_frames, capsys):
    with h5py.File(copy, "r+") as h5:
        h5["sensors/rear/rgb"].resize(8, axis=0)
    rc, out = run_verify(copy, capsys)
    assert rc == 1
    assert f"/sensors/rear/rgb has 8 frames, route has {n_frames}" in out


def test_non_monotonic_time(copy):
    with h5py.File(copy, "r+") as h5:
        h5["frames/time"][3] = h5["frames/time"][2]
    assert any("time is not strictly increasing" in p for p in verify_file(copy).problems)


def test_manifest_must_agree(copy, n_frames, capsys):
    with h5py.File(copy, "r") as h5:
        rid = str(h5.attrs["route_id"])
    m = copy.parent / "manifest.json"
    m.write_text('{"routes": {"%s": {"status": "complete", "split": "val", "n_frames": %d},'
                 ' "ghost": {"status": "complete"}}}' % (rid, n_frames))
    rc, out = run_verify(copy.parent, capsys)
    assert rc == 1
    assert "split is 'val' in the manifest, 'train'" in out
    assert "route ghost listed but no file holds it" in out
    m.write_text('{"routes": {"%s": {"status": "complete", "split": "train", "n_frames": %d}}}'
                 % (rid, n_frames))
    assert run_verify(copy.parent, capsys)[0] == 0


def test_leftover_partial_is_a_warning(copy):
    (copy.parent / "other.h5.partial").write_bytes(b"x")
    rep = verify_dataset(copy.parent)
    assert rep.ok and "unfinished file" in rep.warnings[0]


def test_usage_errors(tmp_path, capsys):
    assert main(["verify", str(tmp_path / "nope")]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    assert main(["verify", str(tmp_path)]) == 1  # a folder without routes is a failure


def test_command_problems_pure():
    ok = np.array([[0.3, 0, -0.7, 0, 0], [0, 1.0, 0.1, 1, 0]], np.float32)
    assert command_problems(ok, np.array([1, -1])) == []
    bad = ok.copy()
    bad[0, 0] = 0.55  # above the throttle range
    bad[1, 1] = 0.3  # between brake steps
    msgs = command_problems(bad, np.array([1, 1]))
    assert any("throttle off the grid" in m for m in msgs)
    assert any("brake off the grid" in m for m in msgs)
    assert any("gear disagrees" in m for m in msgs)


def test_sensor_values(copy, capsys):
    with h5py.File(copy, "r+") as h5:
        h5["sensors/front/depth"][2, 3, 4] = np.nan
        h5["sensors/bev"][7, 0, 0] = 9
        h5["sensors/right/classes"][1, 0, 0] = 42
    rc, out = run_verify(copy, capsys)
    assert rc == 1
    assert "/sensors/front/depth: NaN, inf or outside [0, 100] m at frame(s) 2" in out
    assert "/sensors/bev: class value(s) [9] unknown" in out
    assert "/sensors/right/classes: class value(s) [42] unknown" in out
    assert main(["verify", str(copy), "--quick"]) == 0  # --quick reads no sensor values
