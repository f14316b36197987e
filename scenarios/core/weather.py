"""Weather settings: the sun's position, the light direction and the streetlights' shadows.

Sun azimuth is measured in the world frame, clockwise seen from above, from the world -x
axis to the sun; altitude is the sun's angle above the horizon. With this convention the
paper's three settings put the studied streetlight's shadow on slot 3-9 (weather 0,
default sun), 3-10 (weather 1) and 3-8 (weather 2).

pybullet's own shadows do not render on the EGL path, so shadows are ground geometry:
each streetlight's pole and lamp head are projected along the sun direction onto z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios.core import lot


@dataclass(frozen=True)
class Weather:
    id: int
    name: str
    sun_azimuth_deg: float
    sun_altitude_deg: float
    shadow_slot: str  # the slot the studied streetlight's shadow falls on

    def __post_init__(self) -> None:
        if not 0.0 < self.sun_altitude_deg <= 90.0:
            raise ValueError("sun altitude must be in (0, 90] degrees")

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit vector from the ground towards the sun (world frame)."""
        az, alt = math.radians(self.sun_azimuth_deg), math.radians(self.sun_altitude_deg)
        return np.array([-math.cos(az) * math.cos(alt), math.sin(az) * math.cos(alt),
                         math.sin(alt)])


WEATHERS = {
    0: Weather(0, "default", 0.0, 75.0, "3-9"),
    1: Weather(1, "shadow on 3-10", 65.0, 66.0, "3-10"),
    2: Weather(2, "shadow on 3-8", 301.0, 66.0, "3-8"),
}


class UnknownWeatherError(ValueError):
    pass


def weather(weather_id: int) -> Weather:
    try:
        return WEATHERS[int(weather_id)]
    except (KeyError, ValueError, TypeError):
        raise UnknownWeatherError(
            f"unknown weather {weather_id!r}: known weathers are "
            + ", ".join(f"{k} ({w.name})" for k, w in WEATHERS.items())) from None


def _project(points: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Project 3-D points along the sun direction onto the ground plane z = 0."""
    t = points[:, 2] / sun[2]
    return points[:, :2] - t[:, None] * sun[None, :2]


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """Monotone-chain convex hull, counter-clockwise, of 2-D points."""
    p = sorted(map(tuple, np.round(pts, 9)))
    if len(p) <= 2:
        return np.array(p)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def _min_area_rect(hull: np.ndarray) -> tuple[float, float, float, float, float]:
    """Smallest enclosing rectangle (x, y, yaw, half_length, half_width) of a convex hull."""
    best = None
    for i in range(len(hull)):
        e = hull[(i + 1) % len(hull)] - hull[i]
        if not e.any():
            continue
        yaw = math.atan2(e[1], e[0])
        c, s = math.cos(yaw), math.sin(yaw)
        u = hull @ np.array([c, s])
        v = hull @ np.array([-s, c])
        area = (u.max() - u.min()) * (v.max() - v.min())
        if best is None or area < best[0]:
            uc, vc = (u.max() + u.min()) / 2, (v.max() + v.min()) / 2
            best = (area, (uc * c - vc * s, uc * s + vc * c, yaw, (u.max() - u.min()) / 2,
                           (v.max() - v.min()) / 2))
    return best[1]


def shadow_boxes(w: Weather, lights=lot.STREETLIGHTS) -> list[tuple[float, float, float, float, float]]:
    """Ground shadows as oriented rectangles (x, y, yaw, half_length, half_width).

    Each is the smallest rectangle around the exact projection of a pole or a lamp head;
    the renderer draws these rectangles, so geometry and images agree exactly.
    """
    return [_min_area_rect(p) for p in _shadow_hulls(w, lights)]


def shadow_polygons(w: Weather, lights=lot.STREETLIGHTS) -> list[np.ndarray]:
    """The shadow rectangles of :func:`shadow_boxes` as counter-clockwise corner arrays."""
    out = []
    for x, y, yaw, hl, hw in shadow_boxes(w, lights):
        c, s = math.cos(yaw), math.sin(yaw)
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        out.append(local @ np.array([[c, s], [-s, c]]) + np.array([x, y]))
    return out


def _shadow_hulls(w: Weather, lights=lot.STREETLIGHTS) -> list[np.ndarray]:
    """Exact ground shadow hulls (counter-clockwise (N, 2) arrays) of every streetlight."""
    sun = w.sun_direction
    polys = []
    for s in lights:
        r = s.pole_radius
        pole = np.array([[s.x + dx, s.y + dy, z] for dx in (-r, r) for dy in (-r, r)
                         for z in (0.0, s.height)])
        hx, hy, hz = (v / 2 for v in s.head_size)
        head = np.array([[s.x + dx, s.y + dy, s.height + dz] for dx in (-hx, hx)
                         for dy in (-hy, hy) for dz in (-hz, hz)])
        polys.append(_convex_hull(_project(pole, sun)))
        polys.append(_convex_hull(_project(head, sun)))
    return polys


def point_in_polygon(px: np.ndarray, py: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Vectorised test of points against one convex counter-clockwise polygon."""
    inside = np.ones(np.shape(px), dtype=bool)
    n = len(poly)
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        inside &= (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0) >= 0
    return inside
