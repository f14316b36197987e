"""Observation preprocessing shared by the training dataset and the policy.

Images: centre square crop of side ``min(image_crop, H, W)``, resized to ``image_size``,
ImageNet mean/std; the intrinsics follow the crop (principal point shift) and the resize
(scale). Depth: the same crop, nearest resize, then the per-feature-cell minimum non-zero
depth (docs/original-pipeline.md, "Model") turned into a depth-bin index (-1 = no valid depth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from trainer.training.config import ModelConfig

IMAGENET_MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
IMAGENET_STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


@dataclass(frozen=True)
class CropResize:
    top: int
    left: int
    side: int  # px of the original image
    size: int  # px after resizing

    @property
    def scale(self) -> float:
        return self.size / self.side


def crop_for(h: int, w: int, cfg: ModelConfig) -> CropResize:
    side = min(cfg.image_crop, h, w)
    return CropResize((h - side) // 2, (w - side) // 2, side, cfg.image_size)


def crop_cameras(cameras, cfg: ModelConfig) -> tuple:
    """The cameras a model consumes: each camera narrowed to its :func:`crop_for` square,
    at the crop's own pixel size (``image_crop``, not ``image_size``).

    Drawn this way, the image has the full-size render's pixel centres and projection, so
    it equals that render's centre crop but for a few edge pixels (about 0.1 % of them, where
    other clip planes round differently), and the model's input after the resize to
    ``image_size`` is nearly the one the training crop gives, for half the pixels.
    A camera whose crop is not centred on whole pixels (an odd margin) is kept whole.
    """
    import math
    from dataclasses import replace

    out = []
    for cam in cameras:
        cr = crop_for(cam.height, cam.width, cfg)
        if 2 * cr.top != cam.height - cr.side or 2 * cr.left != cam.width - cr.side:
            out.append(cam)
            continue
        hfov = math.degrees(2 * math.atan(cr.side / (2 * cam.focal)))  # same focal length
        out.append(replace(cam, width=cr.side, height=cr.side, hfov_deg=hfov))
    return tuple(out)


def view_profile(cfg: ModelConfig):
    """The sensor profile (scenarios.render.profiles) that records what ``cfg`` consumes: the
    named one of the same shape (``cpu``, ``paper``), else a ``view...`` profile."""
    from scenarios.render.profiles import PROFILES, model_view

    for p in PROFILES.values():
        if not p.is_full and (p.crop, p.width, p.bev_size) == (cfg.image_crop, cfg.image_size,
                                                               cfg.bev_size) \
                and abs(p.bev_res - cfg.bev_res) < 1e-9:
            return p
    return model_view(cfg.image_crop, cfg.image_size, cfg.bev_size, cfg.bev_res)


def adjust_intrinsics(k: np.ndarray, cr: CropResize) -> np.ndarray:
    """K (..., 3, 3) of the full image -> K of the cropped, resized image."""
    k = np.array(k, dtype=np.float32, copy=True)
    k[..., 0, 2] -= cr.left
    k[..., 1, 2] -= cr.top
    k[..., :2, :] *= cr.scale
    return k


def resize_images(images: np.ndarray, cfg: ModelConfig) -> tuple[torch.Tensor, CropResize]:
    """(..., H, W, 3) uint8 -> (..., 3, S, S) uint8 tensor: the centre crop, resized.

    The training cache stores exactly this, so cached and freshly read samples agree."""
    images = np.asarray(images)
    if images.ndim < 3 or images.shape[-1] != 3:
        raise ValueError(f"images must be (..., H, W, 3), got {images.shape}")
    lead, (h, w) = images.shape[:-3], images.shape[-3:-1]
    cr = crop_for(h, w, cfg)
    crop = images[..., cr.top:cr.top + cr.side, cr.left:cr.left + cr.side, :]
    x = torch.from_numpy(np.ascontiguousarray(crop, dtype=np.uint8)).reshape(
        -1, cr.side, cr.side, 3).permute(0, 3, 1, 2)
    if cr.side != cr.size:  # uint8 antialiased bilinear: torch's fast path (faster than
        # cv2.INTER_AREA and PIL here: bench/bench_trainer.py measures all three)
        x = F.interpolate(x, size=(cr.size, cr.size), mode="bilinear",
                          antialias=cr.size < cr.side, align_corners=False)
    return x.contiguous().reshape(*lead, 3, cr.size, cr.size), cr


_NORM_SCALE = (1 / (255.0 * IMAGENET_STD)).view(3, 1, 1)
_NORM_SHIFT = (-IMAGENET_MEAN / IMAGENET_STD).view(3, 1, 1)


def normalise_images(x: torch.Tensor) -> torch.Tensor:
    """uint8 (..., 3, S, S) -> float32 ImageNet-normalised (x / 255 - mean) / std, same
    shape, as one multiply-add per value."""
    return torch.addcmul(_NORM_SHIFT, x.float(), _NORM_SCALE).contiguous()


def denormalise_images(x: torch.Tensor) -> torch.Tensor:
    """The inverse of :func:`normalise_images`: float32 in 0..255 (for augmentation)."""
    return ((x - _NORM_SHIFT) / _NORM_SCALE).contiguous()


def preprocess_images(images: np.ndarray, intrinsics: np.ndarray,
                      cfg: ModelConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """(4,H,W,3) uint8 + (4,3,3) -> normalised (4,3,S,S) float tensor and adjusted K."""
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(f"images must be (cameras, H, W, 3), got {images.shape}")
    x, cr = resize_images(images, cfg)
    return normalise_images(x), torch.from_numpy(adjust_intrinsics(intrinsics, cr))


def depth_bins(depth: np.ndarray, cfg: ModelConfig) -> np.ndarray:
    """(..., H, W) metres -> (..., F, F) int64 depth-bin target, -1 where no depth in range
    (one (4,H,W) frame, or many frames at once)."""
    depth = np.asarray(depth)
    lead, (h, w) = depth.shape[:-2], depth.shape[-2:]
    cr = crop_for(h, w, cfg)
    idx = cr.top + (np.arange(cr.size) * cr.side) // cr.size  # nearest resize
    jdx = cr.left + (np.arange(cr.size) * cr.side) // cr.size
    d = depth.reshape(-1, h, w)[:, idx][:, :, jdx].astype(np.float32)
    s = cfg.feature_stride
    t = torch.from_numpy(np.ascontiguousarray(d))
    t = torch.where(t > 0, t, torch.full_like(t, float("inf")))
    dmin = (-F.max_pool2d(-t[:, None], s))[:, 0].numpy().reshape(*lead, cr.size // s,
                                                                   cr.size // s)
    b = np.floor((dmin - cfg.depth_min) / cfg.depth_step)
    valid = np.isfinite(dmin) & (b >= 0) & (b < cfg.n_depth)
    return np.where(valid, b, -1).astype(np.int64)


def bev_target(bev: np.ndarray, cfg: ModelConfig, recorded_res: float = 0.1) -> np.ndarray:
    """Recorded BEV classes (200x200 at 0.1 m) -> the model's grid, by block maximum
    (class priority target slot > vehicle > background), both grids ego-centred."""
    bev = np.asarray(bev)
    n = bev.shape[-1]
    if abs(n * recorded_res - cfg.bev_size * cfg.bev_res) > 1e-6:
        raise ValueError("the model's BEV grid must cover the recorded 20 m x 20 m")
    if n == cfg.bev_size:
        return bev.astype(np.int64)
    f = n // cfg.bev_size
    if f * cfg.bev_size != n:
        raise ValueError(f"recorded BEV {n} is not a whole multiple of {cfg.bev_size}")
    out = bev[..., 0::f, 0::f].copy()
    for di in range(f):
        for dj in range(f):
            np.maximum(out, bev[..., di::f, dj::f], out=out)
    return out.astype(np.int64)


def model_inputs(images: np.ndarray, intrinsics: np.ndarray, extrinsics: np.ndarray,
                 target_ego, ego_motion, cfg: ModelConfig) -> dict[str, torch.Tensor]:
    """One observation -> the model's input tensors (no batch axis). The dataset and the
    policy both call this, so training and inference see identical inputs."""
    img, k = preprocess_images(images, intrinsics, cfg)
    return {"images": img, "intrinsics": k,
            "extrinsics": torch.as_tensor(np.asarray(extrinsics, dtype=np.float32)),
            "target": torch.as_tensor(np.asarray(target_ego, dtype=np.float32)[:3]),
            "ego_motion": torch.as_tensor(np.asarray(ego_motion, dtype=np.float32)
                                          [:cfg.n_motion])}
