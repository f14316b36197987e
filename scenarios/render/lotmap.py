"""The lot's top-view map: one projection and one list of what is drawn on it.

Three top views show the same lot: the collector's window (pygame), ``parking-data render``'s
video (OpenCV) and the matplotlib plots (scenarios/render/lotfigure.py, the expert's). They used to
each know where the road, the asphalt, the slot paint, the kerbs, the target and the parked
cars are and in which order they go; :func:`lot_shapes` says it once, in the world frame, and
each one only turns a :class:`Shape` into its own pixels. :func:`world_to_map` is the map
projection the window and the video share (the plots stay in world metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios.core import lot
from scenarios.core.geometry import box_corners

# Map extent (world frame, m): the lot, its kerbs and the road beyond column 1 with the
# parallel bays along its far kerb.
MAP_X = (min(lot.LOT_X_MIN, lot.PARALLEL_X_MIN) - 2.0,
         max(lot.LOT_X_MAX, lot.PARALLEL_X[-1] + lot.PARALLEL_SLOT_LENGTH / 2) + 2.0)
MAP_Y = (lot.LOT_Y_MIN - 2.0, lot.ROAD_Y_MAX + 1.0)

# Rectangles (x0, x1, y0, y1), world frame.
ROAD_RECT = (lot.ROAD_X_MIN, lot.ROAD_X_MAX, lot.ROAD_Y_MIN, lot.ROAD_Y_MAX)
LOT_RECT = (lot.LOT_X_MIN, lot.LOT_X_MAX, lot.LOT_Y_MIN, lot.LOT_Y_MAX)
STREETLIGHT_RADIUS_M = 0.4


def world_to_map(x: float, y: float, px_per_m: float) -> tuple[float, float]:
    """World (x, y) -> map pixel (col, row), relative to the map's top-left corner.

    The map is the lot seen from above turned so its aisle runs across the screen:
    screen right = world -y (column 1 on the left, column 16 on the right), screen up =
    world +x (row 1 at the top, row 4 at the bottom). A rotation, not a mirror.
    """
    return (MAP_Y[1] - y) * px_per_m, (MAP_X[1] - x) * px_per_m


def map_size(px_per_m: float) -> tuple[float, float]:
    """(width, height) in pixels of the whole map at ``px_per_m``."""
    return (MAP_Y[1] - MAP_Y[0]) * px_per_m, (MAP_X[1] - MAP_X[0]) * px_per_m


def rect_to_map(rect, px_per_m: float) -> tuple[float, float, float, float]:
    """A world rectangle (x0, x1, y0, y1) -> map pixels (col0, row0, col1, row1), top-left
    first (the projection turns the world's (x1, y1) corner into the map's top-left)."""
    x0, x1, y0, y1 = rect
    c0, r0 = world_to_map(x1, y1, px_per_m)
    c1, r1 = world_to_map(x0, y0, px_per_m)
    return c0, r0, c1, r1


# Corner order of the map's polygons: front-left, front-right, rear-right, rear-left
# (scenarios.core.geometry.box_corners goes front-left, rear-left, rear-right, front-right).
_MAP_ORDER = [0, 3, 2, 1]


def box_corners_world(x: float, y: float, yaw: float, half_length: float,
                      half_width: float) -> np.ndarray:
    """(4, 2) world corners of an oriented box, in the order of :func:`box_polygon`."""
    return box_corners(x, y, yaw, half_length, half_width)[_MAP_ORDER]


def box_polygon(x: float, y: float, yaw: float, half_length: float, half_width: float,
                px_per_m: float) -> list[tuple[float, float]]:
    """Map-pixel corners of an oriented box (front-left, front-right, rear-right, rear-left)."""
    return [world_to_map(float(cx), float(cy), px_per_m)
            for cx, cy in box_corners_world(x, y, yaw, half_length, half_width)]


def target_box(slot_id: str) -> tuple[float, float, float, float, float]:
    """The target slot's outline as a box (x, y, yaw, half_length, half_width)."""
    t = lot.slot(slot_id)
    return t.x, t.y, 0.0, t.length / 2, t.width / 2


@dataclass(frozen=True)
class Shape:
    """One thing on the top view, in the world frame (metres), bottom layer first.

    ``layer`` names what it is, so that each view picks its own colour: "road", "lot",
    "shadow", "target", "paint" (slot lines), "kerb", "light" (a streetlight), "car", and
    the moving agents' "agent_car" (a box) and "pedestrian" (a dot), both in their colours.
    """

    kind: str  # "rect" (points = ((x0, x1, y0, y1),)) | "polygon" | "line" | "circle"
    layer: str
    points: tuple  # polygon: its corners; line: its two ends; circle: its centre
    width: int = 0  # px of a line; 0 = filled
    radius_m: float = 0.0  # a circle's
    colour: tuple[float, float, float] | None = None  # a parked car's own (RGB 0..1)
    heading: float | None = None  # a moving agent's yaw (rad): views mark where it goes


