"""``parking-data render``: re-render a dataset's sensors at another camera configuration.

The recorded poses are replayed in the route's own scene (rebuilt from its ``scene_spec``),
so nothing is re-driven: only /sensors (four cameras' RGB, depth, classes, their
intrinsics and extrinsics, and the BEV ground truth) is replaced. By default the result is
a copy of the dataset in a new folder; ``--in-place`` rewrites the files through
:func:`collector.dataset.routewriter.open_for_sensors` (work on a copy, atomic replace).

Camera TOML (every key optional; units as in :class:`scenarios.render.cameras.CameraSpec`,
ego frame x forward, y left, z up; pitch positive looks down, yaw positive looks left)::

    [defaults]            # applied to all four cameras
    width = 200           # px
    height = 150          # px
    hfov_deg = 100.0      # horizontal field of view, deg

    [cameras.rear]        # per camera, over the defaults: front, left, right, rear
    x = -2.4              # m
    z = 1.2               # m
    pitch_deg = 25.0

Cameras not named keep the standard rig (docs/original-pipeline.md, "Cameras") with the
defaults applied.

    parking-data render data/gen2b --cameras cams_200.toml --out data/gen2b_200
    parking-data render data/gen2b --cameras cams_200.toml --in-place
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from collector.dataset.routefile import CAMERA_NAMES, RouteFile, list_routes
from collector.dataset.routewriter import open_for_sensors
from scenarios.render.cameras import CAMERAS, CameraSpec
from scenarios.render.profiles import SensorProfile, profile_of

CAMERA_KEYS = ("x", "y", "z", "pitch_deg", "yaw_deg", "width", "height", "hfov_deg",
               "near", "far")
INT_KEYS = ("width", "height")


class CameraConfigError(ValueError):
    """A camera TOML that cannot be used (one line, user-facing)."""


class RerenderError(ValueError):
    """A route that cannot be re-rendered (one line, user-facing)."""


def _apply(cam: CameraSpec, table: dict, where: str) -> CameraSpec:
    unknown = sorted(set(table) - set(CAMERA_KEYS))
    if unknown:
        raise CameraConfigError(f"{where}: unknown key {unknown[0]!r} (known: "
                                f"{', '.join(CAMERA_KEYS)})")
    kw = {}
    for k, v in table.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise CameraConfigError(f"{where}.{k} must be a number, got {v!r}")
        if not math.isfinite(v):
            raise CameraConfigError(f"{where}.{k} must be a finite number, got {v!r}")
        if k in INT_KEYS and (not isinstance(v, int) or v <= 0):
            raise CameraConfigError(f"{where}.{k} must be a positive integer, got {v!r}")
        kw[k] = v if k in INT_KEYS else float(v)
    try:
        return dataclasses.replace(cam, **kw)
    except ValueError as exc:
        raise CameraConfigError(f"{where}: {exc}") from None


def parse_cameras(text: str) -> tuple[CameraSpec, ...]:
    """The four cameras described by a camera TOML (see the module docstring)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CameraConfigError(f"not valid TOML: {exc}") from None
    unknown = sorted(set(doc) - {"defaults", "cameras"})
    if unknown:
        raise CameraConfigError(f"unknown table [{unknown[0]}] (use [defaults] and "
                                "[cameras.<name>])")
    defaults = doc.get("defaults", {})
    per_cam = doc.get("cameras", {})
    if not isinstance(defaults, dict) or not isinstance(per_cam, dict):
        raise CameraConfigError("[defaults] and [cameras] must be tables")
    bad = sorted(set(per_cam) - set(CAMERA_NAMES))
    if bad:
        raise CameraConfigError(f"camera {bad[0]!r} unknown: the route file holds "
                                f"{', '.join(CAMERA_NAMES)}")
    out = []
    for cam in CAMERAS:
        c = _apply(cam, defaults, "defaults")
        c = _apply(c, per_cam.get(cam.name, {}), f"cameras.{cam.name}")
        if not 0 < c.near < c.far:  # else blank or clipped sensors
            raise CameraConfigError(f"cameras.{cam.name}: near must be > 0 and far > near "
                                    f"(m), got near {c.near:g} and far {c.far:g}")
        out.append(c)
    if len({(c.width, c.height) for c in out}) != 1:
        raise CameraConfigError("all four cameras need the same width and height "
                                "(one image size per route file)")
    return tuple(out)


