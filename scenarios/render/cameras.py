"""The four cameras: mounts, intrinsics, extrinsics (pure maths, no pybullet).

Conventions (docs/world.md):
- Ego frame: origin at the footprint centre on the ground, x forward, y left, z up.
- Camera mount: position (x, y, z) in the ego frame; yaw about z (positive = turn left),
  then pitch about the camera's y axis (positive = look down).
- Optical frame (OpenCV): x right, y down, z forward (along the viewing direction).
- ``intrinsics`` K (3x3): pixel (u, v) = (fx X/Z + cx, fy Y/Z + cy) in continuous pixel
  coordinates, the pixel with index (row, col) covering [col, col+1) x [row, row+1);
  principal point (W/2, H/2); fx = fy = W / (2 tan(hfov / 2)).
- ``extrinsics`` T (4x4) = T_ego_from_camera: maps optical-frame points to ego-frame points.
  ``T_world_from_camera = T_world_from_ego @ T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios.core import lot


@dataclass(frozen=True)
class CameraSpec:
    name: str
    x: float  # m, ego frame
    y: float  # m, ego frame (left positive)
    z: float  # m
    pitch_deg: float  # positive looks down
    yaw_deg: float  # positive looks left
    width: int = 400  # px
    height: int = 300  # px
    hfov_deg: float = 100.0
    near: float = 0.05  # m, clip planes
    far: float = 100.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError("camera resolution must be positive")
        if not 0 < self.hfov_deg < 180:
            raise ValueError("hfov_deg must be in (0, 180)")

    @property
    def focal(self) -> float:
        return self.width / (2 * math.tan(math.radians(self.hfov_deg) / 2))

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2 * math.atan(self.height / 2 / self.focal))

    def intrinsics(self) -> np.ndarray:
        f = self.focal
        return np.array([[f, 0, self.width / 2], [0, f, self.height / 2], [0, 0, 1]])

    def extrinsics(self) -> np.ndarray:
        """T_ego_from_camera (optical axes)."""
        p, y = math.radians(self.pitch_deg), math.radians(self.yaw_deg)
        fwd = np.array([math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), -math.sin(p)])
        left = np.array([-math.sin(y), math.cos(y), 0.0])
        up = np.cross(fwd, left)
        T = np.eye(4)
        T[:3, 0] = -left  # optical x = right
        T[:3, 1] = -up  # optical y = down
        T[:3, 2] = fwd  # optical z = forward
        T[:3, 3] = (self.x, self.y, self.z)
        return T


def _from_carla_mount(name, x, y, z, pitch, yaw) -> CameraSpec:
    cx, cy, cz, _, cpitch, cyaw = lot.from_carla(x, y, z, 0.0, pitch, yaw)
    return CameraSpec(name, cx, cy, cz, math.degrees(cpitch), math.degrees(cyaw))


# docs/original-pipeline.md, "Cameras", (CARLA vehicle frame), converted once.
CAMERAS = (
    _from_carla_mount("front", 1.5, 0.0, 1.5, 0.0, 0.0),
    _from_carla_mount("left", 0.0, -0.8, 1.5, -40.0, -90.0),
    _from_carla_mount("right", 0.0, 0.8, 1.5, -40.0, 90.0),
    _from_carla_mount("rear", -2.2, 0.0, 1.5, -30.0, 180.0),
)
CAMERA_NAMES = tuple(c.name for c in CAMERAS)


def ego_to_world_matrix(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def project_points(points_world: np.ndarray, cam: CameraSpec, ego_pose) -> np.ndarray:
    """World points (N, 3) -> (N, 3) array of (u, v, depth) for a camera on the ego at pose."""
    T_wc = ego_to_world_matrix(ego_pose.x, ego_pose.y, ego_pose.yaw) @ cam.extrinsics()
    T_cw = np.linalg.inv(T_wc)
    P = np.c_[np.asarray(points_world, float), np.ones(len(points_world))] @ T_cw.T
    z = P[:, 2]
    uv = (P[:, :3] @ cam.intrinsics().T)[:, :2] / z[:, None]
    return np.c_[uv, z]


def pybullet_view(cam: CameraSpec, ego_pose) -> tuple[list[float], list[float], list[float]]:
    """(eye, target, up) in the world frame for pybullet.computeViewMatrix."""
    T = ego_to_world_matrix(ego_pose.x, ego_pose.y, ego_pose.yaw) @ cam.extrinsics()
    eye = T[:3, 3]
    fwd = T[:3, 2]
    up = -T[:3, 1]
    return eye.tolist(), (eye + fwd).tolist(), up.tolist()
