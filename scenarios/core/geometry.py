"""Planar geometry on oriented boxes: frame transforms, point-in-box, box overlap.

Pure numpy. A box is (x, y, yaw, half_length, half_width) in the world frame. The box
overlap (a separating-axis test) is written here and nowhere else, in three forms: two
boxes (:func:`boxes_overlap`), poses against a set of boxes (:func:`boxes_overlap_many`:
the planner's, the route check's and the kinematic world's) and boxes against boxes
element by element (:func:`boxes_overlap_pairs`: the agents' scripts, the expert's yield).
"""

from __future__ import annotations

import math

import numpy as np


def world_to_ego(px, py, ego_x: float, ego_y: float, ego_yaw: float):
    """World points -> ego frame (x forward, y left)."""
    c, s = math.cos(ego_yaw), math.sin(ego_yaw)
    dx, dy = np.asarray(px) - ego_x, np.asarray(py) - ego_y
    return c * dx + s * dy, -s * dx + c * dy


def ego_to_world(ex, ey, ego_x: float, ego_y: float, ego_yaw: float):
    c, s = math.cos(ego_yaw), math.sin(ego_yaw)
    ex, ey = np.asarray(ex), np.asarray(ey)
    return ego_x + c * ex - s * ey, ego_y + s * ex + c * ey


def pose_in_frame(x: float, y: float, yaw: float, fx: float, fy: float, fyaw: float):
    """A world pose expressed in the frame of pose (fx, fy, fyaw): (x, y, yaw)."""
    ex, ey = world_to_ego(x, y, fx, fy, fyaw)
    dyaw = (yaw - fyaw + math.pi) % (2 * math.pi) - math.pi
    return float(ex), float(ey), dyaw


def box_corners(x: float, y: float, yaw: float, hl: float, hw: float) -> np.ndarray:
    """Four corners (4, 2), counter-clockwise from front-left... of an oriented box."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x, y])


def points_in_box(px, py, x: float, y: float, yaw: float, hl: float, hw: float) -> np.ndarray:
    lx, ly = world_to_ego(px, py, x, y, yaw)
    return (np.abs(lx) <= hl) & (np.abs(ly) <= hw)


def boxes_overlap(a: tuple, b: tuple, margin: float = 0.0) -> bool:
    """Separating-axis test of two oriented boxes; ``margin`` grows both boxes."""
    ax, ay, ayaw, ahl, ahw = a
    bx, by, byaw, bhl, bhw = b
    ahl, ahw, bhl, bhw = ahl + margin, ahw + margin, bhl + margin, bhw + margin
    d = np.array([bx - ax, by - ay])
    axes = [(math.cos(ayaw), math.sin(ayaw)), (-math.sin(ayaw), math.cos(ayaw)),
            (math.cos(byaw), math.sin(byaw)), (-math.sin(byaw), math.cos(byaw))]
    ua, va = np.array(axes[0]), np.array(axes[1])
    ub, vb = np.array(axes[2]), np.array(axes[3])
    for axis in axes:
        n = np.array(axis)
        ra = ahl * abs(ua @ n) + ahw * abs(va @ n)
        rb = bhl * abs(ub @ n) + bhw * abs(vb @ n)
        if abs(d @ n) > ra + rb:
            return False
    return True


def boxes_overlap_many(poses: np.ndarray, hl: float, hw: float, obs: np.ndarray,
                       margin: float = 0.0, grow=None) -> np.ndarray:
    """Vectorised SAT: which of ``poses`` (N, 3) as boxes (hl, hw) hit any box of ``obs``.

    ``obs`` is (M, 5): x, y, yaw, half_length, half_width. ``margin`` grows both boxes;
    ``grow`` (N,), when given, grows each pose's own box by its own amount. Returns (N,) bool.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if len(obs) == 0 or len(poses) == 0:
        return np.zeros(len(poses), dtype=bool)
    obs = np.asarray(obs, dtype=float)
    hl, hw = hl + margin, hw + margin
    if grow is not None:
        g = np.asarray(grow, dtype=float).reshape(-1, 1)
        hl, hw = hl + g, hw + g
    px, py, pyaw = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
    ox, oy, oyaw, ohl, ohw = (obs[None, :, i] for i in range(5))
    ohl, ohw = ohl + margin, ohw + margin
    dx, dy = ox - px, oy - py
    pc, ps = np.cos(pyaw), np.sin(pyaw)
    oc, os_ = np.cos(oyaw), np.sin(oyaw)
    sep = np.zeros(dx.shape, dtype=bool)
    for nx, ny in ((pc, ps), (-ps, pc), (oc, os_), (-os_, oc)):
        ra = hl * np.abs(pc * nx + ps * ny) + hw * np.abs(-ps * nx + pc * ny)
        rb = ohl * np.abs(oc * nx + os_ * ny) + ohw * np.abs(-os_ * nx + oc * ny)
        sep |= np.abs(dx * nx + dy * ny) > ra + rb
    return (~sep).any(axis=1)


def boxes_overlap_pairs(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Element-wise separating-axis test of boxes ``a[...]`` and ``b[...]`` (..., 5), the
    leading axes broadcast (``a[:, None]`` against ``b[None]``: every pair); ``margin`` grows
    both boxes. Returns the broadcast shape, bool."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ahl, ahw = a[..., 3] + margin, a[..., 4] + margin
    bhl, bhw = b[..., 3] + margin, b[..., 4] + margin
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    ac, as_ = np.cos(a[..., 2]), np.sin(a[..., 2])
    bc, bs = np.cos(b[..., 2]), np.sin(b[..., 2])
    sep = np.zeros(np.broadcast(dx, ac, bc).shape, dtype=bool)
    for nx, ny in ((ac, as_), (-as_, ac), (bc, bs), (-bs, bc)):
        ra = ahl * np.abs(ac * nx + as_ * ny) + ahw * np.abs(-as_ * nx + ac * ny)
        rb = bhl * np.abs(bc * nx + bs * ny) + bhw * np.abs(-bs * nx + bc * ny)
        sep |= np.abs(dx * nx + dy * ny) > ra + rb
    return ~sep
