"""import-carla / export-carla on a sample the test writes in the original layout."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from PIL import Image

from collector.dataset.carla import (decode_depth, encode_depth, frame_to_measurement,
                                measurement_to_frame)
from collector.dataset.cli import main
from collector.dataset.routefile import CAMERA_NAMES, FRAME_FIELDS, RouteFile, list_routes
from collector.dataset.verify import verify_dataset
from tests.carla_sample import GOAL, write_carla_sample


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    return write_carla_sample(tmp_path_factory.mktemp("carla") / "dataset")


@pytest.fixture(scope="module")
def imported(sample, tmp_path_factory):
    dst = tmp_path_factory.mktemp("imported")
    assert main(["import-carla", str(sample), str(dst)]) == 0
    return dst


def load(path):
    with RouteFile(path) as rf:
        fr = rf.load_frames()
        sensors = {c: {f: getattr(rf.camera(c), f)[()] for f in ("rgb", "depth", "classes")}
                   for c in CAMERA_NAMES}
        return (fr, sensors, rf.bev[()], rf.intrinsics, rf.extrinsics, rf.split,
                rf.route_spec)


def test_import_layout_splits_and_verify(imported):
    routes = list_routes(imported)
    assert [p.relative_to(imported).as_posix() for p in routes] == [
        "Town04_Opt/12_04_10_17_50/task0.h5", "Town04_Opt/12_04_10_17_50/task1.h5",
        "Town04_Opt_Val/12_05_09_00_00/task0.h5"]
    splits = [RouteFile(p).split for p in routes]
    assert splits == ["train", "train", "val"]
    assert verify_dataset(imported).ok


def test_import_converts_frames_units_and_encodings(sample, imported):
    task = sample / "Town04_Opt" / "12_04_10_17_50" / "task1"  # frames numbered from 0001
    fr, sensors, bev, k, t, _, _ = load(imported / "Town04_Opt" / "12_04_10_17_50" / "task1.h5")
    m = json.loads((task / "measurements" / "0003.json").read_text())
    i = 2
    assert fr["time"][i] == pytest.approx(0.2)
    assert fr["pose"][i, :3] == pytest.approx([m["x"], -m["y"], m["z"]])  # y mirrored
    assert fr["pose"][i, 5] == pytest.approx(-math.radians(m["yaw"]))  # yaw sense flips
    assert fr["command"][i, 2] == pytest.approx(-m["Steer"])  # CARLA +1 = right, ours = left
    assert fr["command"][i, 0] == pytest.approx(m["Throttle"])
    assert fr["speed_kmh"][i] == pytest.approx(m["speed"])
    assert fr["accel"][i] == pytest.approx([m["acc_x"], -m["acc_y"], m["acc_z"] - 9.81], abs=1e-5)
    assert fr["yaw_rate"][i] == pytest.approx(-m["gyr_z"], abs=1e-6)
    # heading +90 in CARLA (towards +y_carla) is -90 in ours: velocity along -y
    assert fr["velocity"][0, 1] < 0 and abs(fr["velocity"][0, 0]) < abs(fr["velocity"][0, 1])
    assert fr["target_world"][i] == pytest.approx([GOAL["x"], -GOAL["y"], -math.pi])
    assert fr["gear"][9] == -1 and fr["command"][9, 3] == 1
    rgb = np.asarray(Image.open(task / "rgb_left" / "0003.png"))
    assert np.array_equal(sensors["left"]["rgb"][i], rgb)
    code = np.asarray(Image.open(task / "depth_left" / "0003.png")).astype(float)
    metres = 1000 * (code[..., 0] + 256 * code[..., 1] + 65536 * code[..., 2]) / (2 ** 24 - 1)
    d = sensors["left"]["depth"][i].astype(float)
    near = metres < 100
    assert np.allclose(d[near], metres[near], rtol=1e-3)  # float16 storage
    assert np.all(d[~near] == 100.0)  # far plane clipped to the schema's 100 m
    assert np.all(sensors["left"]["classes"] == 255)  # no semantic camera in CARLA
    assert set(np.unique(bev)) == {0, 1, 2}
    assert bev[i, 50, 30] == 1 and bev[i, 100, 5] == 0  # grey 75 = vehicle, lane line = 0
    assert k[0, 0, 0] == pytest.approx(40 / (2 * math.tan(math.radians(50))))
    assert k[0, 0, 2] == 20 and k[0, 1, 2] == 15


def test_import_export_import_is_lossless(sample, imported, tmp_path):
    out = tmp_path / "exported"
    assert main(["export-carla", str(imported), str(out)]) == 0
    again = tmp_path / "again"
    assert main(["import-carla", str(out), str(again)]) == 0
    first, second = list_routes(imported), list_routes(again)
    assert len(first) == len(second) == 3
    for a, b in zip(first, second):
        fa, sa, ba, ka, ta, spa, _ = load(a)
        fb, sb, bb, kb, tb, spb, _ = load(b)
        assert spa == spb
        for name in FRAME_FIELDS:
            np.testing.assert_allclose(fb[name], fa[name], atol=1e-6, err_msg=name)
        for c in CAMERA_NAMES:
            for f in ("rgb", "depth", "classes"):
                assert np.array_equal(sa[c][f], sb[c][f]), (a, c, f)
        assert np.array_equal(ba, bb)
        assert np.allclose(ka, kb) and np.allclose(ta, tb)
    # and what CARLA holds survives too: the exported files against the originals
    src = sample / "Town04_Opt_Val" / "12_05_09_00_00" / "task0"
    exp = next((out / "Town04_Opt_Val").glob("*/task0"))
    for n in range(12):
        m0 = json.loads((src / "measurements" / f"{n:04d}.json").read_text())
        m1 = json.loads((exp / "measurements" / f"{n:04d}.json").read_text())
        for key in ("x", "y", "z", "pitch", "yaw", "roll", "speed", "Throttle", "Steer",
                    "Brake", "acc_x", "acc_y", "acc_z", "gyr_z"):
            assert m1[key] == pytest.approx(m0[key], abs=1e-4), key
        for key in ("Reverse", "Hand brake", "Gear"):
            assert m1[key] == m0[key], key
        for c in CAMERA_NAMES:
            assert np.array_equal(np.asarray(Image.open(exp / f"rgb_{c}" / f"{n:04d}.png")),
                                  np.asarray(Image.open(src / f"rgb_{c}" / f"{n:04d}.png")))
        grey = np.asarray(Image.open(exp / "topdown" / f"encoded_{n:04d}.png").convert("L"))
        orig = np.asarray(Image.open(src / "topdown" / f"encoded_{n:04d}.png").convert("L"))
        assert np.array_equal(grey == 75, orig == 75)
    assert json.loads((exp / "parking_goal" / "0001.json").read_text()) == pytest.approx(GOAL)


def test_imported_routes_are_not_rerenderable(imported, tmp_path, capsys):
    cams = tmp_path / "c.toml"
    cams.write_text("[defaults]\nwidth = 32\nheight = 24\n")
    route = list_routes(imported)[0]
    assert main(["render", str(route), "--cameras", str(cams), "--out", str(tmp_path / "o")]) == 1
    assert "not a pybullet scene" in capsys.readouterr().err


def test_broken_task_is_reported_and_others_import(sample, tmp_path, capsys):
    src = tmp_path / "src"
    shutil.copytree(sample, src)
    (src / "Town04_Opt" / "12_04_10_17_50" / "task1" / "rgb_rear" / "0005.png").unlink()
    rc = main(["import-carla", str(src), str(tmp_path / "dst")])
    err = capsys.readouterr().err
    assert rc == 1
    assert "task1" in err and "rgb_rear/0005.png: missing" in err
    assert len(list_routes(tmp_path / "dst")) == 2
    assert not list((tmp_path / "dst").rglob("*.partial"))
    assert main(["import-carla", str(tmp_path / "empty"), str(tmp_path / "d2")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["import-carla", str(tmp_path / "empty"), str(tmp_path / "d2")]) == 2
    assert "no task folders" in capsys.readouterr().err


def test_bad_measurement_is_one_line(sample, tmp_path, capsys):
    src = tmp_path / "src"
    shutil.copytree(sample / "Town04_Opt_Val", src / "Town04_Opt_Val")
    mp = next(src.rglob("measurements")) / "0002.json"
    m = json.loads(mp.read_text())
    del m["Steer"]
    mp.write_text(json.dumps(m))
    assert main(["import-carla", str(src), str(tmp_path / "dst")]) == 1
    assert "0002.json: measurement lacks key 'Steer'" in capsys.readouterr().err


angles = st.floats(-179, 179)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(260, 310), y=st.floats(-245, -175), yaw=angles, pitch=st.floats(-5, 5),
       roll=st.floats(-5, 5), speed=st.floats(0, 20),
       thr=st.sampled_from([0, 0.1, 0.2, 0.3, 0.4, 0.5]),
       steer=st.sampled_from([-0.7, -0.3, 0, 0.1, 0.7]), rev=st.booleans(),
       acc=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(5, 15)),
       gz=st.floats(-2, 2))
def test_measurement_mapping_round_trip(x, y, yaw, pitch, roll, speed, thr, steer, rev, acc, gz):
    m = {"x": x, "y": y, "z": 0.0, "pitch": pitch, "yaw": yaw, "roll": roll, "speed": speed,
         "Throttle": thr, "Steer": steer, "Brake": 0.0, "Reverse": rev, "Hand brake": False,
         "Manual": False, "Gear": -1 if rev else 1, "acc_x": acc[0], "acc_y": acc[1],
         "acc_z": acc[2], "gyr_x": 0.0, "gyr_y": 0.0, "gyr_z": gz, "compass": 0.0,
         "lat": 0.0, "lon": 0.0}
    fr = measurement_to_frame(m)
    fr = {k: np.asarray(v, FRAME_FIELDS[k][0]) for k, v in fr.items()}
    back = frame_to_measurement(fr)
    for k in ("x", "y", "z", "pitch", "yaw", "roll"):
        assert back[k] == pytest.approx(m[k], abs=1e-9)
    for k in ("speed", "Throttle", "Steer", "acc_x", "acc_y", "acc_z", "gyr_z"):
        assert back[k] == pytest.approx(m[k], abs=1e-5)
    assert back["Reverse"] == rev and back["Gear"] == m["Gear"]
    d = (math.degrees(back["compass"]) - (yaw + 90)) % 360  # compass: 0 = north (-y_carla)
    assert min(d, 360 - d) == pytest.approx(0, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0, 100), min_size=1, max_size=20))
def test_depth_code_round_trip(values):
    d = np.asarray(values)
    assert np.allclose(decode_depth(encode_depth(d)), d, atol=1000 / (2 ** 24 - 1))


def test_imported_dataset_trains(tmp_path):
    """The point of the importer: the original layout trains with parking-train."""
    from tests.synthroutes import write_tiny_config
    from trainer.train import main as train_main

    write_carla_sample(tmp_path / "src", n_frames=16, h=96, w=128)
    assert main(["import-carla", str(tmp_path / "src"), str(tmp_path / "routes")]) == 0
    cfg = write_tiny_config(tmp_path)
    rc = train_main(["--data", str(tmp_path / "routes"), "--config", str(cfg), "--epochs", "1",
                     "--out", str(tmp_path / "run"), "--device", "cpu"])
    assert rc in (0, None)
    assert (tmp_path / "run" / "last.pt").is_file()
