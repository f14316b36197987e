"""Sensors: the four cameras (RGB, metric depth, semantic classes), the BEV ground truth,
and the lot's top view.

Camera images come from moderngl (:mod:`scenarios.render.gl`: all cameras, RGB + depth +
classes, in one pass, drawn from the world's scene drawing) where a GL context can be made,
else from pybullet (EGL when available, else TinyRenderer), with one warning
(:mod:`scenarios.render.choice` chooses). On pybullet's path the classes come from
back-projecting each pixel's depth into top-down label maps of the scene (:class:`LabelMaps`);
the GL path draws the same classes straight from the surfaces.
The BEV ground truth (200 x 200, 0.1 m, ego-centred; 0 background, 1 vehicle, 2 target
slot) is computed from the scene geometry, not rendered; moving agents (cars and pedestrians
alike) are drawn into it as class 1 at their poses (docs/world.md, "Moving agents in the
sensors").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from scenarios.core import lot
from scenarios.render.cameras import CAMERAS, CameraSpec, ego_to_world_matrix, pybullet_view
from scenarios.core.geometry import ego_to_world, points_in_box, world_to_ego
from scenarios.core.drawing import (EGO, GROUND, GROUND_Z, MARKING, ROAD, SKY, STATIC,
                                    TARGET_SLOT)
from scenarios.render.choice import camera_renderer, gl_scene, noon_only
from scenarios.sim.console import quiet_stdout

if TYPE_CHECKING:
    from scenarios.sim.world import ParkingWorld

# Colours of the classes for colourised segmentation images (docs/world.md).
CLASS_COLOURS = np.array([
    [70, 130, 180],  # sky
    [128, 64, 128],  # ground
    [90, 90, 90],  # road
    [255, 255, 255],  # marking
    [0, 0, 142],  # vehicle
    [0, 200, 255],  # ego
    [220, 220, 0],  # static
    [0, 220, 60],  # target slot
    [220, 20, 60],  # pedestrian (a moving agent)
], dtype=np.uint8)

BEV_SIZE = 200  # cells
BEV_RES = 0.1  # m per cell
BEV_CLASSES = ("background", "vehicle", "target_slot")


@dataclass
class CameraFrame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray | None  # (H, W) float32, metres along the optical axis (None: RGB only)
    classes: np.ndarray | None  # (H, W) uint8, scenarios.core.drawing.CLASS_NAMES


def _projection_matrix(cam: CameraSpec) -> list[float]:
    import pybullet as p

    return p.computeProjectionMatrixFOV(cam.vfov_deg, cam.width / cam.height, cam.near,
                                        cam.far)


LABEL_RES = 0.05  # m per cell of the label maps


class LabelMaps:
    """Top-down maps of the scene's geometry used to label camera pixels.

    ``ground`` holds the class of the ground surface (ground, road, marking, target slot);
    ``objects`` the index of the obstacle whose footprint covers a cell (-1 none). A pixel
    is labelled from its back-projected world point: sky at the far plane, the ego inside
    the ego's box, a raised point by the footprint it stands in, a ground point by the
    ground map. This needs no second (segmentation) render pass, and gives the same labels
    under EGL and TinyRenderer.
    """

    def __init__(self, world: "ParkingWorld") -> None:
        x0, x1, y0, y1 = TOPVIEW_BOUNDS
        self.x0, self.y0 = x0 - 8.0, y0 - 8.0
        self.nx = int((x1 + 8.0 - self.x0) / LABEL_RES)
        self.ny = int((y1 + 8.0 - self.y0) / LABEL_RES)
        self.ground = np.full((self.nx, self.ny), GROUND, dtype=np.uint8)
        self.objects = np.full((self.nx, self.ny), -1, dtype=np.int16)
        self.object_class = []
        spec = world.spec
        self._fill(self.ground, ROAD, ((lot.ROAD_X_MIN + lot.ROAD_X_MAX) / 2,
                                       (lot.ROAD_Y_MIN + lot.ROAD_Y_MAX) / 2, 0.0,
                                       (lot.ROAD_X_MAX - lot.ROAD_X_MIN) / 2,
                                       (lot.ROAD_Y_MAX - lot.ROAD_Y_MIN) / 2))
        t = lot.slot(spec.target_slot)
        self._fill(self.ground, TARGET_SLOT, (t.x, t.y, 0.0, t.length / 2, t.width / 2))
        for box in world.marking_boxes:
            self._fill(self.ground, MARKING, box)
        for i, (body, ob) in enumerate(world.body_obstacle.items()):
            self.object_class.append(world.body_class[body])
            m = 0.06 if ob.kind == "vehicle" else 0.02  # wheels stand out a little
            self._fill(self.objects, i, (ob.x, ob.y, ob.yaw, ob.half_length + m,
                                         ob.half_width + m))
            if ob.kind == "pole":
                light = lot.STREETLIGHTS[int(ob.name.split()[-1])]
                self._fill(self.objects, i, (ob.x, ob.y, 0.0, light.head_size[0] / 2 + 0.02,
                                             light.head_size[1] / 2 + 0.02))
        self.object_class = np.array(self.object_class + [STATIC], dtype=np.uint8)
        m = world.ego_model
        self.ego_half = (m.length / 2 + 0.06, m.width / 2 + 0.06, m.height + 0.05)

    def _fill(self, grid: np.ndarray, value: int, box) -> None:
        x, y, yaw, hl, hw = box
        r = math.hypot(hl, hw)
        i0, i1 = self._index(x - r, self.x0, self.nx), self._index(x + r, self.x0, self.nx) + 1
        j0, j1 = self._index(y - r, self.y0, self.ny), self._index(y + r, self.y0, self.ny) + 1
        if i1 <= i0 or j1 <= j0:
            return
        cx = self.x0 + (np.arange(i0, i1) + 0.5) * LABEL_RES
        cy = self.y0 + (np.arange(j0, j1) + 0.5) * LABEL_RES
        gx, gy = np.meshgrid(cx, cy, indexing="ij")
        inside = points_in_box(gx, gy, x, y, yaw, hl, hw)
        grid[i0:i1, j0:j1][inside] = value

    @staticmethod
    def _index(v, origin: float, n: int):
        return np.clip(((np.asarray(v) - origin) / LABEL_RES).astype(np.int64), 0, n - 1)

    def label(self, pts: np.ndarray, sky: np.ndarray, pose, agents=None) -> np.ndarray:
        """Classes of world points (N, 3); ``sky`` marks rays that hit nothing.

        ``agents``: (M, 7) [x, y, yaw, half length, half width, height, class] of the
        visible moving agents now (:func:`agent_label_boxes`): a raised point inside one's
        box is its class (they move, so they are not in the static maps)."""
        i = np.clip(((pts[:, 0] - self.x0) * (1 / LABEL_RES)).astype(np.int32), 0, self.nx - 1)
        j = np.clip(((pts[:, 1] - self.y0) * (1 / LABEL_RES)).astype(np.int32), 0, self.ny - 1)
        k = i * self.ny + j
        out = self.ground.ravel()[k]
        raised = np.flatnonzero(pts[:, 2] >= GROUND_Z)
        out[raised] = self.object_class[self.objects.ravel()[k[raised]]]  # -1 -> STATIC
        rp = pts[raised]
        for x, y, yaw, hl, hw, h, cls in (() if agents is None else agents):
            inside = points_in_box(rp[:, 0], rp[:, 1], x, y, yaw, hl + 0.06, hw + 0.06) & \
                (rp[:, 2] <= h + 0.05)
            out[raised[inside]] = int(cls)
        ex, ey = world_to_ego(rp[:, 0], rp[:, 1], pose.x, pose.y, pose.yaw)
        hl, hw, hz = self.ego_half
        ego = (np.abs(ex) <= hl) & (np.abs(ey) <= hw) & (rp[:, 2] <= hz)
        out[raised[ego]] = EGO
        out[sky] = SKY
        return out


class CameraRig:
    """Renders a set of cameras mounted on the ego of a :class:`ParkingWorld`.

    ``renderer``: None follows the world's option (:func:`scenarios.render.choice.camera_renderer`).
    ``sun_shadows``: shadow-mapped sun shadows on the GL path (the geometry shadows of the
    streetlights are drawn on every path).
    """

    def __init__(self, world: "ParkingWorld", cameras: tuple[CameraSpec, ...] = CAMERAS,
                 renderer: str | None = None, sun_shadows: bool = True) -> None:
        self.world = world
        self.cameras = cameras
        self.sun_shadows = sun_shadows
        self.renderer = camera_renderer(world, renderer)
        world.camera_renderer = self.renderer
        self._proj = {c.name: _projection_matrix(c) for c in cameras}
        self._rays: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._light = world.weather.sun_direction.tolist()
        if self.renderer == "gl":
            self._gl = gl_scene(world)
            self.labels = None
            return
        self._gl = None
        self.labels = LabelMaps(world)
        with quiet_stdout():  # the first EGL render prints a banner
            self.render_camera(cameras[0])

    def render_camera(self, cam: CameraSpec, pose=None) -> CameraFrame:
        if self._gl is not None:
            rgb, depth, classes = self._gl.render_cameras((cam,), self.world.moment(pose),
                                                          self.sun_shadows)[0]
            return CameraFrame(rgb, depth, classes)
        return self._render_pybullet(cam, pose)

    def _render_pybullet(self, cam: CameraSpec, pose=None) -> CameraFrame:
        noon_only(self.world)
        pose = pose or self.world.state
        view = self.world.view_matrix(*pybullet_view(cam, pose))
        rgba, zbuf = self.world.camera_image(cam.width, cam.height, view, self._proj[cam.name],
                                             self._light)
        n, f = cam.near, cam.far
        depth = (f * n / (f - (f - n) * zbuf)).astype(np.float32)
        sky = zbuf >= 0.99999
        T = (ego_to_world_matrix(pose.x, pose.y, pose.yaw) @ cam.extrinsics()).astype(np.float32)
        ru, rv = self._camera_rays(cam)
        z = depth.ravel()
        x, y = ru * z, rv * z  # optical-frame coordinates; elementwise beats a (N,3)@(3,3) matmul
        pts = np.stack([T[i, 0] * x + T[i, 1] * y + T[i, 2] * z + T[i, 3] for i in range(3)],
                       axis=1)
        classes = self.labels.label(pts, sky.ravel(), pose, agent_label_boxes(self.world)
                                    ).reshape(cam.height, cam.width)
        return CameraFrame(np.ascontiguousarray(rgba[..., :3]), depth, classes)

    def _camera_rays(self, cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        """Optical-frame ray slopes (x/z, y/z) through every pixel centre, flattened."""
        if cam.name not in self._rays:
            K = cam.intrinsics()
            u = (np.arange(cam.width) + 0.5 - K[0, 2]) / K[0, 0]
            v = (np.arange(cam.height) + 0.5 - K[1, 2]) / K[1, 1]
            uu, vv = np.meshgrid(u.astype(np.float32), v.astype(np.float32))
            self._rays[cam.name] = (uu.ravel(), vv.ravel())
        return self._rays[cam.name]

    def render(self, pose=None, rgb_only: bool = False) -> dict[str, CameraFrame]:
        """Every camera's frame. ``rgb_only``: depth and classes are left out (None) where
        that saves work: the GL path then neither draws nor reads them back, pybullet's
        skips the labelling."""
        if self._gl is not None:  # every camera in one pass
            frames = self._gl.render_cameras(self.cameras, self.world.moment(pose),
                                             self.sun_shadows, rgb_only=rgb_only)
            return {c.name: CameraFrame(*f) for c, f in zip(self.cameras, frames)}
        if rgb_only:
            return {c.name: self._render_pybullet_rgb(c, pose) for c in self.cameras}
        return {c.name: self.render_camera(c, pose) for c in self.cameras}

    def _render_pybullet_rgb(self, cam: CameraSpec, pose=None) -> CameraFrame:
        noon_only(self.world)
        pose = pose or self.world.state
        view = self.world.view_matrix(*pybullet_view(cam, pose))
        rgba, _ = self.world.camera_image(cam.width, cam.height, view, self._proj[cam.name],
                                          self._light)
        return CameraFrame(np.ascontiguousarray(rgba[..., :3]), None, None)

    def intrinsics(self) -> np.ndarray:
        return np.stack([c.intrinsics() for c in self.cameras]).astype(np.float32)

    def extrinsics(self) -> np.ndarray:
        return np.stack([c.extrinsics() for c in self.cameras]).astype(np.float32)


def agent_label_boxes(world: "ParkingWorld") -> np.ndarray | None:
    """(M, 7) [x, y, yaw, half length, half width, height, class] of the world's visible
    agents now (None without agents): how pybullet's path labels them."""
    if not getattr(world, "agents", ()):
        return None
    rows = [(x, y, yaw, a.half_length, a.half_width, a.height, cls)
            for a, (x, y, yaw, vis), cls in zip(world.agents, world.agent_poses(),
                                                (d.cls for d in world.agent_drawings))
            if vis > 0.5]
    return np.array(rows, dtype=float).reshape(-1, 7)


