"""parking-pipeline at a tiny size: the expert's collection, training, the closed-loop test,
one DAgger round (the policy drives the failures with the expert's labels), the report; the
stage bookkeeping (stop, rerun, skip), bad input and the test-scene guard."""

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
from collector_helpers import write_schedule
from synthroutes import write_tiny_config

from collector.dataset.routefile import DRIVER_CODES
from scenarios.tasks import presets
from trainer.loop.pipeline import main

ROOT = Path(__file__).resolve().parents[1]

# two routes (one train, one val) on a scene that is not a test scene
TWO_ROUTES = """\
name = "pipe"
[[block]]
slots = ["2-4"]
seeds = [501]
train = ["near-left"]
val = ["near-right"]
"""


def tiny_args(tmp_path, schedule, out, *extra):
    return ["--schedule", str(schedule), "--out", str(out), "--image-size", "64x48",
            "--config", str(write_tiny_config(tmp_path)), "--epochs", "1", "--threads", "1",
            "--eval-slots", "3-9", "--eval-starts", "1", "--time-limit", "3",
            "--dagger-time-limit", "3", "--renderer", "tiny", *extra]


def pipeline(args):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "trainer.loop.pipeline", *args], capture_output=True,
                       text=True, timeout=300, env=env, cwd=ROOT, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    return p


def test_the_recipe_end_to_end_with_one_dagger_round_stopped_and_resumed(tmp_path):
    out = tmp_path / "pipe"
    args = tiny_args(tmp_path, write_schedule(tmp_path, TWO_ROUTES, "pipe.toml"), out,
                     "--rounds", "1")
    pipeline(args + ["--stop-after", "train"])
    state = json.loads((out / "pipeline.json").read_text())["stages"]
    assert state["collect"]["status"] == state["train-0"]["status"] == "done"
    assert "eval-0" not in state and not (out / "eval-0").exists()
    assert (out / "run-0" / "last.pt").is_file()

    # the rerun: collect and train-0 are skipped, the rest runs, with the held-out test
    p = pipeline(args + ["--held-out"])
    assert "collect: done" in p.stderr and "skipped" in p.stderr
    state = json.loads((out / "pipeline.json").read_text())["stages"]
    names = ["collect", "train-0", "eval-0", "dagger-1", "train-1", "eval-1", "held-out",
             "report"]
    assert list(state) == names and all(state[n]["status"] == "done" for n in names)
    assert state["collect"]["runs"] == 1 and state["train-0"]["runs"] == 1
    assert all(state[n]["wall_s"] > 0 for n in names)

    expert = sorted(p.name for p in (out / "data" / "pipe").glob("*.h5"))
    assert expert == ["pipe-s501-2-4-w0-near-left.h5", "pipe-s501-2-4-w0-near-right.h5"]
    # the tiny policy fails its test task: DAgger drives the failure schedule, labelled
    assert state["dagger-1"]["schedule"].endswith("dagger-1-schedule/failures.toml")
    # the paper's split: the shadow failure on 3-9 is driven on 3-8 and 3-10, under the
    # weathers that put the shadow there (2 and 1), on fresh seeds
    dagger = sorted((out / "data" / "dagger-1").rglob("*.h5"))
    assert [p.name for p in dagger] == ["failures-s1000-3-8-w2-far-left.h5",
                                        "failures-s1001-3-10-w1-far-left.h5"]
    n_model = 0
    for path in dagger:
        with h5py.File(path) as f:
            drv, label = f["frames/driver"][()], f["frames/label"][()]
        assert (drv == DRIVER_CODES["model"]).all() and not np.isnan(label).any()
        n_model += len(drv)
    assert state["train-1"]["data"]["labelled_frames"] == n_model
    assert state["train-1"]["seeded_from"].endswith("run-0/last.pt")  # fine-tuned

    report = json.loads((out / "report.json").read_text())
    assert [r["round"] for r in report["rounds"]] == [0, 1]
    r0, r1 = report["rounds"]
    assert r0["TSR"] is not None and r0["tasks"] == 1
    assert r1["expert_frames_used"] == r0["expert_frames_used"] + n_model
    assert r1["wall_s_to_here"] > r0["wall_s_to_here"]
    assert "| stage | wall s | cumulative s |" in (out / "report.md").read_text()
    held = report["held_out"]  # the last policy on unseen scenes: seeds from 9000
    assert held["tasks"] == 1 and held["initial_seed"] == 9000 and held["round"] == 1
    task = json.loads((out / "held-out" / "tasks.jsonl").read_text().splitlines()[0])
    assert task["seed"] == 9000 and task["slot"] == "3-9"
    assert "Held-out scenes" in (out / "report.md").read_text()
    st = json.loads((out / "pipeline.json").read_text())["stages"]
    evals = sum(st[f"eval-{k}"]["wall_s"] for k in (0,))
    assert abs(r1["compute_s_to_here"] - (r1["wall_s_to_here"] - st["eval-1"]["wall_s"]
                                          - evals)) < 0.05  # the tests are not compute
    from PIL import Image

    with Image.open(out / "report.png") as im:  # the curves: a real figure
        assert im.size[0] > 800 and len(set(im.convert("L").getdata())) > 10


