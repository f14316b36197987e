"""The bridge to the original E2E Parking (CARLA) dataset layout, both ways.

Layout (docs/original-pipeline.md, "CARLA dataset layout"; the paper's released Gen 2B data
uses it)::

    <root>/<map>/<date>/task<N>/
        rgb_{front,left,right,rear}/%04d.png      8-bit RGB
        depth_{front,left,right,rear}/%04d.png    CARLA depth code in R, G, B
        measurements/%04d.json                    CARLA frame, degrees, km/h
        topdown/encoded_%04d.png                  ego-centred raster, grey 75 = vehicle
        parking_goal/0001.json                    {"x", "y", "yaw"} of the goal (CARLA)

Train / val are separate ``<map>`` folders (``Town04_Opt`` / ``Town04_Opt_Val``); a map
name ending in ``_val`` (any case) is the val split. Every CARLA-frame value goes through
the one conversion, :func:`scenarios.lot.from_carla` / :func:`scenarios.lot.to_carla`.
The full field mapping, and what has no counterpart either way, is in docs/data-tools.md.

    parking-data import-carla ~/e2e_parking/dataset data/carla_gen2b
    parking-data export-carla data/gen2b ~/e2e_parking/dataset_ours
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from collector.dataset.routefile import (CAMERA_NAMES, DEPTH_CLIP_M, RouteFile, RouteWriter,
                                 list_routes)
from scenarios import lot
from scenarios.cameras import CAMERAS
from scenarios.geometry import points_in_box, pose_in_frame
from scenarios.sensors import BEV_RES, BEV_SIZE, bev_cell_centres

G = 9.81  # m/s^2: CARLA's accelerometer includes gravity on z, our accel does not
DEPTH_CODE_MAX = 2 ** 24 - 1
DEPTH_CODE_RANGE_M = 1000.0
TOPDOWN_VEHICLE_GREY = 75  # docs/original-pipeline.md, "CARLA dataset layout"
TOPDOWN_TARGET_GREY = 150  # what the exporter paints the target slot with (importer derives it)
UNLABELLED = 255  # our camera classes for data that had no semantic camera
TRAIN_MAP, VAL_MAP = "Town04_Opt", "Town04_Opt_Val"
IMPORT_PRESET = "carla-import"
DATE_FORMAT = "%Y_%m_%d_%H_%M_%S"

MEASUREMENT_KEYS = ("x", "y", "z", "pitch", "yaw", "roll", "speed", "Throttle", "Steer",
                    "Brake", "Reverse", "Hand brake", "Manual", "Gear", "acc_x", "acc_y",
                    "acc_z", "gyr_x", "gyr_y", "gyr_z", "compass", "lat", "lon")
EARTH_RADIUS_M = 6378137.0  # CARLA's geo-reference sphere


class CarlaFormatError(ValueError):
    """A task folder that does not follow the original layout (one line, user-facing)."""


# ------------------------------------------------------------------------- pure mapping
def split_of_map(map_name: str) -> str:
    return "val" if map_name.lower().endswith("_val") else "train"


def map_of_split(split: str) -> str:
    return {"train": TRAIN_MAP, "val": VAL_MAP}.get(split, f"{TRAIN_MAP}_{split.capitalize()}")


def measurement_to_frame(m: dict[str, Any]) -> dict[str, np.ndarray | float | bool]:
    """One CARLA measurement dict -> our per-frame fields (all but time and target_*)."""
    try:
        x, y, z, roll, pitch, yaw = lot.from_carla(m["x"], m["y"], m["z"], m["roll"],
                                                   m["pitch"], m["yaw"])
        speed = float(m["speed"])
        reverse = float(bool(m["Reverse"]))
        throttle, brake = float(m["Throttle"]), float(m["Brake"])
        steer = -float(m["Steer"])  # CARLA +1 turns right (clockwise); ours +1 turns left
        hand = float(bool(m["Hand brake"]))
        acc = (float(m["acc_x"]), -float(m["acc_y"]), float(m["acc_z"]) - G)
        yaw_rate = -float(m["gyr_z"])  # mirroring y flips the sense of rotation about z
    except KeyError as exc:
        raise CarlaFormatError(f"measurement lacks key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise CarlaFormatError(f"measurement holds a non-number ({exc})") from None
    sign = -1.0 if reverse else 1.0  # CARLA's speed is unsigned: the gear gives the sense
    v = sign * speed / 3.6
    cmd = np.array([throttle, brake, steer, reverse, hand], np.float32)
    return {"pose": np.array([x, y, z, roll, pitch, yaw]),
            "velocity": np.array([v * math.cos(yaw), v * math.sin(yaw), 0.0], np.float32),
            "speed_kmh": speed, "accel": np.array(acc, np.float32), "yaw_rate": yaw_rate,
            "raw_input": cmd, "command": cmd, "gear": -1 if reverse else 1,
            "collision": False}


def _geo(x_carla: float, y_carla: float) -> tuple[float, float]:
    """CARLA's default geo-reference (origin lat = lon = 0, Mercator on its sphere)."""
    lon = math.degrees(x_carla / EARTH_RADIUS_M)
    lat = math.degrees(2 * math.atan(math.exp(-y_carla / EARTH_RADIUS_M))) - 90.0
    return lat, lon


