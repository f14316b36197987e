"""A reader of the original layout that takes the same steps as the original training
loader (``dataset/carla_dataset.py`` of the E2E Parking release, config
``config/training.yaml``), written here without CARLA or torch, to check that files we
export read back as the original code would read them.

Steps followed (loader behaviour, not our conventions):

- tasks: ``<root>/<town>/<any>/<any>``; frames ``hist .. total - future - 1`` where
  ``total`` counts the files in ``measurements/`` (10 and 4 in the release config);
- images: PIL ``convert("RGB")``, centre crop ``image_crop`` (256 in the release);
- depth: PIL ``convert("RGB")``, the same crop, ``1000 (R + 256 G + 65536 B) / (2^24 - 1)``;
- segmentation: PIL ``convert("L")``, nearest resize by 1 / 0.5, centre crop 200, the target
  slot painted 255 as 55 x 31 integer points rotated by the relative yaw, then 75 -> 1,
  255 -> 2, else 0, and the rows flipped (ahead = last row);
- target point: the goal in the ego's CARLA frame (inverse of the ego transform), yaw
  difference wrapped to (-180, 180];
- ego motion: ``speed``, ``acc_x``, ``acc_y`` of the frame; controls of the next ``future``
  frames: throttle (or -brake), steer, reverse.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
from PIL import Image

HIST, FUTURE = 10, 4
BEV_RES = 0.1  # bev_x_bound / bev_y_bound step


def carla_matrix(x=0.0, y=0.0, z=0.0, yaw=0.0, pitch=0.0, roll=0.0) -> np.ndarray:
    """CARLA's Transform.get_matrix (degrees; left-handed x fwd, y right, z up)."""
    cy, sy = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    cr, sr = math.cos(math.radians(roll)), math.sin(math.radians(roll))
    return np.array([[cp * cy, cy * sp * sr - sy * cr, -cy * sp * cr - sy * sr, x],
                     [cp * sy, sy * sp * sr + cy * cr, -sy * sp * cr + cy * sr, y],
                     [sp, -cp * sr, cp * cr, z],
                     [0.0, 0.0, 0.0, 1.0]])


def crop_centre(image: Image.Image, scale: float, crop: int) -> np.ndarray:
    w, h = int(image.width // scale), int(image.height // scale)
    arr = np.asarray(image.resize((w, h), resample=Image.NEAREST))
    r0, c0 = h // 2 - crop // 2, w // 2 - crop // 2
    return arr[r0:r0 + crop, c0:c0 + crop].copy()


def target_point(m: dict, goal: dict) -> np.ndarray:
    world_to_ego = np.linalg.inv(carla_matrix(m["x"], m["y"], m["z"], m["yaw"], m["pitch"],
                                              m["roll"]))
    local = world_to_ego @ np.array([goal["x"], goal["y"], 1.0, 1.0])
    dyaw = goal["yaw"] - m["yaw"]
    dyaw = dyaw - 360 if dyaw > 180 else dyaw + 360 if dyaw < -180 else dyaw
    return np.array([local[0], local[1], dyaw], np.float32)


def segmentation(path: Path, target: np.ndarray) -> np.ndarray:
    grey = crop_centre(Image.open(path).convert("L"), 0.5, 200)
    size = grey.shape[0]
    centre = np.array([size / 2 - target[0] / BEV_RES, size / 2 + target[1] / BEV_RES],
                      dtype=int)
    xs, ys = np.meshgrid(np.arange(-27, 28), np.arange(-15, 16), indexing="ij")
    pts = np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size), np.ones(xs.size)]).astype(int)
    rot = carla_matrix(yaw=float(-target[2]))
    px = (rot @ pts)[0:2].astype(int)
    px[0] += centre[0]
    px[1] += centre[1]
    grey[tuple(px)] = 255
    seg = np.zeros(grey.shape)
    seg[grey == 75] = 1
    seg[grey == 255] = 2
    return seg[::-1].copy()


def depth_m(path: Path, crop: int) -> np.ndarray:
    data = crop_centre(Image.open(path).convert("RGB"), 1.0, crop).astype(np.float32)
    return 1000 * (data @ np.array([1.0, 256.0, 65536.0], np.float32)) / (256 ** 3 - 1)


def samples(root: Path, town: str, hist: int = HIST, future: int = FUTURE):
    """(task path, frame) pairs in the loader's order."""
    out = []
    town_dir = Path(root) / town
    for d in os.listdir(town_dir):
        for t in os.listdir(town_dir / d):
            task = town_dir / d / t
            total = len(os.listdir(task / "measurements"))
            out += [(task, f) for f in range(hist, total - future)]
    return out


def read(task: Path, frame: int, image_crop: int = 256, future: int = FUTURE) -> dict:
    name = f"{frame:04d}.png"
    cams = ("front", "left", "right", "rear")
    m = json.loads((task / "measurements" / f"{frame:04d}.json").read_text())
    goal = json.loads((task / "parking_goal" / "0001.json").read_text())
    tp = target_point(m, goal)
    controls = []
    for i in range(future):
        f = json.loads((task / "measurements" / f"{frame + 1 + i:04d}.json").read_text())
        controls.append((-f["Brake"] if f["Brake"] != 0.0 else f["Throttle"], f["Steer"],
                         int(f["Reverse"])))
    return {
        "image": np.stack([crop_centre(Image.open(task / f"rgb_{c}" / name).convert("RGB"),
                                       1.0, image_crop) for c in cams]),
        "depth": np.stack([depth_m(task / f"depth_{c}" / name, image_crop) for c in cams]),
        "segmentation": segmentation(task / "topdown" / f"encoded_{name}", tp),
        "target_point": tp,
        "ego_motion": np.array([m["speed"], m["acc_x"], m["acc_y"]], np.float32),
        "controls": np.array(controls, np.float32),
    }
