"""Training-time levers on the samples: photometric augmentation and the final-hold cut.

**Photometric augmentation** (``TrainConfig.augment``, a strength in [0, 1]; 0 = off, the
default). Each camera image of a training sample gets, as a pure function of (seed, epoch,
sample index, camera) so that every loader gives the same sample:

- a brightness gain, uniform in [1 - 0.4 s, 1 + 0.4 s];
- a contrast gain about the image mean, uniform in [1 - 0.3 s, 1 + 0.3 s];
- a colour cast, each channel times uniform [1 - 0.08 s, 1 + 0.08 s];
- with probability 0.5 s, a dark band: a straight stripe across the image at a random angle
  and place, 6-36 % of the image wide, multiplied by uniform [0.35, 0.7]: the look of the
  streetlight's shadow that the test puts on slot 3-9 (docs/closed-loop.md).

Only the RGB input changes: depth and BEV targets, the target slot and the controls do not.
Validation samples and inference are never augmented.

**The final hold** (``TrainConfig.hold_keep``; -1 = keep all, the default). An expert route
ends with the car standing still in the slot for 2 s (the judge's parked rule), about 14 %
of a route's frames, and almost no other standing frames: in the data, "standing" nearly
always means "stay standing" (the inertia problem of behaviour cloning). ``hold_keep = K``
keeps only the first K samples of that final standstill of each route.
"""

from __future__ import annotations

import numpy as np
import torch

STANDING_KMH = 0.1  # |speed| below this counts as standing (the hold's frames read 0)


def _mix64(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
    return x ^ (x >> 31)


def _rng(seed: int, epoch: int, i: int) -> np.random.Generator:
    return np.random.default_rng(_mix64(_mix64(_mix64(seed + 0x5EED) ^ epoch) ^ i))


def photometric(images: torch.Tensor, strength: float, seed: int, epoch: int,
                i: int) -> torch.Tensor:
    """uint8 (cameras, 3, S, S) -> float32 (cameras, 3, S, S) in 0..255, augmented."""
    x = images.float()
    if strength <= 0:
        return x
    g = _rng(seed, epoch, i)
    n, _, h, w = x.shape
    bright = g.uniform(1 - 0.4 * strength, 1 + 0.4 * strength, n)
    contrast = g.uniform(1 - 0.3 * strength, 1 + 0.3 * strength, n)
    cast = g.uniform(1 - 0.08 * strength, 1 + 0.08 * strength, (n, 3))
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * torch.from_numpy(contrast).float().view(n, 1, 1, 1) + mean
    x = x * torch.from_numpy(bright[:, None] * cast).float().view(n, 3, 1, 1)
    band = g.random(n) < 0.5 * strength
    if band.any():
        yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32) / h,
                                torch.arange(w, dtype=torch.float32) / w, indexing="ij")
        for c in np.flatnonzero(band):
            ang = g.uniform(0, np.pi)
            u = xx * np.cos(ang) + yy * np.sin(ang)  # distance along the band's normal
            lo, hi = float(u.min()), float(u.max())
            centre = g.uniform(lo, hi)
            half = 0.5 * g.uniform(0.02, 0.12) * (hi - lo) * 3.0
            dark = float(g.uniform(0.35, 0.7))
            mask = ((u - centre).abs() < half).float()
            x[c] = x[c] * (1 - mask * (1 - dark))
    return x.clamp_(0, 255)


def hold_start(speed_kmh: np.ndarray) -> int:
    """Index of the first frame of the route's final standstill (len if it ends moving)."""
    moving = np.flatnonzero(np.abs(np.asarray(speed_kmh)) >= STANDING_KMH)
    return int(moving[-1]) + 1 if moving.size else 0


def keep_frames(frames, speed_kmh: np.ndarray, hold_keep: int) -> list[int]:
    """The sample frames to train on: all but the final hold's beyond its first
    ``hold_keep`` (every frame when ``hold_keep`` < 0)."""
    frames = list(frames)
    if hold_keep < 0:
        return frames
    cut = hold_start(speed_kmh) + hold_keep
    return [t for t in frames if t < cut]