def frame_to_measurement(fr: dict[str, Any]) -> dict[str, Any]:
    """Our per-frame fields -> one CARLA measurement dict (the keys of
    docs/original-pipeline.md, "Measurements")."""
    pose = [float(v) for v in fr["pose"]]
    x, y, z, roll, pitch, yaw = lot.to_carla(pose[0], pose[1], pose[2], pose[3], pose[4],
                                             pose[5])
    thr, brk, steer, rev, hand = (float(v) for v in fr["command"])
    acc = [float(v) for v in fr["accel"]]
    lat, lon = _geo(x, y)
    return {"x": x, "y": y, "z": z, "pitch": pitch, "yaw": yaw, "roll": roll,
            "speed": float(fr["speed_kmh"]), "Throttle": thr, "Steer": -steer, "Brake": brk,
            "Reverse": bool(rev >= 0.5), "Hand brake": bool(hand >= 0.5), "Manual": False,
            "Gear": -1 if rev >= 0.5 else 1, "acc_x": acc[0], "acc_y": -acc[1],
            "acc_z": acc[2] + G, "gyr_x": 0.0, "gyr_y": 0.0, "gyr_z": -float(fr["yaw_rate"]),
            "compass": (math.radians(yaw) + math.pi / 2) % (2 * math.pi), "lat": lat,
            "lon": lon}


def decode_depth(png_rgb: np.ndarray) -> np.ndarray:
    """CARLA depth code (H, W, 3) uint8 -> metres float32."""
    c = png_rgb.astype(np.float64)
    code = c[..., 0] + 256.0 * c[..., 1] + 65536.0 * c[..., 2]
    return (DEPTH_CODE_RANGE_M * code / DEPTH_CODE_MAX).astype(np.float32)


def encode_depth(depth_m: np.ndarray) -> np.ndarray:
    """Metres -> CARLA depth code (H, W, 3) uint8 (nearest code)."""
    d = np.clip(np.asarray(depth_m, np.float64), 0.0, DEPTH_CODE_RANGE_M)
    code = np.rint(d * DEPTH_CODE_MAX / DEPTH_CODE_RANGE_M).astype(np.int64)
    return np.stack([code & 255, (code >> 8) & 255, (code >> 16) & 255], -1).astype(np.uint8)


def target_mask(target_ego: np.ndarray, size: int = BEV_SIZE, res: float = BEV_RES) -> np.ndarray:
    """BEV cells covered by the target slot (5.5 x 3.1 m) at ``target_ego`` (x, y, yaw)."""
    ex, ey = bev_cell_centres(size, res)
    tx, ty, tyaw = (float(v) for v in target_ego)
    return points_in_box(ex, ey, tx, ty, tyaw, lot.SLOT_LENGTH / 2, lot.SLOT_WIDTH / 2)


def topdown_to_bev(grey: np.ndarray, target_ego: np.ndarray) -> np.ndarray:
    """Encoded top-down raster (greyscale) -> our BEV classes (0 / 1 vehicle / 2 target).

    The raster's vehicles are grey 75; the target slot is drawn from the goal (the same
    rule as our ground truth: the slot box, vehicles drawn over it)."""
    if grey.shape != (BEV_SIZE, BEV_SIZE):
        raise CarlaFormatError(f"top-down raster is {grey.shape[1]}x{grey.shape[0]}, "
                               f"expected {BEV_SIZE}x{BEV_SIZE} (0.1 m cells)")
    bev = np.zeros(grey.shape, np.uint8)
    bev[target_mask(target_ego)] = 2
    bev[grey == TOPDOWN_VEHICLE_GREY] = 1
    return bev


def bev_to_topdown(bev: np.ndarray) -> np.ndarray:
    grey = np.zeros(bev.shape, np.uint8)
    grey[bev == 2] = TOPDOWN_TARGET_GREY
    grey[bev == 1] = TOPDOWN_VEHICLE_GREY
    return grey


