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

Lifecycle of a write::

    with RouteWriter(final_path, scene_json, route_json, meta) as w:   # writes <final>.partial
        for ...: w.add_frame(time=..., pose=..., ...)
        w.write_sensors(i, rgb=..., depth=..., classes=..., bev=...)   # optional, per frame
    # on success: flushed, status set, atomically renamed to final_path; on error: discarded

Sensors can be added later to a ``drive_only`` file with :func:`open_for_sensors`, which
works on a copy (``<final>.rendering``) and replaces the original atomically, so a crash
never damages the recorded drive. Files ending in ``.partial`` or ``.rendering`` are never
read as routes.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import shutil
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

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


# --------------------------------------------------------------------------------------
# the content checksum
# --------------------------------------------------------------------------------------
DIGEST_ATTR = "content_sha256"  # root attribute: SHA-256 of everything else in the file
PARTS_ATTR = "content_sha256_parts"  # root attribute: JSON {object name: its CRC-32}
DIGEST_BLOCK_ROWS = 16  # chunks' worth of rows read at once while hashing
_OWN_ATTRS = (DIGEST_ATTR, PARTS_ATTR)  # the checksums' own attributes, not hashed


class _Hashes:
    """The file's SHA-256 and, fed the same bytes, a CRC-32 per object (``"/"``: the root's
    attributes): the whole says whether anything changed, a part says where (a CRC: the
    SHA-256 already guards the content, and a second SHA-256 would double the cost)."""

    def __init__(self) -> None:
        import hashlib

        self.whole = hashlib.sha256()
        self.parts: dict[str, int] = {"/": 0}
        self.name = "/"

    def begin(self, name: str) -> None:
        self.name = name
        self.parts.setdefault(name, 0)

    def update(self, b: bytes) -> None:
        self.whole.update(b)
        self.parts[self.name] = zlib.crc32(b, self.parts[self.name])


def _hash_attrs(h, obj) -> None:
    for k in sorted(obj.attrs.keys()):
        if obj.name == "/" and k in _OWN_ATTRS:
            continue
        v = obj.attrs[k]
        h.update(k.encode() + b"\0")
        if isinstance(v, (np.ndarray, np.generic)) and v.dtype.kind not in "OSU":
            h.update(v.dtype.str.encode() + str(np.shape(v)).encode() + v.tobytes())
        elif isinstance(v, bytes):
            h.update(b"b" + v)
        else:  # text, and arrays of text (the same in every numpy and h5py version)
            h.update(repr(v.tolist() if isinstance(v, np.ndarray) else str(v)).encode())
        h.update(b"\1")


def _hash_dataset(h: _Hashes, name: str, obj) -> None:
    h.update(obj.dtype.str.encode() + str(obj.shape).encode() + str(obj.chunks).encode()
             + str(obj.compression).encode())
    step = max(1, (obj.chunks or obj.shape or (1,))[0]) * max(1, DIGEST_BLOCK_ROWS)
    if obj.ndim == 0 or obj.size == 0:
        v = obj[()]
        h.update(repr(v).encode() if obj.dtype.kind == "O"
                 else np.ascontiguousarray(v).tobytes())
        return
    for start in range(0, obj.shape[0], step):  # a block of rows at a time
        try:
            block = obj[start:start + step]
        except (OSError, RuntimeError, ValueError) as exc:  # a damaged chunk: named
            raise OSError(f"dataset {name}: {str(exc).splitlines()[0]}") from exc
        h.update(repr(block.tolist()).encode() if block.dtype.kind == "O"
                 else np.ascontiguousarray(block).tobytes())


def content_digests(h5: h5py.File) -> tuple[str, dict[str, str]]:
    """SHA-256 of a route file's content: every group's and dataset's name and attributes
    (the checksums' own aside), every dataset's dtype, shape, chunking and compression, and
    its values (read in blocks of rows, as a reader gets them: a damaged chunk either fails
    to decompress or reads back otherwise); and the same per object, which names what
    changed. Raises OSError / RuntimeError / KeyError where the file's structure is damaged."""
    h = _Hashes()
    names: list[str] = []
    h5.visit(names.append)
    _hash_attrs(h, h5)
    for name in sorted(names):
        obj = h5[name]
        h.begin(name)
        h.update(b"G" if isinstance(obj, h5py.Group) else b"D")
        h.update(name.encode() + b"\0")
        _hash_attrs(h, obj)
        if isinstance(obj, h5py.Dataset):
            _hash_dataset(h, name, obj)
    return h.whole.hexdigest(), {k: f"{v:08x}" for k, v in h.parts.items()}