def load_cameras(path: str | os.PathLike) -> tuple[CameraSpec, ...]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise CameraConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise CameraConfigError(f"{path}: not a text file in UTF-8 (TOML is UTF-8)") from None
    try:
        return parse_cameras(text)
    except CameraConfigError as exc:
        raise CameraConfigError(f"{path}: {exc}") from None


DEFAULT_IMAGE_SIZE = (CAMERAS[0].width, CAMERAS[0].height)  # px (400 x 300)


def parse_image_size(text: str) -> tuple[int, int]:
    """'400x300' -> (400, 300). Raises ValueError."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"image size {text!r} must look like 400x300") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise ValueError(f"image size {text!r}: width and height must be 16..4096 px")
    return w, h


def cameras_at(size: tuple[int, int]) -> tuple[CameraSpec, ...]:
    """The standard rig at another resolution (same mounts and field of view)."""
    w, h = size
    return tuple(dataclasses.replace(c, width=w, height=h) for c in CAMERAS)


@dataclass(frozen=True)
class RenderResult:
    """One route file whose sensors were rendered."""
    route_id: str
    path: str
    frames: int
    seconds: float


def render_route(path: str | os.PathLike, cameras: tuple[CameraSpec, ...] | None = None,
                 renderer: str = "auto",
                 progress: Callable[[int, int], None] | None = None,
                 profile: SensorProfile | None = None, world_cache=None) -> RenderResult:
    """Write the sensors of the route file at ``path`` (atomically, through
    :func:`open_for_sensors`): its recorded poses replayed in its own scene, seen by
    ``cameras`` or recorded at ``profile`` (scenarios.render.profiles; default: the profile the
    file records, else the standard rig at its ``image_size``).

    ``world_cache``: a :class:`WorldCache` that keeps the world, its GL context and its
    renderer probe across routes (a render worker's); None builds and closes one here.

    Used by the collector (a ``drive_only`` file becomes ``complete``) and by
    ``parking-data render`` (another camera configuration or profile).
    """
    from scenarios.core.scene import SceneSpec
    from scenarios.core.vehicle import VehicleState

    t0 = time.perf_counter()
    path = Path(path)
    with RouteFile(path) as rf:
        attrs = rf.attrs
        try:
            spec = SceneSpec.from_dict(rf.scene_spec)
        except (KeyError, TypeError, ValueError):
            raise RerenderError(f"{path.name}: its scene_spec is not a pybullet scene "
                                "(imported from CARLA?): nothing to render from") from None
        pose = rf.frames["pose"][()]
        times = rf.frames["time"][()]
        agents = replay_agents(rf.agents, rf.agent_poses())
    if cameras is not None and profile is not None:
        raise ValueError("give cameras or a profile, not both")
    if cameras is None:
        profile = profile or profile_of(attrs)
    n = len(pose)
    own = world_cache is None
    cache = WorldCache(renderer) if own else world_cache
    try:
        with open_for_sensors(path) as sw:
            drawn = profile.render_cameras() if profile is not None else cameras
            draw = cache.drawer(spec, drawn, agents)
            if profile is not None:
                recorded = profile.cameras()
                sw.set_profile(profile.name, profile.bev_res,
                               f"{profile.width}x{profile.height}")
                sw.write_camera_params(np.stack([c.intrinsics() for c in recorded]
                                                ).astype(np.float32), draw.extrinsics())
            else:
                sw.write_camera_params(draw.intrinsics(), draw.extrinsics())
            # the model grid straight from the geometry (= profile.bev of the 0.1 m grid)
            block = 1 if profile is None else profile.bev_block
            frames = FrameBlock(sw, n)
            for i in range(n):
                state = VehicleState(x=float(pose[i, 0]), y=float(pose[i, 1]),
                                     yaw=float(pose[i, 5]))
                views, bev = draw.frame(state, float(times[i]) if not agents
                                        else i * REPLAY_GRID_S, block)
                rgb = np.stack([views[c].rgb for c in CAMERA_NAMES])
                depth = np.stack([views[c].depth for c in CAMERA_NAMES])
                classes = np.stack([views[c].classes for c in CAMERA_NAMES])
                if profile is not None:
                    rgb, depth, classes = profile.reduce(rgb, depth, classes)
                frames.add(i, rgb, depth, classes, bev)
                if progress:
                    progress(i + 1, n)
            frames.flush()
    finally:
        if own:
            cache.close()
    return RenderResult(str(attrs["route_id"]), str(path), n, time.perf_counter() - t0)


FRAME_BLOCK_BYTES = 64 * 1024 * 1024  # sensors held in memory before a write


class FrameBlock:
    """A route's rendered frames held in memory and written in blocks of consecutive frames
    (:meth:`SensorWriter.write_frames`): one HDF5 write per dataset and block instead of one
    per frame. A block holds up to ``FRAME_BLOCK_BYTES`` of frames: a whole model-view
    route (76 kB a frame at the cpu profile), 17 frames of the full rig. The file is
    the same as with per-frame writes; it is still published only by the writer's
    ``finalize`` (an error before leaves the route as it was)."""

    def __init__(self, writer, n_frames: int, max_bytes: int | None = None) -> None:
        self.writer, self.n = writer, n_frames
        self.max_bytes = FRAME_BLOCK_BYTES if max_bytes is None else max_bytes
        self.arrays: tuple[np.ndarray, ...] | None = None
        self.start = 0  # the first frame in the block
        self.count = 0  # frames held

    def add(self, index: int, rgb, depth, classes, bev) -> None:
        if self.arrays is None:
            frame = (rgb, depth, classes, bev)
            per_frame = sum(np.asarray(a).nbytes for a in frame)
            cap = max(1, min(self.n, self.max_bytes // max(per_frame, 1)))
            self.arrays = tuple(np.empty((cap, *np.shape(a)), np.asarray(a).dtype)
                                for a in frame)
        if index != self.start + self.count:
            raise ValueError(f"frame {index} out of order (expected "
                             f"{self.start + self.count})")
        for buf, a in zip(self.arrays, (rgb, depth, classes, bev)):
            buf[self.count] = a
        self.count += 1
        if self.count == len(self.arrays[0]):
            self.flush()

    def flush(self) -> None:
        if not self.count:
            return
        rgb, depth, classes, bev = (a[:self.count] for a in self.arrays)
        self.writer.write_frames(self.start, rgb=rgb, depth=depth, classes=classes, bev=bev)
        self.start += self.count
        self.count = 0


class WorldCache:
    """One scene's renderer kept between routes of the same scene (a render worker renders
    many routes; building a scene's meshes and GL context costs seconds): the GL renderer
    of the route's states alone (scenarios.render.replay, no world) where a GL context can
    be made and the renderer option allows it, else a pybullet world and its camera rig."""

    def __init__(self, renderer: str = "auto") -> None:
        self.renderer = renderer
        self._key = None
        self._world = None
        self._states = None
        self._rigs: dict = {}

    def _use_gl(self) -> bool:
        if self.renderer not in ("auto", "gl"):
            return False
        from scenarios.render.gl import gl_available

        return gl_available()  # 'gl' without a context: the world's rig says why

    def world(self, spec):
        from scenarios.sim.world import ParkingWorld

        key = json_key(spec.to_dict())
        if key != self._key or self._world is None:
            self.close()
            self._world = ParkingWorld(spec, renderer=self.renderer)
            self._key = key
        return self._world

    def rig(self, world, cameras):
        from scenarios.render.sensors import CameraRig

        key = tuple(cameras)
        if key not in self._rigs:
            self._rigs[key] = CameraRig(world, cameras)
        return self._rigs[key]

    def drawer(self, spec, cameras, agents) -> "_StatesDrawer | _WorldDrawer":
        """What draws a route of ``spec`` seen by ``cameras`` with its ``agents``."""
        if not self._use_gl():
            world = self.world(spec)
            world.set_agents(agents)
            return _WorldDrawer(spec, world, self.rig(world, cameras), agents)
        from scenarios.render.replay import StateRenderer

        key = (json_key(spec.to_dict()), tuple(cameras))
        if self._states is None or self._states[0] != key:
            self.close()
            self._states = (key, StateRenderer(spec, cameras))
        renderer = self._states[1]
        renderer.set_agents(agents)
        return _StatesDrawer(renderer, agents)

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
        if self._states is not None:
            self._states[1].close()
        self._world, self._key, self._rigs, self._states = None, None, {}, None


class _WorldDrawer:
    """A route's frames on a pybullet world and its camera rig."""

    def __init__(self, spec, world, rig, agents) -> None:
        self.spec, self.world, self.rig, self.agents = spec, world, rig, agents
        self.intrinsics, self.extrinsics = rig.intrinsics, rig.extrinsics

    def frame(self, state, t: float, block: int):
        from scenarios.render.sensors import bev_ground_truth

        self.world.set_state(state)  # the ego body shows in the side and rear cameras
        self.world.time = t
        views = self.rig.render(state)
        return views, bev_ground_truth(self.spec, state, agents=self.agents,
                                       agent_poses=self.world.agent_poses(), block=block)


class _StatesDrawer:
    """A route's frames from its states alone (scenarios.render.replay.StateRenderer)."""

    def __init__(self, renderer, agents) -> None:
        self.renderer, self.agents = renderer, agents

    def intrinsics(self) -> np.ndarray:
        return np.stack([c.intrinsics() for c in self.renderer.cameras]).astype(np.float32)

    def extrinsics(self) -> np.ndarray:
        return np.stack([c.extrinsics() for c in self.renderer.cameras]).astype(np.float32)

    def frame(self, state, t: float, block: int):
        from scenarios.core.agents import poses_at

        at = poses_at(self.agents, t)  # what a world at time t holds
        return (self.renderer.render(state, at),
                self.renderer.bev(state, at, block=block))


def json_key(d) -> str:
    import json

    return json.dumps(d, sort_keys=True, default=str)


REPLAY_GRID_S = 0.1  # a replayed agent's track holds one recorded frame per 0.1 s


def replay_agents(dicts: list[dict], poses: np.ndarray) -> tuple:
    """The route's moving agents as recorded: each one's track is its recorded poses (one
    per frame), so frame i shows them where they were at frame i, whatever the script
    generator of this version would draw."""
    if not dicts:
        return ()
    from scenarios.core.agents import GRID_S, Agent

    assert abs(GRID_S - REPLAY_GRID_S) < 1e-12  # frames and tracks share the 10 Hz grid
    if poses.ndim != 3 or poses.shape[1] != len(dicts):
        raise RerenderError(f"/agents holds {poses.shape[1] if poses.ndim == 3 else '?'} "
                            f"agents, agents_json {len(dicts)}: the file is damaged "
                            "(parking-data verify)")
    try:
        return _agents(dicts, poses, Agent)
    except (KeyError, TypeError, ValueError):
        raise RerenderError("agents_json lacks an agent's name, kind, role, size or colour: "
                            "the file is damaged (parking-data verify)") from None


def _agents(dicts, poses, Agent) -> tuple:
    return tuple(Agent(d["name"], d["kind"], d["role"], float(d["half_length"]),
                       float(d["half_width"]), float(d["height"]), tuple(d["colour"]),
                       d.get("model", ""), d.get("replaces", ""),
                       track=np.asarray(poses[:, k, :], dtype=float))
                 for k, d in enumerate(dicts))


@dataclass
class RenderSummary:
    """What ``parking-data render`` did to a dataset."""
    written: list[Path]
    failed: list[tuple[str, str]]
    n_frames: int = 0


def render_dataset(src: str | os.PathLike, cameras: tuple[CameraSpec, ...] | None,
                   out: str | os.PathLike | None = None, in_place: bool = False,
                   progress: Callable[[str], None] | None = None,
                   profile: SensorProfile | None = None) -> RenderSummary:
    """Re-render every finished route under ``src`` into ``out`` (a new folder) or in place,
    seen by ``cameras`` or recorded at ``profile`` (one of the two); one world kept across
    the routes of a scene."""
    src = Path(src)
    if in_place == (out is not None):
        raise ValueError("give exactly one of out and in_place")
    paths = [src] if src.is_file() else list_routes(src, include_drive_only=True)
    res = RenderSummary([], [])
    worlds = WorldCache()
    try:
        _render_all(paths, src, cameras, profile, out, in_place, progress, res, worlds)
    finally:
        worlds.close()
    return res


def _render_all(paths, src, cameras, profile, out, in_place, progress, res, worlds) -> None:
    from collector.dataset.checksum import digest_problem

    for p in paths:
        why = digest_problem(p)
        if why is not None:  # damaged bytes are never rendered on (nor copied)
            res.failed.append((str(p), why.removeprefix(f"{p}: ")))
            continue
        target = p
        if not in_place:
            rel = p.name if src.is_file() else p.relative_to(src)
            target = Path(out) / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(p, target)
        try:
            res.n_frames += render_route(target, cameras, profile=profile,
                                         world_cache=worlds).frames
            res.written.append(target)
            if progress:
                progress(f"rendered {target}")
        except (RerenderError, ValueError, OSError) as exc:
            if not in_place:
                target.unlink(missing_ok=True)
            res.failed.append((str(p), str(exc)))
