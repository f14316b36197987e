"""One scene's meshes and shadow maps in the shared GL context, and its renders.

A :class:`GLScene` is built from a :class:`~scenarios.core.drawing.SceneDrawing` (its bodies
baked into one world-space buffer, the ego's and the casters' meshes) and draws a
:class:`~scenarios.core.drawing.Moment` of it: the ego at its pose, the moving agents at
theirs, under the moment's light condition. It never sees a world.

One render of a camera set draws every camera into its own rows of one framebuffer with
three colour attachments: the shaded RGB, the class id, and the planar depth (the optical
frame's z, metres, cleared to the far plane for the sky). Each body is a chunk of the
static buffer (first index, count, bounding sphere): a camera draws only the chunks in its
frustum, and a parked car a moving agent replaces is left out.
"""

from __future__ import annotations

import math

import numpy as np

from scenarios.core.conditions import condition
from scenarios.core.drawing import Moment, Role, SceneDrawing
from scenarios.render.cameras import CameraSpec, ego_to_world_matrix
from scenarios.render.gl import lights, shadowmaps
from scenarios.render.gl.context import create_context, current, programs
from scenarios.render.gl.matrices import IDENTITY, gl_projection, look_at, matrix_bytes
from scenarios.render.gl.meshes import body_mesh, indexed
from scenarios.render.gl.programs import DROPS, SHADOW, ProgramKey, scene_key

VERTEX_FORMAT = ("3f 3f 3f 2f", "in_pos", "in_nrm", "in_col", "in_mat")
CAMERA_CACHE = 64  # cameras' matrices kept (a window resized over and over: stay small)


def split_bodies(drawing: SceneDrawing) -> dict:
    """The drawing's bodies as meshes by role: 'ego' (body-frame vertices), 'objects',
    'paint', 'shadows', 'ground' as [(key, vertices)] (paint and ground in drawing order,
    highest first), 'casters' (the objects that cast map shadows) and 'poles'."""
    out: dict = {k: [] for k in ("objects", "paint", "shadows", "ground", "casters", "poles")}
    flat = []
    for b in drawing.bodies:
        if b.role is Role.EGO:
            out["ego"] = body_mesh(b.shapes, b.pos, b.yaw, b.cls, world_frame=False)
        elif b.role is Role.SHADOW:
            out["shadows"].append((b.key, body_mesh(b.shapes, b.pos, b.yaw, b.cls,
                                                    receives=False)))
        elif b.role in (Role.OBSTACLE, Role.POLE):
            out["objects"].append((b.key, body_mesh(b.shapes, b.pos, b.yaw, b.cls)))
            out["casters" if b.role is Role.OBSTACLE else "poles"].append(out["objects"][-1])
        else:
            flat.append((-b.pos[2], b.role, b.key, body_mesh(b.shapes, b.pos, b.yaw, b.cls)))
    for role, name in ((Role.PAINT, "paint"), (Role.GROUND, "ground")):
        out[name] = [(k, v) for _, r, k, v in sorted((t for t in flat if t[1] is role),
                                                      key=lambda t: t[0])]
    return out


