"""parking-data inspect and plot on real routes driven in the pybullet world."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from PIL import Image

from collector.dataset.cli import main
from collector.dataset.inspect import grid_values, precision
from collector.dataset.routefile import RouteFile


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, recorded_routes):
    """The session's routes (tests/conftest.py): a whole expert route that really parks
    (val, drive only: no cameras yet) and the first 17 frames of one (train, cameras)."""
    root = tmp_path_factory.mktemp("inspect")
    for src, dest in ((recorded_routes.parked_drive_only, root / "val" / "parked.h5"),
                      (recorded_routes.short, root / "train" / "short.h5")):
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dest)
    return root


def test_inspect_json(dataset, capsys):
    assert main(["inspect", str(dataset), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["routes"] == 2 and s["unreadable"] == 0
    assert s["splits"] == {"train": 1, "val": 1}
    assert s["statuses"] == {"drive_only": 1, "complete": 1}
    assert s["image_sizes"] == {"64x48": 1}
    with RouteFile(dataset / "val" / "parked.h5") as rf:
        n_parked = rf.n_frames
        fr = rf.load_frames()
    with RouteFile(dataset / "train" / "short.h5") as rf:
        n_short = rf.n_frames
    assert n_short == 17
    assert s["frames"] == n_parked + n_short
    assert s["length_frames"]["max"] == n_parked and s["length_frames"]["min"] == n_short
    # histograms count every frame once, on the grid
    for ch in ("throttle", "brake", "steer"):
        h = s["commands"][ch]["histogram"]
        assert h["off_grid"] == 0 and sum(h.values()) == s["frames"]
    assert s["commands"]["steer"]["max"] == pytest.approx(float(fr["command"][:, 2].max()), abs=1e-6)
    # the expert's precision, as in the paper's expert rows
    p = s["precision"]
    assert p["parked"] == 1
    parked = [r for r in s["per_route"] if r["parked"]][0]
    x, y = fr["pose"][-1, :2]
    tx, ty = fr["target_world"][-1, :2]
    assert parked["position_error_m"] == pytest.approx(math.hypot(x - tx, y - ty))
    assert parked["position_error_m"] < 0.5 and parked["orientation_error_deg"] < 5
    assert 5 < parked["parking_time_s"] < n_parked / 10
    assert p["parked_only"]["position_error_m"]["mean"] == parked["position_error_m"]
    short = [r for r in s["per_route"] if not r["parked"]][0]
    assert short["position_error_m"] > 3  # 17 frames from the start: far from the slot


def test_inspect_text(dataset, capsys):
    assert main(["inspect", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert "2 routes" in out and "precision (parked routes, 1 of 2)" in out
    assert "APE" in out and "steer" in out
    assert "standing (< 0.1 km/h)" in out and "full-stop labels" in out


def test_inspect_unreadable_file(tmp_path, dataset, capsys):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    assert main(["inspect", str(bad)]) == 1
    assert "unreadable" in capsys.readouterr().out


def test_precision_pure():
    pose = np.zeros((3, 6))
    pose[:, 0] = [0.0, 1.0, 2.0]
    pose[-1, 5] = math.radians(183.0)  # slot axis: 3 deg off, either direction counts
    target = np.array([[2.3, 0.4, 0.0]] * 3)
    ape, aoe, apt, parked = precision(pose, target, np.array([5.0, 1.0, 0.0]),
                                      np.array([0.0, 0.1, 0.2]))
    assert ape == pytest.approx(0.5)
    assert aoe == pytest.approx(3.0)
    assert apt == pytest.approx(0.2)
    assert parked
    assert list(grid_values("steer")[[0, -1]]) == [-0.7, 0.7] and len(grid_values("brake")) == 6


def test_plot(dataset, tmp_path, capsys):
    out = tmp_path / "plots"
    assert main(["plot", str(dataset), "--out", str(out), "--frame", "3"]) == 0
    top = np.asarray(Image.open(out / "trajectories.png").convert("RGB"))
    assert top.shape[0] > 500 and top.std() > 10
    sheets = list(out.glob("contact_*_0003.png"))
    assert len(sheets) == 1
    assert np.asarray(Image.open(sheets[0])).std() > 10
    assert main(["plot", str(dataset), "--out", str(out), "--frame", "99"]) == 1
    assert "outside" in capsys.readouterr().err


def test_standstill_runs_and_stop_labels():
    from collector.dataset.inspect import standstill

    speed = np.array([0, 0, 1, 2, 0, 3, 0, 0, 0], float)  # km/h
    label = np.array([[0.1, 0, 0, 0, 0]] * 7 + [[0, 1, 0, 1, 0]] * 2, float)
    label[0] = np.nan
    s = standstill(speed, label)
    assert s["standing"] == 6 and s["runs"] == [[0, 2], [4, 1], [6, 3]]
    assert (s["start"], s["final"], s["mid_runs"], s["mid"], s["longest_mid"]) == (2, 3, 1, 1, 1)
    assert (s["labelled"], s["stop_labels"]) == (8, 2)
    whole = standstill(np.zeros(4))
    assert (whole["final"], whole["start"], whole["mid"]) == (4, 0, 0)
