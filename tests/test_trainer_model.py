"""Model geometry (camera conventions, lift-splat, target channel) and shapes."""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from trainer.training import tokens as tk
from trainer.training.config import CPU, ModelConfig, load_config
from trainer.training.model import (LiftSplat, build_model, compute_loss, ego_to_cell, ego_to_pixel,
                           pixel_to_ego, target_channel)
from synthroutes import extrinsics, intrinsics, write_tiny_config

K = torch.from_numpy(intrinsics(300, 400))
T = torch.from_numpy(extrinsics())

@pytest.fixture
def tiny_config(tmp_path):
    return write_tiny_config(tmp_path)


F_PX = 400 / (2 * math.tan(math.radians(50)))


def test_front_camera_projects_known_point():
    # a ground point 5 m ahead: 3.5 m in front of the camera, 1.5 m below it
    uvd = ego_to_pixel(torch.tensor([[5.0, 0.0, 0.0]]), K[0], T[0])[0]
    np.testing.assert_allclose(uvd, [200.0, 150.0 + F_PX * 1.5 / 3.5, 3.5], atol=1e-3)
    # a point up and to the left of the axis lands left of and above the centre
    u, v, _ = ego_to_pixel(torch.tensor([[6.0, 1.0, 2.0]]), K[0], T[0])[0]
    assert u < 200 and v < 150


def test_side_and_rear_cameras_look_the_right_way():
    left = ego_to_pixel(torch.tensor([[0.0, 4.0, 0.0]]), K[1], T[1])[0]
    right = ego_to_pixel(torch.tensor([[0.0, -4.0, 0.0]]), K[2], T[2])[0]
    rear = ego_to_pixel(torch.tensor([[-8.0, 0.0, 0.0]]), K[3], T[3])[0]
    # hand-computed: v = cy + f tan(depression of the point - camera pitch)
    for uvd, horiz, pitch in ((left, 3.2, 40), (right, 3.2, 40), (rear, 5.8, 30)):
        v = 150 + F_PX * math.tan(math.atan2(1.5, horiz) - math.radians(pitch))
        assert float(uvd[2]) > 0
        np.testing.assert_allclose(uvd[:2], [200.0, v], atol=1e-3)
    # the point ahead of the car is to the right in the left camera (it looks +y)
    ahead = ego_to_pixel(torch.tensor([[3.0, 4.0, 0.0]]), K[1], T[1])[0]
    assert ahead[0] > 200


def test_pixel_to_ego_inverts_projection():
    pts = torch.tensor([[5.0, 0.5, 0.2], [2.0, 6.0, -0.5], [-1.0, -5.0, 0.3], [-9, 1, 0.0]])
    for cam in range(4):
        uvd = ego_to_pixel(pts, K[cam], T[cam])
        vis = uvd[:, 2] > 0
        back = pixel_to_ego(uvd[vis], K[cam], T[cam])
        np.testing.assert_allclose(back, pts[vis], atol=1e-4)


# the geometry these tests were written for: 112 px images (14 x 14 cells), 100 x 100 BEV
GEOM = replace(CPU, image_size=112, bev_size=100, bev_res=0.2, target_square=4)


def test_lift_splat_puts_mass_where_the_pixel_looks():
    cfg = GEOM
    ls = LiftSplat(cfg)
    f, d = cfg.feature_size, cfg.n_depth
    k = torch.from_numpy(intrinsics(128, 128))[None]
    logits = torch.full((1, 4, d, f, f), -1e4)
    feats = torch.zeros(1, 4, cfg.feat_channels, f, f)
    bin_ = 9  # depth bin centre 0.5 + 9.5 * 0.5 = 5.25 m
    logits[0, 0, bin_, 12, 8] = 1e4
    feats[0, 0, 0, 12, 8] = 1.0
    bev, prob = ls(logits, feats, k, T[None])
    assert float(bev.sum()) == pytest.approx(1.0, abs=1e-4)
    u = (8 + 0.5) * 8 - 0.5
    v = (12 + 0.5) * 8 - 0.5
    depth = cfg.depth_min + (bin_ + 0.5) * cfg.depth_step
    ego = pixel_to_ego(torch.tensor([[u, v, depth]]), k[0, 0], T[0])
    cell, ok = ego_to_cell(ego, cfg)
    assert bool(ok[0])
    row, col = divmod(int(cell[0]), cfg.bev_size)
    assert float(bev[0, 0, row, col]) == pytest.approx(1.0, abs=1e-4)
    # sanity of the BEV convention: ahead of the car is the upper half, centre columns
    assert row < cfg.bev_size // 2 and abs(col - cfg.bev_size / 2) < 10


