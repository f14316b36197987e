"""Meshes of the GL renderer: a body's typed shapes (:mod:`scenarios.core.drawing`) as
interleaved vertices, baked into world space or kept in the body frame.

Columns of a vertex: position (3), normal (3), colour (3), class, receives-map-shadow.
Faces no camera can see are left out: the sides of paint, shadow and ground slabs (a few mm
thick) and the undersides of boxes near the ground.
"""

from __future__ import annotations

import math

import numpy as np

from scenarios.core.drawing import Box, Cylinder, Shape

CYLINDER_SEGMENTS = 12
SLAB_HALF = 0.01  # m: a box this thin or thinner shows its top face alone
LOW_BOTTOM = 0.5  # m: a box whose bottom is lower than this shows no underside

_BOX_FACES = (  # (normal axis, sign) -> four corner sign patterns, counter-clockwise
    ((0, 1), ((1, -1, -1), (1, 1, -1), (1, 1, 1), (1, -1, 1))),
    ((0, -1), ((-1, 1, -1), (-1, -1, -1), (-1, -1, 1), (-1, 1, 1))),
    ((1, 1), ((1, 1, -1), (-1, 1, -1), (-1, 1, 1), (1, 1, 1))),
    ((1, -1), ((-1, -1, -1), (1, -1, -1), (1, -1, 1), (-1, -1, 1))),
    ((2, 1), ((-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1))),
    ((2, -1), ((-1, 1, -1), (1, 1, -1), (1, -1, -1), (-1, -1, -1))),
)


def box(half, top_only: bool = False, bottom: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (N, 3) and flat normals (N, 3) of an axis-aligned box at the origin."""
    h = np.asarray(half, dtype=np.float64)
    pos, nrm = [], []
    for (axis, sign), corners in _BOX_FACES:
        if (top_only and (axis, sign) != (2, 1)) or (not bottom and (axis, sign) == (2, -1)):
            continue
        c = np.array(corners, dtype=np.float64) * h
        n = np.zeros(3)
        n[axis] = sign
        for i in (0, 1, 2, 0, 2, 3):
            pos.append(c[i])
            nrm.append(n)
    return np.array(pos), np.array(nrm)


def cylinder(radius: float, length: float, n: int = CYLINDER_SEGMENTS):
    """Triangles and normals of a cylinder along z, centred at the origin."""
    a = np.linspace(0, 2 * math.pi, n + 1)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    h = length / 2
    pos, nrm = [], []
    for i in range(n):
        (x0, y0), (x1, y1) = ring[i] * radius, ring[i + 1] * radius
        n0, n1 = np.r_[ring[i], 0.0], np.r_[ring[i + 1], 0.0]
        quad = [((x0, y0, -h), n0), ((x1, y1, -h), n1), ((x1, y1, h), n1),
                ((x0, y0, -h), n0), ((x1, y1, h), n1), ((x0, y0, h), n0)]
        for p, q in quad:
            pos.append(p)
            nrm.append(q)
        for z, s in ((h, 1.0), (-h, -1.0)):
            tri = [(0.0, 0.0, z), (x0, y0, z), (x1, y1, z)] if s > 0 else \
                [(0.0, 0.0, z), (x1, y1, z), (x0, y0, z)]
            for p in tri:
                pos.append(p)
                nrm.append((0.0, 0.0, s))
    return np.array(pos, dtype=np.float64), np.array(nrm, dtype=np.float64)


def quat_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def indexed(verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique vertices and triangle indices of a triangle soup."""
    unique, inverse = np.unique(verts, axis=0, return_inverse=True)
    return unique, inverse.reshape(-1).astype(np.uint32)


def _shape_triangles(s: Shape, base_z: float) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(s, Box):
        z = s.pos[2] + base_z
        return box(s.half, top_only=s.half[2] <= SLAB_HALF, bottom=z - s.half[2] > LOW_BOTTOM)
    if isinstance(s, Cylinder):
        return cylinder(s.radius, s.length)
    raise ValueError(f"shape {type(s).__name__} is not drawn by the GL renderer")


def body_mesh(shapes, pos, yaw: float, cls: int, receives: bool = True,
              world_frame: bool = True) -> np.ndarray:
    """Interleaved vertices (N, 11) float32 of one body's shapes. With ``world_frame`` the
    body's base pose is applied, else the vertices stay in the body frame."""
    out = []
    R = yaw_matrix(yaw) if world_frame else np.eye(3)
    t = np.asarray(pos, dtype=np.float64) if world_frame else np.zeros(3)
    for s in shapes:
        p, n = _shape_triangles(s, pos[2] if world_frame else 0.0)
        Rs = quat_matrix(s.orn)
        p = p @ Rs.T + np.asarray(s.pos, dtype=np.float64)
        n = n @ Rs.T
        p, n = p @ R.T + t, n @ R.T
        rgb = np.broadcast_to(np.asarray(s.rgba[:3], dtype=np.float64), p.shape)
        mat = np.broadcast_to(np.array([cls, 1.0 if receives else 0.0]), (len(p), 2))
        out.append(np.hstack([p, n, rgb, mat]))
    return np.vstack(out).astype(np.float32)