def content_digest(h5: h5py.File) -> str:
    """The file's content checksum (see :func:`content_digests`)."""
    return content_digests(h5)[0]


def seal(h5: h5py.File) -> None:
    """Write the content checksums (the last thing a writer does before closing)."""
    h5.flush()
    whole, parts = content_digests(h5)
    h5.attrs[DIGEST_ATTR] = whole
    h5.attrs[PARTS_ATTR] = json.dumps(parts, sort_keys=True)


def check_digest(h5: h5py.File) -> str | None:
    """``None`` when the content matches its checksum; ``"none"`` for a file written before
    checksums; else the one-line problem, naming the datasets (or groups, or ``/`` for the
    root's attributes) whose content changed where the file has per-object checksums."""
    want = h5.attrs.get(DIGEST_ATTR)
    if want is None:
        return "none"
    try:
        have, parts = content_digests(h5)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        return f"content unreadable while checking its checksum ({str(exc).splitlines()[0]})"
    recorded = h5.attrs.get(PARTS_ATTR)
    try:
        want_parts = json.loads(recorded) if recorded is not None else {}
    except (TypeError, ValueError):
        want_parts = None
    if have == str(want):
        if recorded is not None and want_parts != parts:
            return (f"the per-object checksums ({PARTS_ATTR}) are damaged; the content "
                    "matches its checksum: restore the file or render it again")
        return None
    want_parts = want_parts or {}
    changed = sorted(set(parts) ^ set(want_parts)
                     | {k for k in parts if k in want_parts and parts[k] != want_parts[k]})
    where = ""
    if want_parts and changed:
        shown = ", ".join("/" + k.lstrip("/") for k in changed[:4])
        where = f" in {shown}" + (f" and {len(changed) - 4} more" if len(changed) > 4 else "")
    return (f"content checksum mismatch{where}: the file's bytes changed after it was "
            "written (a damaged copy or disk); restore it or collect / render it again")


def digest_problem(path: str | os.PathLike) -> str | None:
    """What the route file at ``path`` says against its own checksum, as the one line that
    names it (``ROUTE: content checksum mismatch ...``); None when it matches or was
    written before checksums (verify says "no checksum" for those). For the readers that
    build on a route's values: the training cache and ``parking-data render``."""
    try:
        with h5py.File(path, "r") as h5:
            why = check_digest(h5)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        why = f"cannot be opened ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
    return None if why in (None, "none") else f"{path}: {why}"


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


def _now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _check_json(name: str, text: str) -> str:
    if not isinstance(text, str):
        text = json.dumps(text)
    try:
        json.loads(text)
    except json.JSONDecodeError as exc:
        raise RouteFileError(f"{name} is not valid JSON: {exc}") from None
    return text


# --------------------------------------------------------------------------------------
# sensor writing, shared by the live writer and the later renderer
# --------------------------------------------------------------------------------------
# Free space kept in reserve: HDF5 cannot recover from a write that fails halfway (ENOSPC
# mid-flush leaves the library in a state that crashes the process at the next close), so
# the writers stop with a clean ENOSPC while the file is still consistent.
DRIVE_RESERVE_BYTES = 256 * 1024
SENSOR_RESERVE_FRAMES = 8  # raw frames of sensors kept free on top of DRIVE_RESERVE_BYTES


def ensure_space(path: str | os.PathLike, need_bytes: int) -> None:
    """Raise ``OSError(ENOSPC)`` when the file system of ``path`` has less than
    ``need_bytes`` free (checked before a write, so the HDF5 file stays valid)."""
    st = os.statvfs(Path(path).parent)
    free = st.f_bavail * st.f_frsize
    if free < need_bytes:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC),
                      f"{Path(path).parent} ({free // 1024} kB free, {need_bytes // 1024} kB "
                      "needed to go on)")


