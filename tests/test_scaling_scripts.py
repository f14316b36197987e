"""The scheduler recipes of docs/scaling.md, run here as far as one machine allows: the
Slurm array script's task for two shard ids at once (as two array tasks would run), and the
multi-node training script's per-node part as two "nodes" on localhost (CPU, gloo)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from reliability_helpers import ROOT, env, run
from synthroutes import make_dataset, write_tiny_config

SCRIPTS = ROOT / "docs" / "scaling"
COLLECT = SCRIPTS / "slurm-collect.sbatch"
TRAIN = SCRIPTS / "slurm-train.sbatch"


@pytest.mark.parametrize("script", [COLLECT, TRAIN], ids=lambda p: p.name)
def test_the_scripts_parse_and_run_as_they_are(script):
    assert os.access(script, os.X_OK)
    p = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True,
                       check=False)
    assert p.returncode == 0, p.stderr


def test_an_array_task_without_its_id_says_so():
    p = subprocess.run([str(COLLECT)], env={k: v for k, v in env().items()
                                             if not k.startswith("SLURM_")},
                       capture_output=True, text=True, timeout=30, check=False)
    assert p.returncode != 0 and "sbatch --array=1-N" in p.stderr


@pytest.mark.slow
def test_two_array_tasks_fill_one_dataset_and_one_manifest(tmp_path):
    out = tmp_path / "data"
    procs = []
    for k in (1, 2):  # side by side, as two tasks of `sbatch --array=1-2` on two nodes
        e = {**env(), "SLURM_ARRAY_TASK_ID": str(k), "SLURM_ARRAY_TASK_COUNT": "2",
             "OUT": str(out), "RENDER_WORKERS": "0"}
        procs.append(subprocess.Popen([str(COLLECT), "--limit", "1", "--image-size", "64x48"],
                                      env=e, cwd=tmp_path, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True))
    for p in procs:
        o, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-2000:] + o[-2000:]
    folder = out / "gen2b"
    manifest = json.loads((folder / "manifest.json").read_text())
    files = sorted(folder.glob("*.h5"))
    assert len(files) == 2 and sorted(manifest["routes"]) == sorted(f.stem for f in files)
    import h5py

    shards = sorted(str(h5py.File(f, "r").attrs["shard"]) for f in files)
    assert shards == ["1/2", "2/2"]
    p = run("parking-data", "verify", folder, timeout=300)
    assert p.returncode == 0 and "all good" in p.stdout, p.stdout + p.stderr


@pytest.mark.slow
def test_the_training_script_as_two_nodes_on_localhost(tmp_path):
    data = make_dataset(tmp_path / "routes", n_train=2, n_val=1, n_frames=20, h=60, w=80)
    out = tmp_path / "run"
    procs = []
    for node in (0, 1):
        e = {**env(), "NNODES": "2", "NODE_RANK": str(node), "HEAD_NODE": "127.0.0.1",
             "GPUS_PER_NODE": "1", "DEVICE": "cpu", "DATA": str(data), "OUT": str(out),
             "CONFIG": str(write_tiny_config(tmp_path)), "RDZV_PORT": "29747",
             "SLURM_JOB_ID": f"test-{os.getpid()}"}
        procs.append(subprocess.Popen([str(TRAIN), "--node", "--epochs", "1"], env=e,
                                      cwd=ROOT, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True))
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["world_size"] == 2 and len(s["param_digests"]) == 2
    assert s["param_digests"][0] == s["param_digests"][1]
    assert Path(out / "last.pt").is_file()
