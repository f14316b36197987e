"""The pybullet parking world: the lot, one scene's parked cars, shadows, and the ego car.

The ego moves by :func:`scenarios.core.vehicle.step` (30 Hz); pybullet holds the geometry,
answers collision queries (which object was hit) and renders the cameras
(:mod:`scenarios.render.sensors`). Each world owns its own pybullet client, so several worlds
can live in one process.

Example::

    from scenarios import ParkingWorld, generate_scene
    from scenarios.core import lot
    world = ParkingWorld(generate_scene(seed=3, target_slot="2-4"))
    world.reset(lot.start_pose("2-4", -8.0))
    result = world.step(throttle=0.3)
"""

from __future__ import annotations

import contextlib
import math
import os
import sys

import numpy as np

from scenarios.core import lot
from scenarios.core.agents import GONE_Z, GRID_S, poses_at
from scenarios.tools.cliutil import RENDERERS  # the one list of renderers
from scenarios.core.types import Collision, StepResult  # the step type both worlds return
from scenarios.core.bodies import (EGO_COLLISION_Z, SHADOW_FACTOR, SHADOW_Z,  # noqa: F401
                                   agent_body, scene_drawing)
from scenarios.core.drawing import (CLASS_NAMES, EGO, GROUND, MARKING, PEDESTRIAN,  # noqa: F401
                                    ROAD, SKY, STATIC, TARGET_SLOT, VEHICLE, AgentBody, Body,
                                    Box, Moment, Role, SceneDrawing, ego_pose)
from scenarios.core.scene import EGO_MODEL, Obstacle, SceneSpec, obstacles
from scenarios.core.vehicle import VehicleParams, VehicleState, step as vehicle_step
from scenarios.core.weather import shadow_boxes, weather as get_weather
from scenarios.sim.console import quiet_stdout, warn_once

_quiet_stdout = quiet_stdout

# Renderers: auto (GL cameras where a context can be made, else pybullet's), gl (moderngl
# cameras, required), egl / tiny (pybullet's EGL plugin or TinyRenderer for everything).
MAX_SHAPES = 16  # pybullet's limit of shapes in one visual shape array (more crashes it)


class _RendererChoice:
    """Process-wide memory of whether EGL loaded (tried once)."""

    egl_ok: bool | None = None