# --------------------------------------------------------------------------- BEV
def agent_boxes(agents, poses) -> tuple[np.ndarray, set[str]]:
    """(M, 5) [x, y, yaw, half length, half width] of the visible agents at ``poses``
    ((N, 4) [x, y, yaw, visible], a route file's ``agents`` row or
    ``ParkingWorld.agent_poses()``), and the slots of the parked cars they replace.
    ``agents``: :class:`scenarios.core.agents.Agent` or their ``to_dict()`` (``agents_json``)."""
    def get(a, name):
        return a[name] if isinstance(a, dict) else getattr(a, name)

    poses = np.asarray(poses, dtype=float).reshape(-1, 4)
    rows = [(x, y, yaw, get(a, "half_length"), get(a, "half_width"))
            for a, (x, y, yaw, vis) in zip(agents, poses) if vis > 0.5]
    replaced = {get(a, "replaces") for a in agents if get(a, "replaces")}
    return np.array(rows, dtype=float).reshape(-1, 5), replaced


def bev_cell_centres(size: int = BEV_SIZE, res: float = BEV_RES) -> tuple[np.ndarray, np.ndarray]:
    """Ego-frame (x, y) of every BEV cell: row 0 is farthest ahead, column 0 farthest left."""
    half = size * res / 2
    coords = half - (np.arange(size) + 0.5) * res
    ex, ey = np.meshgrid(coords, coords, indexing="ij")  # ex varies by row, ey by column
    return ex, ey


