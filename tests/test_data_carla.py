"""import-carla / export-carla on a sample written as the original generator writes it
(500 x 500 top-down at 5 px/m included), checked against a reader that follows the
original loader (tests/carla_loader.py)."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from PIL import Image

from collector.dataset.carla import (decode_depth, encode_depth, frame_to_measurement,
                                measurement_to_frame, pil_grey)
from collector.dataset.cli import main
from collector.dataset.routefile import CAMERA_NAMES, FRAME_FIELDS, RouteFile, list_routes
from collector.dataset.verify import verify_dataset
from tests import carla_loader
from tests.carla_sample import GOAL, PARKED, ROAD_CAR, write_carla_sample

TASK1 = ("Town04_Opt", "12_04_10_17_50", "task1")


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
    task = sample.joinpath(*TASK1)
    fr, sensors, _, k, _, _, _ = load(imported.joinpath(*TASK1[:2], "task1.h5"))
    m = json.loads((task / "measurements" / "0003.json").read_text())
    i = 3
    assert fr["time"][i] == pytest.approx(0.3)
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
    assert fr["gear"][9] == -1 and fr["command"][9, 3] == 1  # the file says "Gear": "R"
    rgb = np.asarray(Image.open(task / "rgb_left" / "0003.png").convert("RGB"))  # RGBA file
    assert np.array_equal(sensors["left"]["rgb"][i], rgb)
    code = np.asarray(Image.open(task / "depth_left" / "0003.png").convert("RGB")).astype(float)
    metres = 1000 * (code[..., 0] + 256 * code[..., 1] + 65536 * code[..., 2]) / (2 ** 24 - 1)
    d = sensors["left"]["depth"][i].astype(float)
    near = metres < 100
    assert np.allclose(d[near], metres[near], rtol=1e-3)  # float16 storage
    assert np.all(d[~near] == 100.0)  # far plane clipped to the schema's 100 m
    assert np.all(sensors["left"]["classes"] == 255)  # no semantic camera in CARLA
    assert k[0, 0, 0] == pytest.approx(40 / (2 * math.tan(math.radians(50))))
    assert k[0, 0, 2] == 20 and k[0, 1, 2] == 15


def test_import_bev_is_the_original_loaders_target(sample, imported):
    """The 500 x 500 raster lands on our 200 x 200 cells exactly where the original loader's
    2x up-sampling and 200 px crop puts it; vehicles are its grey 75, nothing else."""
    task = sample.joinpath(*TASK1)
    bev = load(imported.joinpath(*TASK1[:2], "task1.h5"))[2]
    assert bev.shape[1:] == (200, 200) and set(np.unique(bev)) == {0, 1, 2}
    rows, cols = PARKED[0]  # raster pixel (r, c) of the central 100 x 100 -> cells 2 (r - 200)
    block = bev[:, 2 * (rows.start - 200):2 * (rows.stop - 200),
                2 * (cols.start - 200):2 * (cols.stop - 200)]
    assert np.all(block == 1)
    rows, cols = ROAD_CAR  # green 128 over the road bit: grey 90, not a vehicle to the loader
    assert not np.any(bev[:, 2 * (rows.start - 200):2 * (rows.stop - 200),
                          2 * (cols.start - 200):2 * (cols.stop - 200)] == 1)
    frames = [f for t, f in carla_loader.samples(sample, "Town04_Opt") if t == task]
    assert frames == list(range(10, 12))  # 16 frames: hist 10, future 4
    for f in frames:
        seg = carla_loader.read(task, f, image_crop=30)["segmentation"][::-1]  # rows back
        assert np.array_equal(bev[f] == 1, seg == 1)
        ours, theirs = bev[f] == 2, seg == 2  # the slot drawn from the goal by both
        assert (ours & theirs).sum() / (ours | theirs).sum() > 0.8


def test_topdown_of_another_size_needs_its_scale(sample, tmp_path, capsys):
    src = tmp_path / "src"
    shutil.copytree(sample.joinpath(*TASK1), src.joinpath(*TASK1))
    for f in (src.joinpath(*TASK1) / "topdown").glob("*.png"):  # 250 px at 2.5 px/m
        Image.open(f).resize((250, 250), Image.NEAREST).save(f)
    assert main(["import-carla", str(src), str(tmp_path / "a")]) == 1
    err = capsys.readouterr().err
    assert "top-down raster is 250x250 px" in err and "--topdown-ppm" in err
    assert main(["import-carla", str(src), str(tmp_path / "b"), "--topdown-ppm", "2.5"]) == 0
    assert load(list_routes(tmp_path / "b")[0])[2][:, 22:66, 14:26].min() == 1
    assert main(["import-carla", str(src), str(tmp_path / "c"), "--topdown-ppm", "25"]) == 1
    assert "covers 10 m, the BEV needs 20 m" in capsys.readouterr().err
    assert main(["import-carla", str(src), str(tmp_path / "d"), "--topdown-ppm", "0"]) == 2
    assert main(["import-carla", str(src), str(tmp_path / "d"), "--workers", "0"]) == 2


def test_pil_grey_is_bit_exact():
    """Our greyscale of cv2's BGR equals PIL's convert('L'), which the loader uses, for every
    one of the 2^24 colours."""
    v = np.arange(2 ** 24, dtype=np.uint32)
    rgb = np.stack([v & 255, (v >> 8) & 255, v >> 16], -1).astype(np.uint8).reshape(4096, 4096, 3)
    assert np.array_equal(pil_grey(rgb[..., ::-1]), np.asarray(Image.fromarray(rgb).convert("L")))


def test_import_verify_inspect_and_workers(sample, imported, tmp_path, capsys):
    two = tmp_path / "two"
    assert main(["import-carla", str(sample), str(two), "--workers", "2"]) == 0
    for a, b in zip(list_routes(imported), list_routes(two), strict=True):
        fa, sa, ba, *_ = load(a)
        fb, sb, bb, *_ = load(b)
        assert all(np.array_equal(fa[n], fb[n], equal_nan=True) for n in FRAME_FIELDS)
        assert np.array_equal(ba, bb)
        assert all(np.array_equal(sa[c][f], sb[c][f]) for c in CAMERA_NAMES for f in sa[c])
    assert main(["verify", str(two)]) == 0
    capsys.readouterr()
    assert main(["inspect", str(two), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["routes"] == 3 and info["frames"] == 48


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
    for n in range(16):
        m0 = json.loads((src / "measurements" / f"{n:04d}.json").read_text())
        m1 = json.loads((exp / "measurements" / f"{n:04d}.json").read_text())
        for key in ("x", "y", "z", "pitch", "yaw", "roll", "speed", "Throttle", "Steer",
                    "Brake", "acc_x", "acc_y", "acc_z", "gyr_z"):
            assert m1[key] == pytest.approx(m0[key], abs=1e-4), key
        for key in ("Reverse", "Hand brake", "Gear"):
            assert m1[key] == m0[key], key
        for c in CAMERA_NAMES:
            a, b = (Image.open(d / f"rgb_{c}" / f"{n:04d}.png") for d in (exp, src))
            assert a.mode == b.mode == "RGBA"  # as CARLA's save_to_disk
            assert np.array_equal(np.asarray(a), np.asarray(b))
        a, b = (Image.open(d / "topdown" / f"encoded_{n:04d}.png") for d in (exp, src))
        assert a.size == b.size == (500, 500) and a.mode == b.mode == "RGB"
        grey, orig = (np.asarray(x.convert("L")) for x in (a, b))
        # the 20 m the BEV holds comes back; the rest of the 100 m view is unknown (0)
        c = slice(200, 300)
        assert np.array_equal(grey[c, c] == 75, orig[c, c] == 75)
        assert not np.any(np.delete(np.delete(grey, c, 0), c, 1))
    assert (exp / "lidar").is_dir()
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
    from trainer.training.train import main as train_main

    write_carla_sample(tmp_path / "src", n_frames=16, h=96, w=128)
    assert main(["import-carla", str(tmp_path / "src"), str(tmp_path / "routes")]) == 0
    cfg = write_tiny_config(tmp_path)
    rc = train_main(["--data", str(tmp_path / "routes"), "--config", str(cfg), "--epochs", "1",
                     "--out", str(tmp_path / "run"), "--device", "cpu"])
    assert rc in (0, None)
    assert (tmp_path / "run" / "last.pt").is_file()


def test_export_reads_back_as_the_original_loader_reads_it(tmp_path, recorded_routes):
    """A route driven in the real pybullet world, exported, then read by the steps of the
    original loader: images, depth, BEV target, goal, motion and controls agree with ours."""
    route = tmp_path / "routes" / "train" / "r.h5"  # the session's 17 frames, copied
    route.parent.mkdir(parents=True)
    shutil.copyfile(recorded_routes.short, route)
    out = tmp_path / "exported"
    assert main(["export-carla", str(route), str(out)]) == 0
    fr, sensors, bev, *_ = load(route)
    found = carla_loader.samples(out, "Town04_Opt")
    assert [f for _, f in found] == [10, 11, 12]  # 17 frames: hist 10, future 4
    task = found[0][0]
    top = Image.open(task / "topdown" / "encoded_0010.png")
    assert top.size == (500, 500)
    grey = np.asarray(top.convert("L"))
    outside = np.ones(grey.shape, bool)
    outside[200:300, 200:300] = False
    assert np.any(grey[outside] == 75)  # the full 100 m view, rendered from the scene
    h, w = sensors["front"]["rgb"].shape[1:3]
    crop = min(h, w)
    r0, c0 = h // 2 - crop // 2, w // 2 - crop // 2
    for _, f in found:
        d = carla_loader.read(task, f, image_crop=crop)
        for ci, c in enumerate(CAMERA_NAMES):
            assert np.array_equal(d["image"][ci], sensors[c]["rgb"][f, r0:r0 + crop, c0:c0 + crop])
            ours = sensors[c]["depth"][f, r0:r0 + crop, c0:c0 + crop].astype(np.float32)
            np.testing.assert_allclose(d["depth"][ci], ours, atol=1e-4)
        seg = d["segmentation"][::-1]  # the loader flips rows; ours: row 0 ahead
        for cls, iou in ((1, 0.85), (2, 0.8)):
            a, b = seg == cls, bev[f] == cls
            assert a.any() and (a & b).sum() / (a | b).sum() > iou, cls
        te = fr["target_ego"][f]
        assert d["target_point"][:2] == pytest.approx([te[0], -te[1]], abs=1e-3)
        dyaw = (d["target_point"][2] + math.degrees(te[2]) + 180) % 360 - 180
        assert dyaw == pytest.approx(0, abs=1e-3)
        assert d["ego_motion"][0] == pytest.approx(fr["speed_kmh"][f], abs=1e-4)
        cmd = fr["command"][f + 1:f + 5]
        want = np.stack([np.where(cmd[:, 1] != 0, -cmd[:, 1], cmd[:, 0]), -cmd[:, 2],
                         cmd[:, 3]], -1)
        np.testing.assert_allclose(d["controls"], want, atol=1e-6)