def _connect(renderer: str):
    with _quiet_stdout():
        return _connect_loud(renderer)


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT/SIGTERM while a C object is built; they are delivered right after."""
    import signal

    held = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    except (AttributeError, OSError, ValueError):  # no pthread_sigmask here: nothing to hold
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _pygame_window_open() -> bool:
    """True when this process shows a pygame window (the EGL probe must then open one too)."""
    pg = sys.modules.get("pygame")
    try:
        return pg is not None and pg.display.get_init() and pg.display.get_surface() is not None
    except Exception:  # noqa: BLE001 - a half-initialised pygame: treat as no window
        return False


def _connect_loud(renderer: str):
    import pybullet as p
    import pybullet_utils.bullet_client as bc

    from scenarios.sim.glprobe import probe_egl

    # A signal mid-construction would leave a half-built client whose __del__ prints.
    with _signals_held():
        client = bc.BulletClient(connection_mode=p.DIRECT)
    use_egl = False
    reason = ""
    if renderer in ("auto", "egl"):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
        # The plugin fails only at its first render, with exit() from C: ask a child first.
        ok, reason = probe_egl(window=_pygame_window_open())
        if ok and _RendererChoice.egl_ok is not False:
            try:
                import pkgutil

                loader = pkgutil.get_loader("eglRenderer")
                plugin = (client.loadPlugin(loader.get_filename(), "_eglRendererPlugin")
                          if loader else -1)
                use_egl = plugin >= 0
                client._egl_plugin = plugin
            except Exception:  # noqa: BLE001 - any failure means: no EGL here
                use_egl = False
            _RendererChoice.egl_ok = use_egl
            reason = "" if use_egl else "pybullet's eglRenderer plugin did not load"
    if renderer == "egl" and not use_egl:
        client.disconnect()
        raise RuntimeError(f"the EGL renderer was requested but cannot render here ({reason}); "
                           "install libegl1 libgl1-mesa-dri, or use --renderer tiny")
    if renderer == "auto" and not use_egl:
        warn_once("egl", f"pybullet EGL renderer unavailable ({reason}); falling back to "
                  "TinyRenderer (slower; apt-get install libegl1 libgl1-mesa-dri)",
                  stacklevel=4)
    return client, use_egl


class ParkingWorld:
    """One scene in its own pybullet client."""

    def __init__(self, spec: SceneSpec, params: VehicleParams | None = None,
                 renderer: str = "auto") -> None:
        if renderer not in RENDERERS:
            raise ValueError("renderer must be 'auto', 'gl', 'egl' or 'tiny'")
        self.spec = spec
        self.params = params or VehicleParams()
        self.weather = get_weather(spec.weather)
        # How the GL cameras light the scene (scenarios.core.conditions); pybullet's renderers
        # draw noon whatever it says (one warning, scenarios.render.sensors).
        self.condition = getattr(spec, "condition", "noon")
        # 'gl' draws the cameras with moderngl (scenarios.render.gl) and keeps pybullet's EGL
        # plugin for the other views; 'auto' is 'gl' where a GL context can be made.
        self.client, self.use_egl = _connect("auto" if renderer == "gl" else renderer)
        self._plugin = getattr(self.client, '_egl_plugin', -1)
        # The plugin's EGL context, current now: put back where another world's close left
        # none current, before this plugin's GL calls (scenarios.sim.eglcontext)
        self.egl_handles = None
        if self.use_egl:
            from scenarios.sim.eglcontext import egl_handles

            self.egl_handles = egl_handles()
        self.body_class: dict[int, int] = {}
        self.marking_boxes: list[tuple[float, float, float, float, float]] = []
        self.ego_model = EGO_MODEL
        self.body_obstacle: dict[int, Obstacle] = {}
        self.shadow_bodies: list[int] = []
        # What a renderer draws (scenarios.core.drawing): the bodies pybullet's are made of
        self.drawing: SceneDrawing = scene_drawing(spec)
        self.shadows_visible = True
        self.camera_renderer = "egl" if self.use_egl else "tiny"  # set by CameraRig
        self.renderer = renderer
        self._kept: dict = {}  # keep(): what renders this world, released on close
        # Moving agents of the current task (set_agents): their bodies, their shapes for a
        # renderer, and the parked car's body one of them replaces (hidden)
        self.agents: tuple = ()
        self.agent_bodies: list[int] = []
        self.agent_drawings: tuple[AgentBody, ...] = ()
        self.hidden_bodies: frozenset[int] = frozenset()
        self._agents_synced_at: float | None = None
        self._build()
        if self.use_egl:
            # The OpenGL path lights from a point: put it far along the sun direction so the
            # light is effectively directional (no brightness gradient across the lot).
            centre = np.array([(lot.LOT_X_MIN + lot.LOT_X_MAX) / 2,
                               (lot.LOT_Y_MIN + lot.LOT_Y_MAX) / 2, 0.0])
            light = centre + self.weather.sun_direction * 1.0e4
            self.client.configureDebugVisualizer(lightPosition=light.tolist())
            self.client.configureDebugVisualizer(self.client.COV_ENABLE_SHADOWS, 0)
        self.state = VehicleState()
        self.time = 0.0
        self._sync_ego()

    # ----------------------------------------------------------------- building
    def _make_body(self, body: Body) -> int:
        """The pybullet body of one body of the scene drawing (its id is the body's key)."""
        pb = self.client
        if len(body.shapes) > MAX_SHAPES:
            raise ValueError(f"at most {MAX_SHAPES} shapes per body (got {len(body.shapes)})")
        kw = self._shape_arrays(body.shapes)
        if len(body.shapes) == 1 and kw["shapeTypes"][0] == pb.GEOM_BOX:
            # single boxes (ground, paint, shadows) are matte: no specular glare on EGL
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=kw["halfExtents"][0],
                                       rgbaColor=kw["rgbaColors"][0], specularColor=[0, 0, 0],
                                       visualFramePosition=kw["visualFramePositions"][0],
                                       visualFrameOrientation=kw["visualFrameOrientations"][0])
        else:
            vis = pb.createVisualShapeArray(**kw)
        col = -1
        if body.collision is not None:
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(body.collision.half),
                                          collisionFramePosition=list(body.collision.pos))
        made = pb.createMultiBody(0, col, vis, list(body.pos),
                                  pb.getQuaternionFromEuler([0, 0, body.yaw]))
        if made != body.key:
            raise RuntimeError(f"pybullet numbered body {body.key} as {made}: a world's client "
                               "must be fresh")
        self.body_class[made] = body.cls
        return made

    def _shape_arrays(self, shapes) -> dict:
        """pybullet's createVisualShapeArray arguments for ``shapes``."""
        pb = self.client
        kw: dict = {k: [] for k in ("shapeTypes", "halfExtents", "radii", "lengths",
                                     "rgbaColors", "visualFramePositions",
                                     "visualFrameOrientations")}
        for s in shapes:
            box = isinstance(s, Box)
            kw["shapeTypes"].append(pb.GEOM_BOX if box else pb.GEOM_CYLINDER)
            kw["halfExtents"].append(list(s.half) if box else [0.1, 0.1, 0.1])
            kw["radii"].append(0.1 if box else s.radius)
            kw["lengths"].append(0.1 if box else s.length)
            kw["rgbaColors"].append(list(s.rgba))
            kw["visualFramePositions"].append(list(s.pos))
            kw["visualFrameOrientations"].append(list(s.orn))
        return kw

    def _build(self) -> None:
        pb = self.client
        pb.setGravity(0, 0, 0)
        by_name = {ob.name: ob for ob in obstacles(self.spec)}
        for body in self.drawing.bodies:
            made = self._make_body(body)
            if body.role is Role.SHADOW:
                self.shadow_bodies.append(made)
            elif body.obstacle:
                self.body_obstacle[made] = by_name[body.obstacle]
            elif body.role is Role.EGO:
                self.ego = made
        self.marking_boxes = list(self.drawing.markings)
        self._obstacle_bodies = np.array(list(self.body_obstacle), dtype=int)
        self._obstacle_xy = np.array([[o.x, o.y] for o in self.body_obstacle.values()])
        self._obstacle_radius = np.array([math.hypot(o.half_length, o.half_width)
                                          for o in self.body_obstacle.values()])
        m = EGO_MODEL
        self._ego_radius = math.hypot(m.length / 2, m.width / 2)
        self._near_index = np.arange(len(self._obstacle_bodies))
        self._agent_radius = np.zeros(0)

    # ----------------------------------------------------------------- driving
    def _sync_ego(self) -> None:
        s = self.state
        self.client.resetBasePositionAndOrientation(
            self.ego, [s.x, s.y, 0.0], self.client.getQuaternionFromEuler([0, 0, s.yaw]))

    def reset(self, pose: lot.Pose2D) -> VehicleState:
        self.state = VehicleState(x=pose.x, y=pose.y, yaw=pose.yaw)
        self.time = 0.0
        self._sync_ego()
        return self.state

    def set_agents(self, agents) -> None:
        """The moving agents of the task about to be driven (``scenarios.core.agents.for_task``):
        the last task's bodies go, each agent gets a body with a collision box, and the
        parked car an agent replaces (the leaving car) is hidden until the next call."""
        pb = self.client
        self._own_egl()
        for body in self.agent_bodies:
            pb.removeBody(body)
            self.body_class.pop(body, None)
        for body in self.hidden_bodies:  # the replaced parked cars come back
            ob = self.body_obstacle[body]
            pb.resetBasePositionAndOrientation(body, [ob.x, ob.y, 0.0],
                                               pb.getQuaternionFromEuler([0, 0, ob.yaw]))
        self.agents, self.agent_bodies = tuple(agents), []
        self.agent_drawings = tuple(agent_body(a) for a in self.agents)
        hidden = set()
        for a, drawn in zip(self.agents, self.agent_drawings):
            vis = pb.createVisualShapeArray(**self._shape_arrays(drawn.shapes))
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[a.half_length, a.half_width,
                                                                    a.height / 2],
                                          collisionFramePosition=[0, 0, a.height / 2])
            body = pb.createMultiBody(0, col, vis, [0, 0, GONE_Z])
            self.body_class[body] = drawn.cls
            self.agent_bodies.append(body)
            for b, ob in self.body_obstacle.items():
                if a.replaces and ob.name == f"car {a.replaces}":
                    hidden.add(b)
                    pb.resetBasePositionAndOrientation(b, [ob.x, ob.y, GONE_Z], [0, 0, 0, 1])
        self.hidden_bodies = frozenset(hidden)
        keep = [i for i, b in enumerate(self.body_obstacle) if b not in hidden]
        self._near_index = np.array(keep, dtype=int)
        self._agents_synced_at = None
        self._agent_radius = np.array([math.hypot(a.half_length, a.half_width)
                                       for a in self.agents])
        # every track as plain rows, and how near (squared) an agent's grid pose must be for
        # a contact test: both radii, a grid step at 3 m/s and a margin
        self._agent_rows = [[tuple(r) for r in a.track.tolist()] for a in self.agents]
        self._agent_reach2 = ((self._agent_radius + self._ego_radius + 0.5) ** 2).tolist()

    def _own_egl(self) -> None:
        """Before pybullet's plugin makes GL calls: its context current where none is."""
        if self.egl_handles is not None:
            from scenarios.sim.eglcontext import make_current_if_none

            make_current_if_none(self.egl_handles)

    def agent_poses(self, t: float | None = None) -> np.ndarray:
        """(N, 4) [x, y, yaw, visible] of the agents at ``t`` (default: now)."""
        return poses_at(self.agents, self.time if t is None else t)

    def sync_agents(self) -> None:
        """Move the agents' pybullet bodies to their poses now (before pybullet renders;
        collisions move only the agents near the ego)."""
        if not self.agents or self._agents_synced_at == self.time:
            return
        for body, (x, y, yaw, vis) in zip(self.agent_bodies, self.agent_poses()):
            self._place_agent(body, x, y, yaw, vis)
        self._agents_synced_at = self.time

    def _place_agent(self, body: int, x: float, y: float, yaw: float, visible) -> None:
        pb = self.client
        pb.resetBasePositionAndOrientation(body, [x, y, 0.0 if visible else GONE_Z],
                                           pb.getQuaternionFromEuler([0, 0, yaw]))

    def set_condition(self, name: str) -> None:
        """Light and sky of the cameras from now on (scenarios.core.conditions); RGB only."""
        from scenarios.core.conditions import check

        self.condition = check(name)

    def set_shadows_visible(self, visible: bool) -> None:
        """Show or hide the sun shadows (hidden = moved below the ground), for comparisons."""
        self.shadows_visible = bool(visible)
        for body, (x, y, yaw, _, _) in zip(self.shadow_bodies, shadow_boxes(self.weather)):
            self.client.resetBasePositionAndOrientation(
                body, [x, y, SHADOW_Z if visible else -1.0],
                self.client.getQuaternionFromEuler([0, 0, yaw]))

    def moment(self, pose=None) -> Moment:
        """What a renderer draws now (scenarios.core.drawing): the ego at ``pose`` (default:
        its state), the agents at the world's time, the condition, the shadows shown."""
        return Moment(ego_pose(self.state if pose is None else pose), self.condition,
                      self.agent_drawings, self.agent_poses(), self.hidden_bodies,
                      self.shadows_visible)

    def keep(self, name: str, make):
        """The object ``make()`` built on the first call with ``name`` (a renderer's scene
        of this world), kept until :meth:`close`, which calls its ``release()``."""
        if name not in self._kept:
            self._kept[name] = make()
        return self._kept[name]

    def set_state(self, state: VehicleState) -> None:
        """Place the ego at a recorded state (re-rendering, tests)."""
        self.state = state
        self._sync_ego()

    def step(self, command=None, *, throttle: float = 0.0, brake: float = 0.0,
             steer: float = 0.0, reverse: bool = False, hand_brake: bool = False) -> StepResult:
        """One 30 Hz physics tick under a command (any object with the Command fields)."""
        if command is not None:
            throttle, brake, steer = command.throttle, command.brake, command.steer
            reverse, hand_brake = command.reverse, command.hand_brake
        self.state = vehicle_step(self.params, self.state, throttle, brake, steer, reverse,
                                  hand_brake)
        self.time += self.params.dt
        self._sync_ego()
        return StepResult(self.state, self.collisions(), self.in_lot())

    def collisions(self) -> tuple[Collision, ...]:
        """Obstacles the ego's box touches now (pybullet narrow phase on nearby bodies)."""
        s = self.state
        k = self._near_index
        d = np.hypot(self._obstacle_xy[k, 0] - s.x, self._obstacle_xy[k, 1] - s.y)
        near = self._obstacle_bodies[k[d <= self._obstacle_radius[k] + self._ego_radius + 0.05]]
        hits = []
        for body in near:
            if self.client.getClosestPoints(self.ego, int(body), 0.0):
                ob = self.body_obstacle[int(body)]
                hits.append(Collision(ob.kind, ob.name))
        if self.agents:
            hits += self._agent_collisions(s)
        return tuple(hits)

    def _agent_collisions(self, s) -> list[Collision]:
        """The agents the ego touches now. A plain-Python distance test on the tracks'
        grid rows finds the agents within reach (the margin covers a grid step's motion);
        only those are placed and tested by pybullet (numpy on six rows costs more)."""
        u = self.time / GRID_S + 1e-9
        hits = []
        for k, rows in enumerate(self._agent_rows):
            i = min(int(u), len(rows) - 1)
            x, y, _, vis = rows[i]
            if vis < 0.5 or (x - s.x) ** 2 + (y - s.y) ** 2 > self._agent_reach2[k]:
                continue
            j = min(i + 1, len(rows) - 1)
            f = min(u - i, 1.0)
            (x0, y0, a0, _), (x1, y1, a1, v1) = rows[i], rows[j]
            if v1 < 0.5:
                continue
            body = self.agent_bodies[k]
            self._place_agent(body, x0 + (x1 - x0) * f, y0 + (y1 - y0) * f,
                              a0 + (a1 - a0) * f, True)
            self._agents_synced_at = None
            if self.client.getClosestPoints(self.ego, body, 0.0):
                a = self.agents[k]
                hits.append(Collision(a.kind, a.name, moving=True))
        return hits

    def in_lot(self) -> bool:
        return lot.in_lot(self.state.x, self.state.y)

    def view_matrix(self, eye, target, up) -> list[float]:
        """pybullet's view matrix of a camera at ``eye`` looking at ``target`` (world frame)."""
        return self.client.computeViewMatrix(eye, target, up)

    @staticmethod
    def projection_matrix(vfov_deg: float, aspect: float, near: float, far: float) -> list[float]:
        """pybullet's perspective projection matrix (vertical field of view in degrees)."""
        import pybullet as p

        return p.computeProjectionMatrixFOV(vfov_deg, aspect, near, far)

    def camera_image(self, width: int, height: int, view, proj,
                     light_direction=None) -> tuple[np.ndarray, np.ndarray]:
        """One pybullet render (EGL when loaded, else the Tiny renderer), no shadows, no
        segmentation mask: RGBA (H, W, 4) uint8 and the z-buffer (H, W) float32 in [0, 1].

        ``light_direction`` defaults to the weather's sun direction.
        """
        pb = self.client
        self._own_egl()
        self.sync_agents()
        if light_direction is None:
            light_direction = self.weather.sun_direction.tolist()
        renderer = pb.ER_BULLET_HARDWARE_OPENGL if self.use_egl else pb.ER_TINY_RENDERER
        _, _, rgba, zbuf, _ = pb.getCameraImage(
            width, height, view, proj, renderer=renderer, lightDirection=light_direction,
            shadow=0, flags=pb.ER_NO_SEGMENTATION_MASK)
        return (np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4),
                np.asarray(zbuf, dtype=np.float32).reshape(height, width))

    def ego_measurements(self) -> dict:
        """The recorded measurements of the ego now (world frame; accel in the ego frame)."""
        s = self.state
        return {
            "pose": np.array([s.x, s.y, 0.0, 0.0, 0.0, s.yaw]),
            "velocity": np.array([s.v * math.cos(s.yaw), s.v * math.sin(s.yaw), 0.0]),
            "speed_kmh": s.speed_kmh,
            "accel": np.array([s.accel, s.lateral_accel, 0.0]),
            "yaw_rate": s.yaw_rate,
        }

    def close(self) -> None:
        kept, self._kept = self._kept, {}
        for obj in kept.values():
            obj.release()
        try:
            with _quiet_stdout():
                self.client.disconnect()
        except Exception:  # noqa: BLE001 - already gone
            pass

    def __enter__(self) -> "ParkingWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