def bev_ground_truth(spec, pose, size: int = BEV_SIZE, res: float = BEV_RES, agents=(),
                     agent_poses=None, block: int = 1) -> np.ndarray:
    """(size, size) uint8: 0 background, 1 vehicle (parked cars), 2 target slot.

    ``agents`` with ``agent_poses`` (N, 4) (see :func:`agent_boxes`): the moving agents,
    pedestrians too, are class 1 at their poses (the BEV's three classes are what the
    trainer's head predicts: an agent is something to keep off, like a car), and a parked
    car an agent replaces (the leaving car) is left out.

    ``block`` > 1: the (size // block, size // block) grid of ``block * res`` m cells, each
    the maximum of its ``block x block`` cells (class priority target slot > vehicle >
    background): :func:`scenarios.render.profiles.reduce_bev` of the ``res`` grid, as a model-view
    profile records it.

    Each box is tested only on the cells of its bounding range in the grid (its extent in
    the ego frame, one cell of margin), with the very arithmetic of a test over the whole
    grid (cell centre -> world -> box frame), so the result is the same to the bit."""
    boxes, replaced = agent_boxes(agents, agent_poses if agent_poses is not None
                                  else np.zeros((len(agents), 4)))
    out = np.zeros((size, size), dtype=np.uint8)
    reach = size * res / 2 * math.sqrt(2) + 3.5
    t = lot.slot(spec.target_slot)
    cars = _scene_boxes(spec)
    # rows in painting order: the target slot (2), the parked cars, the agents (1)
    keep = [k for k, slot in enumerate(cars.slots) if slot not in replaced]
    rows = np.concatenate([[[t.x, t.y, 0.0, t.length / 2, t.width / 2]], cars.boxes[keep],
                           boxes])
    i0, i1, j0, j1 = _bev_ranges(rows, pose, size, res)
    live = np.flatnonzero((i1 > i0) & (j1 > j0))  # the boxes that reach the grid
    if len(live) == 0:
        return out if block == 1 else _block_max(out, block)
    coords = _bev_coords(size, res)
    n_cars = len(keep)
    for k in live:
        x, y, yaw, hl, hw = (float(v) for v in rows[k])
        d = math.hypot(x - pose.x, y - pose.y)  # the same reach tests as ever
        if (k == 0 and not d < reach) or (0 < k <= n_cars and d > reach) or \
                (k > n_cars and not d <= reach):
            continue
        a, b, e, f = int(i0[k]), int(i1[k]), int(j0[k]), int(j1[k])
        ex, ey = coords[a:b, None], coords[None, e:f]
        wx, wy = ego_to_world(ex, ey, pose.x, pose.y, pose.yaw)  # broadcast: (rows, cols)
        out[a:b, e:f][points_in_box(wx, wy, x, y, yaw, hl, hw)] = 2 if k == 0 else 1
    return out if block == 1 else _block_max(out, block)


