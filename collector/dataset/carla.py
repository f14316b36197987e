"""The bridge to the original E2E Parking (CARLA) dataset layout, both ways.

Layout (docs/original-pipeline.md, "CARLA dataset layout"; the paper's released Gen 2B data uses it)::

    <root>/<map>/<date>/task<N>/
        rgb_{front,left,right,rear}/%04d.png      8-bit RGB
        depth_{front,left,right,rear}/%04d.png    CARLA depth code in R, G, B
        measurements/%04d.json                    CARLA frame, degrees, km/h
        topdown/encoded_%04d.png                  500 x 500 px at 5 px/m, ego-centred, bit planes
        parking_goal/0001.json                    {"x", "y", "yaw"} of the goal (CARLA)
        lidar/                                    created empty by the generator

Train / val are separate ``<map>`` folders (``Town04_Opt`` / ``Town04_Opt_Val``); a map
name ending in ``_val`` (any case) is the val split. Every CARLA-frame value goes through
the one conversion, :func:`scenarios.core.lot.from_carla` / :func:`scenarios.core.lot.to_carla`.
The full field mapping, and what has no counterpart either way, is in docs/data-tools.md.

The top-down raster is read the way the original loader reads it: greyscale by PIL's
integer rule, grey 75 = vehicle, re-sampled (nearest) onto our 200 x 200 cells of 0.1 m,
which is exactly the loader's 2x nearest up-sampling and 200 px centre crop for 5 px/m.
Each assumption about the original files, with the line of the original code it follows,
is listed in docs/data-tools.md. PNGs are decoded and encoded with OpenCV (bench/bench_data.py).

    parking-data import-carla ~/e2e_parking/dataset data/carla_gen2b --workers 2
    parking-data export-carla data/gen2b ~/e2e_parking/dataset_ours
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import multiprocessing as mp
import os
import re
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from collector.dataset.routefile import CAMERA_NAMES, DRIVER_CODES, RouteFile, list_routes
from collector.dataset.routewriter import RouteWriter
from scenarios.core import lot
from scenarios.render.cameras import CAMERAS
from scenarios.core.geometry import points_in_box, pose_in_frame
from scenarios.render.sensors import BEV_RES, BEV_SIZE, bev_cell_centres

G = 9.81  # m/s^2: CARLA's accelerometer includes gravity on z, our accel does not
DEPTH_CODE_MAX = 2 ** 24 - 1
DEPTH_CODE_RANGE_M = 1000.0
# The generator's top-down raster (data_generation/bev_render.py: PIXELS_PER_METER = 5,
# local_view_dims = (500, 500) when generating data): 100 m x 100 m around the ego.
TOPDOWN_SIZE_PX = 500
TOPDOWN_PPM = 5.0  # px per metre
KNOWN_TOPDOWN_PPM = {(TOPDOWN_SIZE_PX, TOPDOWN_SIZE_PX): TOPDOWN_PPM}  # (w, h) -> px/m
# Its bit planes, as written by cv2 (BGR): blue = map (road 128, lane 64), green = vehicles
# (128). The loader turns it to PIL greyscale and keeps grey 75 as vehicle: green 128 alone.
TOPDOWN_VEHICLE_GREY = 75
TOPDOWN_VEHICLE_GREEN = 128
UNLABELLED = 255  # our camera classes for data that had no semantic camera
TRAIN_MAP, VAL_MAP = "Town04_Opt", "Town04_Opt_Val"
IMPORT_PRESET = "carla-import"
DATE_FORMAT = "%m_%d_%H_%M_%S"  # data_generator.py: month, day, hour, minute, second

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
            "collision": False,
            # schema 2: a person drove the original's data; it has no expert label (NaN)
            "driver": DRIVER_CODES["human"], "label": np.full(5, np.nan, np.float32),
            "takeover": False, "takeover_event": 0}


def _geo(x_carla: float, y_carla: float) -> tuple[float, float]:
    """CARLA's default geo-reference (origin lat = lon = 0, Mercator on its sphere)."""
    lon = math.degrees(x_carla / EARTH_RADIUS_M)
    lat = math.degrees(2 * math.atan(math.exp(-y_carla / EARTH_RADIUS_M))) - 90.0
    return lat, lon