class GLScene:
    """One scene's meshes and shadow maps in the shared GL context (``host``: the EGL
    context to put back where none was current, a pybullet world's plugin context)."""

    def __init__(self, drawing: SceneDrawing, host: tuple | None = None) -> None:
        self.drawing, self.host = drawing, host
        self.ctx = ctx = create_context()
        self.programs = programs()
        with current(host):
            self.shadow_prog = self.programs.get(SHADOW)
            self._buffers: list = []
            self._vaos: dict = {}
            parts = split_bodies(drawing)
            self._build_static(parts)
            self.ego_verts = parts["ego"]
            self._ego_data = self._upload(*indexed(self.ego_verts))
            self.static_casters = self._caster_vao([v for _, v in parts["casters"]])
            # (key, first index, count) of each caster: the static map is redrawn without
            # a hidden body's (the leaving car's parked twin)
            sizes = np.array([len(v) for _, v in parts["casters"]], dtype=np.int64)
            self._caster_ranges = list(zip([k for k, _ in parts["casters"]],
                                           np.r_[0, np.cumsum(sizes)[:-1]], sizes))
            # Under a condition with its own sun (dusk) the poles cast map shadows too: the
            # geometry shadow boxes belong to the weather's sun and are undone then.
            self.pole_casters = self._caster_vao([v for _, v in parts["poles"]])
            self.ego_caster = self._caster_vao([self.ego_verts])
            self._hidden: frozenset = frozenset()
            self._agents: tuple = ()
            self._agent_ranges: list[tuple[int, int, int]] = []  # (first, count, class)
            self._agent_data: tuple | None = None
            self._agent_vaos: dict = {}
            self._cond_maps: dict = {}
            self._drops: dict = {}
            self._lamps = None
            self._targets: dict = {}
            self._cam_mats: dict = {}
            self.sun = np.asarray(drawing.sun, dtype=np.float64)
            self.light_static = shadowmaps.static_light(self.sun)
            self.map_static, self.fbo_static = shadowmaps.depth_map(ctx, shadowmaps.SHADOW_MAP)
            self.map_ego, self.fbo_ego = shadowmaps.depth_map(ctx, shadowmaps.EGO_SHADOW_MAP)
            self._draw_static_map()
            self._ego_light_pose: tuple | None = None
            self.light_ego = np.eye(4)
        self.target = drawing.target

    def _build_static(self, parts: dict) -> None:
        """One buffer in drawing order (the obstacles, paint, shadows, ground: front to back,
        so the depth test rejects hidden ground fragments early; llvmpipe is fill-rate
        bound here), each body a chunk (first, count, centre, radius, is a shadow)."""
        chunk_parts = [(k, v, False) for k, v in parts["objects"] + parts["paint"]] + \
            [(k, v, True) for k, v in parts["shadows"]] + \
            [(k, v, False) for k, v in parts["ground"]]
        self.chunk_body = np.array([k for k, _, _ in chunk_parts], dtype=np.int64)
        chunks, verts, index, first, base = [], [], [], 0, 0
        for _, v, is_shadow in chunk_parts:
            lo, hi = v[:, :3].min(axis=0), v[:, :3].max(axis=0)
            c = (lo + hi) / 2
            u, i = indexed(v)
            verts.append(u)
            index.append(i + base)
            chunks.append((first, len(i), *c, float(np.linalg.norm(hi - lo) / 2),
                           float(is_shadow)))
            first += len(i)
            base += len(u)
        self.chunks = np.array(chunks, dtype=np.float64)
        self._static_data = self._upload(np.vstack(verts), np.concatenate(index))
        self.n_static_vertices, self.n_static_triangles = base, first // 3

    def _upload(self, verts: np.ndarray, index: np.ndarray) -> tuple:
        buf = self.ctx.buffer(np.ascontiguousarray(verts, dtype=np.float32).tobytes())
        ib = self.ctx.buffer(np.ascontiguousarray(index, dtype=np.uint32).tobytes())
        self._buffers += [buf, ib]
        return buf, ib

    def _caster_vao(self, meshes: list[np.ndarray]):
        """The shadow pass's vertex array of ``meshes`` (positions only); None if none."""
        if not meshes:
            return None
        buf, ib = self._upload(*indexed(np.vstack(meshes)))
        return self.ctx.vertex_array(self.shadow_prog, [(buf, "3f 32x", "in_pos")], ib, 4)

    def _use_program(self, key: ProgramKey) -> None:
        """Select the scene's program ``key`` and its vertex arrays (made on first use)."""
        if key not in self._vaos:
            prog = self.programs.get(key)
            self._vaos[key] = (prog, *(self.ctx.vertex_array(prog, [(buf, *VERTEX_FORMAT)],
                                                             ib, 4)
                                       for buf, ib in (self._static_data, self._ego_data)))
        self.prog, self.static, self.ego = self._vaos[key]
        self.agents_vao = self._agents_vao(key)

    # ------------------------------------------------------------- shadow maps
    def _sun_maps(self, cond) -> tuple:
        """(sun, world -> static map matrix, static map) under ``cond``: the weather's own
        for noon, else one made once per sun with the poles casting too."""
        if cond.is_default:
            return self.sun, self.light_static, self.map_static
        sun = cond.sun_direction(self.sun)
        key = tuple(np.round(sun, 9))
        if key not in self._cond_maps:
            M = shadowmaps.static_light(sun)
            tex, fbo = shadowmaps.depth_map(self.ctx, shadowmaps.SHADOW_MAP)

            def draw() -> None:
                self._render_casters()
                if self.pole_casters is not None:
                    self.pole_casters.render()

            shadowmaps.draw_map(self.ctx, self.shadow_prog, fbo, M, IDENTITY, draw)
            self._cond_maps[key] = (sun, M, tex, fbo)
        return self._cond_maps[key][:3]

    def _draw_static_map(self) -> None:
        """The noon sun's shadow map of the static casters (bound, cleared, drawn)."""
        shadowmaps.draw_map(self.ctx, self.shadow_prog, self.fbo_static, self.light_static,
                            IDENTITY, self._render_casters)

    def _render_casters(self) -> None:
        """The static casters into the bound shadow map, less the hidden bodies'."""
        if self.static_casters is None:
            return
        if not self._hidden:
            self.static_casters.render()  # noon's one draw call, as before agents
            return
        for body, first, count in self._caster_ranges:
            if body not in self._hidden:
                self.static_casters.render(first=int(first), vertices=int(count))

    def _update_ego_shadow(self, pose, sun=None) -> None:
        sun = self.sun if sun is None else sun
        key = (pose.x, pose.y, pose.yaw, *map(float, sun))
        if key == self._ego_light_pose:
            return
        self.light_ego = shadowmaps.ego_light(sun, pose.x, pose.y)
        shadowmaps.draw_map(self.ctx, self.shadow_prog, self.fbo_ego, self.light_ego,
                            matrix_bytes(self._ego_model(pose)), self.ego_caster.render)
        self._ego_light_pose = key

    # ------------------------------------------------------------- moving agents
    def _sync_agents(self, moment: Moment) -> None:
        """Follow the moment's agents: their meshes (body frame, one buffer) are made again
        when they change; when the hidden parked cars change, the sun's shadow maps are
        redrawn without them. Call inside the context."""
        if moment.agents is not self._agents and moment.agents != self._agents:
            for vao in self._agent_vaos.values():
                vao.release()
            for b in self._agent_data or ():
                self._buffers.remove(b)
                b.release()
            self._agent_vaos, self._agent_ranges, self._agent_data = {}, [], None
            if moment.agents:
                verts, index, first, base = [], [], 0, 0
                for a in moment.agents:
                    u, i = indexed(body_mesh(a.shapes, (0.0, 0.0, 0.0), 0.0, a.cls,
                                             world_frame=False))
                    verts.append(u)
                    index.append(i + base)
                    self._agent_ranges.append((first, len(i), int(a.cls)))
                    first += len(i)
                    base += len(u)
                self._agent_data = self._upload(np.vstack(verts), np.concatenate(index))
        self._agents = moment.agents
        hidden = frozenset(int(b) for b in moment.hidden)
        if hidden != self._hidden:
            self._hidden = hidden
            self._draw_static_map()
            for _, _, tex, fbo in self._cond_maps.values():
                fbo.release()
                tex.release()
            self._cond_maps = {}

    def _agents_vao(self, key: ProgramKey):
        """The agents' vertex array for the program ``key`` (None without agents)."""
        if self._agent_data is None:
            return None
        if key not in self._agent_vaos:
            buf, ib = self._agent_data
            self._agent_vaos[key] = self.ctx.vertex_array(
                self.programs.get(key), [(buf, *VERTEX_FORMAT)], ib, 4)
        return self._agent_vaos[key]

    def _frame_models(self, moment: Moment) -> tuple:
        """(the ego's model matrix, [(first, count, model matrix)] of the visible agents) as
        uniform bytes: the same for every camera of a render, made once."""
        ego = matrix_bytes(self._ego_model(moment.ego))
        agents = []
        if self._agent_ranges:
            for (first, count, _), (x, y, yaw, vis) in zip(self._agent_ranges,
                                                         moment.agent_poses):
                if vis > 0.5:
                    agents.append((first, count, matrix_bytes(ego_to_world_matrix(x, y, yaw))))
        return ego, agents

    def _ego_model(self, pose) -> np.ndarray:
        return ego_to_world_matrix(pose.x, pose.y, pose.yaw)

    # ------------------------------------------------------------- drawing
    def _camera_matrices(self, cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        """(T_ego_from_camera, clip matrix) of ``cam``, made once per camera."""
        mats = self._cam_mats.get(cam)
        if mats is None:
            mats = (cam.extrinsics(), gl_projection(cam.intrinsics(), cam.width, cam.height,
                                                    cam.near, cam.far))
            for m in mats:
                m.flags.writeable = False
            if len(self._cam_mats) >= CAMERA_CACHE:
                self._cam_mats.clear()
            self._cam_mats[cam] = mats
        return mats

    def _draw(self, view: np.ndarray, proj: np.ndarray, moment: Moment, models,
              hide=()) -> None:
        """One camera's draws; ``models``: :meth:`_frame_models` of the moment; ``hide``:
        bodies not drawn."""
        ego_model, agent_models = models
        prog = self.prog
        clip = proj @ view
        prog["view_proj"].write(matrix_bytes(clip))
        prog["view"].write(matrix_bytes(view))
        if "eye" in prog:
            prog["eye"].value = tuple(float(v) for v in np.linalg.inv(view)[:3, 3])
        prog["model"].write(ego_model)
        self.ego.render()
        if self.agents_vao is not None:
            for first, count, model in agent_models:
                prog["model"].write(model)
                self.agents_vao.render(first=first, vertices=count)
        prog["model"].write(IDENTITY)
        for first, count in self._visible_ranges(clip, moment.shadows_visible, hide):
            self.static.render(first=first, vertices=count)

    def _visible_ranges(self, clip: np.ndarray, shadows_visible: bool = True, hide=()
                        ) -> list[tuple[int, int]]:
        """Contiguous vertex ranges of the chunks whose bounding spheres meet the frustum."""
        ch = self.chunks
        planes = np.stack([clip[3] + clip[0], clip[3] - clip[0], clip[3] + clip[1],
                           clip[3] - clip[1], clip[3] + clip[2], clip[3] - clip[2]])
        norms = np.linalg.norm(planes[:, :3], axis=1)
        dist = ch[:, 2:5] @ planes[:, :3].T + planes[:, 3]
        visible = (dist >= -ch[:, 5:6] * norms).all(axis=1)
        if not shadows_visible:
            visible &= ch[:, 6] < 0.5
        if self._hidden or hide:  # the parked car an agent replaces; the render's own
            visible &= ~np.isin(self.chunk_body, list(self._hidden | set(hide)))
        idx = np.flatnonzero(visible)
        if len(idx) == 0:
            return []
        firsts, counts = ch[idx, 0].astype(np.int64), ch[idx, 1].astype(np.int64)
        breaks = np.flatnonzero(firsts[1:] != firsts[:-1] + counts[:-1]) + 1
        starts = np.r_[0, breaks]
        ends = np.r_[breaks, len(idx)]
        return [(int(firsts[a]), int(firsts[b - 1] + counts[b - 1] - firsts[a]))
                for a, b in zip(starts, ends)]

    def _frame_uniforms(self, shadows_on: bool, cond, pose) -> None:
        """Every per-frame uniform of the scene's program under ``cond``."""
        noon = cond.is_default
        sun, light_static, map_static = (self.sun, self.light_static, self.map_static)
        if not noon:  # the sun's map is made (once) before the frame's target is bound
            sun, light_static, map_static = self._sun_maps(cond) if shadows_on else \
                (cond.sun_direction(self.sun), self.light_static, self.map_static)
        self._use_program(scene_key(shadows_on, cond))
        ex, ey = self._ego_light_pose[:2] if self._ego_light_pose else (0.0, 0.0)
        values = {"sun": tuple(float(v) for v in sun),
                  "ego_xyr": shadowmaps.ego_reach(sun, ex, ey, not noon and shadows_on),
                  "target": tuple(float(v) for v in self.target), "ambient": cond.ambient,
                  "diffuse": cond.diffuse, "shadow_static": 0, "shadow_ego": 1}
        if not noon:
            values.update(lights.condition_uniforms(cond))
            if cond.lamps > 0:
                self._lamp_map().use(location=lights.LAMP_UNIT)
                values.update(lights.lamp_uniforms(cond))
        for name, value in values.items():
            if name in self.prog:
                self.prog[name].value = value
        for name, M in (("light_static", light_static), ("light_ego", self.light_ego)):
            if name in self.prog:
                self.prog[name].write(matrix_bytes(M))
        if not noon:
            for name, rows in zip(("light_pos", "light_dir", "light_rgb"),
                                  lights.beams(cond, pose, self.drawing.ego_length)):
                if name in self.prog:
                    self.prog[name].write(rows.tobytes())
        map_static.use(location=0)
        self.map_ego.use(location=1)

    def _lamp_map(self):
        if self._lamps is None:
            self._lamps = lights.lamp_map(self.ctx)
        return self._lamps

    def _composite_drops(self, cameras, cond, width: int, height: int) -> None:
        """Blend the seeded lens drops over the colour attachment, drawn only over the tiles
        that hold a drop; depth and classes are not touched."""
        key = (cond.name, tuple((c.width, c.height) for c in cameras), width)
        if key not in self._drops:
            rgba = lights.drops_rgba(self.drawing.seed, cameras, cond, width, height)
            t = self.ctx.texture((width, height), 4, np.ascontiguousarray(rgba).tobytes())
            t.repeat_x = t.repeat_y = False
            prog = self.programs.get(DROPS)
            buf = self.ctx.buffer(lights.drop_tiles(rgba).tobytes())
            self._buffers.append(buf)
            self._drops[key] = (t, self.ctx.vertex_array(prog, [(buf, "2f", "in_pos")]), prog)
        tex, vao, prog = self._drops[key]
        _, f_rgb, _, _ = self._targets[(width, height)]
        f_rgb.use()
        f_rgb.viewport = (0, 0, width, height)
        ctx = self.ctx
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA
        tex.use(location=2)
        prog["drops"].value = 2
        vao.render()
        ctx.disable(ctx.BLEND)
        ctx.enable(ctx.DEPTH_TEST)

    # ------------------------------------------------------------- public
    def _begin(self, moment: Moment, shadows_on: bool):
        """The moment's condition, its agents followed, its sun's maps made: the part of a
        render before its target is bound. Returns (condition, shadows drawn)."""
        cond = condition(moment.condition)
        shadows_on = shadows_on and cond.shadows
        self._sync_agents(moment)
        if shadows_on:
            self._update_ego_shadow(moment.ego, None if cond.is_default
                                    else cond.sun_direction(self.sun))
            self._sun_maps(cond)
        return cond, shadows_on

    def render_cameras(self, cameras: tuple[CameraSpec, ...], moment: Moment,
                       shadows: bool = True, rgb_only: bool = False, lens: bool = True,
                       hide=()) -> list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]:
        """(rgb, depth, classes) of every camera on the ego at the moment, drawn in one pass.

        ``rgb_only``: draw into the colour attachment alone (no class or depth target to
        clear, write or read back); depth and classes are then None. The RGB is the same.
        The moment's condition shades the RGB; under one without hard shadows ``shadows`` is
        ignored. ``lens`` False leaves out the lens drops (rain) for a view that is no
        camera lens (the window's chase view). ``hide``: bodies left out of this render's
        draws (not of the shadow maps): what stands between the window's chase camera and
        the car (collector/chase.py)."""
        width = max(c.width for c in cameras)
        height = sum(c.height for c in cameras)
        pose = moment.ego
        T_we = ego_to_world_matrix(pose.x, pose.y, pose.yaw)
        rgb = np.empty((height, width, 3), np.uint8)
        classes = None if rgb_only else np.empty((height, width), np.uint8)
        depth = None if rgb_only else np.empty((height, width), np.float32)
        with current(self.host):
            cond, shadows = self._begin(moment, shadows)
            fbo = self._clear(width, height, cameras[0].far, rgb_only, cond.sky_rgb)
            self._frame_uniforms(shadows, cond, pose)
            models = self._frame_models(moment)
            y = 0
            for cam in cameras:
                extrinsics, proj = self._camera_matrices(cam)
                view = np.linalg.inv(T_we @ extrinsics)
                fbo.viewport = (0, y, cam.width, cam.height)
                self._draw(view, proj, moment, models, hide)
                y += cam.height
            if cond.drops and lens:
                self._composite_drops(cameras, cond, width, height)
                fbo.use()
            fbo.viewport = (0, 0, width, height)
            fbo.read_into(rgb, components=3, attachment=0)
            if not rgb_only:
                fbo.read_into(classes, components=1, attachment=1)
                fbo.read_into(depth, components=1, attachment=2, dtype="f4")
        return _per_camera(cameras, width, (rgb, depth, classes))

    def _clear(self, width: int, height: int, far: float, rgb_only: bool, sky):
        """The (width, height) target, cleared: sky colour, class 0 (sky), depth ``far``.

        A framebuffer clear writes one value to every colour attachment, so each attachment
        is cleared through a framebuffer of its own. ``rgb_only``: the colour attachment and
        the z-buffer alone, cleared and returned to draw into.
        """
        key = (width, height)
        if key not in self._targets:
            ctx = self.ctx
            rgb = ctx.renderbuffer((width, height), components=3)
            cls = ctx.renderbuffer((width, height), components=1)
            depth_m = ctx.renderbuffer((width, height), components=1, dtype="f4")
            zbuf = ctx.depth_renderbuffer((width, height))
            self._targets[key] = (ctx.framebuffer([rgb, cls, depth_m], zbuf),
                                  ctx.framebuffer([rgb], zbuf), ctx.framebuffer([cls]),
                                  ctx.framebuffer([depth_m]))
        fbo, f_rgb, f_cls, f_depth = self._targets[key]
        f_rgb.use()
        f_rgb.clear(*sky, 1.0, depth=1.0)
        if not rgb_only:
            f_cls.use()
            f_cls.clear(0.0, 0.0, 0.0, 0.0)
            f_depth.use()
            f_depth.clear(far, 0.0, 0.0, 0.0)
            fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        self.ctx.disable(self.ctx.CULL_FACE | self.ctx.BLEND)
        return f_rgb if rgb_only else fbo

    def render_view(self, eye, target, up, width: int, height: int, vfov_deg: float,
                    moment: Moment, near: float = 0.05, far: float = 200.0,
                    shadows: bool = True) -> np.ndarray:
        """RGB (H, W, 3) of a free camera (e.g. the driver's chase view) at the moment.
        Shaded under the moment's condition, without lens drops (it is no camera lens)."""
        f = height / (2 * math.tan(math.radians(vfov_deg) / 2))
        K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
        with current(self.host):
            cond, shadows = self._begin(moment, shadows)
            fbo = self._clear(width, height, far, False, cond.sky_rgb)
            self._frame_uniforms(shadows, cond, moment.ego)
            fbo.viewport = (0, 0, width, height)
            self._draw(look_at(eye, target, up), gl_projection(K, width, height, near, far),
                       moment, self._frame_models(moment))
            rgb = np.empty((height, width, 3), np.uint8)
            fbo.read_into(rgb, components=3, attachment=0)
        return rgb

    def release(self) -> None:
        if self.ctx is None:
            return
        with current(self.host):
            for fbos in self._targets.values():
                for fbo in fbos:
                    fbo.release()
            for obj in (self.fbo_static, self.fbo_ego, self.map_static, self.map_ego):
                obj.release()
            for _, _, tex, fbo in self._cond_maps.values():
                fbo.release()
                tex.release()
            for tex, vao, _ in self._drops.values():
                vao.release()
                tex.release()
            if self._lamps is not None:
                self._lamps.release()
            vaos = [v for _, *pair in self._vaos.values() for v in pair] + \
                list(self._agent_vaos.values())
            for vao in vaos + [self.static_casters, self.pole_casters, self.ego_caster]:
                if vao is not None:
                    vao.release()
            for b in self._buffers:
                b.release()
        self._targets, self._buffers, self.ctx = {}, [], None


def _per_camera(cameras, width: int, arrays) -> list:
    """The rows of each camera in the shared target's read-back arrays."""
    out, y = [], 0
    for cam in cameras:
        rows = slice(y, y + cam.height)
        frame = tuple(None if a is None else a[rows] for a in arrays)
        if cam.width != width:
            frame = tuple(None if a is None else np.ascontiguousarray(a[:, :cam.width])
                          for a in frame)
        out.append(frame)
        y += cam.height
    return out
