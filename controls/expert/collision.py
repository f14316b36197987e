"""Collision tests of the expert's search and check: the footprint's clearance, the distance
field and its rasters, and the separating-axis tests of footprints against obstacle boxes.

Poses are tested on two rasters of one distance field (0.1 m cells over the goal's part of
the lot, built once per expert): certainly free (12 circles covering the grown footprint)
or certainly hit (discs on the centre line inside it); only the poses in between get the
exact box test (:class:`Footprint`). Both rasters are conservative, so the answer is always
the exact test's.
"""

from __future__ import annotations

import math

import numpy as np

from controls.expert import kernels
from scenarios.core.geometry import boxes_overlap_many
from scenarios.core.vehicle import VehicleParams

RASTER_RES = 0.1  # m


def clearance(pose, obstacles: np.ndarray, params: VehicleParams, cap: float = 1.0) -> float:
    """Largest margin (<= cap, to 1 mm) by which the footprint at ``pose`` can grow without
    touching an obstacle; negative (-1) if it already overlaps one."""
    p = np.asarray(pose, dtype=float)[None]
    hl, hw = params.length / 2, params.width / 2
    if boxes_overlap_many(p, hl, hw, obstacles)[0]:
        return -1.0
    if not boxes_overlap_many(p, hl + cap, hw + cap, obstacles)[0]:
        return cap
    lo, hi = 0.0, cap
    while hi - lo > 1e-3:
        mid = (lo + hi) / 2
        if boxes_overlap_many(p, hl + mid, hw + mid, obstacles)[0]:
            hi = mid
        else:
            lo = mid
    return lo


def _box_distance(px, py, box) -> np.ndarray:
    x, y, yaw, hl, hw = box
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = px - x, py - y
    lx, ly = np.abs(c * dx + s * dy) - hl, np.abs(-s * dx + c * dy) - hw
    return np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))


class DistanceField:
    """Distance (m) from each 0.1 m cell centre to the nearest obstacle box, exact up to
    ``reach`` (farther cells hold ``inf``), over ``region`` (x0, x1, y0, y1) of the lot."""

    def __init__(self, obstacles: np.ndarray, region: tuple[float, float, float, float],
                 reach: float, res: float = RASTER_RES):
        x0, x1, y0, y1 = region
        self.region = region
        self.x0, self.y0, self.res = x0, y0, res
        nx, ny = int(math.ceil((x1 - x0) / res)), int(math.ceil((y1 - y0) / res))
        self.dist = np.full((nx, ny), np.inf, dtype=np.float32)
        for box in obstacles:
            x, y, yaw, hl, hw = box
            ext = abs(hl * math.cos(yaw)) + abs(hw * math.sin(yaw)) + reach
            eyt = abs(hl * math.sin(yaw)) + abs(hw * math.cos(yaw)) + reach
            i0, i1 = max(int((x - ext - x0) / res), 0), min(int((x + ext - x0) / res) + 2, nx)
            j0, j1 = max(int((y - eyt - y0) / res), 0), min(int((y + eyt - y0) / res) + 2, ny)
            if i0 >= i1 or j0 >= j1:
                continue
            cx = x0 + (np.arange(i0, i1) + 0.5) * res
            cy = y0 + (np.arange(j0, j1) + 0.5) * res
            d = _box_distance(cx[:, None], cy[None, :], box)
            np.minimum(self.dist[i0:i1, j0:j1], d, out=self.dist[i0:i1, j0:j1])


