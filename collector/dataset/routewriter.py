"""The route file's writers: :class:`RouteWriter` records a route into
``<final>.partial`` and publishes it atomically; :class:`SensorWriter` (through
:func:`open_for_sensors`) adds sensors to a finished ``drive_only`` route on a copy
(``<final>.rendering``). Both check the free space before each write and seal the file
with its checksum (:mod:`collector.dataset.checksum`). The schema is
:mod:`collector.dataset.routefile`."""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import shutil
import warnings
from pathlib import Path
from typing import Any, Mapping

import h5py
import numpy as np

from collector.dataset.checksum import seal
from collector.dataset.routefile import (AGENTS, BEV_CLASSES, BEV_RES_M, CAMERA_FIELDS,
                                         CAMERA_NAMES, DEPTH_CLIP_M, FRAME_FIELDS, HZ,
                                         IMAGE_COMPRESSION, PARTIAL_SUFFIX, RENDERING_SUFFIX,
                                         REQUIRED_META, SCHEMA_VERSION, STATUS_COMPLETE,
                                         STATUS_DRIVE_ONLY, RouteFileError, partial_path,
                                         rendering_path, v1_defaults)
from collector.dataset.schemacheck import validate_route_file
from scenarios.core.goal import Outcome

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