def frame_to_measurement(fr: dict[str, Any]) -> dict[str, Any]:
    """Our per-frame fields -> one CARLA measurement dict (the keys of docs/original-pipeline.md, "Measurements")."""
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


def pil_grey(bgr: np.ndarray) -> np.ndarray:
    """(H, W, 3) BGR uint8 -> what PIL's ``convert("L")`` gives for the same pixels,
    bit for bit (ITU-R 601-2 luma in 16-bit fixed point, rounded)."""
    b, g, r = (bgr[..., i].astype(np.uint32) for i in range(3))
    return ((r * 19595 + g * 38470 + b * 7471 + 0x8000) >> 16).astype(np.uint8)


def topdown_ppm(width: int, height: int, ppm: float | None = None) -> float:
    """Pixels per metre of a top-down raster: ``ppm`` if given, else known from its size."""
    if ppm is None:
        ppm = KNOWN_TOPDOWN_PPM.get((width, height))
        if ppm is None:
            raise CarlaFormatError(
                f"top-down raster is {width}x{height} px; the original generator writes "
                f"{TOPDOWN_SIZE_PX}x{TOPDOWN_SIZE_PX} at {TOPDOWN_PPM:g} px/m: give "
                "--topdown-ppm for this size")
    if not ppm > 0:
        raise CarlaFormatError(f"top-down scale must be > 0 px/m, got {ppm}")
    need = BEV_SIZE * BEV_RES
    if min(width, height) / ppm < need - 1e-9:
        raise CarlaFormatError(f"top-down raster {width}x{height} px at {ppm:g} px/m covers "
                               f"{min(width, height) / ppm:g} m, the BEV needs {need:g} m")
    return float(ppm)


def _raster_index(n_px: int, ppm: float) -> np.ndarray:
    """Raster row (or column) holding the centre of each of our BEV rows (or columns).

    Both frames put row 0 ahead and column 0 on the left, the ego at the centre (the
    loader draws the slot at row size/2 - x, column size/2 + y_carla). For 500 px at 5 px/m
    this is 200 + i // 2: the loader's 2x nearest up-sampling and 200 px centre crop."""
    half = BEV_SIZE * BEV_RES / 2
    offset_m = (np.arange(BEV_SIZE) + 0.5) * BEV_RES - half  # distance from the centre
    return np.floor(n_px / 2 + offset_m * ppm).astype(np.intp)


def topdown_grey_cells(bgr: np.ndarray, ppm: float | None = None) -> np.ndarray:
    """Top-down raster as cv2 reads it (any size) -> PIL greyscale at our 200 x 200 cells."""
    h, w = bgr.shape[:2]
    ppm = topdown_ppm(w, h, ppm)
    return pil_grey(bgr[np.ix_(_raster_index(h, ppm), _raster_index(w, ppm))])


def cells_to_bev(grey_cells: np.ndarray, target_ego: np.ndarray) -> np.ndarray:
    """Greyscale at our cells -> BEV classes (0 / 1 vehicle / 2 target).

    Vehicles are grey 75, the loader's rule; the target slot is drawn from the goal, as the
    loader does, but as our ground truth does it: the 5.5 x 3.1 m box, vehicles over it."""
    bev = np.zeros(grey_cells.shape, np.uint8)
    bev[target_mask(target_ego)] = 2
    bev[grey_cells == TOPDOWN_VEHICLE_GREY] = 1
    return bev


def topdown_to_bev(bgr: np.ndarray, target_ego: np.ndarray, ppm: float | None = None
                   ) -> np.ndarray:
    """Top-down raster (BGR as cv2 reads it) -> our BEV classes."""
    return cells_to_bev(topdown_grey_cells(bgr, ppm), target_ego)


def vehicles_to_topdown(vehicle: np.ndarray) -> np.ndarray:
    """(500, 500) vehicle mask -> the generator's raster as cv2 writes it (BGR: green 128)."""
    img = np.zeros((*vehicle.shape, 3), np.uint8)
    img[vehicle, 1] = TOPDOWN_VEHICLE_GREEN
    return img