class _SensorSink:
    """Creates /sensors datasets lazily and writes per-frame or whole-route arrays."""

    def __init__(self, h5: h5py.File, n_frames_hint: int, compression: Mapping[str, Any]):
        self.h5 = h5
        self.n_hint = n_frames_hint
        self.compression = dict(compression)
        self.written: set[int] = set()
        self.bev_res = BEV_RES_M  # m per BEV cell (a model-view profile's grid is coarser)
        self._ds: list | None = None  # dataset handles, once created
        self.capacity = 0

    def _create(self, h: int, w: int, bev_hw: tuple[int, int]) -> None:
        g = self.h5.require_group("sensors")
        n = self.n_hint
        for cam in CAMERA_NAMES:
            cg = g.require_group(cam)
            cg.create_dataset("rgb", (n, h, w, 3), "u1", maxshape=(None, h, w, 3),
                              chunks=(1, h, w, 3), **self.compression)
            cg.create_dataset("depth", (n, h, w), "f2", maxshape=(None, h, w),
                              chunks=(1, h, w), **self.compression)
            cg.create_dataset("classes", (n, h, w), "u1", maxshape=(None, h, w),
                              chunks=(1, h, w), **self.compression)
        g.create_dataset("bev", (n, *bev_hw), "u1", maxshape=(None, *bev_hw),
                         chunks=(1, *bev_hw), **self.compression)
        g.attrs["depth_clip_m"] = DEPTH_CLIP_M
        g.attrs["bev_res_m"] = self.bev_res
        g.attrs["bev_classes"] = list(BEV_CLASSES)

    def _datasets(self) -> list:
        if self._ds is None:  # h5py's name look-ups cost more than a small frame's write
            g = self.h5["sensors"]
            self._ds = [g[c][f] for c in CAMERA_NAMES for f in CAMERA_FIELDS] + [g["bev"]]
            self.capacity = self._ds[0].shape[0]
        return self._ds

    def _ensure(self, n_needed: int) -> None:
        """Room for ``n_needed`` frames, grown geometrically (``trim`` cuts it back)."""
        ds_all = self._datasets()
        if self.capacity >= n_needed:
            return
        n = max(n_needed, 2 * self.capacity, 16)
        for ds in ds_all:
            ds.resize(n, axis=0)
        self.capacity = n

    def write_camera_params(self, intrinsics: np.ndarray, extrinsics: np.ndarray) -> None:
        k = np.asarray(intrinsics, dtype="f4")
        t = np.asarray(extrinsics, dtype="f4")
        if k.shape != (4, 3, 3) or t.shape != (4, 4, 4):
            raise RouteFileError(f"intrinsics must be (4,3,3) and extrinsics (4,4,4), got "
                                 f"{k.shape} and {t.shape}")
        g = self.h5.require_group("sensors")
        for name, arr in (("intrinsics", k), ("extrinsics", t)):
            if name in g:
                del g[name]
            g.create_dataset(name, data=arr)

    def write(self, index: int | None, rgb, depth, classes, bev, start: int = 0) -> None:
        """``index`` one frame's arrays (rgb (4,H,W,3)); None: consecutive frames from
        ``start`` (rgb (N,4,H,W,3)), the whole route or a block of it."""
        rgb = np.asarray(rgb)
        depth = np.asarray(depth)
        classes = np.asarray(classes)
        bev = np.asarray(bev)
        if index is None:  # whole arrays: rgb (N,4,H,W,3)
            if rgb.ndim != 5:
                raise RouteFileError(f"whole-route rgb must be (N,4,H,W,3), got {rgb.shape}")
            frames = range(int(start), int(start) + rgb.shape[0])
            sl = slice(int(start), int(start) + rgb.shape[0])
        else:
            if rgb.ndim != 4:
                raise RouteFileError(f"per-frame rgb must be (4,H,W,3), got {rgb.shape}")
            frames = [int(index)]
            sl = slice(int(index), int(index) + 1)
            rgb, depth, classes, bev = rgb[None], depth[None], classes[None], bev[None]
        n, cams, h, w, c = rgb.shape
        if cams != len(CAMERA_NAMES) or c != 3:
            raise RouteFileError(f"rgb needs 4 cameras x 3 channels, got {rgb.shape[1:]}")
        if depth.shape != (n, cams, h, w) or classes.shape != (n, cams, h, w):
            raise RouteFileError(f"depth/classes must be {(n, cams, h, w)}, got "
                                 f"{depth.shape} / {classes.shape}")
        if bev.ndim != 3 or bev.shape[0] != n:
            raise RouteFileError(f"bev must be (N,H,W), got {bev.shape}")
        if self._ds is None and ("sensors" not in self.h5 or "front" not in self.h5["sensors"]):
            self._create(h, w, bev.shape[1:])
        ds_all = self._datasets()
        if ds_all[0].shape[1:3] != (h, w):
            raise RouteFileError(f"image size {h}x{w} differs from the file's "
                                 f"{ds_all[0].shape[1:3]}")
        frame_bytes = len(CAMERA_NAMES) * h * w * 6 + int(np.prod(bev.shape[1:]))
        # as before a frame's write: a block of frames compresses to far less than raw
        ensure_space(self.h5.filename, DRIVE_RESERVE_BYTES
                     + (1 + SENSOR_RESERVE_FRAMES) * frame_bytes)
        self._ensure(sl.stop)
        depth16 = np.clip(depth, 0.0, DEPTH_CLIP_M).astype("f2")
        for ci in range(len(CAMERA_NAMES)):
            ds_rgb, ds_depth, ds_classes = ds_all[3 * ci:3 * ci + 3]
            ds_rgb[sl] = rgb[:, ci].astype("u1", copy=False)
            ds_depth[sl] = depth16[:, ci]
            ds_classes[sl] = classes[:, ci].astype("u1", copy=False)
        ds_all[-1][sl] = bev.astype("u1", copy=False)
        self.written.update(frames)

    def complete_for(self, n_frames: int) -> bool:
        g = self.h5.get("sensors")
        return (g is not None and "intrinsics" in g and "extrinsics" in g
                and self.written >= set(range(n_frames)))

    def trim(self, n_frames: int) -> None:
        for ds in self._datasets():
            ds.resize(n_frames, axis=0)
        self.capacity = n_frames


