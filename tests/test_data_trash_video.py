"""parking-data delete / restore (a real collected dataset) and parking-data video
(frame count and size read back with OpenCV)."""

import hashlib
import json
import shutil

import cv2
import pytest

from collector.collect import Collection, CollectionConfig
from collector.dataset.cli import main
from collector.dataset.routefile import list_routes
from collector.dataset.trash import TRASH_DIR, trashed_ids
from collector.dataset.video import frame_size
from controls.expert.driver import ExpertDriver
from scenarios.presets import load_custom_schedule
from collector_helpers import write_schedule


def _collect(root, schedule_path, limit):
    sched = load_custom_schedule(schedule_path)
    cfg = CollectionConfig(out=root, driver_name="auto", paced=False, limit=limit,
                           render_workers=0, image_size=(48, 36), renderer="tiny")
    c = Collection(sched, cfg)
    c.prepare()
    return c.run(ExpertDriver())


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("trash")
    sched = write_schedule(root)
    _collect(root / "out", sched, 2)
    return root, sched, root / "out" / "tiny"


def _hashes(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.glob("*.h5"))}


def _routes(folder):
    return json.loads((folder / "manifest.json").read_text())["routes"]


def test_delete_then_restore_gives_back_the_same_dataset(dataset, tmp_path, capsys):
    root, sched, src = dataset
    folder = tmp_path / "tiny"
    shutil.copytree(src, folder)
    before, entries = _hashes(folder), _routes(folder)
    assert len(before) == 2
    rid = sorted(entries)[0]
    assert main(["delete", str(folder), rid]) == 0
    assert rid not in _routes(folder) and f"{rid}.h5" not in _hashes(folder)
    assert trashed_ids(folder) == [rid]
    assert [p.stem for p in list_routes(folder)] == [sorted(entries)[1]]  # out of every listing
    assert main(["verify", str(folder)]) == 0
    # unknown id, already deleted: one line each, exit 1
    assert main(["delete", str(folder), rid, "nope"]) == 1
    err = capsys.readouterr().err
    assert "already in the trash" in err and "nope: no such route file" in err
    assert main(["restore", str(folder), rid]) == 0
    assert _hashes(folder) == before and _routes(folder) == entries
    assert not (folder / TRASH_DIR).exists()
    assert main(["verify", str(folder)]) == 0


def test_a_deleted_route_is_driven_again(dataset, tmp_path, capsys):
    root, sched, src = dataset
    out = tmp_path / "out"
    shutil.copytree(src, out / "tiny")
    rid = sorted(_routes(out / "tiny"))[0]
    assert main(["delete", str(out / "tiny"), rid]) == 0
    summary = _collect(out, sched, 1)  # the first route not in the manifest: the deleted one
    assert summary.driven == 1 and rid in _routes(out / "tiny")
    assert (out / "tiny" / f"{rid}.h5").exists()
    # the trash still holds the old drive; restoring over the new one is refused
    assert main(["restore", str(out / "tiny"), rid]) == 1
    assert "driven again" in capsys.readouterr().err


def test_usage_errors(tmp_path, capsys):
    assert main(["delete", str(tmp_path / "missing"), "x"]) == 2
    assert main(["restore", str(tmp_path), "x"]) == 1
    assert "no manifest and no route files" in capsys.readouterr().err


def test_video_frame_count_and_size(dataset, tmp_path, capsys):
    _, _, folder = dataset
    path = sorted(folder.glob("*.h5"))[0]
    out = tmp_path / "v.mp4"
    assert main(["video", str(path), "--out", str(out)]) == 0
    cap = cv2.VideoCapture(str(out))
    n = 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        n += 1
        assert (img.shape[1], img.shape[0]) == frame_size()
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    cap.release()
    from collector.dataset.routefile import RouteFile

    with RouteFile(path) as rf:
        assert n == rf.n_frames > 0


def test_video_all_with_progress(dataset, tmp_path, capsys):
    _, _, folder = dataset
    assert main(["video", "--all", str(folder), "--out", str(tmp_path / "vids")]) == 0
    out, err = capsys.readouterr()
    assert "2 written" in out and "2/2" in err
    assert len(list((tmp_path / "vids").glob("*.mp4"))) == 2
    assert main(["video", str(folder)]) == 2  # a folder without --all
