"""The closed-loop test's speed paths: the model's cropped cameras give the policy the same
input as the full-size render, and an interrupted test resumed gives the same report."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scenarios.render import gl
from scenarios.render.cameras import CAMERAS

REPO = Path(__file__).resolve().parents[1]


def _world():
    from scenarios.tasks.presets import test_protocol
    from trainer.evaluation.episode import make_world

    task = test_protocol(slots=("2-3",), starts=1).routes[0]
    return make_world(task), task


@pytest.mark.skipif(not gl.gl_available(), reason="no GL context")
@pytest.mark.parametrize("preset", ["cpu", "paper"])
def test_cropped_cameras_give_the_policy_nearly_the_same_input(preset):
    import torch

    from scenarios.render.sensors import CameraRig
    from trainer.training.config import MODEL_PRESETS
    from trainer.training.observation import crop_cameras, model_inputs

    from controls.command import Command

    cfg = MODEL_PRESETS[preset]
    world, task = _world()
    try:
        world.reset(task.start_pose)  # the first pose of a test, then 1 s of driving
        full = CameraRig(world)
        crop = CameraRig(world, crop_cameras(CAMERAS, cfg))
        assert [(c.width, c.height) for c in crop.cameras] == [(256, 256)] * 4
        for ticks in (0, 30):
            for _ in range(ticks):
                world.step(Command(0.6, 0.0, 0.3, False))
            inputs = []
            for rig, rgb_only in ((full, False), (crop, True)):
                frames = rig.render(rgb_only=rgb_only)
                if rgb_only:
                    assert all(f.depth is None and f.classes is None for f in frames.values())
                images = np.stack([frames[c.name].rgb for c in rig.cameras])
                inputs.append(model_inputs(images, rig.intrinsics(), rig.extrinsics(),
                                           np.zeros(3), np.zeros(3), cfg))
            a, b = inputs
            assert a["images"].shape == (4, 3, cfg.image_size, cfg.image_size)
            # the same pixel centres: equal but for a few edge pixels (other clip planes
            # round a triangle's window coordinates differently, so an edge pixel may go to
            # the neighbouring surface): in uint8 levels, mean |difference| ~0.002, about
            # 0.1 % of the values differ; after the cpu resize to 48 px by a few levels
            d = ((a["images"] - b["images"]).abs() * 255 * 0.226).round()
            assert float(d.mean()) < 0.02 and float((d > 0).float().mean()) < 0.01
            if preset == "cpu":
                assert float(d.max()) < 10
            assert torch.allclose(a["intrinsics"], b["intrinsics"], atol=1e-4)
            assert torch.equal(a["extrinsics"], b["extrinsics"])
    finally:
        world.close()


def test_crop_cameras_keep_a_camera_whose_crop_is_off_centre():
    from trainer.training.config import CPU
    from trainer.training.observation import crop_cameras

    odd = replace(CAMERAS[0], width=401)  # margin 145 px: not a whole pixel each side
    assert crop_cameras((odd,), CPU) == (odd,)
    (c,) = crop_cameras(CAMERAS[:1], CPU)
    assert c.focal == pytest.approx(CAMERAS[0].focal)


# ------------------------------------------------------------------ resume
EXPERT = ["--driver", "expert", "--slots", "2-3,3-5", "--starts", "2", "--workers", "1"]
TIMING = {"ait_s"}


def _report(out: Path) -> dict:
    """Every report file, less the wall-time fields (AIT, wall_s, workers)."""
    summary = json.loads((out / "summary.json").read_text())
    summary.pop("AIT")
    for k in ("wall_s", "workers"):
        summary["run"].pop(k)
    csvs = {}
    for name in ("epoch_0.csv", "mean.csv", "std.csv"):
        csvs[name] = [row.split(",")[:-1] for row in (out / name).read_text().splitlines()]
    tasks = [{k: v for k, v in json.loads(line).items() if k not in TIMING}
             for line in (out / "tasks.jsonl").read_text().splitlines()]
    return {"summary": summary, "csv": csvs, "tasks": tasks}


def _lines(out: Path) -> int:
    p = out / "tasks.jsonl"
    return len(p.read_text().splitlines()) if p.exists() else 0


def test_interrupted_and_resumed_test_gives_the_same_report(tmp_path, capsys):
    from trainer.evaluation.evaluate import main

    whole = tmp_path / "whole"
    assert main(EXPERT + ["--out", str(whole)]) == 0
    part = tmp_path / "part"
    assert main(EXPERT + ["--max-tasks", "1", "--out", str(part)]) == 0
    assert _lines(part) == 1 and not (part / "summary.json").exists()
    assert main(EXPERT + ["--max-tasks", "1", "--resume", "--out", str(part)]) == 0
    assert _lines(part) == 2
    with open(part / "tasks.jsonl", "a") as f:  # killed while writing the third line
        f.write('{"route_id": "test-e0-s0')
    # other settings are refused, the log is kept
    assert main(EXPERT[:-2] + ["--starts", "3", "--resume", "--out", str(part)]) == 2
    assert "other settings" in capsys.readouterr().err
    # the rest on two workers
    assert main(EXPERT[:-1] + ["2", "--resume", "--out", str(part)]) == 0
    assert "resuming: 2/4 tasks done" in capsys.readouterr().err
    assert _report(part) == _report(whole)
    # --resume of a finished test runs nothing and writes the same reports
    assert main(EXPERT + ["--resume", "--out", str(part)]) == 0
    assert _report(part) == _report(whole)
    # without --resume a finished test is refused; --overwrite starts it afresh
    before = (part / "tasks.jsonl").read_bytes()
    assert main(EXPERT + ["--max-tasks", "1", "--out", str(part)]) == 2
    assert "holds a test already" in capsys.readouterr().err
    assert (part / "tasks.jsonl").read_bytes() == before
    assert main(EXPERT + ["--max-tasks", "1", "--overwrite", "--out", str(part)]) == 0
    assert _lines(part) == 1 and not (part / "summary.json").exists()


def test_damaged_log_is_one_line(tmp_path, capsys):
    from trainer.evaluation.evaluate import main

    out = tmp_path / "ev"
    assert main(EXPERT + ["--max-tasks", "2", "--out", str(out)]) == 0
    lines = (out / "tasks.jsonl").read_text().splitlines()
    (out / "tasks.jsonl").write_text("garbage\n" + lines[1] + "\n")
    assert main(EXPERT + ["--resume", "--out", str(out)]) == 2
    assert "line 1 is not a task result" in capsys.readouterr().err


@pytest.mark.slow
def test_killed_test_resumes_to_the_same_report(tmp_path):
    """A real kill -9 after some tasks, then --resume, against an uninterrupted run."""
    from trainer.evaluation.evaluate import main

    args = ["--driver", "expert", "--slots", "2-3,3-5,2-11", "--starts", "6",
            "--workers", "2"]
    whole = tmp_path / "whole"
    assert main(args + ["--out", str(whole)]) == 0
    part = tmp_path / "part"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "trainer.evaluation.evaluate", *args, "--out",
                             str(part)], env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.time()
    while _lines(part) < 3 and proc.poll() is None and time.time() - t0 < 120:
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGKILL)  # the test and its workers
    proc.wait()
    killed_at = _lines(part)
    assert 3 <= killed_at < 18, killed_at
    assert main(args + ["--resume", "--out", str(part)]) == 0
    assert _report(part) == _report(whole)


def test_model_test_resumed_gives_the_same_report(tmp_path):
    """A random tiny `cpu` checkpoint, 2 tasks of 2 s: one, then the other on resume."""
    import torch

    from trainer.training.config import CPU
    from trainer.evaluation.evaluate import main
    from trainer.training.model import build_model

    threads = torch.get_num_threads()
    torch.manual_seed(0)
    ckpt = tmp_path / "tiny.pt"
    torch.save({"model": build_model(CPU).state_dict(), "model_config": CPU.to_dict(),
                "step": 0}, ckpt)
    args = ["--checkpoint", str(ckpt), "--slots", "3-9", "--starts", "2", "--time-limit",
            "2", "--workers", "1"]
    try:
        assert main(args + ["--out", str(tmp_path / "whole")]) == 0
        assert main(args + ["--max-tasks", "1", "--out", str(tmp_path / "part")]) == 0
        assert main(args + ["--resume", "--out", str(tmp_path / "part")]) == 0
    finally:
        torch.set_num_threads(threads)
    assert _report(tmp_path / "part") == _report(tmp_path / "whole")
    summary = json.loads((tmp_path / "part" / "summary.json").read_text())
    assert summary["run"]["camera_view"] == "model" and summary["run"]["tasks"] == 2