def bev_vehicles_to_raster(bev: np.ndarray) -> np.ndarray:
    """Our 20 m BEV (200 x 200 at 0.1 m) -> the vehicle mask of a 500 x 500 raster at 5 px/m:
    the centre 100 x 100 px, a pixel a vehicle when any of its 2 x 2 cells is; the rest of
    the 100 m view is unknown and left background."""
    k = round(1.0 / (TOPDOWN_PPM * BEV_RES))  # cells per raster pixel: 2
    n = BEV_SIZE // k
    blocks = (bev == 1).reshape(n, k, n, k).any(axis=(1, 3))
    out = np.zeros((TOPDOWN_SIZE_PX, TOPDOWN_SIZE_PX), bool)
    a = (TOPDOWN_SIZE_PX - n) // 2
    out[a:a + n, a:a + n] = blocks
    return out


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


_IMREAD = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION  # 8-bit BGR, alpha dropped


def _read_bgr(path: Path) -> np.ndarray:
    """A PNG as (H, W, 3) BGR uint8 (grey, palette, RGBA all expanded / dropped as PIL's
    ``convert("RGB")`` does)."""
    arr = cv2.imread(str(path), _IMREAD)
    if arr is None:
        if not path.is_file():
            raise CarlaFormatError(f"{path}: missing")
        raise CarlaFormatError(f"{path}: not a readable PNG")
    return arr


def decode_depth_bgr(bgr: np.ndarray) -> np.ndarray:
    """CARLA depth code as cv2 reads it (B = high byte, R = low) -> metres float32."""
    code = (bgr[..., 0].astype(np.uint32) << 16) | (bgr[..., 1].astype(np.uint32) << 8) \
        | bgr[..., 2]
    return code.astype(np.float32) * np.float32(DEPTH_CODE_RANGE_M / DEPTH_CODE_MAX)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise CarlaFormatError(f"{path}: missing") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise CarlaFormatError(f"{path}: not valid JSON ({exc})") from None


def _task_frames(p: Path) -> list[tuple[int, Path]]:
    frames = sorted((int(f.stem), f) for f in (p / "measurements").glob("*.json")
                    if f.stem.isdigit())
    if not frames:
        raise CarlaFormatError(f"{p}: no measurements/%04d.json files")
    return frames


def _decode_frame(p: Path, k: int, ppm: float | None):
    """The PNGs of frame ``k``: rgb (4, H, W, 3), depth metres (4, H, W), and the top-down
    raster's greyscale at our BEV cells (200, 200). Runs in a decode thread: cv2 and numpy
    release the GIL, so it overlaps the HDF5 write of the previous frame."""
    rgb = depth = hw = None
    for ci, c in enumerate(CAMERA_NAMES):
        bgr = _read_bgr(p / f"rgb_{c}" / f"{k:04d}.png")
        dbgr = _read_bgr(p / f"depth_{c}" / f"{k:04d}.png")
        if rgb is None:
            hw = bgr.shape[:2]
            rgb = np.empty((len(CAMERA_NAMES), *hw, 3), np.uint8)
            depth = np.empty((len(CAMERA_NAMES), *hw), np.float32)
        if bgr.shape[:2] != hw or dbgr.shape[:2] != hw:
            raise CarlaFormatError(
                f"{p} frame {k}: rgb_{c} {bgr.shape[1]}x{bgr.shape[0]} and depth_{c} "
                f"{dbgr.shape[1]}x{dbgr.shape[0]}, expected {hw[1]}x{hw[0]}")
        cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB, dst=rgb[ci])
        depth[ci] = decode_depth_bgr(dbgr)
    tpath = p / "topdown" / f"encoded_{k:04d}.png"
    top = _read_bgr(tpath)
    try:
        grey = topdown_grey_cells(top, ppm)
    except CarlaFormatError as exc:
        raise CarlaFormatError(f"{tpath}: {exc}") from None
    return rgb, depth, grey


