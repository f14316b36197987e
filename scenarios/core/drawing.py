"""What a renderer is handed: one typed description of the scene, and one of a moment in it.

The world builds them (:mod:`scenarios.core.bodies` makes the bodies of a scene spec, the
pybullet world is made of those very bodies) and a renderer reads them and nothing else
(:mod:`scenarios.render.gl`): it never sees a world. So a recorded route renders again from
its states alone, with no physics running (:mod:`scenarios.render.replay`).

- :class:`SceneDrawing`: what does not move within a world: its bodies (each of typed
  shapes, a base pose, a semantic class and a role), the weather's sun, the target slot's
  box, the scene's seed (lens drops) and the ego's length (its lights).
- :class:`Moment`: one render's state: the ego's pose, the moving agents (their shapes and
  their poses at the moment's time), the parked cars they replace, the light condition and
  whether the streetlights' geometry shadows are shown.

Units: metres and radians, world frame (docs/world.md); colours RGBA in [0, 1].
"""

from __future__ import annotations

from typing import Any

import enum
from dataclasses import dataclass, field

import numpy as np

# Semantic classes of the camera segmentation (docs/world.md): the id is the index.
CLASS_NAMES = ("sky", "ground", "road", "marking", "vehicle", "ego", "static", "target_slot",
               "pedestrian")
SKY, GROUND, ROAD, MARKING, VEHICLE, EGO, STATIC, TARGET_SLOT, PEDESTRIAN = range(9)
# m: a point below this is on the ground (paint, shadows): inside the target slot it is
# target_slot on every renderer (the GL shaders and pybullet's label maps)
GROUND_Z = 0.03

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # x, y, z, w
RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in its body's frame, turned by ``orn``."""

    half: Vec3  # m, half extents
    rgba: RGBA
    pos: Vec3 = (0.0, 0.0, 0.0)  # m, centre in the body frame
    orn: Quat = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along its frame's z axis, centred at ``pos``, turned by ``orn``."""

    radius: float  # m
    length: float  # m
    rgba: RGBA
    pos: Vec3 = (0.0, 0.0, 0.0)
    orn: Quat = (0.0, 0.0, 0.0, 1.0)


Shape = Box | Cylinder


class Role(enum.Enum):
    """What a body is to a renderer (how it is drawn and whether it casts a sun shadow)."""

    GROUND = "ground"  # grass, asphalt, road: drawn last, receives shadows
    PAINT = "paint"  # lines and dashes a few mm above the ground
    SHADOW = "shadow"  # a streetlight's geometry shadow (weather.shadow_boxes)
    OBSTACLE = "obstacle"  # a parked car or a kerb: casts map shadows
    POLE = "pole"  # a streetlight: its shadow is the geometry box (under noon's sun)
    EGO = "ego"  # the ego car, drawn at the moment's pose (shapes in its body frame)


@dataclass(frozen=True)
class CollisionBox:
    half: Vec3  # m
    pos: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Body:
    """One body of the scene: ``key`` is its number in the scene (the pybullet body id of
    the world made of it); ``obstacle`` the scene's obstacle it is (``"car 2-5"``), if any."""

    key: int
    shapes: tuple[Shape, ...]
    pos: Vec3  # m, base position
    yaw: float  # rad
    cls: int  # a class of CLASS_NAMES
    role: Role
    obstacle: str = ""
    collision: CollisionBox | None = None


@dataclass(frozen=True)
class AgentBody:
    """A moving agent's shapes in its body frame (z up from the ground) and its class."""

    name: str
    shapes: tuple[Shape, ...]
    cls: int


@dataclass(frozen=True)
class SceneDrawing:
    bodies: tuple[Body, ...]
    sun: Vec3  # unit vector towards the weather's sun
    target: tuple[float, float, float, float]  # the target slot: x, y, half length, half width
    ego_length: float  # m, where the ego's head- and reversing lights sit
    seed: int = 0  # the scene's seed: the lens drops' pattern
    markings: tuple[tuple[float, float, float, float, float], ...] = ()  # x, y, yaw, hl, hw


@dataclass(frozen=True)
class EgoPose:
    x: float
    y: float
    yaw: float


@dataclass(frozen=True, eq=False)
class Moment:
    """One render's state. ``agent_poses`` (N, 4): x, y, yaw, visible of ``agents`` at the
    moment's time; ``hidden``: the keys of the parked cars the agents replace."""

    ego: EgoPose
    condition: str = "noon"
    agents: tuple[AgentBody, ...] = ()
    agent_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    hidden: frozenset[int] = frozenset()
    shadows_visible: bool = True


def ego_pose(pose: Any) -> EgoPose:
    """Any pose with x, y, yaw (a VehicleState, a Pose2D) as the ego's pose of a moment."""
    return EgoPose(float(pose.x), float(pose.y), float(pose.yaw))