# --------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------
class _StagedFile:
    """An HDF5 file written under a staging name (``self.work``) and published by
    ``os.replace`` in the subclass's ``finalize``; ``discard`` drops the staging file.
    As a context manager it publishes on success and discards on an exception."""

    work: Path
    h5: h5py.File
    _done: bool

    def finalize(self) -> Path:  # pragma: no cover - defined by subclasses
        raise NotImplementedError

    def discard(self) -> None:
        if self._done:
            return
        try:
            self.h5.close()
        except (RuntimeError, OSError):  # after a failed write: the file goes anyway
            pass
        finally:
            self.work.unlink(missing_ok=True)
            self._done = True

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.finalize()
        else:
            self.discard()


class RouteWriter(_StagedFile):
    """Records one route into ``<path_final>.partial``; :meth:`finalize` publishes it."""

    def __init__(self, path_final: str | os.PathLike, scene_spec_json: str,
                 route_spec_json: str, meta: Mapping[str, Any],
                 compression: Mapping[str, Any] | None = None):
        missing = [k for k in REQUIRED_META if k not in meta]
        if missing:
            raise RouteFileError(f"route meta lacks {', '.join(missing)}")
        self.path = Path(path_final)
        if self.path.name.endswith((PARTIAL_SUFFIX, RENDERING_SUFFIX)):
            raise RouteFileError(f"{self.path}: the final name must not end in .partial")
        self.partial = self.work = partial_path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        ensure_space(self.partial, DRIVE_RESERVE_BYTES)
        self.h5 = h5py.File(self.partial, "w")
        self.n_frames = 0
        self._done = False
        self._v2_defaults: dict | None = None
        a = self.h5.attrs
        a["schema_version"] = SCHEMA_VERSION
        for k in REQUIRED_META:
            a[k] = str(meta[k])
        for k, v in meta.items():  # extra metadata travels as plain attributes
            if k not in REQUIRED_META and k not in a:
                a[k] = v if isinstance(v, (int, float, str, bool)) else json.dumps(v)
        a["status"] = STATUS_DRIVE_ONLY
        a["scene_spec"] = _check_json("scene_spec", scene_spec_json)
        a["route_spec"] = _check_json("route_spec", route_spec_json)
        a["hz"] = HZ
        a["n_frames"] = 0
        a["created"] = _now_iso()
        a["camera_names"] = list(CAMERA_NAMES)
        a["outcome"] = Outcome.TSR.value
        g = self.h5.create_group("frames")
        for name, (dtype, shape) in FRAME_FIELDS.items():
            g.create_dataset(name, (0, *shape), dtype, maxshape=(None, *shape),
                             chunks=(256, *shape))
        self._frame_ds = {name: g[name] for name in FRAME_FIELDS}
        self._frame_capacity = 0
        self._sensors = _SensorSink(self.h5, 0, compression or IMAGE_COMPRESSION)
        self._agents_ds = None

    def set_agents(self, agents: list[dict]) -> None:
        """Declare the route's moving agents (``Agent.to_dict()`` each) before the first
        frame: every frame then needs ``agents=`` (N, 4) poses."""
        if self.n_frames:
            raise RouteFileError("set_agents: call it before the first frame")
        if not agents:
            return
        n = len(agents)
        self.h5.attrs["agents_json"] = _check_json("agents_json", json.dumps(list(agents)))
        self._agents_ds = self.h5.create_dataset(AGENTS, (0, n, 4), "f8",
                                                 maxshape=(None, n, 4), chunks=(256, n, 4))

    # -- drive ----------------------------------------------------------------------
    def add_frame(self, **fields: Any) -> int:
        """Append one 10 Hz frame. Every field of FRAME_FIELDS is required except the
        version-2 ones, which default to the file's one driver (its ``driver`` attribute),
        an unknown (NaN) label and no takeover. Returns its index."""
        if self._v2_defaults is None:
            self._v2_defaults = {k: v[0] for k, v in
                                 v1_defaults(1, str(self.h5.attrs["driver"])).items()}
        fields = {**self._v2_defaults, **fields}
        agents = fields.pop("agents", None)
        if (agents is None) != (self._agents_ds is None):
            raise RouteFileError("add_frame: agents= is required exactly when the route has "
                                 "agents (set_agents)")
        if agents is not None:
            agents = np.asarray(agents, dtype="f8")
            if agents.shape != self._agents_ds.shape[1:]:
                raise RouteFileError(f"add_frame: agents must have shape "
                                     f"{self._agents_ds.shape[1:]}, got {agents.shape}")
        missing = FRAME_FIELDS.keys() - fields.keys()
        extra = fields.keys() - FRAME_FIELDS.keys()
        if missing or extra:
            raise RouteFileError(f"add_frame: missing {sorted(missing)}, unknown {sorted(extra)}")
        rows = {}
        for name, (dtype, shape) in FRAME_FIELDS.items():
            v = np.asarray(fields[name], dtype=dtype)
            if v.shape != shape:
                raise RouteFileError(f"add_frame: {name} must have shape {shape}, got {v.shape}")
            rows[name] = v
        i = self.n_frames
        ensure_space(self.partial, DRIVE_RESERVE_BYTES)
        if i >= self._frame_capacity:  # grown geometrically, cut back in finalize
            self._frame_capacity = max(2 * self._frame_capacity, 64)
            for ds in self._all_frame_datasets():
                ds.resize(self._frame_capacity, axis=0)
        for name, v in rows.items():
            self._frame_ds[name][i] = v
        if agents is not None:
            self._agents_ds[i] = agents
        self.n_frames = i + 1
        return i

    def set_label(self, index: int, label) -> None:
        """The expert's label of frame ``index``, once it is known (labels computed beside
        the drive loop come after their frame: collector/labels.py)."""
        if not 0 <= index < self.n_frames:
            raise RouteFileError(f"set_label: no frame {index} (the route has {self.n_frames})")
        self._frame_ds["label"][index] = np.asarray(label, dtype=FRAME_FIELDS["label"][0])

    def _all_frame_datasets(self) -> list:
        return list(self._frame_ds.values()) + ([self._agents_ds] if self._agents_ds else [])

    def set_outcome(self, outcome: Outcome | str) -> None:
        """How the drive ended: the judge's :class:`Outcome`, TSR (parked, the default) or a
        kept failure (every other verdict: a model's failed route kept for its labels)."""
        if outcome not in set(Outcome):
            raise RouteFileError(f"outcome {outcome!r} not one of {', '.join(Outcome)}")
        self.h5.attrs["outcome"] = Outcome(outcome).value

    # -- sensors --------------------------------------------------------------------
    def write_camera_params(self, intrinsics, extrinsics) -> None:
        self._sensors.write_camera_params(intrinsics, extrinsics)

    def write_sensors(self, frame_index: int | None = None, *, rgb, depth, classes, bev) -> None:
        """One frame (rgb (4,H,W,3), depth/classes (4,H,W), bev (200,200)) or, with
        ``frame_index=None``, the whole route (the same with a leading N axis)."""
        self._sensors.write(frame_index, rgb, depth, classes, bev)

    # -- lifecycle ------------------------------------------------------------------
    def finalize(self) -> Path:
        """Flush, set n_frames and status, and rename atomically to the final name."""
        if self._done:
            return self.path
        a = self.h5.attrs
        a["n_frames"] = self.n_frames
        for ds in self._all_frame_datasets():
            ds.resize(self.n_frames, axis=0)
        if self._sensors.written:
            if self._sensors.complete_for(self.n_frames):
                self._sensors.trim(self.n_frames)
                a["status"] = STATUS_COMPLETE
            else:
                warnings.warn(f"{self.path.name}: sensors incomplete at finalize; dropped, "
                              "the route is kept as drive_only", stacklevel=2)
                del self.h5["sensors"]
                a["status"] = STATUS_DRIVE_ONLY
        seal(self.h5)
        self.h5.flush()
        self.h5.close()
        os.replace(self.partial, self.path)
        self._done = True
        return self.path


