"""Dataset over route files: sample range, shapes, target transform, labels, preprocessing."""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from collector.dataset.routefile import RouteFile
from trainer.training import tokens as tk
from trainer.training.config import CPU, PAPER
from trainer.training.data import EpochSampler, RouteDataset, split_routes, target_in_ego
from trainer.training.observation import adjust_intrinsics, bev_target, crop_for, depth_bins
from synthroutes import make_dataset, make_route


def test_target_transform_hand_computed():
    # ego at (10, 5) facing +y; slot goal at (12, 8) facing -x:
    # 3 m ahead, 2 m to the right, rotated +90 deg relative to the ego
    t = target_in_ego(np.array([10, 5, 0, 0, 0, math.pi / 2]), np.array([12, 8, math.pi]))
    np.testing.assert_allclose(t, [3.0, -2.0, math.pi / 2], atol=1e-6)
    t = target_in_ego(np.array([0, 0, 0, 0, 0, math.pi]), np.array([-4, 1, -math.pi / 2]))
    np.testing.assert_allclose(t, [4.0, -1.0, math.pi / 2], atol=1e-6)


def test_dataset_samples_shapes_and_labels(tmp_path):
    root = make_dataset(tmp_path / "d", n_train=2, n_val=1, n_frames=20, h=150, w=200)
    train, val = split_routes(root)
    assert len(train) == 2 and len(val) == 1
    ds = RouteDataset(train, CPU, train=False)
    assert len(ds) == 2 * (20 - 14)  # frames 10 .. T-5
    assert [t for r, t in ds.index if r == 0] == list(range(10, 16))
    s = ds[3]
    n, f = CPU.bev_size, CPU.feature_size
    assert s["images"].shape == (4, 3, CPU.image_size, CPU.image_size)
    assert s["images"].dtype == torch.float32 and abs(float(s["images"].mean())) < 3
    assert s["intrinsics"].shape == (4, 3, 3) and s["extrinsics"].shape == (4, 4, 4)
    assert s["depth"].shape == (4, f, f) and s["depth"].max() < CPU.n_depth
    assert s["seg"].shape == (n, n) and set(s["seg"].unique().tolist()) <= {0, 1, 2}
    r, t = ds.index[3]
    with RouteFile(train[r]) as rf:
        fr = rf.load_frames()
    np.testing.assert_allclose(s["target"], target_in_ego(fr["pose"][t], fr["target_world"][t]),
                               atol=1e-5)
    np.testing.assert_allclose(s["target"], fr["target_ego"][t], atol=1e-4)
    np.testing.assert_allclose(s["ego_motion"], [fr["speed_kmh"][t], *fr["accel"][t, :2]])
    expect = tk.control_sequence(fr["command"][t:t + 4, :4])
    np.testing.assert_array_equal(s["control_seq"], expect)
    assert (s["seg"] == 2).any()  # the target slot is within 10 m in the synthetic drive
    ds.close()


def test_train_jitter_is_deterministic_and_bounded(tmp_path):
    p = make_route(tmp_path / "r.h5", n_frames=16, h=60, w=80)
    a = RouteDataset([p], CPU, train=True, seed=3)
    b = RouteDataset([p], CPU, train=False)
    d1, d2, d0 = (x["target"].numpy() for x in (a[(1, 5)], a[(1, 5)], b[1]))
    np.testing.assert_array_equal(d1, d2)
    assert np.all(np.abs(d1[:2] - d0[:2]) <= CPU.target_jitter * CPU.bev_res + 1e-5)
    assert d1[2] == d0[2]


def test_crop_adjusts_intrinsics():
    k = np.array([[167.8, 0, 200], [0, 167.8, 150], [0, 0, 1]], np.float32)[None]
    cr = crop_for(300, 400, CPU)  # 256 px crop at (22, 72) -> image_size px
    assert (cr.top, cr.left, cr.side) == (22, 72, 256)
    s = CPU.image_size / 256
    k2 = adjust_intrinsics(k, cr)[0]
    np.testing.assert_allclose(k2, [[167.8 * s, 0, 128 * s], [0, 167.8 * s, 128 * s], [0, 0, 1]],
                               atol=1e-4)
    cr = crop_for(300, 400, PAPER)
    np.testing.assert_allclose(adjust_intrinsics(k, cr)[0, :2, 2], [128, 128])


def test_depth_bins_take_minimum_nonzero_per_cell():
    cfg = PAPER
    d = np.zeros((4, 300, 400), np.float32)
    d[:, 22:30, 72:80] = 3.3  # the first 8x8 feature cell of the 256 crop
    d[:, 22, 72] = 0.0  # zero = no return, ignored
    d[:, 23, 73] = 2.0  # the minimum wins
    b = depth_bins(d, cfg)
    assert b.shape == (4, 32, 32)
    assert b[0, 0, 0] == int((2.0 - 0.5) / 0.25)
    assert b[0, 0, 1] == -1  # no depth in that cell


def test_bev_target_block_max_keeps_classes():
    bev = np.zeros((200, 200), np.uint8)
    bev[0, 1] = 1
    bev[101, 100] = 2
    out = bev_target(bev, replace(CPU, bev_size=100, bev_res=0.2))
    assert out.shape == (100, 100) and out[0, 0] == 1 and out[50, 50] == 2
    out = bev_target(bev, CPU)  # 50 x 50 cells of 0.4 m: 4 x 4 blocks
    assert out.shape == (50, 50) and out[0, 0] == 1 and out[25, 25] == 2
    np.testing.assert_array_equal(bev_target(bev, PAPER), bev)


def test_epoch_sampler_shards_deterministically():
    s0, s1 = EpochSampler(10, True, 1, 0, 2), EpochSampler(10, True, 1, 1, 2)
    a, b = [i for i, _ in s0], [i for i, _ in s1]
    assert sorted(a + b) == list(range(10)) and len(a) == len(b) == 5
    s0.set_epoch(1)
    assert [i for i, _ in s0] != a and all(e == 1 for _, e in s0)
    assert [i for i, _ in EpochSampler(10, True, 1, 0, 2)] == a


def test_drive_only_route_is_refused(tmp_path):
    p = make_route(tmp_path / "r.h5", n_frames=16, sensors=False)
    with pytest.raises(ValueError, match="no sensors"):
        RouteDataset([p], CPU)
