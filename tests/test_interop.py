"""``parking-data export-lerobot`` and ``parking-data view`` (docs/interop.md), on real
routes the collector records here (two gen2b routes, train and val, and one dynamic route
with moving agents; 48 x 36 cameras, TinyRenderer), read back with readers no one here
wrote: Rerun's ``rerun.experimental.LeRobotReader`` and its RRD reader, pyarrow and PyAV
following LeRobot's v3.0 layout."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow", reason="the lerobot extra: pip install -e '.[lerobot]'")
av = pytest.importorskip("av", reason="the lerobot extra: pip install -e '.[lerobot]'")
rr = pytest.importorskip("rerun", reason="the lerobot extra: pip install -e '.[lerobot]'")
import pyarrow.parquet as pq  # noqa: E402

from collector.cli import main as collect_main  # noqa: E402
from collector.dataset import lerobot as lr  # noqa: E402
from collector.dataset import lerobot_episode  # noqa: E402
from collector.dataset import lerobot_format  # noqa: E402
from collector.dataset.cli import main as data_main  # noqa: E402
from collector.dataset.rerunview import read_recording  # noqa: E402
from collector.dataset.routefile import CAMERA_NAMES, RouteFile, list_routes  # noqa: E402

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
FAST = ["--driver", "expert", "--headless", "--no-tui", "--image-size", "48x36",
        "--renderer", "tiny", "--render-workers", "0"]


@pytest.fixture(scope="module")
def routes(tmp_path_factory):
    """DATA/gen2b: the first train and the first val route of gen2b; DATA/dynamic: the
    first route of the dynamic preset (six moving agents). Recorded by parking-collect."""
    data = tmp_path_factory.mktemp("interop") / "data"
    for extra in (["--scenario", "gen2b", "--limit", "1"],
                  ["--scenario", "gen2b", "--split", "val", "--limit", "1"],
                  ["--scenario", "dynamic", "--limit", "1"]):
        assert collect_main([*extra, *FAST, "--out", str(data)]) == 0
    paths = list_routes(data)
    assert len(paths) == 3
    return data, paths


@pytest.fixture(scope="module")
def exported(routes, tmp_path_factory):
    data, paths = routes
    out = tmp_path_factory.mktemp("export") / "lerobot"
    assert data_main(["export-lerobot", str(data), str(out)]) == 0
    return data, paths, out


def _routes_by_id(paths):
    out = {}
    for p in paths:
        with RouteFile(p) as rf:
            out[rf.attrs["route_id"]] = p
    return out


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def _decode(path: Path) -> tuple[list[np.ndarray], list[float]]:
    with av.open(str(path)) as c:
        frames, ts = [], []
        for f in c.decode(video=0):
            frames.append(f.to_ndarray(format="rgb24"))
            ts.append(float(f.pts * f.time_base))
    return frames, ts


def test_the_export_follows_lerobot_v3_read_with_pyarrow_and_pyav(exported):
    data, paths, out = exported
    info = json.loads((out / "meta" / "info.json").read_text())
    by_id = _routes_by_id(paths)
    lengths = {}
    for rid, p in by_id.items():
        with RouteFile(p) as rf:
            lengths[rid] = rf.n_frames
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_episodes"] == 3 and info["total_frames"] == sum(lengths.values())
    assert info["splits"] == {"train": "0:2", "val": "2:3"}  # the files' (the manifest's)
    assert info["features"]["observation.state"]["names"] == list(lerobot_format.STATE_NAMES)
    assert info["features"]["action"]["names"] == ["throttle", "brake", "steer", "reverse"]
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    tasks = pq.read_table(out / "meta" / "tasks.parquet").to_pylist()
    task_of = {t["task_index"]: t["task"] for t in tasks}
    assert [e["episode_index"] for e in eps] == [0, 1, 2]
    assert sorted(e["route_id"] for e in eps) == sorted(by_id)
    frm = 0
    all_actions = []
    for e in eps:
        rid, n = e["route_id"], e["length"]
        with RouteFile(by_id[rid]) as rf:
            fr = rf.load_frames()
            spec = rf.route_spec
            rgb = {c: rf.camera(c).rgb[()] for c in CAMERA_NAMES}
            agents = rf.agents
        assert n == lengths[rid] and e["dataset_from_index"] == frm
        assert e["dataset_to_index"] == frm + n
        assert e["tasks"] == [f"reverse into slot {spec['target_slot']}"]
        assert (e["seed"], e["slot"], e["weather"], e["condition"]) == (
            spec["seed"], spec["target_slot"], spec["weather"], "noon")
        assert e["agents"] == len(agents) and json.loads(e["agents_json"]) == agents
        assert e["split"] == spec["split"]
        table = pq.read_table(out / info["data_path"].format(
            chunk_index=e["data/chunk_index"], file_index=e["data/file_index"])).to_pydict()
        action = np.array(table["action"], np.float32)
        assert action.shape == (n, 4)
        assert np.array_equal(action, fr["command"][:, :4])  # every frame: the route's command
        assert np.array_equal(np.array(table["expert_label"], np.float32), fr["label"][:, :4],
                              equal_nan=True)
        assert table["driver"] == fr["driver"].astype(int).tolist()
        assert table["index"] == list(range(frm, frm + n))
        assert table["frame_index"] == list(range(n))
        assert set(table["episode_index"]) == {e["episode_index"]}
        assert {task_of[t] for t in table["task_index"]} == set(e["tasks"])
        state = np.array(table["observation.state"], np.float32)
        assert np.array_equal(state[:, 0], fr["speed_kmh"])
        assert np.array_equal(state[:, 5:8], fr["target_ego"])
        all_actions.append(action)
        for cam in CAMERA_NAMES:
            key = f"observation.images.{cam}"
            video = out / info["video_path"].format(
                video_key=key, chunk_index=e[f"videos/{key}/chunk_index"],
                file_index=e[f"videos/{key}/file_index"])
            frames, ts = _decode(video)
            t0, t1 = e[f"videos/{key}/from_timestamp"], e[f"videos/{key}/to_timestamp"]
            assert len(frames) == n and t0 == 0.0 and t1 == pytest.approx(n / 10)
            assert np.allclose(ts, np.arange(n) / 10)
            worst = min(_psnr(f, rgb[cam][i]) for i, f in enumerate(frames))
            assert worst >= 35.0, f"{rid} {cam}: {worst:.1f} dB"
        frm += n
    stats = json.loads((out / "meta" / "stats.json").read_text())
    allv = np.concatenate(all_actions)
    assert np.allclose(stats["action"]["mean"], allv.mean(0), atol=1e-5)
    assert np.allclose(stats["action"]["std"], allv.std(0), atol=1e-5)
    assert stats["action"]["count"] == [len(allv)]
    card = (out / "README.md").read_text()
    assert card.startswith("---\nlicense: mit\n") and "- LeRobot" in card
    assert "**Episodes**: 3" in card and "gen2b" in card and "dynamic" in card


def test_rerun_lerobot_reader_finds_every_episode_and_streams_it(exported, tmp_path):
    _, paths, out = exported
    from rerun.experimental import LeRobotReader

    reader = LeRobotReader(out)
    assert reader.version == "v3" and reader.episodes() == [0, 1, 2]
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    for e in eps:
        rrd = tmp_path / f"episode_{e['episode_index']}.rrd"
        reader.stream(e["episode_index"]).write_rrd(str(rrd), application_id="parking",
                                                     recording_id=f"ep{e['episode_index']}")
        got = {}
        from rerun.chunk import RrdReader

        for ch in RrdReader(rrd).store().stream():
            if "frame_index" in ch.timeline_names:
                got.setdefault(ch.entity_path, set()).update(
                    ch.to_record_batch().column("frame_index").to_pylist())
        want = set(range(e["length"]))
        for ent in ("/action", "/observation.state", "/expert_label", "/task",
                    *(f"/observation.images.{c}" for c in CAMERA_NAMES)):
            assert got.get(ent) == want, ent


def test_an_interrupted_export_resumes_and_a_foreign_folder_is_refused(routes, tmp_path,
                                                                       monkeypatch, capsys):
    data, _ = routes
    out = tmp_path / "lerobot"
    real = lerobot_episode.export_episode
    calls = []

    def stop_at_second(*a, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(lr, "export_episode", stop_at_second)
    with pytest.raises(KeyboardInterrupt):
        lr.export_lerobot(data, out)
    assert not (out / "meta" / "info.json").exists()
    (out / "data" / "chunk-000" / "file-001.parquet.partial").write_bytes(b"half")
    monkeypatch.setattr(lr, "export_episode", real)
    assert data_main(["export-lerobot", str(data), str(out)]) == 0
    o = capsys.readouterr().out
    assert "resuming: 1 of 3 episode(s) already exported" in o
    assert "3 episode(s) (2 written, 1 already there)" in o
    assert not list(out.rglob("*.partial"))
    assert json.loads((out / "meta" / "info.json").read_text())["total_episodes"] == 3
    # the same command again: nothing to do, the same dataset
    assert data_main(["export-lerobot", str(data), str(out)]) == 0
    assert "(0 written, 3 already there)" in capsys.readouterr().out
    # another selection into it, and a folder of other files: refused, one line, exit 2
    assert data_main(["export-lerobot", str(data), str(out), "--limit", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another selection" in err[0]
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert data_main(["export-lerobot", str(data), str(other)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds other files (notes.txt" in err[0]
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]


def test_unreadable_and_drive_only_routes_are_named_and_counted(routes, tmp_path, capsys):
    from synthroutes import make_route

    data, paths = routes
    src = tmp_path / "data"
    src.mkdir()
    shutil.copy(paths[0], src / paths[0].name)
    (src / "broken.h5").write_bytes(b"not hdf5 at all")
    make_route(src / "drive_only.h5", n_frames=5, sensors=False)
    out = tmp_path / "out"
    assert data_main(["export-lerobot", str(src), str(out), "--split", "train"]) == 0
    cap = capsys.readouterr()
    assert "1 episode(s)" in cap.out and "2 route(s) skipped" in cap.out
    assert "skipped " + str(src / "broken.h5") + ": unreadable" in cap.err
    assert "skipped " + str(src / "drive_only.h5") + ": drive-only" in cap.err


def test_without_the_extra_one_line_and_exit_2(routes, tmp_path, monkeypatch, capsys):
    data, paths = routes
    monkeypatch.setitem(sys.modules, "av", None)  # import av -> ImportError
    assert data_main(["export-lerobot", str(data), str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["parking-data: export-lerobot needs av, not installed here: "
                   "pip install -e '.[lerobot]'"]
    assert not (tmp_path / "o").exists()
    monkeypatch.setitem(sys.modules, "rerun", None)
    assert data_main(["view", str(paths[0]), "--save", str(tmp_path / "v.rrd")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install -e '.[lerobot]'" in err[0]


@pytest.mark.parametrize("pix_fmt, video_hw", [("yuv444p", (35, 47)), ("yuv420p", (36, 48))])
def test_odd_camera_sizes(tmp_path, pix_fmt, video_hw):
    """A model-view size need not be even: 4:4:4 encodes it as it is, 4:2:0 pads one
    row and column (the last repeated) and the frames' top-left 35 x 47 are the images."""
    from synthroutes import make_route

    src = make_route(tmp_path / "d" / "r.h5", n_frames=12, h=35, w=47)
    out = tmp_path / "out"
    res = lr.export_lerobot(src.parent, out, lerobot_format.ExportOptions(pix_fmt=pix_fmt))
    assert res.complete and res.episodes == 1
    info = json.loads((out / "meta" / "info.json").read_text())
    feat = info["features"]["observation.images.front"]
    assert feat["shape"] == [*video_hw, 3] and feat["info"]["video.pix_fmt"] == pix_fmt
    frames, _ = _decode(lerobot_format.video_file(out, 0, "observation.images.front"))
    with RouteFile(src) as rf:
        rgb = rf.camera("front").rgb[()]
    assert len(frames) == 12 and frames[0].shape == (*video_hw, 3)
    if pix_fmt == "yuv444p":  # 4:2:0 halves the colour of these noisy synthetic frames
        assert min(_psnr(f[:35, :47], rgb[i]) for i, f in enumerate(frames)) >= 35.0


