"""The bodies a scene is made of: ground, road, paint, geometry shadows, kerbs, streetlights,
parked cars and the ego, as typed shapes (:mod:`scenarios.core.drawing`).

Pure: no pybullet. The pybullet world (:mod:`scenarios.sim.world`) makes one pybullet body
of each, in this order (so a body's ``key`` is its pybullet id), and a renderer draws the
very same shapes: the cameras agree with the collision geometry, and a recorded route's
scene is drawn again from its spec alone.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

import math

import numpy as np

from scenarios.core import lot
from scenarios.core.drawing import (EGO, GROUND, MARKING, PEDESTRIAN, ROAD, STATIC, VEHICLE,
                                    AgentBody, Body, Box, CollisionBox, Cylinder, Role,
                                    SceneDrawing, Shape)
from scenarios.core.scene import (CAR_MODEL_BY_NAME, EGO_COLOUR, EGO_MODEL, CarModel,
                                  SceneSpec, obstacles)
from scenarios.core.weather import shadow_boxes, weather as get_weather

if TYPE_CHECKING:
    from scenarios.core.agents import Agent

ASPHALT = (0.36, 0.36, 0.37, 1)
ROAD_ASPHALT = (0.25, 0.25, 0.26, 1)
GRASS = (0.33, 0.42, 0.27, 1)
PAINT = (0.93, 0.93, 0.90, 1)
KERB = (0.70, 0.70, 0.68, 1)
POLE = (0.45, 0.47, 0.50, 1)
LAMP = (0.95, 0.92, 0.75, 1)
SHADOW_FACTOR = 0.45  # shadowed asphalt = asphalt x this
SKIN = (0.80, 0.62, 0.50, 1)
TROUSERS = (0.18, 0.20, 0.28, 1)
GLASS = (0.12, 0.16, 0.22, 1)
TYRE = (0.05, 0.05, 0.05, 1)
WHEEL_ORN = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))  # x by 90 deg: axle y
WHEEL_RADIUS = 0.34  # m

EGO_COLLISION_Z = (0.08, 1.45)  # m, bottom and top of the ego's collision box
SHADOW_Z = 0.003  # m, where the geometry shadows lie (under the paint)


def car_shapes(m: CarModel, colour: tuple[float, float, float]) -> tuple[Shape, ...]:
    """Body, cabin glass, roof and four wheels of a car model in its body frame."""
    rgba = (*colour, 1)
    body_h = (m.body_height - m.ground_clearance) / 2
    cab_h = (m.cabin_height - m.body_height) / 2
    shapes: list[Shape] = [
        Box((m.length / 2, m.width / 2, body_h), rgba, (0, 0, m.ground_clearance + body_h)),
        Box((m.length * m.cabin_length / 2, m.width * 0.42, cab_h), GLASS,
            (m.length * m.cabin_offset, 0, m.body_height + cab_h)),
        Box((m.length * m.cabin_length / 2 - 0.05, m.width * 0.43, 0.04), rgba,
            (m.length * m.cabin_offset, 0, m.cabin_height - 0.02)),
    ]
    r = WHEEL_RADIUS
    for sx in (1, -1):
        for sy in (1, -1):
            shapes.append(Cylinder(r, 0.22, TYRE, (sx * m.length * 0.31,
                                                   sy * (m.width / 2 - 0.1), r), WHEEL_ORN))
    return tuple(shapes)


def pedestrian_shapes(agent: Agent) -> tuple[Shape, ...]:
    """Legs, torso and head as boxes (the cameras and pybullet's body are the same)."""
    h = agent.height
    hl, hw = agent.half_length, agent.half_width
    return (Box((hl * 0.6, hw * 0.6, h * 0.24), TROUSERS, (0, 0, h * 0.24)),
            Box((hl * 0.8, hw, h * 0.17), (*agent.colour, 1), (0, 0, h * 0.48 + h * 0.17)),
            Box((0.11, 0.1, 0.12), SKIN, (0, 0, h - 0.12)))


def agent_body(agent: Agent) -> AgentBody:
    """A moving agent (:class:`scenarios.core.agents.Agent`) as the shapes it is drawn of."""
    from scenarios.core.agents import CAR

    if agent.kind == CAR:
        return AgentBody(agent.name, car_shapes(CAR_MODEL_BY_NAME[agent.model], agent.colour),
                         VEHICLE)
    return AgentBody(agent.name, pedestrian_shapes(agent), PEDESTRIAN)


class _Bodies:
    """The bodies in the making, each numbered in order."""

    def __init__(self) -> None:
        self.bodies: list[Body] = []
        self.markings: list[tuple[float, float, float, float, float]] = []

    def add(self, shapes: Iterable[Shape], pos: tuple[float, float, float], yaw: float = 0.0,
            cls: int = GROUND, role: Role = Role.GROUND, obstacle: str = "",
            collision: CollisionBox | None = None) -> Body:
        x, y, z = pos
        body = Body(len(self.bodies), tuple(shapes), (float(x), float(y), float(z)), float(yaw),
                    cls, role, obstacle, collision)
        self.bodies.append(body)
        return body


def _ground(out: _Bodies, spec: SceneSpec) -> None:
    """Grass around the lot, the lot's asphalt, the road and its dashes, the geometry
    shadows under the paint, the slot lines."""
    cx, cy = (lot.LOT_X_MIN + lot.LOT_X_MAX) / 2, (lot.LOT_Y_MIN + lot.LOT_Y_MAX) / 2
    out.add([Box((120, 120, 0.05), GRASS)], (cx, cy, -0.06))
    out.add([Box(((lot.LOT_X_MAX - lot.LOT_X_MIN) / 2, (lot.LOT_Y_MAX - lot.LOT_Y_MIN) / 2,
                  0.005), ASPHALT)], (cx, cy, -0.005))
    road_c = [(lot.ROAD_X_MIN + lot.ROAD_X_MAX) / 2, (lot.ROAD_Y_MIN + lot.ROAD_Y_MAX) / 2]
    road_hx, road_hy = (lot.ROAD_X_MAX - lot.ROAD_X_MIN) / 2, (lot.ROAD_Y_MAX - lot.ROAD_Y_MIN) / 2
    dash_x = [float(x) for x in np.arange(lot.ROAD_X_MIN + 2, lot.ROAD_X_MAX - 2, 6.0)]
    out.markings += [(x, road_c[1], 0.0, 1.5, 0.08) for x in dash_x]
    out.add([Box((road_hx, road_hy, 0.005), ROAD_ASPHALT, (0, 0, -0.005))], (road_c[0], road_c[1], 0.0),
            cls=ROAD)
    for x in dash_x:
        out.add([Box((1.5, 0.08, 0.002), PAINT)], ((x - road_c[0]) + road_c[0], road_c[1], 0.002),
                cls=MARKING, role=Role.PAINT)
    shade = (ASPHALT[0] * SHADOW_FACTOR, ASPHALT[1] * SHADOW_FACTOR,
             ASPHALT[2] * SHADOW_FACTOR, 1)
    for x, y, yaw, hl, hw in shadow_boxes(get_weather(spec.weather)):
        out.add([Box((hl, hw, 0.0015), shade)], (x, y, SHADOW_Z), yaw, role=Role.SHADOW)
    for x0, y0, x1, y1 in lot.slot_lines(lot.has_bays(spec.target_slot)):
        length = math.hypot(x1 - x0, y1 - y0)
        yaw = math.atan2(y1 - y0, x1 - x0)
        out.markings.append(((x0 + x1) / 2, (y0 + y1) / 2, yaw, length / 2 + 0.06, 0.06))
        out.add([Box((length / 2 + 0.06, 0.06, 0.002), PAINT)],
                ((x0 + x1) / 2, (y0 + y1) / 2, 0.006), yaw, MARKING, Role.PAINT)


def _obstacles(out: _Bodies, spec: SceneSpec) -> None:
    """Kerbs, streetlights and parked cars, each a body of its own (for "which was hit")."""
    for ob in obstacles(spec):
        if ob.kind == "kerb":
            half = (ob.half_length, ob.half_width, ob.height / 2)
            out.add([Box(half, KERB)], (ob.x, ob.y, ob.height / 2), ob.yaw, STATIC,
                    Role.OBSTACLE, ob.name, CollisionBox(half))
        elif ob.kind == "pole":
            light = lot.STREETLIGHTS[int(ob.name.split()[-1])]
            hx, hy, hz = (v / 2 for v in light.head_size)
            shapes: list[Shape] = [Cylinder(light.pole_radius, light.height, POLE, (0, 0, light.height / 2)),
                      Box((hx, hy, hz), LAMP, (0, 0, light.height))]
            out.add(shapes, (ob.x, ob.y, 0), 0.0, STATIC, Role.POLE, ob.name,
                    CollisionBox((ob.half_length, ob.half_width, light.height / 2),
                                 (0, 0, light.height / 2)))
        else:
            car = next(p for p in spec.parked if f"car {p.slot}" == ob.name)
            m = car.car_model
            out.add(car_shapes(m, car.colour), (ob.x, ob.y, 0), ob.yaw, VEHICLE, Role.OBSTACLE,
                    ob.name, CollisionBox((m.length / 2, m.width / 2, m.height / 2),
                                          (0, 0, m.height / 2)))


def scene_drawing(spec: SceneSpec) -> SceneDrawing:
    """Every body of ``spec``'s world, in the order the pybullet world makes them."""
    out = _Bodies()
    _ground(out, spec)
    _obstacles(out, spec)
    m = EGO_MODEL
    z0, z1 = EGO_COLLISION_Z
    out.add(car_shapes(m, EGO_COLOUR), (0, 0, 0), 0.0, EGO, Role.EGO,
            collision=CollisionBox((m.length / 2, m.width / 2, (z1 - z0) / 2),
                                   (0, 0, (z0 + z1) / 2)))
    t = lot.slot(spec.target_slot)
    sx, sy, sz = (float(v) for v in get_weather(spec.weather).sun_direction)
    return SceneDrawing(tuple(out.bodies), (sx, sy, sz), (t.x, t.y, t.length / 2, t.width / 2),
                        m.length, int(getattr(spec, "seed", 0)), tuple(out.markings))