def test_a_schedule_on_a_test_slot_is_refused_before_anything_runs(tmp_path, capsys):
    """The paper's split: a pipeline whose schedule targets a test slot (or is a test scene)
    is refused in one line naming the routes (first few and the count), exit 2."""
    scene = presets.test_protocol(epochs=1).routes[0]  # seed 0 on 2-1
    text = (f'name = "leak"\n[[block]]\nslots = ["{scene.target_slot}", "2-3", "2-4"]\n'
            f'seeds = [{scene.seed}, 77]\ntrain = ["near-left", "far-left"]\n')
    out = tmp_path / "leak"
    assert main(tiny_args(tmp_path, write_schedule(tmp_path, text, "leak.toml"), out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("parking-pipeline: --schedule "), err
    assert "8 routes may not be trained on" in err and "and 5 more" in err
    assert f"leak-s000-{scene.target_slot}-w0-near-left (test slot {scene.target_slot})" in err
    assert not out.exists()  # nothing collected, no record


def test_a_test_slot_route_in_the_data_stops_before_training(tmp_path, capsys):
    """A route on a test slot (or a held-out seed) that reached OUT/data some other way is
    refused before training: one line naming the routes, exit 1; the record says so."""
    from synthroutes import make_route

    from trainer.training.data import split_problems

    out = tmp_path / "leak"
    leak = out / "data" / "other"
    make_route(leak / "a.h5", 16, seed=5, slot_id="2-3", h=24, w=32)
    make_route(leak / "b.h5", 16, seed=9001, slot_id="2-4", h=24, w=32)
    make_route(leak / "c.h5", 16, seed=6, slot_id="2-6", h=24, w=32)
    assert [(p.name, why) for p, why in split_problems(sorted(leak.glob("*.h5")))] == [
        ("a.h5", "test slot 2-3"), ("b.h5", "held-out seed 9001")]
    one = 'name = "one"\n[[block]]\nslots = ["2-4"]\nseeds = [501]\ntrain = ["near-left"]\n'
    args = tiny_args(tmp_path, write_schedule(tmp_path, one, "one.toml"), out)
    assert main(args + ["--image-size", "32x24"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("parking-pipeline: ") and "2 routes may not be trained on" in err
    assert "a.h5 (test slot 2-3)" in err and "b.h5 (held-out seed 9001)" in err
    state = json.loads((out / "pipeline.json").read_text())["stages"]
    assert state["collect"]["status"] == "done"
    assert state["train-0"]["status"] == "failed" and not (out / "run-0").exists()
    assert "2 routes may not be trained on" in state["train-0"]["error"]


def test_the_record_survives_sigterm_mid_stage(tmp_path):
    """SIGTERM while a stage runs (a real subprocess, killed during its collection): one
    line, exit 143, and pipeline.json marks the stage interrupted with its wall time so far;
    the same command then finishes the stage."""
    import signal
    import time

    out = tmp_path / "term"
    args = tiny_args(tmp_path, write_schedule(tmp_path, TWO_ROUTES, "pipe.toml"), out,
                     "--stop-after", "collect")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-m", "trainer.loop.pipeline", *args], cwd=ROOT,
                         env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    lines = []
    try:
        for line in p.stderr:  # the stage has begun once the pipeline names its command
            lines.append(line)
            if line.startswith("parking-pipeline: parking-collect "):
                break
        state = json.loads((out / "pipeline.json").read_text())["stages"]
        assert state["collect"]["status"] == "running"
        time.sleep(1.5)
        p.send_signal(signal.SIGTERM)
        lines += p.stderr.readlines()
        assert p.wait(timeout=120) == 143, "".join(lines)[-3000:]
    finally:
        if p.poll() is None:
            p.kill()
    last = [ln for ln in lines if ln.strip()][-1]
    assert last.startswith("parking-pipeline: interrupted by SIGTERM while a stage ran")
    rec = json.loads((out / "pipeline.json").read_text())["stages"]["collect"]
    assert rec["status"] == "interrupted" and rec["stopped_by"] == "SIGTERM"
    assert rec["wall_s"] >= 1.5 and rec["runs"] == 1
    pipeline(args)  # the dataset lock was released: the rerun completes the stage
    rec = json.loads((out / "pipeline.json").read_text())["stages"]["collect"]
    assert rec["status"] == "done" and rec["runs"] == 2 and "stopped_by" not in rec
    assert len(list((out / "data" / "pipe").glob("*.h5"))) == 2


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    sched = write_schedule(tmp_path, TWO_ROUTES, "pipe.toml")
    cases = [[], ["--out", str(tmp_path / "a")],
             ["--scenario", "nope", "--out", str(tmp_path / "a")],
             ["--schedule", str(sched), "--out", str(tmp_path / "a"), "--rounds", "-1"],
             ["--schedule", str(sched), "--out", str(tmp_path / "a"), "--stop-after", "eval-3"],
             ["--schedule", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "a")],
             ["--schedule", str(sched), "--out", str(tmp_path / "a"), "--noise", "bogus"]]
    for argv in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("parking-pipeline: ") and err.count("\n") == 1, (argv, err)
    # a folder made by another pipeline is refused
    out = tmp_path / "b"
    out.mkdir()
    (out / "pipeline.json").write_text(json.dumps({"recipe": {"rounds": 3}, "stages": {}}))
    assert main(["--schedule", str(sched), "--out", str(out)]) == 2
    assert "other options" in capsys.readouterr().err
    # a cut-short record: one line, and the file is left as it was
    cut = tmp_path / "c"
    cut.mkdir()
    (cut / "pipeline.json").write_text('{"recipe": {"scen')
    assert main(["--schedule", str(sched), "--out", str(cut)]) == 2
    err = capsys.readouterr().err
    assert "is damaged" in err and err.count("\n") == 1, err
    assert (cut / "pipeline.json").read_text() == '{"recipe": {"scen'


def test_data_stats_reads_version_1_routes(tmp_path):
    """Routes recorded before schema 2 (no driver or label columns) count as expert frames:
    the pipeline adopts an existing collection without a KeyError."""
    from synthroutes import make_dataset

    from trainer.loop.pipeline import data_stats

    root = make_dataset(tmp_path / "d", n_train=2, n_val=1, n_frames=12)
    for p in sorted(root.rglob("*.h5"))[:2]:
        with h5py.File(p, "r+") as h5:
            for k in ("driver", "label", "takeover", "takeover_event"):
                if k in h5["frames"]:
                    del h5["frames"][k]
            h5.attrs["schema_version"] = 1
            h5.attrs["driver"] = "auto"  # the collector's expert, as gen2b was recorded
            h5.attrs.pop("outcome", None)
    st = data_stats(root, include_failed=False)
    assert st["routes"] == 3 and st["frames"] == 36
    assert st["expert_frames"] == 24 and st["labelled_frames"] == 0  # the scripted one: 0


def test_curves_from_a_points_file(tmp_path, capsys):
    from trainer.loop.learning_curves import main as curves

    pts = tmp_path / "points.csv"
    pts.write_text("series,label,wall_s,expert_frames,TSR,tasks\n"
                   "BC,e2,6000,26000,2.1,96\nBC,e12,9000,26000,20,96\n"
                   "DAgger,r1,10000,30000,30,96\n")
    assert curves([str(pts), str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 10_000
    pts.write_text("series,label,wall_s\nBC,e2,6000\n")
    assert curves([str(pts), str(tmp_path / "d.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing columns" in err[0] and not (tmp_path / "d.png").exists()
