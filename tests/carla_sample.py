"""A small dataset in the original E2E Parking (CARLA) layout, with the files as the original
generator writes them, independently of collector.dataset.carla (docs/data-tools.md lists each
fact with the line of the original code it follows):

- ``rgb_<cam>/%04d.png`` and ``depth_<cam>/%04d.png``: CARLA's ``save_to_disk``, i.e. 8-bit
  RGBA PNGs (alpha 255), depth as the raw code R + 256 G + 65536 B over 1000 m;
- ``measurements/%04d.json``: the generator's 23 keys, ``json.dump(..., indent=4)``, gear -1
  written as ``"R"``; frames numbered from 0000 without gaps;
- ``topdown/encoded_%04d.png``: 500 x 500 px at 5 px/m around the ego, written by cv2 from
  the bit planes (first plane: road 128 + lane 64; second: vehicles 128; third: empty), so
  the PNG's blue is the map and its green the vehicles;
- ``parking_goal/0001.json``: ``{"x", "y", "yaw"}``, indent 4; an empty ``lidar/`` folder.

    write_carla_sample(root)   # root/Town04_Opt/<date>/task{0,1}, root/Town04_Opt_Val/<date>/task0
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

CAMS = ("front", "left", "right", "rear")
# CARLA frame (left-handed, y right, yaw clockwise in degrees): slot 2-4 at (290.9, -226.43)
GOAL = {"x": 290.9, "y": -226.43, "yaw": 180.0}
TOPDOWN = 500  # px, 5 px/m: 100 m x 100 m, ego at the centre

# Raster blocks (rows, cols) of the sample's top-down, in 500 x 500 pixels (0.2 m)
PARKED = [(slice(210, 235), slice(205, 214)), (slice(265, 275), slice(280, 298)),
          (slice(40, 60), slice(30, 40))]  # the last one outside the loader's 20 m crop
ROAD_CAR = (slice(250, 262), slice(225, 234))  # a car on a road pixel: grey 90, not 75
ROAD = (slice(240, 270), slice(0, 500))  # the aisle (road bit)
LANE = (slice(255, 256), slice(0, 500))  # a lane line on it (road + lane bits)


def depth_png(metres: np.ndarray) -> np.ndarray:
    code = np.rint(metres / 1000.0 * (2 ** 24 - 1)).astype(np.int64)
    return np.stack([code % 256, (code // 256) % 256, code // 65536], -1).astype(np.uint8)


def rgba(rgb: np.ndarray) -> Image.Image:
    """What CARLA's save_to_disk leaves: an 8-bit RGBA PNG with alpha 255."""
    return Image.fromarray(np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]), "RGBA")


def topdown_planes() -> np.ndarray:
    """(3, 500, 500) uint8 bit planes, the generator's encoding of its 15 BEV channels."""
    planes = np.zeros((3, TOPDOWN, TOPDOWN), np.uint8)
    planes[0][ROAD] |= 1 << 7  # channel 0: road
    planes[0][LANE] |= 1 << 6  # channel 1: lane marking
    for block in PARKED + [ROAD_CAR]:
        planes[1][block] |= 1 << 7  # channel 5: vehicles
    return planes


def measurement(i: int, rng: np.random.Generator) -> dict:
    reverse = i >= 8
    y = -234.0 + 0.4 * i  # driving along +y_carla (yaw +90) up the aisle
    return {"x": 285.6 + 0.01 * i, "y": y, "z": 0.03, "pitch": 0.2 * rng.standard_normal(),
            "yaw": 90.0 + 2.0 * i, "roll": 0.1 * rng.standard_normal(),
            "speed": 4.0 + 0.25 * i, "Throttle": [0.3, 0.2, 0.0][i % 3],
            "Steer": [0.0, 0.3, -0.5, 0.7][i % 4], "Brake": 0.0 if i % 3 != 2 else 0.4,
            "Reverse": reverse, "Hand brake": False, "Manual": False,
            "Gear": "R" if reverse else 1, "acc_x": 0.5 * rng.standard_normal(),
            "acc_y": 0.3 * rng.standard_normal(), "acc_z": 9.81 + 0.05 * rng.standard_normal(),
            "gyr_x": 0.01, "gyr_y": -0.02, "gyr_z": 0.2 * rng.standard_normal(),
            "compass": math.radians(180.0), "lat": 0.002, "lon": 0.0026}


def write_task(task: Path, n_frames: int, seed: int, h: int = 30, w: int = 40,
               smooth: bool = False) -> Path:
    """One task folder; ``smooth`` images compress like camera images (noise is the
    worst case for PNG and lzf)."""
    rng = np.random.default_rng(seed)
    for c in CAMS:
        (task / f"rgb_{c}").mkdir(parents=True)
        (task / f"depth_{c}").mkdir(parents=True)
    for d in ("measurements", "lidar", "parking_goal", "topdown"):
        (task / d).mkdir(parents=True)
    (task / "parking_goal" / "0001.json").write_text(json.dumps(GOAL, indent=4))
    top = np.moveaxis(topdown_planes(), 0, 2)  # cv2 takes the planes as B, G, R
    for k in range(n_frames):
        (task / "measurements" / f"{k:04d}.json").write_text(
            json.dumps(measurement(k, rng), indent=4))
        for c in CAMS:
            if smooth:
                yy, xx = np.mgrid[0:h, 0:w]
                base = (np.stack([xx * 255 // w, yy * 255 // h, (xx + yy + 7 * k) % 256], -1)
                        + rng.integers(0, 8, (h, w, 3)))
                img = np.clip(base, 0, 255).astype(np.uint8)
            else:
                img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
            rgba(img).save(task / f"rgb_{c}" / f"{k:04d}.png")
            metres = np.concatenate([rng.uniform(0.5, 60.0, (h - 4, w)),
                                     np.full((4, w), 1000.0)])  # sky rows at the far plane
            rgba(depth_png(metres)).save(task / f"depth_{c}" / f"{k:04d}.png")
        cv2.imwrite(str(task / "topdown" / f"encoded_{k:04d}.png"), top)
    return task


def write_carla_sample(root: Path, n_frames: int = 16, **kw) -> Path:
    write_task(root / "Town04_Opt" / "12_04_10_17_50" / "task0", n_frames, 0, **kw)
    write_task(root / "Town04_Opt" / "12_04_10_17_50" / "task1", n_frames, 1, **kw)
    write_task(root / "Town04_Opt_Val" / "12_05_09_00_00" / "task0", n_frames, 2, **kw)
    return root
