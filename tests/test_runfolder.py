"""Every output folder knows its kind (scenarios/tools/runfolder.py): each command refuses a
folder another command wrote, or files none of ours wrote, in one line with exit 2, and
leaves every byte there as it was; resume takes its settings from what was recorded."""

from __future__ import annotations

import json

import pytest

from reliability_helpers import assert_one_line, run, snapshot
from scenarios.tools import runfolder
from synthroutes import make_dataset, write_tiny_config

EVAL_TASKS = ("--slots", "3-9", "--starts", "1", "--renderer", "tiny", "--time-limit", "20")


def _eval_folder(out):
    """A folder as a finished parking-eval leaves it."""
    out.mkdir(parents=True)
    (out / "tasks.jsonl").write_text('{"route_id": "test-e0-s000-3-9", "outcome": "TSR"}\n')
    (out / "run.json").write_text('{"driver": "expert", "status": "finished"}\n')
    (out / "summary.json").write_text('{"TSR": 100.0}\n')
    (out / "report.md").write_text("# Closed-loop test\n")
    return snapshot(out)


def _train_folder(out):
    """A folder as a finished parking-train leaves it (the bytes do not matter here)."""
    out.mkdir(parents=True)
    (out / "last.pt").write_bytes(b"not read: the folder is refused first")
    (out / "summary.json").write_text('{"status": "finished", "step": 4, "epochs": 1}\n')
    (out / "metrics.csv").write_text("step,loss\n")
    return snapshot(out)


def test_kinds_from_markers_and_from_files(tmp_path):
    assert runfolder.folder_kind(tmp_path / "missing") == "empty"
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / ".lock").write_text("")
    assert runfolder.folder_kind(tmp_path / "e") == "empty"
    _eval_folder(tmp_path / "ev")
    assert runfolder.folder_kind(tmp_path / "ev") == "eval"
    _train_folder(tmp_path / "tr")
    assert runfolder.folder_kind(tmp_path / "tr") == "train"
    (tmp_path / "d" / "gen2b").mkdir(parents=True)
    (tmp_path / "d" / "gen2b" / "manifest.json").write_text("{}")
    assert runfolder.folder_kind(tmp_path / "d") == "dataset"
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("mine")
    assert runfolder.folder_kind(tmp_path / "x") is None
    runfolder.mark(tmp_path / "x", "pipeline")  # the marker wins over the files
    assert runfolder.folder_kind(tmp_path / "x") == "pipeline"
    with pytest.raises(runfolder.FolderKindError, match="holds a pipeline's folder"):
        runfolder.check(tmp_path / "x", "train")
    assert runfolder.check(tmp_path / "x", "pipeline") == "pipeline"


@pytest.mark.parametrize("files", [
    {"report.md": "# someone's report\n", "report.json": '{"theirs": 1}\n'},
    {"run-0/keep.txt": "keep me\n", "eval-0/summary.json": '{"TSR": 50.0}\n'},
])
def test_the_recipe_refuses_a_folder_it_did_not_make(tmp_path, files):
    out = tmp_path / "P"
    for name, text in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    before = snapshot(out)
    p = run("parking-pipeline", "--scenario", "gen2b", "--out", out, timeout=120)
    assert_one_line(p, 2, "nothing there was touched; give an empty or new --out")
    assert snapshot(out) == before


def test_train_refuses_a_finished_test(tmp_path):
    out = tmp_path / "E"
    before = _eval_folder(out)
    (tmp_path / "data").mkdir()
    for extra in ((), ("--overwrite",), ("--resume",)):
        p = run("parking-train", "--data", tmp_path / "data", "--out", out, *extra)
        assert_one_line(p, 2, f"--out {out} holds a closed-loop test (made by parking-eval)")
        assert snapshot(out) == before


def test_eval_refuses_a_training_run(tmp_path):
    out = tmp_path / "R"
    before = _train_folder(out)
    for extra in ((), ("--overwrite",), ("--resume",)):
        p = run("parking-eval", "--driver", "expert", "--out", out, *EVAL_TASKS, *extra)
        line = assert_one_line(p, 2, f"--out {out} holds a training run (made by parking-train)")
        assert "holds a test already" not in line
        assert snapshot(out) == before