class _Done:
    """An already computed result with a future's ``result()``."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def import_task(task: TaskFolder, dst_file: Path, hfov_deg: float = 100.0,
                hz: float = 10.0, topdown_ppm_: float | None = None,
                decode_ahead: int = 2) -> Path:
    """Convert one task folder into one complete route file. One thread decodes up to
    ``decode_ahead`` frames ahead of the writer (0: decode inline, as before)."""
    p = task.path
    frames = _task_frames(p)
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
    with RouteWriter(dst_file, json.dumps(scene), json.dumps(route), meta) as wr, \
            ThreadPoolExecutor(1) as decoder:
        def decode(k: int):
            if decode_ahead <= 0:
                return _Done(_decode_frame(p, k, topdown_ppm_))
            return decoder.submit(_decode_frame, p, k, topdown_ppm_)

        n_ahead = max(decode_ahead, 1)
        ahead = [decode(k) for k, _ in frames[:n_ahead]]
        classes = None
        for i, (k, mpath) in enumerate(frames):
            try:
                fr = measurement_to_frame(_read_json(mpath))
            except CarlaFormatError as exc:
                raise CarlaFormatError(f"{mpath}: {exc}") from None
            te = pose_in_frame(gx, gy, gyaw, fr["pose"][0], fr["pose"][1], fr["pose"][5])
            wr.add_frame(time=(k - first) / hz, target_world=target, target_ego=te, **fr)
            rgb, depth, grey = ahead[i].result()
            if i + n_ahead < len(frames):  # keep decode_ahead frames in flight
                ahead.append(decode(frames[i + n_ahead][0]))
            ahead[i] = None
            if classes is None:
                classes = np.full(depth.shape, UNLABELLED, np.uint8)
            bev = cells_to_bev(grey, np.asarray(te))
            # the writer clips depth to DEPTH_CLIP_M (the far plane, sky, reads 100 m)
            wr.write_sensors(i, rgb=rgb, depth=depth, classes=classes, bev=bev)
        hw = classes.shape[1:]
        cams = rig_for(hw[1], hw[0], hfov_deg)
        wr.write_camera_params(np.stack([c.intrinsics() for c in cams]),
                               np.stack([c.extrinsics() for c in cams]))
    return dst_file


@dataclass
class ConvertResult:
    written: list[Path]  # route files (import) or task folders (export)
    failed: list[tuple[str, str]]  # (source, one-line reason)
    n_frames: int = 0


def _import_one(t: TaskFolder, out: Path, hfov_deg: float, ppm: float | None
                ) -> tuple[Path | None, int, str | None]:
    """One task in a worker: (route file, frames, None) or (None, 0, one-line reason)."""
    cv2.setNumThreads(1)  # parallelism is across tasks; no thread pools inside
    try:
        import_task(t, out, hfov_deg, topdown_ppm_=ppm)
        with RouteFile(out) as rf:
            return out, rf.n_frames, None
    except CarlaFormatError as exc:
        return None, 0, str(exc)


def _pool_context():
    """Workers from a fork server that imported this module before any thread existed:
    cheap to start (no re-import per worker) and safe, unlike a plain fork of a parent
    whose OpenCV or decode threads may hold locks (a forked child then deadlocks)."""
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["collector.dataset.carla"])
        return ctx
    return mp.get_context("spawn")


def import_carla(src: str | os.PathLike, dst: str | os.PathLike, hfov_deg: float = 100.0,
                 overwrite: bool = False, workers: int = 1,
                 topdown_ppm: float | None = None) -> ConvertResult:
    """Every task under ``src`` -> ``dst/<map>/<date>/task<N>.h5``; ``workers`` processes
    convert tasks in parallel (results in task order either way)."""
    if workers < 1:
        raise CarlaFormatError(f"--workers must be >= 1, got {workers}")
    if topdown_ppm is not None and not topdown_ppm > 0:
        raise CarlaFormatError(f"--topdown-ppm must be > 0, got {topdown_ppm}")
    tasks = find_tasks(src)
    if not tasks:
        raise CarlaFormatError(f"{src}: no task folders (<map>/<date>/task<N>/measurements)")
    res = ConvertResult([], [])
    jobs = []
    for t in tasks:
        out = Path(dst) / t.map_name / (t.date or "nodate") / f"task{t.task}.h5"
        if out.exists() and not overwrite:
            res.failed.append((str(t.path), f"{out} exists (use --overwrite)"))
            continue
        jobs.append((t, out))
    n = min(workers, len(jobs))
    if n <= 1:
        outcomes = [_import_one(t, out, hfov_deg, topdown_ppm) for t, out in jobs]
    else:
        with ProcessPoolExecutor(n, mp_context=_pool_context()) as ex:
            futs = [ex.submit(_import_one, t, out, hfov_deg, topdown_ppm) for t, out in jobs]
            outcomes = [f.result() for f in futs]
    for (t, _), (path, n_frames, err) in zip(jobs, outcomes):
        if err is None:
            res.written.append(path)
            res.n_frames += n_frames
        else:
            res.failed.append((str(t.path), err))
    return res


# ------------------------------------------------------------------------- export
def _date_of(created: str) -> str:
    try:
        return _dt.datetime.fromisoformat(created).strftime(DATE_FORMAT)
    except (TypeError, ValueError):
        return "nodate"


_PNG_FAST = [cv2.IMWRITE_PNG_COMPRESSION, 1]


def _write_png(path: Path, bgr: np.ndarray) -> None:
    """Write a BGR / BGRA / grey array as cv2 does (the generator's own topdown writer)."""
    if not cv2.imwrite(str(path), bgr, _PNG_FAST):
        raise CarlaFormatError(f"{path}: could not be written")


def _bgra(rgb: np.ndarray) -> np.ndarray:
    """RGB -> the 4-channel image CARLA's ``save_to_disk`` leaves (BGRA for cv2, alpha 255)."""
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGRA)