def test_task_texts():
    assert lr.task_text({"target_slot": "2-2"}) == "reverse into slot 2-2"
    assert lr.task_text({"target_slot": "3-5", "manoeuvre": "nose-in"}) == \
        "drive nose-in into slot 3-5"
    assert lr.task_text({"target_slot": "P-3"}) == "parallel park in bay P-3"


def test_view_save_read_back_with_rerun(routes, tmp_path, capsys):
    _, paths = routes
    for p in paths:
        with RouteFile(p) as rf:
            n, has_agents = rf.n_frames, bool(rf.agents)
            labelled = set(np.flatnonzero(~np.isnan(rf.load_frames()["label"][:, 0])).tolist())
        rrd = tmp_path / f"{p.stem}.rrd"
        assert data_main(["view", str(p), "--save", str(rrd)]) == 0
        assert f"wrote {rrd} ({n} frames" in capsys.readouterr().out
        got = read_recording(rrd)
        per_frame = [f"/cameras/{c}/{k}" for c in CAMERA_NAMES for k in ("rgb", "depth",
                                                                         "classes")]
        per_frame += ["/bev/classes", "/top/car", "/plots/speed_kmh", "/plots/driver"]
        per_frame += [f"/plots/command/{c}" for c in ("throttle", "brake", "steer", "reverse")]
        for ent in per_frame:
            assert got.get(ent) == set(range(n)), ent
        for ent in ("/cameras", "/bev", "/top/lot", "/top/target", "/top/path"):
            assert ent in got and got[ent] == set(), ent  # static
        assert got.get("/plots/label/steer") == labelled
        assert ("/top/agents" in got) == has_agents
        if has_agents:
            assert got["/top/agents"] == set(range(n))


