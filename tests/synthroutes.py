"""Synthetic but schema-valid route files for tests, written through the real RouteWriter.

The pose track is a consistent kinematic drive (velocity = d pose / dt), images are smooth
random fields with noise, depth is a plausible ground-plane-ish field, and the BEV label
holds the target slot where the target actually is in the ego frame.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from collector.dataset.routefile import BEV_RES_M, BEV_SIZE, CAMERA_NAMES
from collector.dataset.routewriter import RouteWriter
from scenarios.core import lot
from scenarios.core.geometry import pose_in_frame

# docs/original-pipeline.md, "Cameras", CARLA vehicle frame: x, y, z, pitch, yaw (deg)
CARLA_RIG = {"front": (1.5, 0.0, 1.5, 0.0, 0.0), "left": (0.0, -0.8, 1.5, -40.0, -90.0),
             "right": (0.0, 0.8, 1.5, -40.0, 90.0), "rear": (-2.2, 0.0, 1.5, -30.0, 180.0)}
# body (x fwd, y left, z up) <- OpenCV optical (x right, y down, z forward)
BODY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def intrinsics(h: int, w: int, fov_deg: float = 100.0) -> np.ndarray:
    f = w / (2 * math.tan(math.radians(fov_deg) / 2))
    k = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]], dtype=np.float32)
    return np.stack([k] * 4)


def extrinsics() -> np.ndarray:
    """T_ego_from_camera (4,4,4) for the rig, in our right-handed ego frame."""
    out = []
    for cam in CAMERA_NAMES:
        x, y_c, z, pitch_c, yaw_c = CARLA_RIG[cam]
        yaw, pitch_down = math.radians(-yaw_c), math.radians(-pitch_c)
        cz, sz = math.cos(yaw), math.sin(yaw)
        cy, sy = math.cos(pitch_down), math.sin(pitch_down)
        rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])  # +angle tilts x down
        t = np.eye(4)
        t[:3, :3] = rz @ ry @ BODY_FROM_OPTICAL
        t[:3, 3] = (x, -y_c, z)
        out.append(t)
    return np.stack(out).astype(np.float32)


def smooth_image(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    img = np.empty((h, w, 3), np.float32)
    for c in range(3):
        a, b, p = rng.uniform(-1, 1, 3)
        img[..., c] = 128 + 80 * np.sin(a * xx / 30 + b * yy / 25 + p * 6)
    img[h // 3: h // 3 + h // 6, w // 4: w // 2] = rng.uniform(0, 255, 3)  # an edge-y box
    img += rng.normal(0, 6, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def bev_label(target_ego: np.ndarray) -> np.ndarray:
    bev = np.zeros((BEV_SIZE, BEV_SIZE), np.uint8)
    half = BEV_SIZE * BEV_RES_M / 2
    rows = ((half - np.arange(BEV_SIZE) * BEV_RES_M - BEV_RES_M / 2))  # x of each row
    cols = ((half - np.arange(BEV_SIZE) * BEV_RES_M - BEV_RES_M / 2))  # y of each column
    ex, ey = np.meshgrid(rows, cols, indexing="ij")
    tx, ty, tyaw = (float(v) for v in target_ego)
    c, s = math.cos(tyaw), math.sin(tyaw)
    lx, ly = c * (ex - tx) + s * (ey - ty), -s * (ex - tx) + c * (ey - ty)
    bev[(np.abs(lx) <= 2.75) & (np.abs(ly) <= 1.55)] = 2
    bev[(np.abs(ex - 3.0) <= 2.3) & (np.abs(ey + 4.0) <= 0.9)] = 1  # a car at right-front
    return bev


def drive_frames(n: int, seed: int = 0, slot_id: str = "2-4") -> list[dict]:
    """A smooth, kinematically consistent reversing-ish track near ``slot_id``."""
    rng = np.random.default_rng(seed)
    goal = lot.slot(slot_id).goal
    x, y, yaw = lot.AISLE_X, goal.y + rng.uniform(-6, 6), -math.pi / 2
    frames, dt = [], 1.0 / 10
    for i in range(n):
        t = i * dt
        steer_cmd = round(0.5 * math.sin(0.3 * i + seed), 1)
        thr = round(0.3 + 0.2 * math.sin(0.2 * i), 1)
        brake = 0.4 if i % 13 == 12 else 0.0
        thr = 0.0 if brake else thr
        reverse = 1.0 if (i // 15) % 2 else 0.0
        v = 1.5 * (-1 if reverse else 1)
        yaw_rate = v / 2.9 * math.tan(math.radians(70) * steer_cmd)
        te = pose_in_frame(goal.x, goal.y, goal.yaw, x, y, yaw)
        frames.append(dict(
            time=t, pose=[x, y, 0.0, 0.0, 0.0, yaw],
            velocity=[v * math.cos(yaw), v * math.sin(yaw), 0.0], speed_kmh=abs(v) * 3.6,
            accel=[rng.normal(0, 0.3), v * yaw_rate, 0.0], yaw_rate=yaw_rate,
            raw_input=[thr + 0.01, brake, steer_cmd + 0.02, reverse, 0.0],
            command=[thr, brake, steer_cmd, reverse, 0.0], gear=-1 if reverse else 1,
            target_world=[goal.x, goal.y, goal.yaw], target_ego=list(te), collision=False))
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw = (yaw + yaw_rate * dt + math.pi) % (2 * math.pi) - math.pi
    return frames


def make_route(path: Path, n_frames: int = 30, seed: int = 0, split: str = "train",
               sensors: bool = True, h: int = 150, w: int = 200, slot_id: str = "2-4") -> Path:
    """Write one synthetic route (complete, or drive_only when ``sensors`` is False)."""
    rng = np.random.default_rng(seed + 1000)
    scene = json.dumps({"seed": seed, "weather": 0, "target_slot": slot_id})
    route = json.dumps({"seed": seed, "start_offset": 0.0})
    meta = {"route_id": f"synthetic-{seed:04d}", "preset": "synthetic", "split": split,
            "driver": "script"}
    frames = drive_frames(n_frames, seed, slot_id)
    with RouteWriter(path, scene, route, meta) as wr:
        for i, fr in enumerate(frames):
            wr.add_frame(**fr)
            if sensors:
                rgb = np.stack([smooth_image(rng, h, w) for _ in CAMERA_NAMES])
                yy = np.linspace(1.0, 0.0, h, dtype=np.float32)[:, None]
                depth = np.stack([np.broadcast_to(1.5 / np.maximum(yy - 0.45, 0.02) / 2
                                                  + rng.uniform(0, 3), (h, w))
                                  for _ in CAMERA_NAMES]).astype(np.float32)
                classes = (depth < 6).astype(np.uint8)
                wr.write_sensors(i, rgb=rgb, depth=depth, classes=classes,
                                 bev=bev_label(np.asarray(fr["target_ego"])))
        if sensors:
            wr.write_camera_params(intrinsics(h, w), extrinsics())
    return path


def make_dataset(root: Path, n_train: int = 2, n_val: int = 1, n_frames: int = 30,
                 **kw) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for i in range(n_train):
        make_route(root / "train" / f"route_{i:03d}.h5", n_frames, seed=i, split="train", **kw)
    for i in range(n_val):
        make_route(root / "val" / f"route_{100 + i:03d}.h5", n_frames, seed=100 + i,
                   split="val", **kw)
    return root


# The cpu preset's code path at test scale (64 px images, 3x3 tokens): seconds, not minutes.
TINY_TOML = """base = "cpu"
[model]
image_size = 64
aspp_channels = 32
feat_channels = 8
bev_input_size = 48
resnet_widths = [16, 32, 62]
motion_hidden = [16, 32]
heads = 4
encoder_layers = 1
decoder_layers = 1
ffn_dim = 128
[train]
batch_size = 4
workers = 0
log_every = 1
"""


def write_tiny_config(folder: Path, model: str = "", train: str = "") -> Path:
    """The tiny config, with extra TOML lines appended to its [model] / [train] tables
    (later keys must not repeat earlier ones: write overrides with ``replace_keys``)."""
    text = TINY_TOML.replace("[train]\n", model + "[train]\n") + train
    p = Path(folder) / "tiny.toml"
    p.write_text(text)
    return p
