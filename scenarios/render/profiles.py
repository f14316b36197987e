"""Sensor profiles: what a route's sensors record, and at which size.

``full`` is the paper's rig: four 400 x 300 cameras with a 100 deg field of view and the
200 x 200 BEV ground truth at 0.1 m (what a person collects to share). A *model view*
records what one model consumes and nothing more: each camera narrowed to the centre
square the model crops (the crop's own field of view, same focal length and mounts), at
the model's pixel size, and the BEV at the model's grid. It is rendered ``supersample``
times larger and reduced:

- RGB: the mean of each ``s x s`` block (a box filter over the pixel's footprint, so a thin
  slot line is averaged in instead of aliased away);
- depth and classes: the sample nearest each output pixel's centre (the block's
  ``(s // 2, s // 2)`` sample; they are labels, not to be blended);
- BEV: the block maximum of the 0.1 m ground truth (class priority target slot > vehicle >
  background), the reduction the training cache applies to a full route.

So a model-view route is, within a small tolerance (docs/collecting.md, "Sensors at the model's view"),
the crop + resize of a full one, and the training cache takes it as it is.

The named profiles are data: ``cpu`` and ``paper`` carry the image crop, image size and BEV
grid of the trainer's model presets of those names (the trainer checks they agree).
``view<crop>-<size>px-bev<n>x<res>m[-ss<s>]`` names any other one.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

import numpy as np

from scenarios.render.cameras import CAMERAS, CameraSpec

FULL_SIZE = (CAMERAS[0].width, CAMERAS[0].height)  # px of the paper's rig (400 x 300)
FULL_BEV = (200, 0.1)  # cells per side, m per cell
BEV_EXTENT_M = FULL_BEV[0] * FULL_BEV[1]  # every BEV covers 20 m x 20 m


class ProfileError(ValueError):
    """A profile name or shape that cannot be used (one line, user-facing)."""


@dataclass(frozen=True)
class SensorProfile:
    """``crop`` 0 = the whole image (the full rig at ``width`` x ``height``)."""
    name: str
    width: int = FULL_SIZE[0]  # px recorded
    height: int = FULL_SIZE[1]
    crop: int = 0  # px of the full rig's image: the centre square the model crops
    supersample: int = 1
    bev_size: int = FULL_BEV[0]
    bev_res: float = FULL_BEV[1]

    def __post_init__(self) -> None:
        if self.crop < 0 or self.crop > min(FULL_SIZE):
            raise ProfileError(f"profile {self.name}: crop {self.crop} px must be 1..."
                               f"{min(FULL_SIZE)} (the full rig's {FULL_SIZE[0]}x"
                               f"{FULL_SIZE[1]})")
        if self.crop and self.width != self.height:
            raise ProfileError(f"profile {self.name}: a model view is square")
        if not 1 <= self.supersample <= 8:
            raise ProfileError(f"profile {self.name}: supersample must be 1..8")
        if abs(self.bev_size * self.bev_res - BEV_EXTENT_M) > 1e-6:
            raise ProfileError(f"profile {self.name}: the BEV must cover {BEV_EXTENT_M:g} m "
                               f"({self.bev_size} x {self.bev_res} m does not)")
        f = round(self.bev_res / FULL_BEV[1])
        if abs(f * FULL_BEV[1] - self.bev_res) > 1e-9 or f < 1:
            raise ProfileError(f"profile {self.name}: BEV cell {self.bev_res} m must be a "
                               f"whole multiple of {FULL_BEV[1]} m")

    @property
    def is_full(self) -> bool:
        return self.crop == 0

    @property
    def hfov_deg(self) -> float:
        """The recorded cameras' horizontal field of view."""
        if self.is_full:
            return CAMERAS[0].hfov_deg
        return crop_hfov_deg(self.crop)

    def cameras(self) -> tuple[CameraSpec, ...]:
        """The rig as recorded (mounts of the standard rig, this size and field of view)."""
        return tuple(dataclasses.replace(c, width=self.width, height=self.height,
                                         hfov_deg=self.hfov_deg) for c in CAMERAS)

    def render_cameras(self) -> tuple[CameraSpec, ...]:
        """The rig as drawn: ``supersample`` times the recorded size."""
        s = self.supersample
        return tuple(dataclasses.replace(c, width=c.width * s, height=c.height * s)
                     for c in self.cameras())

    def reduce(self, rgb: np.ndarray, depth: np.ndarray | None = None,
               classes: np.ndarray | None = None):
        """Drawn (..., H s, W s[, 3]) arrays -> recorded ones (see the module doc)."""
        s = self.supersample
        if s == 1:
            return rgb, depth, classes
        pick = np.s_[..., s // 2::s, s // 2::s]
        return (box_mean(rgb, s), None if depth is None else np.ascontiguousarray(depth[pick]),
                None if classes is None else np.ascontiguousarray(classes[pick]))

    @property
    def bev_block(self) -> int:
        """0.1 m cells per side of one of this profile's BEV cells (1 for the full grid):
        ``bev_ground_truth(..., block=)`` gives :meth:`bev` of the 0.1 m grid directly."""
        return FULL_BEV[0] // self.bev_size

    def bev(self, full_bev: np.ndarray) -> np.ndarray:
        """A 0.1 m BEV (..., 200, 200) -> this profile's grid, by block maximum."""
        return reduce_bev(full_bev, self.bev_size)

    def describe(self) -> str:
        if self.is_full:
            return f"{self.name}: {self.width}x{self.height} cameras, BEV {self.bev_size} x " \
                   f"{self.bev_res:g} m"
        return (f"{self.name}: the centre {self.crop} px of the {FULL_SIZE[0]}x{FULL_SIZE[1]} "
                f"rig ({self.hfov_deg:.1f} deg) at {self.width} px, drawn x{self.supersample}, "
                f"BEV {self.bev_size} x {self.bev_res:g} m")


def crop_hfov_deg(crop: int) -> float:
    """Field of view of the full rig's centre ``crop`` px square (same focal length)."""
    return math.degrees(2 * math.atan(crop / (2 * CAMERAS[0].focal)))


def box_mean(rgb: np.ndarray, s: int) -> np.ndarray:
    """(..., H s, W s, C) uint8 -> (..., H, W, C): the mean of each ``s x s`` block, rounded
    half up (``(sum + s s // 2) // (s s)``). Summed exactly in uint16 (at most 64 x 255):
    the ``s`` rows of a block first (whole contiguous rows), then its ``s`` columns, rather
    than a sum over non-contiguous axes (eight times slower at the cpu profile's size)."""
    rgb = np.asarray(rgb)
    *lead, hs, ws, c = rgb.shape
    h, w = hs // s, ws // s
    rows = rgb.reshape(*lead, h, s, ws * c)
    acc = rows[..., 0, :].astype(np.uint16)
    for di in range(1, s):
        acc += rows[..., di, :]
    cols = acc.reshape(*lead, h, w, s, c)
    out = cols[..., 0, :].copy()
    for dj in range(1, s):
        out += cols[..., dj, :]
    n = s * s
    out += n // 2
    if n & (n - 1) == 0:  # a power of two: a shift is the floor division
        out >>= n.bit_length() - 1
    else:
        out //= n
    return out.astype(np.uint8)


def reduce_bev(bev: np.ndarray, size: int) -> np.ndarray:
    """(..., n, n) classes -> (..., size, size) by block maximum (n a multiple of size)."""
    bev = np.asarray(bev)
    n = bev.shape[-1]
    if n == size:
        return bev
    f = n // size
    if f * size != n:
        raise ProfileError(f"BEV {n} is not a whole multiple of {size}")
    out = bev[..., 0::f, 0::f].copy()
    for di in range(f):
        for dj in range(f):
            np.maximum(out, bev[..., di::f, dj::f], out=out)
    return out


def model_view(crop: int, size: int, bev_size: int, bev_res: float,
               supersample: int | None = None, name: str | None = None) -> SensorProfile:
    """The model view of a model that crops ``crop`` px and feeds ``size`` px; default
    supersampling: enough that each recorded pixel averages the footprint of about half the
    crop pixels it stands for, at most 4x."""
    if supersample is None:
        supersample = max(1, min(4, math.ceil(crop / size / 2)))
    if name is None:
        name = f"view{crop}-{size}px-bev{bev_size}x{bev_res:g}m-ss{supersample}"
    return SensorProfile(name, size, size, crop, supersample, bev_size, bev_res)


FULL = SensorProfile("full")
PROFILES = {
    "full": FULL,
    # trainer presets (trainer/training/config.py): crop, size, BEV grid
    "cpu": model_view(256, 48, 50, 0.4, supersample=2, name="cpu"),
    "paper": model_view(256, 256, 200, 0.1, name="paper"),
}
_VIEW_RE = re.compile(r"^view(\d+)-(\d+)px-bev(\d+)x([0-9.]+)m(?:-ss(\d))?$")


def get_profile(name: str) -> SensorProfile:
    """A named profile or a ``view...`` spec; raises ProfileError with the known names."""
    if name in PROFILES:
        return PROFILES[name]
    m = _VIEW_RE.match(name)
    if m:
        crop, size, n, res, ss = m.groups()
        return model_view(int(crop), int(size), int(n), float(res),
                          int(ss) if ss else None)
    raise ProfileError(f"sensor profile {name!r} unknown: use {', '.join(PROFILES)} or "
                       "view<crop>-<size>px-bev<n>x<res>m[-ss<s>] (docs/collecting.md)")


def profile_of(attrs) -> SensorProfile:
    """The profile a route file's attributes record (files before profiles: full at their
    ``image_size``)."""
    name = attrs.get("sensor_profile", "")
    if isinstance(name, bytes):
        name = name.decode()
    if name:
        return get_profile(str(name))
    size = str(attrs.get("image_size", "") or f"{FULL_SIZE[0]}x{FULL_SIZE[1]}")
    try:
        w, h = (int(v) for v in size.lower().split("x"))
    except ValueError:
        w, h = FULL_SIZE
    return dataclasses.replace(FULL, width=w, height=h)
