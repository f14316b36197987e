"""Training cache: equal samples, rebuilt on a config or route change, whole after a kill;
KV-cache decoding gives the uncached decoder's tokens."""

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from trainer.training.cache import CachedDataset, config_key, ensure_cache
from trainer.training.config import CPU, PAPER
from trainer.training.data import RouteDataset
from trainer.training.model import build_model
from synthroutes import make_route

ROOT = Path(__file__).resolve().parents[1]


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert torch.equal(a[k], b[k]), k


@pytest.mark.parametrize("cfg", [CPU, replace(PAPER, image_crop=128, image_size=64)],
                         ids=["cpu", "paper-geometry"])
def test_cached_sample_equals_route_sample(tmp_path, cfg):
    paths = [make_route(tmp_path / f"r{i}.h5", n_frames=20, seed=i, h=150, w=200)
             for i in range(2)]
    routes = RouteDataset(paths, cfg, train=True, seed=5)
    cached = CachedDataset(paths, cfg, train=True, seed=5, cache_dir=tmp_path / "c", log=None)
    assert len(cached) == len(routes) == 2 * 6
    for i in range(len(routes)):
        for epoch in (0, 3):  # the jitter differs by epoch and is the same in both
            assert_same(cached[(i, epoch)], routes[(i, epoch)])
    val = CachedDataset(paths, cfg, train=False, cache_dir=tmp_path / "c", log=None)
    assert_same(val[4], RouteDataset(paths, cfg, train=False)[4])
    assert val.build_stats["built"] == 0  # the same entries, not built again
    routes.close()


def test_rebuilt_when_config_or_route_changes(tmp_path):
    cache = tmp_path / "c"
    p = make_route(tmp_path / "r.h5", n_frames=16, seed=1, h=60, w=80)
    entries, st = ensure_cache([p], CPU, cache, log=None)
    assert st["built"] == 1 and st["frames"] == 2 and st["frames_per_s"] > 0
    assert ensure_cache([p], CPU, cache, log=None)[1]["built"] == 0
    # a field that shapes the arrays -> a new entry; one that does not -> the same
    other = replace(CPU, image_size=64)
    assert config_key(other) != config_key(CPU)
    e2, st = ensure_cache([p], other, cache, log=None)
    assert st["built"] == 1 and e2 != entries
    assert config_key(replace(CPU, heads=2, target_jitter=0)) == config_key(CPU)
    # touching the file (same bytes) re-hashes it but keeps the entry
    os.utime(p, ns=(time.time_ns(), time.time_ns() + 10**9))
    e1, st = ensure_cache([p], CPU, cache, log=None)
    assert e1 == entries and st["built"] == 0
    # rewriting the route with other content -> rebuilt, and the samples follow the file
    make_route(p, n_frames=16, seed=2, h=60, w=80)
    e3, st = ensure_cache([p], CPU, cache, log=None)
    assert st["built"] == 1 and e3 != entries
    assert_same(CachedDataset([p], CPU, train=False, cache_dir=cache, log=None)[1],
                RouteDataset([p], CPU, train=False)[1])


def test_killed_build_leaves_no_entry_and_next_build_is_whole(tmp_path):
    cache = tmp_path / "c"
    p = make_route(tmp_path / "r.h5", n_frames=60, seed=3, h=150, w=200)
    # a build slowed to about a second per chunk of frames, killed half-way
    code = (f"import sys, time; sys.path[:0] = [{str(ROOT)!r}]\n"
            "import trainer.training.cache as c\n"
            "orig = c.bev_target\n"
            "def slow(*a, **k):\n    time.sleep(1.0)\n    return orig(*a, **k)\n"
            "c.bev_target = slow\n"
            "from trainer.training.config import CPU\n"
            f"c.ensure_cache([{str(p)!r}], CPU, {str(cache)!r}, log=None)\n")
    proc = subprocess.Popen([sys.executable, "-c", code],
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    deadline = time.time() + 60
    while time.time() < deadline and not list(cache.glob(".tmp-*/images.npy")):
        time.sleep(0.05)
    assert list(cache.glob(".tmp-*")), "the build never started"
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert [e.name for e in cache.iterdir() if not e.name.startswith(".")] == \
        ["digests.json"]  # no finished-looking entry
    entries, st = ensure_cache([p], CPU, cache, log=None)
    assert st["built"] == 1 and not list(cache.glob(".tmp-*"))  # stale temp removed
    ds = CachedDataset([p], CPU, train=False, cache_dir=cache, log=None)
    assert_same(ds[len(ds) - 1], RouteDataset([p], CPU, train=False)[len(ds) - 1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kv_cache_decoding_gives_the_uncached_tokens(seed):
    torch.manual_seed(seed)
    cfg = replace(CPU, decoder_layers=3)
    model = build_model(cfg).eval()
    memory = torch.randn(3, cfg.n_tokens, cfg.d_model) * 2
    with torch.inference_mode():
        fast = model.generate(memory)
        slow = model.generate(memory, kv_cache=False)
    assert fast.shape == (3, 12) and torch.equal(fast, slow)
    assert int(fast.max()) <= 200
    assert len(np.unique(fast.numpy())) > 3  # not a degenerate constant sequence


def test_policy_frozen_encoder_matches_the_eager_model(tmp_path):
    from trainer.training.predict import Policy
    from synthroutes import extrinsics, intrinsics

    torch.manual_seed(0)
    ck = tmp_path / "m.pt"
    torch.save({"model": build_model(CPU).state_dict(), "model_config": CPU.to_dict()}, ck)
    fast, eager = Policy(ck, threads=1), Policy(ck, jit=False)
    assert fast.encoder is not None and eager.encoder is None
    rng = np.random.default_rng(1)
    for _ in range(3):
        obs = {"images": rng.integers(0, 255, (4, 300, 400, 3), dtype=np.uint8),
               "intrinsics": intrinsics(300, 400), "extrinsics": extrinsics(),
               "target_ego": rng.uniform(-5, 5, 3), "ego_motion": rng.uniform(0, 3, 3)}
        (c1, b1), (c2, b2) = fast.predict(obs), eager.predict(obs)
        np.testing.assert_array_equal(c1, c2)
        assert (b1 == b2).mean() > 0.999
