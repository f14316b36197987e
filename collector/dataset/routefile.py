"""The route file: one HDF5 file per recorded route. This module alone owns its schema.

Schema version 2 (see docs/dataset.md for the full table); version 1 files (no
``driver``, ``label``, ``takeover``, ``takeover_event`` frames, no ``outcome`` attribute)
are still read, with those fields filled in by :func:`v1_defaults`:

    /                 attrs: schema_version, route_id, preset, split, driver, status,
                      scene_spec, route_spec (JSON strings), hz, n_frames, created,
                      camera_names, outcome ("TSR" parked; "CR" / "TR": a failed route
                      kept for its labels)
    /frames/<field>   one row per 10 Hz frame (FRAME_FIELDS below)
    /sensors/<cam>/{rgb,depth,classes}, /sensors/intrinsics, /sensors/extrinsics,
    /sensors/bev      present and full when status == "complete"
    /agents           routes with moving agents only: (n_frames, N, 4) f8, each agent's
                      x, y, yaw, visible (1/0) at every frame; root attribute
                      ``agents_json`` (a JSON list: name, kind, role, size, colour, model,
                      replaces of each, in the dataset's order)

The schema and the reader are here; the writers are :mod:`collector.dataset.routewriter`,
the content checksum :mod:`collector.dataset.checksum`, the schema check
:mod:`collector.dataset.schemacheck`.

Lifecycle of a write (:class:`collector.dataset.routewriter.RouteWriter`)::

    with RouteWriter(final_path, scene_json, route_json, meta) as w:   # writes <final>.partial
        for ...: w.add_frame(time=..., pose=..., ...)
        w.write_sensors(i, rgb=..., depth=..., classes=..., bev=...)   # optional, per frame
    # on success: flushed, status set, atomically renamed to final_path; on error: discarded

Sensors can be added later to a ``drive_only`` file with
:func:`collector.dataset.routewriter.open_for_sensors`, which
works on a copy (``<final>.rendering``) and replaces the original atomically, so a crash
never damages the recorded drive. Files ending in ``.partial`` or ``.rendering`` are never
read as routes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from scenarios.core.clock import CONTROL_HZ
from scenarios.core.goal import Outcome

SCHEMA_VERSION = 2
READABLE_VERSIONS = (1, 2)  # this module reads both; it writes SCHEMA_VERSION
HZ = CONTROL_HZ
CAMERA_NAMES = ("front", "left", "right", "rear")
ROUTE_SUFFIX = ".h5"
PARTIAL_SUFFIX = ".partial"
RENDERING_SUFFIX = ".rendering"
STATUS_COMPLETE = "complete"
STATUS_DRIVE_ONLY = "drive_only"
STATUSES = (STATUS_COMPLETE, STATUS_DRIVE_ONLY)
DEPTH_CLIP_M = 100.0  # depth stored as float16, clipped here (float16 step is 1/16 m at 100 m)

BEV_SIZE = 200  # cells per side
BEV_RES_M = 0.1  # metres per cell; row 0 = 10 m ahead, column 0 = 10 m to the left
BEV_CLASSES = ("background", "vehicle", "target_slot")

# name -> (dtype, per-frame shape)
FRAME_FIELDS: dict[str, tuple[str, tuple[int, ...]]] = {
    "time": ("f8", ()),  # s since route start
    "pose": ("f8", (6,)),  # x, y, z, roll, pitch, yaw (world frame, m / rad)
    "velocity": ("f4", (3,)),  # world frame, m/s
    "speed_kmh": ("f4", ()),
    "accel": ("f4", (3,)),  # ego frame m/s^2: x forward, y left, z up
    "yaw_rate": ("f4", ()),  # rad/s, CCW positive
    "raw_input": ("f4", (5,)),  # throttle, brake, steer, reverse, hand_brake as the device gave
    "command": ("f4", (5,)),  # same order, quantised (what the car received)
    "gear": ("i1", ()),  # +1 forward, -1 reverse
    "target_world": ("f8", (3,)),  # x, y, yaw of the target slot goal pose
    "target_ego": ("f4", (3,)),  # the same in the ego frame (x fwd, y left, yaw)
    "collision": ("bool", ()),
    # version 2
    "driver": ("i1", ()),  # who drove this frame: DRIVER_CODES
    "label": ("f4", (5,)),  # the expert's label (Expert.label on the true state), command
    #                         order; NaN where unknown (labels off, imported data)
    "takeover": ("bool", ()),  # the human drives because they took over from the driver
    "takeover_event": ("i1", ()),  # TAKEOVER_START | TAKEOVER_END bits since the last frame
}
V1_FIELDS = ("time", "pose", "velocity", "speed_kmh", "accel", "yaw_rate", "raw_input",
             "command", "gear", "target_world", "target_ego", "collision")
DRIVER_CODES = {"human": 0, "expert": 1, "model": 2}
DRIVER_NAMES = {v: k for k, v in DRIVER_CODES.items()}
TAKEOVER_START, TAKEOVER_END = 1, 2
NAN_OK_FIELDS = ("label",)  # float fields that may hold NaN (unknown)
CAMERA_FIELDS = {"rgb": "u1", "depth": "f2", "classes": "u1"}

# Chosen from bench/bench_codecs.py (docs/benchmarks.md): on synthetic frames lzf writes
# 2.7x and reads 4.7x faster than gzip-1 for 12 % more bytes (gzip-4 gains nothing more);
# the write runs in the collector's loop and the read in the training loader.
IMAGE_COMPRESSION: dict[str, Any] = {"compression": "lzf"}

REQUIRED_META = ("route_id", "preset", "split", "driver")
AGENTS = "agents"  # the moving agents' poses per frame (routes with agents only)


class RouteFileError(ValueError):
    """A route file that does not follow the schema (one line, user-facing)."""


def driver_code(driver_attr: str) -> int:
    """The per-frame driver code of a version-1 file, from its ``driver`` attribute."""
    return DRIVER_CODES["expert" if driver_attr == "auto" else
                        "model" if driver_attr.startswith("model") else "human"]


def v1_defaults(n: int, driver_attr: str) -> dict[str, np.ndarray]:
    """The version-2 frame fields of a version-1 file: its one driver, labels unknown."""
    return {"driver": np.full(n, driver_code(driver_attr), "i1"),
            "label": np.full((n, 5), np.nan, "f4"),
            "takeover": np.zeros(n, bool), "takeover_event": np.zeros(n, "i1")}


def partial_path(final: str | os.PathLike) -> Path:
    return Path(str(final) + PARTIAL_SUFFIX)


def rendering_path(final: str | os.PathLike) -> Path:
    return Path(str(final) + RENDERING_SUFFIX)


# --------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CameraData:
    rgb: h5py.Dataset  # (N,H,W,3) u1
    depth: h5py.Dataset  # (N,H,W) f2 metres
    classes: h5py.Dataset  # (N,H,W) u1


class RouteFile:
    """Read-only view of one route file. Datasets are lazy (h5py); ``frames`` is a dict."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if self.path.name.endswith((PARTIAL_SUFFIX, RENDERING_SUFFIX)):
            raise RouteFileError(f"{self.path}: unfinished file (.partial/.rendering), "
                                 "not a route")
        try:
            self.h5 = h5py.File(self.path, "r")
        except OSError as exc:
            raise RouteFileError(f"{self.path}: cannot open as HDF5 ({exc})") from None
        self.version = int(self.h5.attrs.get("schema_version", -1))
        if self.version not in READABLE_VERSIONS:
            v = self.h5.attrs.get("schema_version")
            self.h5.close()
            raise RouteFileError(f"{self.path}: schema_version {v}, this reader knows "
                                 f"{', '.join(map(str, READABLE_VERSIONS))}")

    @property
    def attrs(self) -> dict[str, Any]:
        out = {}
        for k, v in self.h5.attrs.items():
            if isinstance(v, bytes):
                v = v.decode()
            elif isinstance(v, np.ndarray):
                v = [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
            elif isinstance(v, np.generic):
                v = v.item()
            out[k] = v
        return out

    @property
    def n_frames(self) -> int:
        return int(self.h5.attrs["n_frames"])

    @property
    def status(self) -> str:
        return str(self.h5.attrs["status"])

    @property
    def is_complete(self) -> bool:
        return self.status == STATUS_COMPLETE

    @property
    def split(self) -> str:
        return str(self.h5.attrs["split"])

    @property
    def scene_spec(self) -> dict:
        return json.loads(self.h5.attrs["scene_spec"])

    @property
    def route_spec(self) -> dict:
        return json.loads(self.h5.attrs["route_spec"])

    @property
    def condition(self) -> str:
        """The light and sky it was recorded under (scenarios.core.conditions); files from
        before conditions have no such attribute and are noon."""
        v = self.h5.attrs.get("condition")
        if v is None:
            return str(json.loads(self.h5.attrs["route_spec"]).get("condition", "noon")) \
                if "route_spec" in self.h5.attrs else "noon"
        return v.decode() if isinstance(v, bytes) else str(v)

    @property
    def outcome(self) -> str:
        """"TSR" for a parked route (every version-1 file), "CR" / "TR" for a kept failure."""
        return str(self.h5.attrs.get("outcome", Outcome.TSR))

    @property
    def failed(self) -> bool:
        return self.outcome != Outcome.TSR

    @property
    def frames(self) -> dict[str, h5py.Dataset]:
        """The stored frame datasets (a version-1 file lacks the version-2 fields)."""
        g = self.h5["frames"]
        return {name: g[name] for name in FRAME_FIELDS if name in g}

    def load_frames(self) -> dict[str, np.ndarray]:
        """All per-frame arrays in memory (small: ~300 bytes a frame); every field of
        FRAME_FIELDS, a version-1 file's missing ones from :func:`v1_defaults`."""
        out = {k: v[()] for k, v in self.frames.items()}
        if self.version == 1:
            out.update(v1_defaults(self.n_frames, str(self.attrs.get("driver", ""))))
        return out

    @property
    def agents(self) -> list[dict]:
        """The route's moving agents as recorded (``Agent.to_dict()``); [] without any."""
        v = self.h5.attrs.get("agents_json")
        if v is None:
            return []
        try:
            agents = json.loads(v.decode() if isinstance(v, bytes) else v)
        except (TypeError, ValueError, UnicodeDecodeError):
            raise RouteFileError(f"{self.path}: agents_json is not JSON (parking-data "
                                 "verify names what else is wrong)") from None
        if not isinstance(agents, list) or not all(isinstance(a, dict) for a in agents):
            raise RouteFileError(f"{self.path}: agents_json is not a list of agents")
        return agents

    def agent_poses(self) -> np.ndarray:
        """(n_frames, N, 4) [x, y, yaw, visible] of the agents at every frame; (n, 0, 4)
        for a route without agents."""
        if AGENTS not in self.h5:
            return np.zeros((self.n_frames, 0, 4))
        ds = self.h5[AGENTS]
        if not isinstance(ds, h5py.Dataset) or ds.ndim != 3 or ds.shape[2] != 4 \
                or ds.shape[0] != self.n_frames:
            raise RouteFileError(f"{self.path}: /agents is not the (frames, agents, 4) "
                                 "dataset of agent poses (parking-data verify)")
        return ds[()].astype("f8")

    @property
    def has_sensors(self) -> bool:
        return "sensors" in self.h5 and "front" in self.h5["sensors"]

    def camera(self, name: str) -> CameraData:
        g = self.h5["sensors"][name]
        return CameraData(g["rgb"], g["depth"], g["classes"])

    @property
    def intrinsics(self) -> np.ndarray:
        return self.h5["sensors"]["intrinsics"][()]

    @property
    def extrinsics(self) -> np.ndarray:
        return self.h5["sensors"]["extrinsics"][()]

    @property
    def bev(self) -> h5py.Dataset:
        return self.h5["sensors"]["bev"]

    def close(self) -> None:
        self.h5.close()

    def __enter__(self) -> "RouteFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def list_routes(directory: str | os.PathLike, include_drive_only: bool = False,
                include_failed: bool = True, unreadable: list | None = None) -> list[Path]:
    """Finished route files under ``directory`` (recursive, sorted); complete ones only
    unless ``include_drive_only``; kept failures (outcome CR, TR, NTSR, ...) unless not
    ``include_failed``. Unfinished (.partial / .rendering) files are skipped.

    ``unreadable``: a list that gets ``(path, why)`` for each ``*.h5`` file that is not a
    readable route (not HDF5, truncated, or a schema this version cannot read), so that
    every reader can name and count them instead of skipping them in silence."""
    out = []
    for p in sorted(Path(directory).rglob(f"*{ROUTE_SUFFIX}")):
        if not p.is_file():
            continue
        try:
            with h5py.File(p, "r") as h5:
                status = str(h5.attrs.get("status", ""))
                version = int(h5.attrs.get("schema_version", -1))
                ok = version in READABLE_VERSIONS
                ok = ok and (include_failed or str(h5.attrs.get("outcome", Outcome.TSR))
                             == Outcome.TSR)
        except (OSError, ValueError, TypeError) as exc:
            if unreadable is not None:
                unreadable.append((p, str(exc).splitlines()[0] if str(exc) else "unreadable"))
            continue
        if version not in READABLE_VERSIONS and unreadable is not None:
            unreadable.append((p, f"route schema {version}, not one this version reads"))
        if ok and (status == STATUS_COMPLETE or (include_drive_only
                                                  and status == STATUS_DRIVE_ONLY)):
            out.append(p)
    return out


def iter_routes(directory: str | os.PathLike) -> Iterator[RouteFile]:
    for p in list_routes(directory):
        with RouteFile(p) as rf:
            yield rf
