"""Training-time levers: photometric augmentation and the final-hold cut (trainer.training.augment)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from trainer.training.augment import hold_start, keep_frames, photometric
from trainer.training.config import TrainConfig


def _images(seed=0):
    g = np.random.default_rng(seed)
    return torch.from_numpy(g.integers(0, 256, (4, 3, 48, 48), dtype=np.uint8))


def test_off_is_identity():
    x = _images()
    assert torch.equal(photometric(x, 0.0, 0, 0, 0), x.float())


def test_pure_function_of_seed_epoch_index():
    x = _images()
    a = photometric(x, 0.8, 3, 2, 17)
    assert torch.equal(a, photometric(x, 0.8, 3, 2, 17))
    assert not torch.equal(a, photometric(x, 0.8, 3, 3, 17))  # another epoch, other gains
    assert not torch.equal(a, photometric(x, 0.8, 4, 2, 17))
    assert a.dtype == torch.float32 and a.shape == x.shape
    assert float(a.min()) >= 0 and float(a.max()) <= 255


def test_changes_pixels_and_darkens_bands():
    x = torch.full((4, 3, 48, 48), 128, dtype=torch.uint8)
    seen_band = False
    for i in range(40):
        a = photometric(x, 1.0, 0, 0, i)
        assert not torch.equal(a, x.float())
        for c in range(4):  # a flat image stays flat unless a band crosses it
            vals = a[c, 0].flatten()
            if float(vals.max() - vals.min()) > 20:
                seen_band = True
    assert seen_band


def test_hold_cut():
    speed = np.array([0, 0, 1, 2, 3, 0.0, 2, 1, 0, 0, 0, 0, 0])  # a gear change, then the hold
    assert hold_start(speed) == 8
    frames = range(len(speed))
    assert keep_frames(frames, speed, -1) == list(frames)
    assert keep_frames(frames, speed, 2) == list(range(10))  # the mid-route stop stays
    assert keep_frames(frames, speed, 0) == list(range(8))


def test_config_checks():
    with pytest.raises(ValueError):
        TrainConfig(augment=1.5)
    with pytest.raises(ValueError):
        TrainConfig(hold_keep=-2)
