"""A small dataset in the original E2E Parking (CARLA) layout, written with the original key
names and encodings (docs/original-pipeline.md, "CARLA dataset layout"), independently of
collector.dataset.carla.

    write_carla_sample(root)   # root/Town04_Opt/<date>/task{0,1}, root/Town04_Opt_Val/<date>/task0
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from PIL import Image

CAMS = ("front", "left", "right", "rear")
# CARLA frame (left-handed, y right, yaw clockwise in degrees): slot 2-4 at (290.9, -226.43)
GOAL = {"x": 290.9, "y": -226.43, "yaw": 180.0}


def depth_png(metres: np.ndarray) -> np.ndarray:
    code = np.rint(metres / 1000.0 * (2 ** 24 - 1)).astype(np.int64)
    return np.stack([code % 256, (code // 256) % 256, code // 65536], -1).astype(np.uint8)


def measurement(i: int, rng: np.random.Generator) -> dict:
    reverse = i >= 8
    y = -234.0 + 0.4 * i  # driving along +y_carla (yaw +90) up the aisle
    return {"x": 285.6 + 0.01 * i, "y": y, "z": 0.03, "pitch": 0.2 * rng.standard_normal(),
            "yaw": 90.0 + 2.0 * i, "roll": 0.1 * rng.standard_normal(),
            "speed": 4.0 + 0.25 * i, "Throttle": [0.3, 0.2, 0.0][i % 3],
            "Steer": [0.0, 0.3, -0.5, 0.7][i % 4], "Brake": 0.0 if i % 3 != 2 else 0.4,
            "Reverse": reverse, "Hand brake": False, "Manual": False,
            "Gear": -1 if reverse else 1, "acc_x": 0.5 * rng.standard_normal(),
            "acc_y": 0.3 * rng.standard_normal(), "acc_z": 9.81 + 0.05 * rng.standard_normal(),
            "gyr_x": 0.01, "gyr_y": -0.02, "gyr_z": 0.2 * rng.standard_normal(),
            "compass": math.radians(180.0), "lat": 0.002, "lon": 0.0026}


def write_task(task: Path, n_frames: int, seed: int, h: int = 30, w: int = 40,
               first: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    for c in CAMS:
        (task / f"rgb_{c}").mkdir(parents=True)
        (task / f"depth_{c}").mkdir(parents=True)
    for d in ("measurements", "topdown", "parking_goal"):
        (task / d).mkdir(parents=True)
    (task / "parking_goal" / "0001.json").write_text(json.dumps(GOAL))
    for k in range(first, first + n_frames):
        (task / "measurements" / f"{k:04d}.json").write_text(
            json.dumps(measurement(k - first, rng), indent=4))
        for c in CAMS:
            Image.fromarray(rng.integers(0, 256, (h, w, 3), dtype=np.uint8)).save(
                task / f"rgb_{c}" / f"{k:04d}.png")
            metres = np.concatenate([rng.uniform(0.5, 60.0, (h - 4, w)),
                                     np.full((4, w), 1000.0)])  # sky rows at the far plane
            Image.fromarray(depth_png(metres)).save(task / f"depth_{c}" / f"{k:04d}.png")
        top = np.full((200, 200, 3), (30, 30, 30), np.uint8)  # background
        top[40:90, 20:40] = (75, 75, 75)  # a parked car (grey 75 after greyscale)
        top[120:140, 150:190] = (75, 75, 75)
        top[100:101, :] = (200, 200, 200)  # a lane line: not a class of ours
        Image.fromarray(top).save(task / "topdown" / f"encoded_{k:04d}.png")
    return task


def write_carla_sample(root: Path, n_frames: int = 12, **kw) -> Path:
    write_task(root / "Town04_Opt" / "12_04_10_17_50" / "task0", n_frames, 0, **kw)
    write_task(root / "Town04_Opt" / "12_04_10_17_50" / "task1", n_frames, 1, first=1, **kw)
    write_task(root / "Town04_Opt_Val" / "12_05_09_00_00" / "task0", n_frames, 2, **kw)
    return root