def _scene_raster(rf: RouteFile):
    """A function frame -> 500 x 500 vehicle mask rendered from the route's pybullet scene
    (the full 100 m view the generator writes), or None when the route has no such scene
    (imported from CARLA): then the stored 20 m BEV is placed in the centre."""
    from scenarios.core.scene import SceneSpec
    from scenarios.render.sensors import bev_ground_truth
    from scenarios.core.vehicle import VehicleState

    try:
        spec = SceneSpec.from_dict(rf.scene_spec)
    except (KeyError, TypeError, ValueError):
        return None
    pose = rf.frames["pose"][()]
    res = 1.0 / TOPDOWN_PPM

    def raster(i: int) -> np.ndarray:
        x, y, yaw = float(pose[i, 0]), float(pose[i, 1]), float(pose[i, 5])
        # the generator draws the vehicles within 50 m of the ego (bev_render.py)
        near = tuple(c for c in spec.parked
                     if math.hypot(c.pose.x - x, c.pose.y - y) < EXPORT_VEHICLE_RADIUS_M)
        view = bev_ground_truth(replace(spec, parked=near), VehicleState(x=x, y=y, yaw=yaw),
                                size=TOPDOWN_SIZE_PX, res=res)
        return view == 1
    return raster


EXPORT_VEHICLE_RADIUS_M = 50.0  # bev_render.py: detection_radius


def export_route(rf: RouteFile, task_dir: Path) -> Path:
    """One complete route -> one task folder of the original layout, files as the
    original generator writes them (docs/data-tools.md)."""
    if not rf.is_complete:
        raise CarlaFormatError(f"{rf.path.name}: status {rf.status}, needs sensors "
                               "(parking-collect render first)")
    fr = rf.load_frames()
    task_dir.mkdir(parents=True, exist_ok=True)
    for d in ("measurements", "lidar", "parking_goal", "topdown",
              *(f"{kind}_{c}" for kind in ("rgb", "depth") for c in CAMERA_NAMES)):
        (task_dir / d).mkdir(exist_ok=True)
    cams = {c: rf.camera(c) for c in CAMERA_NAMES}
    raster = _scene_raster(rf)
    tw = fr["target_world"][0]
    gx, gy, _, _, _, gyaw = lot.to_carla(tw[0], tw[1], 0.0, 0.0, 0.0, tw[2])
    (task_dir / "parking_goal" / "0001.json").write_text(
        json.dumps({"x": gx, "y": gy, "yaw": gyaw}, indent=4))
    for i in range(rf.n_frames):
        m = frame_to_measurement({k: v[i] for k, v in fr.items()})
        m["Gear"] = "R" if m["Reverse"] else m["Gear"]  # the generator writes -1 as "R"
        (task_dir / "measurements" / f"{i:04d}.json").write_text(json.dumps(m, indent=4))
        for c, cam in cams.items():
            _write_png(task_dir / f"rgb_{c}" / f"{i:04d}.png", _bgra(cam.rgb[i]))
            depth_rgb = encode_depth(cam.depth[i].astype(np.float32))
            _write_png(task_dir / f"depth_{c}" / f"{i:04d}.png", _bgra(depth_rgb))
        vehicles = raster(i) if raster is not None else bev_vehicles_to_raster(rf.bev[i])
        _write_png(task_dir / "topdown" / f"encoded_{i:04d}.png", vehicles_to_topdown(vehicles))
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
