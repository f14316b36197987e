"""The matrices of the GL renderer: a pinhole camera's clip matrix, a look-at view, the
sun's orthographic view into a shadow map, and the bytes of a matrix for a uniform.

Optical frame: x right, y down, z forward (:mod:`scenarios.render.cameras`); the clip-space
y axis is flipped so the framebuffer's first row is the image's top row.
"""

from __future__ import annotations

import numpy as np


def gl_projection(K: np.ndarray, width: int, height: int, near: float, far: float
                   ) -> np.ndarray:
    """Clip matrix of optical-frame points (x right, y down, z forward) for a pinhole K.

    NDC x = 2u/W - 1 and NDC y = 2v/H - 1 (flipped, so framebuffer row 0 = image row 0);
    w = z, depth the standard perspective mapping of [near, far].
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return np.array([
        [2 * fx / width, 0.0, 2 * cx / width - 1, 0.0],
        [0.0, 2 * fy / height, 2 * cy / height - 1, 0.0],
        [0.0, 0.0, (far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, 1.0, 0.0]])


def look_at(eye, target, up) -> np.ndarray:
    """World -> optical frame (x right, y down, z forward) of a camera at eye."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    M = np.eye(4)
    M[0, :3], M[1, :3], M[2, :3] = x, y, z
    M[:3, 3] = -M[:3, :3] @ eye
    return M


def ortho_light(sun: np.ndarray, centre: np.ndarray, half_x: float, half_y: float,
                 depth: float = 80.0) -> np.ndarray:
    """World -> [0,1]^3 texture space of an orthographic sun view (x, y, depth)."""
    up = np.array([0.0, 1.0, 0.0]) if abs(sun[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    V = look_at(centre + sun * depth / 2, centre, up)  # z along -sun, distance from the eye
    S = np.diag([0.5 / half_x, 0.5 / half_y, 1.0 / depth, 1.0])
    S[:3, 3] = (0.5, 0.5, 0.0)
    return S @ V


def tex_to_clip(M: np.ndarray) -> np.ndarray:
    """[0,1]^3 texture-space matrix -> the clip matrix that rasterises into it."""
    C = np.diag([2.0, 2.0, 2.0, 1.0])
    C[:3, 3] = -1.0
    return C @ M


def matrix_bytes(M: np.ndarray) -> bytes:
    return np.asarray(M, dtype=np.float32).T.tobytes()  # GLSL matrices are column-major


IDENTITY = matrix_bytes(np.eye(4))
