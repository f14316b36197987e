"""parking-collect end to end with the expert: complete HDF5 routes read back, --limit,
--shard, background rendering, and bad input (one line, non-zero exit, nothing touched)."""

import json

import numpy as np
import pytest

from collector.cli import main
from collector.dataset.routefile import RouteFile, list_routes
from collector.dataset.schemacheck import validate_route_file
from controls.command import PAPER_GRID
from scenarios.core import goal
from scenarios.tasks.custom import load_custom_schedule
from collector_helpers import FAST_ARGS, write_schedule


def collect(capsys, tmp_path, *extra):
    sched = write_schedule(tmp_path)
    rc = main(["--schedule", str(sched), "--driver", "expert", "--out", str(tmp_path / "out"),
               *FAST_ARGS, *extra])
    out, err = capsys.readouterr()
    return rc, out, err


def on_grid(values, step, lo, hi):
    v = np.asarray(values, dtype=float)
    return bool(np.all((v >= lo - 1e-6) & (v <= hi + 1e-6))
                and np.allclose(np.round(v / step) * step, v, atol=1e-5))


def check_complete_route(path, spec):
    assert validate_route_file(path, require_complete=True) == []
    with RouteFile(path) as rf:
        assert rf.is_complete and rf.route_spec == spec.to_dict()
        assert rf.scene_spec["seed"] == spec.seed and rf.attrs["driver"] == "auto"
        f = rf.load_frames()
        n = rf.n_frames
        assert n > 50 and f["time"].shape == (n,)
        assert np.allclose(np.diff(f["time"]), 0.1)
        cmd = f["command"]
        assert on_grid(cmd[:, 0], PAPER_GRID.throttle_step, 0, PAPER_GRID.throttle_max)
        assert on_grid(cmd[:, 1], PAPER_GRID.brake_step, 0, PAPER_GRID.brake_max)
        assert on_grid(cmd[:, 2], PAPER_GRID.steer_step, -PAPER_GRID.steer_max,
                       PAPER_GRID.steer_max)
        assert set(np.unique(f["gear"])) <= {-1, 1} and -1 in f["gear"]
        assert np.array_equal(f["gear"] == -1, cmd[:, 3] == 1)
        # the start pose, and parked at the end
        assert np.allclose(f["pose"][0, [0, 1, 5]], [spec.start_pose.x, spec.start_pose.y,
                                                       spec.start_pose.yaw])
        x, y, yaw = f["pose"][-1, [0, 1, 5]]
        assert goal.SUCCESS_WINDOW.contains(goal.parking_error(x, y, yaw, spec.target_slot))
        assert f["speed_kmh"][-1] < goal.STOPPED_SPEED_KMH
        for cam in ("front", "left", "right", "rear"):
            c = rf.camera(cam)
            assert c.rgb.shape == (n, 36, 48, 3) and c.rgb.dtype == np.uint8
            assert c.depth.shape == (n, 36, 48) and c.classes.shape == (n, 36, 48)
        rgb = rf.camera("front").rgb[n // 2]
        assert rgb.std() > 5  # an image, not a blank
        assert rf.intrinsics.shape == (4, 3, 3) and rf.extrinsics.shape == (4, 4, 4)
        assert rf.intrinsics[0, 0, 2] == pytest.approx(24.0)  # principal point at W/2
        bev = rf.bev[()]
        assert bev.shape == (n, 200, 200) and (bev[-1] == 2).any()  # target slot under the car
        return n


def test_limit_one_twice_gives_two_complete_routes(capsys, tmp_path):
    sched = load_custom_schedule(write_schedule(tmp_path))
    rc, out, err = collect(capsys, tmp_path, "--limit", "1", "--render-workers", "0")
    assert rc == 0, err
    folder = tmp_path / "out" / "tiny"
    files = list_routes(folder)
    assert [p.stem for p in files] == [sched.routes[0].route_id]
    n0 = check_complete_route(files[0], sched.routes[0])
    assert "routes complete: train 1/2, val 0/1" in out and str(folder) in out
    created = RouteFile(files[0]).attrs["created"]
    before = files[0].read_bytes()

    rc, out, err = collect(capsys, tmp_path, "--limit", "1", "--render-workers", "0")
    assert rc == 0, err
    files = list_routes(folder)
    assert [p.stem for p in files] == sorted(r.route_id for r in sched.routes[:2])
    assert (folder / f"{sched.routes[0].route_id}.h5").read_bytes() == before  # untouched
    with RouteFile(folder / f"{sched.routes[0].route_id}.h5") as rf:
        assert rf.attrs["created"] == created
    check_complete_route(folder / f"{sched.routes[1].route_id}.h5", sched.routes[1])
    m = json.loads((folder / "manifest.json").read_text())
    assert m["preset"] == "tiny" and set(m["routes"]) == {r.route_id for r in sched.routes[:2]}
    assert {e["status"] for e in m["routes"].values()} == {"complete"}
    assert m["routes"][sched.routes[0].route_id]["n_frames"] == n0
    assert "this run: 1 driven, 1 rendered, 0 attempts discarded" in out


def test_shard_and_background_worker(capsys, tmp_path):
    sched = load_custom_schedule(write_schedule(tmp_path))
    rc, out, err = collect(capsys, tmp_path, "--shard", "2/2", "--render-workers", "1")
    assert rc == 0, err
    files = list_routes(tmp_path / "out" / "tiny")
    assert [p.stem for p in files] == [sched.routes[1].route_id]  # index 1 of 0, 1, 2
    check_complete_route(files[0], sched.routes[1])
    assert "sensors rendered" in out
    rc, out, err = collect(capsys, tmp_path, "--split", "val", "--limit", "0")
    assert rc == 0 and "routes complete: val 0/1" in out


def test_unknown_scenario(capsys, tmp_path):
    rc = main(["--scenario", "gen9", "--driver", "auto", "--out", str(tmp_path), *FAST_ARGS])
    out, err = capsys.readouterr()
    assert rc == 2 and err.count("\n") == 1 and "unknown scenario 'gen9'" in err
    assert list(tmp_path.iterdir()) == []


def test_unwritable_out(capsys, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    sched = write_schedule(tmp_path)
    rc = main(["--schedule", str(sched), "--driver", "auto", "--out", str(blocker / "sub"),
               *FAST_ARGS])
    out, err = capsys.readouterr()
    assert rc == 1 and err.count("\n") == 1 and "cannot write to --out" in err
    assert blocker.read_text() == "x"


@pytest.mark.parametrize("change,msg", [({"preset": "gen2b"}, "preset 'gen2b', not 'tiny'"),
                                        ({"schema_version": 0}, "schema version 0")])
def test_dataset_of_another_preset_or_schema(capsys, tmp_path, change, msg):
    folder = tmp_path / "out" / "tiny"
    folder.mkdir(parents=True)
    text = json.dumps({"manifest_version": 1, "schema_version": 1, "preset": "tiny",
                       "routes": {}, **change})
    (folder / "manifest.json").write_text(text)
    rc, out, err = collect(capsys, tmp_path)
    assert rc == 1 and err.count("\n") == 1 and msg in err
    assert (folder / "manifest.json").read_text() == text
    assert [p.name for p in folder.iterdir() if p.name != ".lock"] == ["manifest.json"]


def test_corrupt_route_file(capsys, tmp_path):
    folder = tmp_path / "out" / "tiny"
    folder.mkdir(parents=True)
    bad = folder / "tiny-s001-2-4-w0-near-left.h5"
    bad.write_bytes(b"not an hdf5 file")
    leftover = folder / "tiny-s001-2-4-w0-near-right.h5.partial"
    leftover.write_bytes(b"half")
    rc, out, err = collect(capsys, tmp_path)
    assert rc == 1 and err.count("\n") == 1
    assert "corrupt route file" in err and bad.name in err
    assert bad.read_bytes() == b"not an hdf5 file" and leftover.exists()  # nothing touched
    assert sorted(p.name for p in folder.iterdir() if p.name != ".lock") == sorted(
        [bad.name, leftover.name])