class SensorWriter(_StagedFile):
    """Adds sensors to a finished drive_only route, on a copy, published atomically."""

    def __init__(self, path: str | os.PathLike, compression: Mapping[str, Any] | None = None):
        self.path = Path(path)
        problems = validate_route_file(self.path, require_complete=False)
        if problems:
            raise RouteFileError(f"{self.path}: {problems[0]}")
        self.work = rendering_path(self.path)
        ensure_space(self.work, DRIVE_RESERVE_BYTES + self.path.stat().st_size)
        shutil.copyfile(self.path, self.work)
        self.h5 = h5py.File(self.work, "r+")
        if "sensors" in self.h5:  # a half-rendered earlier attempt never reaches here, but
            del self.h5["sensors"]  # a complete one being re-rendered starts from scratch
        self.n_frames = int(self.h5.attrs["n_frames"])
        self.h5.attrs["status"] = STATUS_DRIVE_ONLY
        self._sensors = _SensorSink(self.h5, self.n_frames, compression or IMAGE_COMPRESSION)
        self._done = self._profiled = False

    def write_camera_params(self, intrinsics, extrinsics) -> None:
        self._sensors.write_camera_params(intrinsics, extrinsics)

    def set_profile(self, name: str, bev_res: float, image_size: str) -> None:
        """The sensor profile (scenarios.render.profiles) these sensors are recorded at: the root
        attributes ``sensor_profile`` and ``image_size`` ("WxH") and the BEV's cell size.
        Call before the first frame."""
        self.h5.attrs["sensor_profile"] = name
        self.h5.attrs["image_size"] = image_size
        self._profiled = True
        self._sensors.bev_res = float(bev_res)

    def write_sensors(self, frame_index: int | None = None, *, rgb, depth, classes, bev) -> None:
        if frame_index is not None and not 0 <= frame_index < self.n_frames:
            raise RouteFileError(f"frame {frame_index} outside 0..{self.n_frames - 1}")
        if frame_index is None and np.asarray(rgb).shape[0] != self.n_frames:
            raise RouteFileError(f"whole-route sensors need {self.n_frames} frames")
        self._sensors.write(frame_index, rgb, depth, classes, bev)

    def write_frames(self, start: int, *, rgb, depth, classes, bev) -> None:
        """Frames ``start`` .. ``start + N - 1`` at once (arrays with a leading N axis, as
        ``write_sensors(None, ...)`` takes the whole route): the same file as N per-frame
        writes, in one HDF5 write per dataset."""
        n = np.asarray(rgb).shape[0] if np.ndim(rgb) == 5 else -1
        if n < 0:
            raise RouteFileError(f"a block of frames needs rgb (N,4,H,W,3), got "
                                 f"{np.shape(rgb)}")
        if not (0 <= start and start + n <= self.n_frames):
            raise RouteFileError(f"frames {start}..{start + n - 1} outside "
                                 f"0..{self.n_frames - 1}")
        self._sensors.write(None, rgb, depth, classes, bev, start=start)

    def finalize(self) -> Path:
        if self._done:
            return self.path
        if not self._sensors.complete_for(self.n_frames):
            self.discard()
            raise RouteFileError(f"{self.path.name}: sensors missing for some frames or the "
                                 "camera parameters; the route stays drive_only")
        self._sensors.trim(self.n_frames)
        if not self._profiled:  # cameras of a TOML: the root says the size they recorded
            h, w = self.h5[f"sensors/{CAMERA_NAMES[0]}/rgb"].shape[1:3]
            self.h5.attrs["image_size"] = f"{w}x{h}"
        self.h5.attrs["status"] = STATUS_COMPLETE
        seal(self.h5)
        self.h5.flush()
        self.h5.close()
        os.replace(self.work, self.path)
        self._done = True
        return self.path