def test_lerobots_own_loader_reads_the_export(request):
    """The lines of docs/interop.md, "Load it with LeRobot". LeRobot imports torchvision,
    which does not load beside this machine's CPU torch wheel (torchvision::nms does not
    exist): skipped where it cannot import."""
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except Exception as exc:  # noqa: BLE001 - ImportError, or torchvision's RuntimeError
        pytest.skip(f"LeRobot does not import here ({type(exc).__name__}: "
                    f"{str(exc).splitlines()[0] if str(exc) else ''}); it needs torchvision")
    _, _, out = request.getfixturevalue("exported")
    ds = LeRobotDataset("local/parking", root=out)
    assert ds.num_episodes == 3
    item = ds[0]
    assert tuple(item["action"].shape) == (4,)
    assert tuple(item["observation.images.front"].shape) == (3, 36, 48)


def test_image_stats_from_histograms_equal_the_float_figures():
    """The export's image stats (per-channel histograms) equal min / max / mean / std
    taken over a float copy of the same pixels."""
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, (6, 17, 23, 3), dtype=np.uint8)
    frames[..., 1] = frames[..., 1] // 4 + 60  # a channel that spans part of the range
    v = frames.reshape(-1, 3).astype(np.float64) / 255.0
    got = lerobot_episode._image_stats(frames)
    for key, want in (("min", v.min(0)), ("max", v.max(0)), ("mean", v.mean(0)),
                      ("std", v.std(0))):
        np.testing.assert_allclose(np.asarray(got[key]).reshape(3), want, atol=1e-12)
    assert np.asarray(got["min"]).shape == (3, 1, 1) and got["count"] == [6]