def rig_for(width: int, height: int, hfov_deg: float = 100.0):
    """The original rig (docs/original-pipeline.md, "Cameras") at the images' resolution."""
    return tuple(replace(c, width=width, height=height, hfov_deg=hfov_deg) for c in CAMERAS)


# ------------------------------------------------------------------------- import
@dataclass(frozen=True)
class TaskFolder:
    path: Path
    map_name: str
    date: str
    task: int

    @property
    def route_id(self) -> str:
        return f"carla-{self.map_name}-{self.date}-task{self.task}"


def find_tasks(src: str | os.PathLike) -> list[TaskFolder]:
    """Task folders (``.../<map>/<date>/task<N>``) under ``src``, sorted."""
    out = []
    src = Path(src)
    for meas in sorted(src.rglob("measurements")):
        task = meas.parent
        m = re.fullmatch(r"task(\d+)", task.name)
        if not meas.is_dir() or m is None:
            continue
        rel = task.relative_to(src).parts
        map_name = rel[-3] if len(rel) >= 3 else (src.name if len(rel) < 3 else rel[0])
        date = rel[-2] if len(rel) >= 2 else ""
        out.append(TaskFolder(task, map_name, date, int(m.group(1))))
    return sorted(out, key=lambda t: (t.map_name, t.date, t.task))


def _read_png(path: Path, mode: str) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert(mode))
    except FileNotFoundError:
        raise CarlaFormatError(f"{path}: missing") from None
    except OSError as exc:
        raise CarlaFormatError(f"{path}: not a readable PNG ({exc})") from None


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise CarlaFormatError(f"{path}: missing") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise CarlaFormatError(f"{path}: not valid JSON ({exc})") from None


def import_task(task: TaskFolder, dst_file: Path, hfov_deg: float = 100.0,
                hz: float = 10.0) -> Path:
    """Convert one task folder into one complete route file."""
    p = task.path
    frames = sorted((int(f.stem), f) for f in (p / "measurements").glob("*.json")
                    if f.stem.isdigit())
    if not frames:
        raise CarlaFormatError(f"{p}: no measurements/%04d.json files")
    g = _read_json(p / "parking_goal" / "0001.json")
    try:
        gx, gy, _, _, _, gyaw = lot.from_carla(g["x"], g["y"], 0.0, 0.0, 0.0, g["yaw"])
    except (KeyError, TypeError, ValueError):
        raise CarlaFormatError(f"{p}/parking_goal/0001.json: needs numbers x, y, yaw") from None
    target = np.array([gx, gy, gyaw])
    slot_id = lot.closest_slot(gx, gy).id
    scene = {"source": "carla", "map": task.map_name, "target_slot": slot_id}
    route = {"source": "carla", "task_folder": str(p), "first_frame": frames[0][0]}
    meta = {"route_id": task.route_id, "preset": IMPORT_PRESET,
            "split": split_of_map(task.map_name), "driver": "carla", "source": "carla",
            "carla_map": task.map_name, "carla_date": task.date, "carla_task": task.task}
    first = frames[0][0]
    with RouteWriter(dst_file, json.dumps(scene), json.dumps(route), meta) as wr:
        hw = None
        for i, (k, mpath) in enumerate(frames):
            try:
                fr = measurement_to_frame(_read_json(mpath))
            except CarlaFormatError as exc:
                raise CarlaFormatError(f"{mpath}: {exc}") from None
            te = pose_in_frame(gx, gy, gyaw, fr["pose"][0], fr["pose"][1], fr["pose"][5])
            wr.add_frame(time=(k - first) / hz, target_world=target, target_ego=te, **fr)
            rgb = np.stack([_read_png(p / f"rgb_{c}" / f"{k:04d}.png", "RGB")
                            for c in CAMERA_NAMES])
            depth = np.stack([decode_depth(_read_png(p / f"depth_{c}" / f"{k:04d}.png", "RGB"))
                              for c in CAMERA_NAMES])
            if depth.shape[1:] != rgb.shape[1:3]:
                raise CarlaFormatError(f"{p} frame {k}: depth {depth.shape[1:]} and rgb "
                                       f"{rgb.shape[1:3]} sizes differ")
            hw = hw or rgb.shape[1:3]
            classes = np.full(depth.shape, UNLABELLED, np.uint8)
            grey = _read_png(p / "topdown" / f"encoded_{k:04d}.png", "L")
            wr.write_sensors(i, rgb=rgb, depth=np.minimum(depth, DEPTH_CLIP_M),
                             classes=classes, bev=topdown_to_bev(grey, np.asarray(te)))
        cams = rig_for(hw[1], hw[0], hfov_deg)
        wr.write_camera_params(np.stack([c.intrinsics() for c in cams]),
                               np.stack([c.extrinsics() for c in cams]))
    return dst_file


