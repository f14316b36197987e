"""The two worlds keep the :class:`scenarios.core.types.World` contract: checked by mypy.

Nothing here runs (the functions are never called, and importing this module costs
nothing): ``.ci/run`` type-checks it (``[tool.mypy]`` in pyproject.toml), so a world that
loses a method the runner or a driver uses, or changes one's signature, fails CI there
with the world and the missing member named.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from scenarios.core.types import World
    from scenarios.sim.kinematic import KinematicWorld
    from scenarios.sim.world import ParkingWorld


def pybullet_world(world: ParkingWorld) -> World:
    return world


def kinematic_world(world: KinematicWorld) -> World:
    return world