@dataclass(frozen=True)
class _SceneBoxes:
    slots: tuple[str, ...]
    boxes: np.ndarray  # (M, 5) x, y, yaw, half length, half width of the parked cars


_SCENE_BOXES: list = [None, None]  # the last scene spec and its boxes


def _scene_boxes(spec) -> _SceneBoxes:
    """The parked cars' boxes of ``spec`` (kept for the last spec: a route's every frame)."""
    last, boxes = _SCENE_BOXES
    if last is not spec:
        rows = []
        for car in spec.parked:
            p, m = car.pose, car.car_model
            rows.append((p.x, p.y, p.yaw, m.length / 2, m.width / 2))
        boxes = _SceneBoxes(tuple(car.slot for car in spec.parked),
                            np.array(rows, dtype=float).reshape(-1, 5))
        _SCENE_BOXES[:] = [spec, boxes]
    return boxes


def _bev_coords(size: int, res: float) -> np.ndarray:
    """The ego-frame coordinate of each BEV row (x) and column (y) centre, as
    :func:`bev_cell_centres` makes them."""
    key = (size, res)
    if key not in _BEV_COORDS:
        c = size * res / 2 - (np.arange(size) + 0.5) * res
        c.flags.writeable = False
        _BEV_COORDS[key] = c
    return _BEV_COORDS[key]


