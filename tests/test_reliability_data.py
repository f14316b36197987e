"""Unreadable route files are named and counted by every reader, ``parking-data delete``
removes one, and the training cache rebuilds an entry whose files are damaged."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from reliability_helpers import ROOT, env, run
from synthroutes import make_route


@pytest.fixture
def dataset(tmp_path):
    """One good route and one junk ``.h5`` beside it (the collector's layout)."""
    data = tmp_path / "data"
    make_route(data / "synthetic-0001.h5", 16, seed=1, h=24, w=32)
    (data / "junk.h5").write_bytes(b"not an HDF5 file at all" * 10)
    return data


def test_inspect_counts_and_names_the_unreadable_file(dataset):
    p = run("parking-data", "inspect", dataset)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert "2 routes (1 unreadable)" in p.stdout
    assert any("junk.h5" in ln and "unreadable" in ln for ln in p.stdout.splitlines())


def test_video_all_counts_it_as_failed(dataset, tmp_path):
    p = run("parking-data", "video", dataset, "--all", "--out", tmp_path / "videos")
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "1 failed" in p.stdout
    assert [ln for ln in p.stderr.splitlines() if "junk.h5" in ln and ln.startswith("FAIL")]


def test_verify_names_it(dataset):
    p = run("parking-data", "verify", dataset)
    assert p.returncode != 0 and "Traceback" not in p.stderr
    assert f"FAIL  {dataset / 'junk.h5'}" in p.stdout


def test_delete_moves_a_file_that_is_not_a_route_into_the_trash(dataset):
    junk = (dataset / "junk.h5").read_bytes()
    p = run("parking-data", "delete", dataset, "junk")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "1 route(s) moved to the trash" in p.stdout
    assert not (dataset / "junk.h5").exists()
    assert (dataset / "trash" / "junk.h5.trashed").read_bytes() == junk
    p = run("parking-data", "restore", dataset, "junk")  # and back, byte for byte
    assert p.returncode == 0 and (dataset / "junk.h5").read_bytes() == junk


# ---------------------------------------------------------------------- the training cache
BUILD = """
import sys
import torch
torch.set_num_threads(1)
from trainer.training.cache import CachedDataset
from trainer.training.config import load_config
mcfg, _ = load_config(sys.argv[1])
ds = CachedDataset([sys.argv[2]], mcfg, cache_dir=sys.argv[3], build_workers=0)
x = ds[0]
print(len(ds), float(x["images"].double().sum()))
"""


def _build(cfg, route, cache):
    return subprocess.run([sys.executable, "-c", BUILD, str(cfg), str(route), str(cache)],
                          env=env(), cwd=ROOT, capture_output=True, text=True, timeout=300)


def _damage(entry, kind):
    images = entry / "images.npy"
    if kind == "random-bytes":
        data = bytearray(images.read_bytes())
        mid = len(data) // 2
        data[mid:mid + 256] = np.random.default_rng(0).integers(0, 256, 256, np.uint8).tobytes()
        images.write_bytes(bytes(data))
    elif kind == "truncated":
        images.write_bytes(images.read_bytes()[:-100])
    elif kind == "broken-header":
        data = bytearray(images.read_bytes())
        data[10:40] = b"{'descr': garbage!!!!!!!!!!!!!"[:30]
        images.write_bytes(bytes(data))
    elif kind == "missing-seg":
        (entry / "seg.npy").unlink()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["random-bytes", "truncated", "broken-header", "missing-seg"])
def test_a_damaged_cache_entry_is_rebuilt_with_one_warning(tmp_path, kind):
    from synthroutes import write_tiny_config

    cfg = write_tiny_config(tmp_path)
    route = make_route(tmp_path / "data" / "r.h5", 16, seed=3, h=48, w=64)
    cache = tmp_path / "cache"
    first = _build(cfg, route, cache)
    assert first.returncode == 0, first.stderr[-2000:]
    (entry,) = [p for p in cache.iterdir() if p.is_dir()]
    _damage(entry, kind)
    again = _build(cfg, route, cache)
    assert again.returncode == 0 and "Traceback" not in again.stderr, again.stderr[-2000:]
    warn = [ln for ln in again.stderr.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "damaged" in warn[0] and "rebuilding it" in warn[0], warn
    assert again.stdout == first.stdout  # the same samples as before the damage
    third = _build(cfg, route, cache)  # whole again: no warning
    assert "warning" not in third.stderr and third.stdout == first.stdout