@dataclass
class ConvertResult:
    written: list[Path]  # route files (import) or task folders (export)
    failed: list[tuple[str, str]]  # (source, one-line reason)
    n_frames: int = 0


def import_carla(src: str | os.PathLike, dst: str | os.PathLike, hfov_deg: float = 100.0,
                 overwrite: bool = False) -> ConvertResult:
    """Every task under ``src`` -> ``dst/<map>/<date>/task<N>.h5``."""
    tasks = find_tasks(src)
    if not tasks:
        raise CarlaFormatError(f"{src}: no task folders (<map>/<date>/task<N>/measurements)")
    res = ConvertResult([], [])
    for t in tasks:
        out = Path(dst) / t.map_name / (t.date or "nodate") / f"task{t.task}.h5"
        if out.exists() and not overwrite:
            res.failed.append((str(t.path), f"{out} exists (use --overwrite)"))
            continue
        try:
            res.written.append(import_task(t, out, hfov_deg))
            with RouteFile(out) as rf:
                res.n_frames += rf.n_frames
        except CarlaFormatError as exc:
            res.failed.append((str(t.path), str(exc)))
    return res


# ------------------------------------------------------------------------- export
def _date_of(created: str) -> str:
    try:
        return _dt.datetime.fromisoformat(created).strftime(DATE_FORMAT)
    except (TypeError, ValueError):
        return "nodate"


def _write_png(path: Path, arr: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(arr).save(path, compress_level=1)


def export_route(rf: RouteFile, task_dir: Path) -> Path:
    """One complete route -> one task folder of the original layout."""
    if not rf.is_complete:
        raise CarlaFormatError(f"{rf.path.name}: status {rf.status}, needs sensors "
                               "(parking-collect render first)")
    fr = rf.load_frames()
    task_dir.mkdir(parents=True, exist_ok=True)
    cams = {c: rf.camera(c) for c in CAMERA_NAMES}
    tw = fr["target_world"][0]
    gx, gy, _, _, _, gyaw = lot.to_carla(tw[0], tw[1], 0.0, 0.0, 0.0, tw[2])
    (task_dir / "parking_goal").mkdir(exist_ok=True)
    (task_dir / "parking_goal" / "0001.json").write_text(
        json.dumps({"x": gx, "y": gy, "yaw": gyaw}, indent=1))
    (task_dir / "measurements").mkdir(exist_ok=True)
    for i in range(rf.n_frames):
        m = frame_to_measurement({k: v[i] for k, v in fr.items()})
        (task_dir / "measurements" / f"{i:04d}.json").write_text(json.dumps(m, indent=1))
        for c, cam in cams.items():
            _write_png(task_dir / f"rgb_{c}" / f"{i:04d}.png", cam.rgb[i])
            _write_png(task_dir / f"depth_{c}" / f"{i:04d}.png",
                       encode_depth(cam.depth[i].astype(np.float32)))
        _write_png(task_dir / "topdown" / f"encoded_{i:04d}.png", bev_to_topdown(rf.bev[i]))
    return task_dir


def export_carla(src: str | os.PathLike, dst: str | os.PathLike) -> ConvertResult:
    """Every complete route under ``src`` -> ``dst/<map>/<date>/task<N>/``."""
    src = Path(src)
    paths = [src] if src.is_file() else list_routes(src)
    if not paths:
        raise CarlaFormatError(f"{src}: no complete route files")
    res = ConvertResult([], [])
    next_task: dict[tuple[str, str], int] = {}
    for p in paths:
        try:
            with RouteFile(p) as rf:
                a = rf.attrs
                map_name = map_of_split(str(a.get("split", "train")))
                date = _date_of(str(a.get("created", "")))
                key = (map_name, date)
                n = next_task.get(key, 0)
                task_dir = Path(dst) / map_name / date / f"task{n}"
                while task_dir.exists():
                    n += 1
                    task_dir = Path(dst) / map_name / date / f"task{n}"
                next_task[key] = n + 1
                res.written.append(export_route(rf, task_dir))
                res.n_frames += rf.n_frames
        except (CarlaFormatError, ValueError, OSError) as exc:
            res.failed.append((str(p), str(exc)))
    return res