def open_for_sensors(path: str | os.PathLike, **kw) -> SensorWriter:
    """Reopen a finished (drive_only) route to add its sensors; see :class:`SensorWriter`."""
    return SensorWriter(path, **kw)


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
        """The light and weather it was recorded under (scenarios.core.conditions); files from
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


# --------------------------------------------------------------------------------------
# validation and listing
# --------------------------------------------------------------------------------------
ROOT_ATTRS = ("schema_version", "route_id", "preset", "split", "driver", "status",
              "scene_spec", "route_spec", "hz", "n_frames", "created", "camera_names")


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def validate_route_file(path: str | os.PathLike, require_complete: bool = False) -> list[str]:
    """Problems with a route file, one line each; empty when the file follows the schema."""
    path = Path(path)
    if path.name.endswith((PARTIAL_SUFFIX, RENDERING_SUFFIX)):
        return [f"unfinished file ({path.suffix}), not a route"]
    if not path.is_file():
        return ["file does not exist"]
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        return [f"not a readable HDF5 file ({exc})"]
    problems: list[str] = []
    with h5:
        a = h5.attrs
        for k in ROOT_ATTRS:
            if k not in a:
                problems.append(f"root attribute {k} missing")
        if problems:
            return problems
        version = int(a["schema_version"])
        if version not in READABLE_VERSIONS:
            problems.append(f"schema_version {a['schema_version']} not one of "
                            f"{READABLE_VERSIONS}")
            return problems
        outcome = str(a.get("outcome", Outcome.TSR))
        if outcome not in set(Outcome):
            problems.append(f"outcome {outcome!r} not one of {', '.join(Outcome)}")
        status = str(a["status"])
        if status not in STATUSES:
            problems.append(f"status {status!r} not one of {STATUSES}")
        for k in ("scene_spec", "route_spec"):
            try:
                json.loads(a[k])
            except (TypeError, json.JSONDecodeError):
                problems.append(f"{k} is not JSON")
        n = int(a["n_frames"])
        if "frames" not in h5:
            return problems + ["group /frames missing"]
        g = h5["frames"]
        fields = {k: v for k, v in FRAME_FIELDS.items() if version > 1 or k in V1_FIELDS}
        for name, (dtype, shape) in fields.items():
            if name not in g:
                problems.append(f"/frames/{name} missing")
                continue
            ds = g[name]
            if ds.shape != (n, *shape):
                problems.append(f"/frames/{name} shape {ds.shape} != {(n, *shape)}")
            elif np.dtype(ds.dtype) != np.dtype(dtype):
                problems.append(f"/frames/{name} dtype {ds.dtype} != {dtype}")
        if problems:
            return problems
        if n:
            t = g["time"][()]
            if np.any(np.diff(t) <= 0):
                problems.append("/frames/time is not strictly increasing")
            for name in fields:
                v = g[name][()]
                if name in NAN_OK_FIELDS:
                    v = v[~np.isnan(v)]
                if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
                    problems.append(f"/frames/{name} holds NaN or inf")
            pose, tw, te = g["pose"][()], g["target_world"][()], g["target_ego"][()]
            c, s = np.cos(pose[:, 5]), np.sin(pose[:, 5])
            dx, dy = tw[:, 0] - pose[:, 0], tw[:, 1] - pose[:, 1]
            ex, ey = c * dx + s * dy, -s * dx + c * dy
            eyaw = _wrap(tw[:, 2] - pose[:, 5])
            err = max(np.abs(ex - te[:, 0]).max(), np.abs(ey - te[:, 1]).max())
            if err > 0.01 or np.abs(_wrap(eyaw - te[:, 2])).max() > 1e-3:
                problems.append("/frames/target_ego disagrees with target_world and pose")
            if version > 1:
                problems += _v2_frame_problems(g)
        problems += _agent_problems(h5, n)
        if status == STATUS_COMPLETE or require_complete:
            problems += _validate_sensors(h5, n)
    return problems


AGENT_KEYS = ("name", "kind", "half_length", "half_width", "height")
AGENT_LIMIT_M = 1000.0  # |x|, |y| of a visible agent: the lot is some 60 m across


def _agent_problems(h5, n: int) -> list[str]:
    """The moving agents: the attribute and the dataset together, one pose row per frame
    and agent, finite where the agent is visible, visible 0 or 1."""
    has_attr, has_ds = "agents_json" in h5.attrs, AGENTS in h5
    if not has_attr and not has_ds:
        return []
    if has_attr != has_ds:
        return ["/agents and the agents_json attribute come together: one is missing"]
    try:
        agents = json.loads(h5.attrs["agents_json"])
    except (TypeError, json.JSONDecodeError):
        return ["agents_json is not JSON"]
    if not isinstance(agents, list) or not all(
            isinstance(a, dict) and all(k in a for k in AGENT_KEYS) for a in agents):
        return [f"agents_json must be a list of agents with {', '.join(AGENT_KEYS)}"]
    ds = h5[AGENTS]
    if not isinstance(ds, h5py.Dataset):
        return ["/agents is a group, not the (frames, agents, 4) dataset of agent poses"]
    if np.dtype(ds.dtype) != np.dtype("f8"):  # an int16 yaw of -1.5708 reads back as -1
        return [f"/agents dtype {ds.dtype} != f8"]
    if ds.shape != (n, len(agents), 4):
        return [f"/agents shape {ds.shape} != {(n, len(agents), 4)} (frames, agents, "
                "x y yaw visible): an agent pose is missing"]
    v = ds[()]
    vis = v[..., 3]
    out = []
    if not np.all(np.isin(vis, (0.0, 1.0))):
        out.append("/agents visible column holds values other than 0 and 1")
    bad = ~np.isfinite(v[..., :3]).all(axis=-1) & (vis == 1.0)
    if bad.any():
        out.append(f"/agents holds NaN or inf for a visible agent at "
                   f"{int(bad.any(axis=1).sum())} frame(s)")
    with np.errstate(invalid="ignore"):
        far = (np.abs(v[..., :2]) > AGENT_LIMIT_M).any(axis=-1) & (vis == 1.0)
        yaw = (np.abs(v[..., 2]) > 2 * np.pi + 1e-6) & (vis == 1.0)
    if far.any():
        out.append(f"/agents puts a visible agent more than {AGENT_LIMIT_M:g} m from the lot "
                   f"at {int(far.any(axis=1).sum())} frame(s)")
    if yaw.any():
        out.append(f"/agents yaw outside [-2 pi, 2 pi] rad at {int(yaw.any(axis=1).sum())} "
                   "frame(s)")
    return out


def _v2_frame_problems(g) -> list[str]:
    """Checks of the version-2 frame fields (codes known, whole label rows or none)."""
    out = []
    drv = g["driver"][()]
    bad = np.flatnonzero(~np.isin(drv, list(DRIVER_NAMES)))
    if bad.size:
        out.append(f"/frames/driver holds unknown codes at {bad.size} frame(s), first frame "
                   f"{int(bad[0])}: {int(drv[bad[0]])} (known: {DRIVER_CODES})")
    ev = g["takeover_event"][()]
    bad = np.flatnonzero((ev < 0) | (ev > TAKEOVER_START | TAKEOVER_END))
    if bad.size:
        out.append(f"/frames/takeover_event outside 0..3 at {bad.size} frame(s)")
    take = g["takeover"][()]
    bad = np.flatnonzero(take & (drv != DRIVER_CODES["human"]))
    if bad.size:
        out.append(f"/frames/takeover set on a frame the human did not drive at {bad.size} "
                   f"frame(s), first frame {int(bad[0])}")
    lab = np.isnan(g["label"][()])
    bad = np.flatnonzero(lab.any(axis=1) != lab.all(axis=1))
    if bad.size:
        out.append(f"/frames/label partly NaN at {bad.size} frame(s), first frame {int(bad[0])}")
    return out


def _validate_sensors(h5: h5py.File, n: int) -> list[str]:
    if "sensors" not in h5:
        return ["/sensors missing for a complete route"]
    g = h5["sensors"]
    out = []
    for name, shape in (("intrinsics", (4, 3, 3)), ("extrinsics", (4, 4, 4))):
        if name not in g or not isinstance(g[name], h5py.Dataset) or g[name].shape != shape:
            out.append(f"/sensors/{name} missing or not {shape}")
        elif not np.isfinite(g[name][()]).all():  # a camera pose of inf renders nothing
            out.append(f"/sensors/{name} holds NaN or inf: the camera geometry is not finite")
    hw = None
    for cam in CAMERA_NAMES:
        if cam not in g:
            out.append(f"/sensors/{cam} missing")
            continue
        for f, dtype in CAMERA_FIELDS.items():
            if f not in g[cam]:
                out.append(f"/sensors/{cam}/{f} missing")
                continue
            ds = g[cam][f]
            if ds.shape[0] != n:
                out.append(f"/sensors/{cam}/{f} has {ds.shape[0]} frames, route has {n}")
            if np.dtype(ds.dtype) != np.dtype(dtype):
                out.append(f"/sensors/{cam}/{f} dtype {ds.dtype} != {dtype}")
            hw = hw or ds.shape[1:3]
            if ds.shape[1:3] != hw:
                out.append(f"/sensors/{cam}/{f} image size {ds.shape[1:3]} != {hw}")
    res = float(g.attrs.get("bev_res_m", BEV_RES_M))
    side = int(round(BEV_SIZE * BEV_RES_M / res)) if res > 0 else BEV_SIZE
    if "bev" not in g or g["bev"].shape != (n, side, side):
        out.append(f"/sensors/bev missing or not {(n, side, side)} (cells of {res:g} m)")
    return out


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