def test_target_channel_square_position():
    cfg = GEOM  # 100 cells of 0.2 m, square of 4 cells
    ch = target_channel(torch.tensor([[5.0, 3.0, 0.0], [0.0, 0.0, 0.0]]), cfg)
    assert ch.shape == (2, 1, 100, 100)
    rows, cols = torch.nonzero(ch[0, 0], as_tuple=True)
    # x = 5 m ahead -> row (10 - 5) / 0.2 = 25; y = 3 m left -> column (10 - 3) / 0.2 = 35
    assert rows.float().mean() == pytest.approx(24.5, abs=0.6)
    assert cols.float().mean() == pytest.approx(34.5, abs=0.6)
    assert int(ch[0].sum()) == 16 and int(ch[1].sum()) == 16


def test_forward_shapes_loss_and_generation(tiny_config):
    cfg, _ = load_config(str(tiny_config))
    model = build_model(cfg)
    b = 2
    batch = {"images": torch.randn(b, 4, 3, cfg.image_size, cfg.image_size),
             "intrinsics": torch.from_numpy(intrinsics(cfg.image_size, cfg.image_size))[None]
             .expand(b, -1, -1, -1), "extrinsics": T[None].expand(b, -1, -1, -1),
             "target": torch.tensor([[4.0, 1.0, 0.0]] * b), "ego_motion": torch.randn(b, 3),
             "control_seq": torch.from_numpy(np.stack([tk.control_sequence(np.zeros((4, 4)))] * b)),
             "seg": torch.randint(0, 3, (b, cfg.bev_size, cfg.bev_size)),
             "depth": torch.randint(-1, cfg.n_depth, (b, 4, cfg.feature_size, cfg.feature_size))}
    out = model(batch)
    assert out["control_logits"].shape == (b, tk.SEQ_LEN - 1, tk.VOCAB)
    assert out["seg_logits"].shape == (b, 3, cfg.bev_size, cfg.bev_size)
    assert out["memory"].shape == (b, cfg.n_tokens, cfg.d_model)
    losses = compute_loss(out, batch, cfg)
    assert all(torch.isfinite(v) for v in losses.values())
    assert float(losses["control"].detach()) == pytest.approx(math.log(tk.VOCAB), rel=0.3)
    model.eval()
    seq = model.generate(out["memory"])
    assert seq.shape == (b, 12) and int(seq.max()) <= 200


def test_paper_config_matches_the_reference():
    from trainer.training.config import PAPER
    assert PAPER.n_depth == 48 and PAPER.feature_size == 32 and PAPER.bev_size == 200
    assert PAPER.n_tokens == 256 and PAPER.d_model == 258 and PAPER.heads == 6
    from trainer.training.model import EfficientTrunk
    tr = EfficientTrunk(PAPER)
    assert (tr.ch8, tr.ch16) == (56, 160)


def test_config_validation():
    with pytest.raises(ValueError):
        ModelConfig(heads=5)  # 258 does not split into 5 heads
    with pytest.raises(ValueError):
        load_config("nope")


def test_load_local_weights(tmp_path):
    from efficientnet_pytorch import EfficientNet
    net = EfficientNet.from_name(CPU.trunk, width_coefficient=CPU.trunk_width,
                                 depth_coefficient=CPU.trunk_depth, image_size=128)
    torch.save(net.state_dict(), tmp_path / "w.pth")
    model = build_model(CPU, str(tmp_path / "w.pth"))
    np.testing.assert_array_equal(model.camera.trunk.conv_stem.weight.detach(),
                                  net._conv_stem.weight.detach())