def test_collect_refuses_a_training_run_and_foreign_files(tmp_path):
    for out, before in ((tmp_path / "R", _train_folder(tmp_path / "R")),
                        (tmp_path / "X", None)):
        if before is None:
            out.mkdir()
            (out / "thesis.tex").write_text("\\section{mine}\n")
            before = snapshot(out)
        p = run("parking-collect", "--scenario", "gen2b", "--driver", "expert", "--headless",
                "--no-tui", "--limit", "1", "--out", out, timeout=120)
        assert_one_line(p, 2, "nothing there was touched")
        assert snapshot(out) == before


def test_eval_refuses_a_bad_schedule_before_making_the_folder(tmp_path):
    out = tmp_path / "ev"
    for args in (("--protocol", "parallel", "--slots", "2-5", "--starts", "1"),
                 ("--initial-seed", "-1", "--slots", "3-9", "--starts", "1"),
                 ("--protocol", "parallel", "--starts", "5"),
                 ("--slots", "P-3", "--starts", "1")):  # a parallel slot in the paper's test
        p = run("parking-eval", "--driver", "expert", "--out", out, *args)
        assert_one_line(p, 2, "")
        assert not out.exists(), args


def test_a_lerobot_export_is_named_in_another_commands_refusal(tmp_path):
    """export-lerobot's folder (its plan file is its marker) is refused as what it is."""
    out = tmp_path / "export"
    out.mkdir()
    (out / runfolder.EXPORT_PLAN).mkdir()
    (out / runfolder.EXPORT_PLAN / "plan.json").write_text("{}")
    (out / "README.md").write_text("a dataset card\n")
    before = snapshot(out)
    p = run("parking-eval", "--driver", "expert", "--out", out, "--slots", "2-1",
            "--starts", "1")
    assert_one_line(p, 2, "a LeRobot export")
    assert snapshot(out) == before


def test_eval_starts_default_to_all_of_the_protocols():
    """``--starts`` left out means every start of the protocol: 6, and 4 for parallel (the
    parallel test's own command, ``--protocol parallel`` alone, is not refused)."""
    from trainer.evaluation.evaluate import parse_config

    assert parse_config(["--driver", "expert"]).starts == 6
    assert parse_config(["--driver", "expert", "--protocol", "parallel"]).starts == 4
    assert parse_config(["--driver", "expert", "--protocol", "parallel",
                         "--starts", "2"]).starts == 2


@pytest.mark.parametrize("record", [
    {"recipe": [], "stages": {}},
    {"recipe": {}, "stages": {"collect": "done"}},
    {"recipe": {}, "stages": {"collect": {"status": "done", "runs": 1}}},
])
def test_a_recipe_record_of_the_wrong_shape_is_one_line(tmp_path, record):
    out = tmp_path / "P"
    out.mkdir()
    (out / "pipeline.json").write_text(json.dumps(record))
    before = snapshot(out)
    p = run("parking-pipeline", "--scenario", "gen2b", "--out", out, timeout=120)
    assert_one_line(p, 2, "is damaged")
    assert snapshot(out) == before


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("data"), n_train=1, n_val=1, n_frames=16,
                        h=48, w=64)


def test_resume_keeps_the_recorded_epochs_and_marks_the_run(data, tmp_path):
    cfg = write_tiny_config(tmp_path)
    out = tmp_path / "run"
    p = run("parking-train", "--data", data, "--config", cfg, "--epochs", 1, "--out", out)
    assert p.returncode == 0, p.stderr[-2000:]
    assert runfolder.folder_kind(out) == "train"
    assert json.loads((out / runfolder.MARKER).read_text())["kind"] == "train"
    last = (out / "last.pt").read_bytes()
    p = run("parking-train", "--data", data, "--config", cfg, "--out", out, "--resume")
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads((out / "summary.json").read_text())["epochs"] == 1
    assert (out / "last.pt").read_bytes() == last  # nothing trained past the recorded end
    # the eval of this run refuses its folder too
    p = run("parking-eval", "--checkpoint", out / "last.pt", "--out", out, *EVAL_TASKS)
    assert_one_line(p, 2, "holds a training run")