_BEV_COORDS: dict = {}


def _bev_ranges(boxes: np.ndarray, pose, size: int, res: float):
    """Row and column ranges [i0, i1) x [j0, j1) of the cells each box (M, 5) may cover:
    its bounding rectangle in the ego frame, one cell of margin (far more than any
    rounding), clipped to the grid; empty where it misses the grid."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx, dy = boxes[:, 0] - pose.x, boxes[:, 1] - pose.y
    cx, cy = c * dx + s * dy, -s * dx + c * dy
    r = boxes[:, 2] - pose.yaw
    cr, sr = np.abs(np.cos(r)), np.abs(np.sin(r))
    hx = cr * boxes[:, 3] + sr * boxes[:, 4] + res
    hy = sr * boxes[:, 3] + cr * boxes[:, 4] + res
    half = size * res / 2
    # cell k's centre is at half - (k + 0.5) res: the cells within [lo, hi]

    def span(lo, hi):
        k0 = np.floor((half - hi) / res - 0.5)
        k1 = np.ceil((half - lo) / res - 0.5) + 1
        return (np.clip(k0, 0, size).astype(np.int64), np.clip(k1, 0, size).astype(np.int64))

    i0, i1 = span(cx - hx, cx + hx)
    j0, j1 = span(cy - hy, cy + hy)
    return i0, i1, j0, j1


def _block_max(grid: np.ndarray, block: int) -> np.ndarray:
    from scenarios.render.profiles import reduce_bev

    return reduce_bev(grid, grid.shape[-1] // block)


# --------------------------------------------------------------------------- top view
TOPVIEW_BOUNDS = (lot.LOT_X_MIN - 4.0, lot.LOT_X_MAX + 4.0, lot.LOT_Y_MIN - 4.0,
                  lot.ROAD_Y_MAX + 1.0)


def render_topview(world: "ParkingWorld", px_per_m: float = 10.0) -> tuple[np.ndarray, dict]:
    """An orthographic image of the whole lot from above (world x to the right, y up).

    Returns (rgb, mapping) where mapping holds the bounds and scale to draw on it.
    """
    x0, x1, y0, y1 = TOPVIEW_BOUNDS
    w, h = int((x1 - x0) * px_per_m), int((y1 - y0) * px_per_m)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    # A camera far above with a narrow field: nearly orthographic (a 2 m tall car is drawn
    # 0.5 % larger than the ground), and both renderers accept it.
    height = 400.0
    view = world.view_matrix([cx, cy, height], [cx, cy, 0.0], [0, 1, 0])
    vfov = math.degrees(2 * math.atan((y1 - y0) / 2 / height))
    proj = world.projection_matrix(vfov, w / h, height - 20.0, height + 5.0)
    rgba, _ = world.camera_image(w, h, view, proj)
    rgb = rgba[..., :3].copy()
    return rgb, {"x0": x0, "y1": y1, "px_per_m": px_per_m, "width": w, "height": h}


def world_to_topview(x, y, mapping: dict) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) -> top-view pixel (col, row)."""
    s = mapping["px_per_m"]
    return (np.asarray(x) - mapping["x0"]) * s, (mapping["y1"] - np.asarray(y)) * s


def colourise_classes(classes: np.ndarray) -> np.ndarray:
    return CLASS_COLOURS[np.clip(classes, 0, len(CLASS_COLOURS) - 1)]


def colourise_depth(depth: np.ndarray, max_m: float = 30.0) -> np.ndarray:
    """Near = bright, far = dark, log-scaled; sky (far plane) black."""
    d = np.clip(depth, 0.1, max_m)
    v = 1.0 - np.log(d / 0.1) / math.log(max_m / 0.1)
    g = (v * 255).astype(np.uint8)
    return np.stack([g, g, g], axis=-1)


def sky_mask(classes: np.ndarray) -> np.ndarray:
    return classes == SKY


__all__ = ["CameraRig", "CameraFrame", "bev_ground_truth", "bev_cell_centres", "render_topview",
           "world_to_topview", "colourise_classes", "colourise_depth", "CLASS_COLOURS",
           "MARKING", "BEV_SIZE", "BEV_RES", "agent_boxes",
           "agent_label_boxes"]