class Raster:
    """Cells whose centre lies within ``radius`` of an obstacle box; outside the field's
    region counts as blocked (a border of blocked cells, so a look-up needs no mask)."""

    def __init__(self, field: DistanceField, radius: float):
        self.x0, self.y0, self.res = field.x0, field.y0, field.res
        nx, ny = field.dist.shape
        self.blocked = np.ones((nx + 2, ny + 2), dtype=bool)
        self.blocked[1:-1, 1:-1] = field.dist <= radius
        self.hi = (nx + 1, ny + 1)

    def hits(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        i = np.floor((px - self.x0) / self.res)
        j = np.floor((py - self.y0) / self.res)
        i = np.maximum(np.minimum(i + 1, self.hi[0]), 0).astype(np.intp)
        j = np.maximum(np.minimum(j + 1, self.hi[1]), 0).astype(np.intp)
        return self.blocked[i, j]


class Footprint:
    """Collision test of rear-axle poses on two rasters, exact boxes only where they disagree.

    Certainly free: none of 12 circles covering the footprint (grown by the margin) has an
    obstacle within its radius. Certainly hit: a point of the centre line at least half a
    width from the ends has an obstacle within half a width plus the margin (that disc lies
    inside the grown footprint). Both rasters allow for a point's offset inside its cell.
    """

    ROWS, COLS = 2, 6
    SPINE = 5

    def __init__(self, obstacles: np.ndarray, field: DistanceField, params: VehicleParams,
                 margin: float, compiled: bool = True):
        self.obs = np.ascontiguousarray(obstacles, dtype=float)
        self.params = params
        self.margin = margin
        self.compiled = compiled  # False: the numpy test (the search before issue 36)
        slack = RASTER_RES / math.sqrt(2)  # a point is within this of its cell's centre
        self.ox, self.oy, r = self._cover(params, self.ROWS, self.COLS)
        self.raster = Raster(field, r + margin + slack)
        half = params.width / 2
        self.spine = np.linspace(-params.length / 2 + half, params.length / 2 - half,
                                 self.SPINE) + params.rear_axle_offset
        self.inner = Raster(field, max(half + margin - slack, 0.0))
        self.reach = math.hypot(params.length / 2, params.width / 2) + margin

    @staticmethod
    def _cover(params: VehicleParams, rows: int, cols: int):
        """Centres (rear-axle frame) and radius of rows x cols circles covering the car."""
        a, b = params.length / (2 * cols), params.width / (2 * rows)
        along = -params.length / 2 + a * (1 + 2 * np.arange(cols)) + params.rear_axle_offset
        across = -params.width / 2 + b * (1 + 2 * np.arange(rows))
        return np.repeat(along, rows), np.tile(across, cols), math.hypot(a, b)

    def centres(self, poses: np.ndarray) -> np.ndarray:
        off = self.params.rear_axle_offset
        return np.stack([poses[:, 0] + off * np.cos(poses[:, 2]),
                         poses[:, 1] + off * np.sin(poses[:, 2]), poses[:, 2]], axis=1)

    def collides(self, poses: np.ndarray, margin: float | None = None) -> np.ndarray:
        """(N,) bool for rear-axle poses (N, 3), footprint grown by ``margin``."""
        margin = self.margin if margin is None else margin
        if self.compiled:
            return self._collides_compiled(poses, margin)
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        out = np.zeros(len(poses), dtype=bool)
        if margin > self.margin + 1e-12:
            flagged = np.ones(len(poses), dtype=bool)  # the rasters only vouch for their own
        else:
            px = poses[:, 0:1] + c * self.ox - s * self.oy
            py = poses[:, 1:2] + s * self.ox + c * self.oy
            flagged = self.raster.hits(px.ravel(), py.ravel()).reshape(px.shape).any(axis=1)
            if margin == self.margin and flagged.any():
                sure = self.inner.hits((poses[:, 0:1] + c * self.spine).ravel(),
                                       (poses[:, 1:2] + s * self.spine).ravel())
                sure = sure.reshape(len(poses), -1).any(axis=1) & flagged
                out |= sure
                flagged &= ~sure
        if flagged.any():
            p = self.params
            idx = np.flatnonzero(flagged)
            cen = self.centres(poses[idx])
            near = _near(self.obs, cen, self.reach + max(margin - self.margin, 0.0))
            out[idx] = boxes_overlap_many(cen, p.length / 2 + margin, p.width / 2 + margin, near)
        return out


    def _mode(self, margin: float) -> int:
        """The rasters that vouch at ``margin`` (kernels.footprint_hits): 2 both, 1 the outer."""
        if margin > self.margin + 1e-12:
            return 0
        return 2 if margin == self.margin else 1

    def _kernel_args(self) -> tuple:
        return (self.ox, self.oy, self.raster.blocked, self.spine, self.inner.blocked,
                self.raster.x0, self.raster.y0, self.raster.res)

    def _collides_compiled(self, poses: np.ndarray, margin: float) -> np.ndarray:
        poses = np.ascontiguousarray(poses, dtype=float)
        out = np.empty(len(poses), dtype=bool)
        p = self.params
        kernels.footprint_hits(poses, 0, len(poses), out, *self._kernel_args(),
                               self._mode(margin), p.rear_axle_offset, p.length / 2 + margin,
                               p.width / 2 + margin, self.obs,
                               self.reach + max(margin - self.margin, 0.0))
        return out

    def shot_args(self) -> tuple:
        """The footprint as the shot kernels take it (kernels.shot_hits, after the chunk)."""
        p = self.params
        return (*self._kernel_args(), p.rear_axle_offset, p.length / 2 + self.margin,
                p.width / 2 + self.margin, self.obs, self.reach)

    def shot_hits(self, poses: np.ndarray, chunk: int) -> bool:
        """Whether any of a shot's poses hits at the footprint's margin, tested from the end
        in chunks (the first hit ends the test): ``collides`` chunk by chunk, compiled."""
        return bool(kernels.shot_hits(np.ascontiguousarray(poses, dtype=float), chunk,
                                      *self.shot_args()))


def overlap_grown(centres: np.ndarray, grow: np.ndarray, params: VehicleParams,
                  obstacles: np.ndarray) -> np.ndarray:
    """``boxes_overlap_many`` with the footprint at each pose grown by its own ``grow`` (N,)."""
    return boxes_overlap_many(centres, params.length / 2, params.width / 2, obstacles,
                              grow=np.broadcast_to(np.asarray(grow, dtype=float),
                                                   (len(np.atleast_2d(centres)),)))


def _near(obstacles: np.ndarray, poses: np.ndarray, reach: float) -> np.ndarray:
    """The obstacle rows that can touch a footprint at ``poses`` grown by ``reach``."""
    if len(obstacles) == 0:
        return obstacles
    lo, hi = poses[:, :2].min(axis=0), poses[:, :2].max(axis=0)
    dx = np.maximum(np.maximum(lo[0] - obstacles[:, 0], obstacles[:, 0] - hi[0]), 0.0)
    dy = np.maximum(np.maximum(lo[1] - obstacles[:, 1], obstacles[:, 1] - hi[1]), 0.0)
    return obstacles[np.hypot(dx, dy) <= np.hypot(obstacles[:, 3], obstacles[:, 4]) + reach]

