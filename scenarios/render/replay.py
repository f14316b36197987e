"""A recorded route's sensors drawn again from its states alone: no world, no physics.

:class:`StateRenderer` draws the scene of a :class:`~scenarios.core.scene.SceneSpec` (its
bodies from :func:`scenarios.core.bodies.scene_drawing`, the very bodies the pybullet world
is made of) with the GL renderer: the four cameras' RGB, depth and classes, and the BEV
ground truth, at any ego pose and with the moving agents at their recorded poses. No
pybullet client is connected. What a route recorded is what this draws, to the bit
(tests/test_render_replay.py), so re-rendering at another camera set or profile needs no
world.

Example::

    r = StateRenderer(spec, CAMERAS)
    frames = r.render(EgoPose(x, y, yaw))            # {camera name: CameraFrame}
    bev = r.bev(EgoPose(x, y, yaw))
"""

from __future__ import annotations

import numpy as np

from scenarios.core.bodies import agent_body, scene_drawing
from scenarios.core.drawing import EgoPose, Moment, ego_pose
from scenarios.render.cameras import CAMERAS, CameraSpec
from scenarios.render.gl import GLScene
from scenarios.render.sensors import CameraFrame, bev_ground_truth


class StateRenderer:
    """The sensors of one scene at recorded states (GL only: it needs no world).

    ``agents``: the route's moving agents (:class:`scenarios.core.agents.Agent`, e.g.
    ``collector.dataset.rerender.replay_agents``); ``condition`` default: the spec's.
    """

    def __init__(self, spec, cameras: tuple[CameraSpec, ...] = CAMERAS, agents=(),
                 condition: str | None = None, sun_shadows: bool = True) -> None:
        self.spec, self.cameras, self.sun_shadows = spec, tuple(cameras), sun_shadows
        self.condition: str = condition or str(getattr(spec, "condition", "noon"))
        self.drawing = scene_drawing(spec)
        self.scene = GLScene(self.drawing)
        self.set_agents(agents)

    def set_agents(self, agents) -> None:
        """The moving agents drawn from now on, and the parked cars they replace hidden."""
        self.agents = tuple(agents)
        self._agent_bodies = tuple(agent_body(a) for a in self.agents)
        replaced = {f"car {a.replaces}" for a in self.agents if a.replaces}
        self._hidden = frozenset(b.key for b in self.drawing.bodies if b.obstacle in replaced)

    def moment(self, pose, agent_poses=None) -> Moment:
        """The moment of the ego at ``pose`` with the agents at ``agent_poses`` ((N, 4) x, y,
        yaw, visible: a route file's ``agents`` row)."""
        poses = np.zeros((0, 4)) if agent_poses is None else np.asarray(agent_poses, float)
        return Moment(pose if isinstance(pose, EgoPose) else ego_pose(pose), self.condition,
                      self._agent_bodies, poses.reshape(-1, 4), self._hidden)

    def render(self, pose, agent_poses=None, rgb_only: bool = False
               ) -> dict[str, CameraFrame]:
        """Every camera's frame at ``pose``, drawn in one pass."""
        frames = self.scene.render_cameras(self.cameras, self.moment(pose, agent_poses),
                                           self.sun_shadows, rgb_only=rgb_only)
        return {c.name: CameraFrame(*f) for c, f in zip(self.cameras, frames)}

    def bev(self, pose, agent_poses=None, block: int = 1) -> np.ndarray:
        """The BEV ground truth at ``pose`` (:func:`scenarios.render.sensors.bev_ground_truth`)."""
        poses = None if agent_poses is None else np.asarray(agent_poses, float)
        return bev_ground_truth(self.spec, pose, agents=self.agents, agent_poses=poses,
                                block=block)

    def close(self) -> None:
        self.scene.release()

    def __enter__(self) -> "StateRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