def lot_shapes(parked=(), target_slot: str | None = None, shadows=(),
               streetlights: bool = False, bays: bool | None = None, agents=(),
               agent_poses=None) -> list[Shape]:
    """The static lot, bottom layer first: road, asphalt, ``shadows`` (world corner arrays,
    scenarios.core.weather.shadow_polygons), the target slot, slot paint, kerbs, the streetlights
    (when asked) and the ``parked`` cars (scenarios.core.scene.ParkedCar) with their colours.
    The parallel bays are drawn where the scene has them (``lot.has_bays`` of the target),
    or as ``bays`` says. ``agents`` with ``agent_poses`` (N, 4): the moving agents on top
    (:func:`agent_shapes`), and a parked car one of them replaces is left out."""
    replaced = {_get(a, "replaces") for a in agents} - {""}
    parked = [c for c in parked if c.slot not in replaced]
    if bays is None:
        bays = lot.has_bays(target_slot)
    out = [Shape("rect", "road", (ROAD_RECT,)), Shape("rect", "lot", (LOT_RECT,))]
    out += [Shape("polygon", "shadow", tuple(map(tuple, poly))) for poly in shadows]
    if target_slot is not None:
        out.append(Shape("polygon", "target",
                         tuple(map(tuple, box_corners_world(*target_box(target_slot))))))
    out += [Shape("line", "paint", ((x0, y0), (x1, y1)), width=1)
            for x0, y0, x1, y1 in lot.slot_lines(bays)]
    out += [Shape("line", "kerb", ((x0, y0), (x1, y1)), width=2)
            for x0, y0, x1, y1 in lot.kerb_segments(bays)]
    if streetlights:
        out += [Shape("circle", "light", ((s.x, s.y),), radius_m=STREETLIGHT_RADIUS_M)
                for s in lot.STREETLIGHTS]
    for car in parked:
        p, m = car.pose, car.car_model
        corners = box_corners_world(p.x, p.y, p.yaw, m.length / 2, m.width / 2)
        out.append(Shape("polygon", "car", tuple(map(tuple, corners)),
                         colour=tuple(car.colour)))
    if len(agents) and agent_poses is not None:
        out += agent_shapes(agents, agent_poses)
    return out


def _get(agent, name: str):
    """An attribute of a :class:`scenarios.core.agents.Agent` or of its ``to_dict()``."""
    return agent.get(name, "") if isinstance(agent, dict) else getattr(agent, name, "")


def agent_shapes(agents, poses) -> list[Shape]:
    """The visible moving agents at ``poses`` ((N, 4) [x, y, yaw, visible]: a route file's
    ``agents`` row, or ``ParkingWorld.agent_poses()``): a car as its box ("agent_car"), a
    pedestrian as a dot of its shoulder width ("pedestrian"), each in its own colour.
    ``agents``: Agent objects or their dicts (a route file's ``agents_json``)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 4)
    out = []
    for a, (x, y, yaw, vis) in zip(agents, poses):
        if vis <= 0.5:
            continue
        colour = tuple(float(c) for c in _get(a, "colour"))
        hl, hw = float(_get(a, "half_length")), float(_get(a, "half_width"))
        if _get(a, "kind") == "pedestrian":
            out.append(Shape("circle", "pedestrian", ((float(x), float(y)),),
                             radius_m=max(hl, hw), colour=colour, heading=float(yaw)))
        else:
            corners = box_corners_world(x, y, yaw, hl, hw)
            out.append(Shape("polygon", "agent_car", tuple(map(tuple, corners)),
                             colour=colour, heading=float(yaw)))
    return out


PEDESTRIAN_TICK_M = 1.2  # m, the heading tick of a pedestrian on a top view


def heading_marker(sh: Shape) -> tuple:
    """Where a moving agent heads, in the world frame: a car's nose (the front quarter of
    its box, a polygon), a pedestrian's tick (a line from its centre, PEDESTRIAN_TICK_M
    long); () for a shape without a heading."""
    if sh.heading is None:
        return ()
    c, s = math.cos(sh.heading), math.sin(sh.heading)
    if sh.kind == "circle":
        (x, y), = sh.points
        return ((x, y), (x + c * PEDESTRIAN_TICK_M, y + s * PEDESTRIAN_TICK_M))
    pts = np.asarray(sh.points, dtype=float)
    cx, cy = pts.mean(axis=0)
    along = (pts - (cx, cy)) @ (c, s)
    across = (pts - (cx, cy)) @ (-s, c)
    hl, hw = float(along.max()), float(across.max())
    return tuple(map(tuple, box_corners_world(cx + c * hl * 0.75, cy + s * hl * 0.75,
                                              sh.heading, hl * 0.25, hw * 0.8)))


def route_agents(rf) -> tuple[list[dict], np.ndarray]:
    """(agent dicts, (n_frames, N, 4) poses) of a route file (a RouteFile or an open
    h5py file): its ``agents_json`` attribute and ``agents`` dataset; ([], (n, 0, 4))
    for a route without agents (every file written before agents existed)."""
    import json

    h5 = getattr(rf, "h5", rf)
    if "agents" not in h5 or "agents_json" not in h5.attrs:
        n = int(h5.attrs.get("n_frames", 0))
        return [], np.zeros((n, 0, 4))
    return list(json.loads(h5.attrs["agents_json"])), np.asarray(h5["agents"][()], dtype=float)
