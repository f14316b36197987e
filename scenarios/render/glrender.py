"""The cameras drawn with moderngl: RGB, metric planar depth and the 9 classes in one pass.

pybullet keeps the vehicle, the collisions and ``in_lot``; this module only draws. The
scene's meshes are built once per world from the very shapes pybullet's bodies were made
of (``ParkingWorld.visual_bodies``: the lot, the road, paint, the geometry shadows, kerbs,
poles, lamp heads, parked cars and the ego), baked into world-space vertex buffers.

One render of a camera set draws every camera into its own rows of one framebuffer with
two colour attachments:

- attachment 0, RGBA8: the shaded colour in RGB and the class id in A (no blending), so one
  read-back gives both;
- attachment 1, R32F: the planar depth (the optical-frame z, metres), written by the
  fragment shader, cleared to the far plane for the sky.

The projection is built from the documented ``K`` and ``T_ego_from_camera``
(:mod:`scenarios.render.cameras`) unchanged; the clip-space y axis is flipped so the framebuffer's
first row is the image's top row.

Lighting: ambient + Lambert diffuse from the weather's sun direction; sun shadows of the
parked cars, the ego and the kerbs by shadow mapping (one orthographic 2048 x 2048 map of
the static scene per world, one 512 x 512 map around the ego per render, 2 x 2
percentage-closer filtering). The streetlights' (poles' and lamp heads') shadows remain the
geometry boxes of :func:`scenarios.core.weather.shadow_boxes`: they are the specification the
weather presets and the tests hold to, and ``set_shadows_visible(False)`` still removes
them completely.

Conditions (:mod:`scenarios.core.conditions`: dusk, night, overcast, rain, fog) shade the RGB in
the same single pass with programs compiled for the features each uses (fog, wet ground,
the streetlights as one baked ground light map, the ego's two beams as analytic spots), plus
one blended draw of seeded lens drops for rain; ``noon`` draws with exactly the programs
above. Depth and classes never depend on the condition.

Moving agents (``world.set_agents``): each one's mesh in its body frame, drawn with its model
matrix at the world's time in every program and view; invisible ones are skipped, they cast
no shadows, and the parked car an agent replaces is left out of the static buffer's draws
and of the sun's shadow maps (docs/world.md, "Moving agents in the sensors").

Classes, per pixel, from the surface drawn: every body's class, and ground or road points
(below 3 cm) inside the target slot are ``target_slot``, as the label maps of
:class:`scenarios.render.sensors.LabelMaps` define them.

One EGL context serves the process (``EGL_PLATFORM=surfaceless``: Mesa llvmpipe here). It
coexists with pybullet's eglRenderer plugin: pybullet's plugin expects its own context to
stay current, so every render here makes the moderngl context current and puts back
whatever EGL context was current before (see :func:`_context`).
"""

from __future__ import annotations

import contextlib
import math
import os
import warnings
from dataclasses import dataclass

import numpy as np

from scenarios.core import lot
from scenarios.render.cameras import CameraSpec, ego_to_world_matrix
from scenarios.sim.eglcontext import EGL as _EGL
from scenarios.sim.eglcontext import shared_egl

SKY_RGB = (0.70, 0.78, 0.88)
AMBIENT = 0.42
DIFFUSE = 0.62
SHADOW_MAP = 2048  # texels of the static sun-shadow map (square)
EGO_SHADOW_MAP = 512
EGO_SHADOW_HALF = 5.0  # m, half side of the ego's shadow map
CYLINDER_SEGMENTS = 12
TARGET_Z = 0.03  # m, ground points below this inside the target slot are target_slot

GROUND, ROAD, TARGET_SLOT = 1, 2, 7


class GLUnavailable(RuntimeError):
    """No OpenGL 3.3 context could be made (no EGL, no Mesa, no moderngl)."""


# --------------------------------------------------------------------------- context
class _Shared:
    ctx = None
    egl: _EGL | None = None
    mine: tuple | None = None  # our (display, draw, read, context)
    error: str | None = None
    warned = False
    programs: dict = {}


def _forget_after_fork() -> None:
    """A forked child cannot use its parent's context: it makes its own on first use."""
    _Shared.ctx = _Shared.egl = _Shared.mine = None
    _Shared.programs = {}


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_after_fork)


def _create_context():
    if _Shared.ctx is not None:
        return _Shared.ctx
    if _Shared.error is not None:
        raise GLUnavailable(_Shared.error)
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    try:
        import moderngl

        egl = shared_egl()
        before = egl.current()
        ctx = moderngl.create_standalone_context(backend="egl", require=330)
        ctx.__enter__()  # make it current, then remember its handles
        mine = egl.current()
        egl.make_current(before)
        ctx.gc_mode = "auto"
    except Exception as e:  # noqa: BLE001 - any failure: no GL here
        _Shared.error = f"no OpenGL 3.3 context ({type(e).__name__}: {e})".strip()
        raise GLUnavailable(_Shared.error) from None
    _Shared.ctx, _Shared.egl, _Shared.mine = ctx, egl, mine
    return ctx


def gl_available() -> bool:
    """Whether a headless GL context can be made in this process (tried once)."""
    try:
        _create_context()
        return True
    except GLUnavailable:
        return False


def gl_error() -> str | None:
    return _Shared.error


@contextlib.contextmanager
def _context(host: tuple | None = None):
    """Make the moderngl context current; restore the previously current one afterwards,
    or, where none was, ``host`` (the world's own pybullet plugin context)."""
    ctx = _create_context()
    egl = _Shared.egl
    before = egl.current()
    if before[3] != _Shared.mine[3]:
        egl.make_current(_Shared.mine)
    try:
        yield ctx
    finally:
        if before[3] and before[3] != _Shared.mine[3]:
            egl.make_current(before)
        elif not before[3] and host is not None:
            egl.make_current(host)


# --------------------------------------------------------------------------- shaders
_VS = """
#version 330
uniform mat4 view_proj;
uniform mat4 model;
uniform mat4 view;
in vec3 in_pos;
in vec3 in_nrm;
in vec3 in_col;
in vec2 in_mat;
out vec3 v_world;
out vec3 v_nrm;
out vec3 v_col;
flat out vec2 v_mat;
out float v_z;
#ifdef SATURATION
uniform float saturation;  // a condition's muted colours, per vertex: free per pixel
#endif
void main() {
    vec4 w = model * vec4(in_pos, 1.0);
    v_world = w.xyz;
    v_nrm = mat3(model) * in_nrm;
    v_col = in_col;
#ifdef SATURATION
    v_col = mix(vec3(dot(in_col, vec3(0.299, 0.587, 0.114))), in_col, saturation);
#endif
    v_mat = in_mat;
    v_z = (view * w).z;
    gl_Position = view_proj * w;
}
"""

_FS = """
#version 330
uniform vec3 sun;
uniform vec4 target;       // centre x, y, half length (x), half width (y)
uniform float ambient;
uniform float diffuse;
#ifdef CONDITION
uniform vec3 sun_rgb;       // the sun's colour x its strength (scenarios.core.conditions)
uniform vec3 amb_rgb;       // the ambient light's colour x its strength
uniform vec3 sky_rgb;       // what wet ground reflects at grazing angles
uniform vec3 eye;           // the camera's position (world), for highlights
uniform float fog;          // extinction per metre
uniform vec3 fog_rgb;
uniform float wet;          // 0 dry .. 1 wet ground
uniform float geo_unshade;  // 1 / SHADOW_FACTOR: the streetlights' geometry shadows undone
#ifdef LAMPS
uniform sampler2D lamp_map; // the streetlights' summed light vector on the ground (world xy)
uniform vec4 lamp_box;      // the map's corner (x, y) and 1 / its size (x, y)
uniform vec3 lamp_rgb;
#endif
#ifdef HEADLIGHTS
uniform vec4 light_pos[2];  // the ego's headlights, reversing lights: xyz, strength
uniform vec4 light_dir[2];  // the beam's axis, the cosine where it ends
uniform vec4 light_rgb[2];  // colour, the cosine where it is full
#endif
#endif
#ifdef SHADOWS
uniform mat4 light_static;  // world -> static shadow map [0,1]^3
uniform mat4 light_ego;     // world -> ego shadow map [0,1]^3
uniform sampler2DShadow shadow_static;
uniform sampler2DShadow shadow_ego;
uniform vec3 ego_xyr;       // ego centre and the radius its shadow can reach
#endif
in vec3 v_world;
in vec3 v_nrm;
in vec3 v_col;
flat in vec2 v_mat;
in float v_z;
layout(location = 0) out vec3 out_rgb;
layout(location = 1) out float out_class;
layout(location = 2) out float out_depth;

#ifdef SHADOWS
float lit_by(sampler2DShadow map, mat4 m, float bias) {
    vec4 p = m * vec4(v_world, 1.0);
    if (p.x <= 0.0 || p.x >= 1.0 || p.y <= 0.0 || p.y >= 1.0 || p.z >= 1.0) return 1.0;
    return texture(map, vec3(p.xy, p.z - bias));
}
#endif

#ifdef CONDITION
#ifdef WET
float tri(float x) { return abs(fract(x) - 0.5) * 4.0 - 1.0; }  // a cheap wave in [-1, 1]

float puddle(vec2 p) {
    // crossed triangle waves, stable in world space: patches of standing water
    float n = tri(p.x * 0.097 + tri(p.y * 0.059) * 0.35)
        * tri(p.y * 0.083 + tri(p.x * 0.047) * 0.3);
    return smoothstep(0.35, 0.7, n);
}

float pow64(float x) {
    x *= x; x *= x; x *= x; x *= x; x *= x; return x * x;
}
#endif

#ifdef HEADLIGHTS
// One of the ego's beams (i = 0 headlights, 1 reversing lights): an analytic spot, no map.
vec3 beam(int i, vec3 n, float self_lit, inout vec3 spec, vec3 v, float gloss) {
    vec3 L = light_pos[i].xyz - v_world;
    float d2 = dot(L, L);
    vec3 l = L * inversesqrt(d2);
    float cone = smoothstep(light_dir[i].w, light_rgb[i].w, dot(-l, light_dir[i].xyz)) * self_lit;
    float e;
    if (i == 0) {
        // a low beam: its intensity grows towards the cut-off just below the horizon as
        // 1 / (sin^3 + c) of the angle down, so the asphalt is lit evenly out to ~10 m and
        // fades beyond; nothing above the cut-off, nothing steeply under the bumper
        float lz = l.z;
        e = light_pos[i].w * cone * smoothstep(0.45, 0.2, lz) * smoothstep(-0.03, 0.01, lz)
            / ((lz * lz * lz + 2.2e-4) * d2);
    } else {
        e = light_pos[i].w * cone / (d2 + 1.0);
    }
#ifdef WET
    spec += light_rgb[i].rgb * (e * gloss * 3.0 * pow64(max(dot(n, normalize(l + v)), 0.0)));
#endif
    return light_rgb[i].rgb * (e * max(dot(n, l), 0.0));
}
#endif

vec3 shade(vec3 albedo, float d, int cls) {
    vec3 n = normalize(v_nrm);
    vec3 light = amb_rgb + sun_rgb * d;
    vec3 v = vec3(0.0);
    float gloss = 0.0;
    vec3 spec = vec3(0.0);
#ifdef WET
    v = normalize(eye - v_world);
    if (v_world.z < 0.03 && n.z > 0.9) {  // the ground is wet: darker, glossy, puddles
        float pud = puddle(v_world.xy) * wet;
        albedo *= mix(1.0, 0.5, wet) * (1.0 - 0.35 * pud);
        gloss = wet * (0.35 + 0.65 * pud);
    }
#endif
    vec3 lamps = vec3(0.0);
#ifdef LAMPS
    // the streetlights: their light vector at the ground, baked once per world
    if (cls == 6 && v_world.z > 11.5) return lamp_rgb * 1.6;  // a lamp head glows
    vec3 s = texture(lamp_map, (v_world.xy - lamp_box.xy) * lamp_box.zw).xyz;
    lamps += lamp_rgb * max(dot(n, s), 0.0);
#endif
#ifdef HEADLIGHTS
    float self_lit = cls == 5 ? 0.0 : 1.0;  // the ego's lights do not light the ego
    lamps += beam(0, n, self_lit, spec, v, gloss) + beam(1, n, self_lit, spec, v, gloss);
#endif
    // the lights saturate softly instead of clipping to white near the lamps
    light += lamps / (1.0 + lamps * (1.0 / 1.5));
    vec3 c = albedo * light;
#ifdef WET
    if (gloss > 0.0) {
        float f = 1.0 - max(dot(n, v), 0.0);
        f *= f;
        c += spec / (1.0 + spec * (1.0 / 1.2)) + sky_rgb * (gloss * 0.45 * f * f);
    }
#endif
#ifdef FOG
    c = mix(c, fog_rgb, 1.0 - exp(-fog * v_z));
#endif
    return c;
}
#endif

void main() {
    float cls = v_mat.x;
    if ((cls == 1.0 || cls == 2.0) && v_world.z < 0.03
        && abs(v_world.x - target.x) <= target.z && abs(v_world.y - target.y) <= target.w)
        cls = 7.0;
    float d = max(dot(normalize(v_nrm), sun), 0.0);
#ifdef CONDITION
    bool geo = v_mat.y < 0.5;  // a streetlight's geometry shadow: drawn as the asphalt
#endif
#ifdef SHADOWS
#ifdef CONDITION
    if (d > 0.0) {
#else
    if (v_mat.y > 0.5 && d > 0.0) {
#endif
        float slope = 1.0 - d;
        float lit = lit_by(shadow_static, light_static, 0.0008 + 0.002 * slope);
        vec2 e = v_world.xy - ego_xyr.xy;
        if (dot(e, e) < ego_xyr.z * ego_xyr.z)
            lit = min(lit, lit_by(shadow_ego, light_ego, 0.002 + 0.004 * slope));
        d *= lit;
    }
#endif
#ifdef CONDITION
    out_rgb = shade(geo ? v_col * geo_unshade : v_col, d, int(cls + 0.5));
#else
    out_rgb = v_col * (ambient + diffuse * d);
#endif
    out_class = cls / 255.0;
    out_depth = v_z;
}
"""

_SHADOW_VS = """
#version 330
uniform mat4 light;
uniform mat4 model;
in vec3 in_pos;
void main() { gl_Position = light * model * vec4(in_pos, 1.0); }
"""

_SHADOW_FS = """
#version 330
void main() { }
"""


_DROPS_VS = """
#version 330
in vec2 in_pos;
out vec2 v_uv;
void main() { v_uv = in_pos * 0.5 + 0.5; gl_Position = vec4(in_pos, 0.0, 1.0); }
"""

_DROPS_FS = """
#version 330
uniform sampler2D drops;
in vec2 v_uv;
layout(location = 0) out vec4 out_rgba;
void main() { out_rgba = texture(drops, v_uv); }
"""

# The streetlights at night (scenarios.core.conditions): a warm sodium-like colour, each lamp's
# strength (irradiance x distance^2 straight below it) and its beam's cone (the cosines from
# the vertical where it ends and where it is full); baked into one ground map.
LAMP_RGB = (1.0, 0.86, 0.62)
LAMP_POWER = 150.0
LAMP_CONE = (0.47, 0.94)
LAMP_MAP_BOX = (lot.LOT_X_MIN - 30.0, lot.LOT_Y_MIN - 30.0,
                lot.LOT_X_MAX - lot.LOT_X_MIN + 60.0, lot.LOT_Y_MAX - lot.LOT_Y_MIN + 60.0)
LAMP_MAP_TEXELS = 512
DROP_TILE = 16  # px: the lens drops are drawn over the tiles that hold one


def _program(ctx, kind: str):
    """'lit' (sun shadows), 'flat' (diffuse only), either with '+cond' (a condition's fog,
    wet ground and analytic lights: scenarios.core.conditions), 'shadow' (the depth-only map
    pass) or 'drops' (the lens-drop composite). Plain 'lit' and 'flat' are noon: their
    source is exactly what drew noon before conditions existed."""
    if kind not in _Shared.programs:
        if kind == "shadow":
            prog = ctx.program(vertex_shader=_SHADOW_VS, fragment_shader=_SHADOW_FS)
        elif kind == "drops":
            prog = ctx.program(vertex_shader=_DROPS_VS, fragment_shader=_DROPS_FS)
        else:
            base, _, features = kind.partition("+cond")
            defines = ["SHADOWS"] if base == "lit" else []
            if "+cond" in kind:
                defines += ["CONDITION"] + \
                    [f for f in features.lstrip(":").split(",") if f]
            head = "#version 330\n" + "\n".join(f"#define {d}" for d in defines)
            fs = _FS.replace("#version 330", head, 1) if defines else _FS
            vs = _VS.replace("#version 330", head, 1) if "SATURATION" in defines else _VS
            prog = ctx.program(vertex_shader=vs, fragment_shader=fs)
        _Shared.programs[kind] = prog
    return _Shared.programs[kind]


# --------------------------------------------------------------------------- meshes
_BOX_FACES = (  # (normal axis, sign) -> four corner sign patterns, counter-clockwise
    ((0, 1), ((1, -1, -1), (1, 1, -1), (1, 1, 1), (1, -1, 1))),
    ((0, -1), ((-1, 1, -1), (-1, -1, -1), (-1, -1, 1), (-1, 1, 1))),
    ((1, 1), ((1, 1, -1), (-1, 1, -1), (-1, 1, 1), (1, 1, 1))),
    ((1, -1), ((-1, -1, -1), (1, -1, -1), (1, -1, 1), (-1, -1, 1))),
    ((2, 1), ((-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1))),
    ((2, -1), ((-1, 1, -1), (1, 1, -1), (1, -1, -1), (-1, -1, -1))),
)


def _box(half, top_only: bool = False, bottom: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (N, 3) and flat normals (N, 3) of an axis-aligned box at the origin."""
    h = np.asarray(half, dtype=np.float64)
    pos, nrm = [], []
    for (axis, sign), corners in _BOX_FACES:
        if (top_only and (axis, sign) != (2, 1)) or (not bottom and (axis, sign) == (2, -1)):
            continue
        c = np.array(corners, dtype=np.float64) * h
        n = np.zeros(3)
        n[axis] = sign
        for i in (0, 1, 2, 0, 2, 3):
            pos.append(c[i])
            nrm.append(n)
    return np.array(pos), np.array(nrm)


def _cylinder(radius: float, length: float, n: int = CYLINDER_SEGMENTS):
    """Triangles and normals of a cylinder along z, centred at the origin."""
    a = np.linspace(0, 2 * math.pi, n + 1)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    h = length / 2
    pos, nrm = [], []
    for i in range(n):
        (x0, y0), (x1, y1) = ring[i] * radius, ring[i + 1] * radius
        n0, n1 = np.r_[ring[i], 0.0], np.r_[ring[i + 1], 0.0]
        quad = [((x0, y0, -h), n0), ((x1, y1, -h), n1), ((x1, y1, h), n1),
                ((x0, y0, -h), n0), ((x1, y1, h), n1), ((x0, y0, h), n0)]
        for p, q in quad:
            pos.append(p)
            nrm.append(q)
        for z, s in ((h, 1.0), (-h, -1.0)):
            tri = [(0.0, 0.0, z), (x0, y0, z), (x1, y1, z)] if s > 0 else \
                [(0.0, 0.0, z), (x1, y1, z), (x0, y0, z)]
            for p in tri:
                pos.append(p)
                nrm.append((0.0, 0.0, s))
    return np.array(pos, dtype=np.float64), np.array(nrm, dtype=np.float64)


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def indexed(verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique vertices and triangle indices of a triangle soup."""
    unique, inverse = np.unique(verts, axis=0, return_inverse=True)
    return unique, inverse.reshape(-1).astype(np.uint32)


def body_mesh(shapes: list[dict], pos, yaw: float, cls: int, receives: bool = True,
              world_frame: bool = True) -> np.ndarray:
    """Interleaved vertices (N, 11) float32 of one pybullet body's visual shapes.

    Columns: position (3), normal (3), colour (3), class, receives-map-shadow. With
    ``world_frame`` the body's base pose is applied, else the vertices stay in the body frame.
    """
    import pybullet as pb

    out = []
    R = _yaw_matrix(yaw) if world_frame else np.eye(3)
    t = np.asarray(pos, dtype=np.float64) if world_frame else np.zeros(3)
    for s in shapes:
        kind = s.get("type", pb.GEOM_BOX)
        if kind == pb.GEOM_BOX:
            # Faces no camera can see are left out: the sides of paint, shadow and ground
            # slabs (a few mm thick) and the undersides of boxes near the ground.
            half = s.get("half", [0.1, 0.1, 0.1])
            z = s.get("pos", [0, 0, 0])[2] + (pos[2] if world_frame else 0.0)
            p, n = _box(half, top_only=half[2] <= 0.01, bottom=z - half[2] > 0.5)
        elif kind == pb.GEOM_CYLINDER:
            p, n = _cylinder(s.get("radius", 0.1), s.get("length", 0.1))
        else:
            raise ValueError(f"shape type {kind} is not drawn by the GL renderer")
        Rs = _quat_matrix(s.get("orn", [0, 0, 0, 1]))
        p = p @ Rs.T + np.asarray(s.get("pos", [0, 0, 0]), dtype=np.float64)
        n = n @ Rs.T
        p, n = p @ R.T + t, n @ R.T
        rgb = np.broadcast_to(np.asarray(s["rgba"][:3], dtype=np.float64), p.shape)
        mat = np.broadcast_to(np.array([cls, 1.0 if receives else 0.0]), (len(p), 2))
        out.append(np.hstack([p, n, rgb, mat]))
    return np.vstack(out).astype(np.float32)


# --------------------------------------------------------------------------- matrices
def _gl_projection(K: np.ndarray, width: int, height: int, near: float, far: float
                   ) -> np.ndarray:
    """Clip matrix of optical-frame points (x right, y down, z forward) for a pinhole K.

    NDC x = 2u/W - 1 and NDC y = 2v/H - 1 (flipped, so framebuffer row 0 = image row 0);
    w = z, depth the standard perspective mapping of [near, far].
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return np.array([
        [2 * fx / width, 0.0, 2 * cx / width - 1, 0.0],
        [0.0, 2 * fy / height, 2 * cy / height - 1, 0.0],
        [0.0, 0.0, (far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, 1.0, 0.0]])


def _look_at(eye, target, up) -> np.ndarray:
    """World -> optical frame (x right, y down, z forward) of a camera at eye."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    M = np.eye(4)
    M[0, :3], M[1, :3], M[2, :3] = x, y, z
    M[:3, 3] = -M[:3, :3] @ eye
    return M


def _ortho_light(sun: np.ndarray, centre: np.ndarray, half_x: float, half_y: float,
                 depth: float = 80.0) -> np.ndarray:
    """World -> [0,1]^3 texture space of an orthographic sun view (x, y, depth)."""
    up = np.array([0.0, 1.0, 0.0]) if abs(sun[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    V = _look_at(centre + sun * depth / 2, centre, up)  # z along -sun, distance from the eye
    S = np.diag([0.5 / half_x, 0.5 / half_y, 1.0 / depth, 1.0])
    S[:3, 3] = (0.5, 0.5, 0.0)
    return S @ V


def _tex_to_clip(M: np.ndarray) -> np.ndarray:
    """[0,1]^3 texture-space matrix -> the clip matrix that rasterises into it."""
    C = np.diag([2.0, 2.0, 2.0, 1.0])
    C[:3, 3] = -1.0
    return C @ M


def _mat(M: np.ndarray) -> bytes:
    return np.asarray(M, dtype=np.float32).T.tobytes()  # GLSL matrices are column-major


_IDENTITY = _mat(np.eye(4))


# --------------------------------------------------------------------------- scene
def _split_bodies(world) -> tuple:
    """The world's visual bodies as meshes by role: (ego vertices, objects, paint, shadows,
    ground, casters, the body of each caster, poles); objects, paint, shadows and ground as
    (body, vertices), paint and ground in drawing order (highest first)."""
    objects, paint, shadows, ground, casters, poles = [], [], [], [], [], []
    ego_verts = None
    shadow_ids = {int(b) for b in getattr(world, "shadow_bodies", [])}
    caster_bodies = []  # the body of each of ``casters``, in order
    for body, shapes, pos, yaw, cls in world.visual_bodies:
        if body == world.ego:
            ego_verts = body_mesh(shapes, pos, yaw, cls, world_frame=False)
        elif body in shadow_ids:
            shadows.append((body, body_mesh(shapes, pos, yaw, cls, receives=False)))
        elif body in world.body_obstacle:
            objects.append((body, body_mesh(shapes, pos, yaw, cls)))
            if world.body_obstacle[body].kind != "pole":
                casters.append(objects[-1][1])
                caster_bodies.append(body)
            else:
                poles.append(objects[-1][1])
        else:
            (paint if pos[2] > 0.001 else ground).append(
                (-pos[2], body, body_mesh(shapes, pos, yaw, cls)))
    paint = [(b, v) for _, b, v in sorted(paint, key=lambda t: t[0])]
    ground = [(b, v) for _, b, v in sorted(ground, key=lambda t: t[0])]
    return ego_verts, objects, paint, shadows, ground, casters, caster_bodies, poles


class GLScene:
    """One world's meshes and shadow maps in the shared GL context."""

    def __init__(self, world) -> None:
        self.world = world
        ctx = _create_context()
        with _context(self._host()):
            self.shadow_prog = _program(ctx, "shadow")
            self.ctx = ctx
            self._vaos: dict = {}
            # Drawn front to back (the ego, obstacles, paint, shadows, ground) so the depth
            # test rejects hidden ground fragments early: llvmpipe is fill-rate bound here.
            (self.ego_verts, objects, paint, shadows, ground, casters, caster_bodies,
             poles) = _split_bodies(world)
            self._buffers = []
            # One buffer in drawing order; each body is a chunk (first vertex, count,
            # bounding sphere) so every camera draws only the bodies in its frustum, and
            # each chunk knows its body (a parked car a moving agent replaces is not drawn).
            parts = [(b, v, False) for b, v in objects + paint] + \
                [(b, v, True) for b, v in shadows] + [(b, v, False) for b, v in ground]
            self.chunk_body = np.array([b for b, _, _ in parts], dtype=np.int64)
            chunks, verts, index, first, base = [], [], [], 0, 0
            for _, v, is_shadow in parts:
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
            self._ego_data = self._upload(*indexed(self.ego_verts))
            self.static_casters = self._vao(*indexed(np.vstack(casters)), shadow=True) \
                if casters else None
            # (body, first index, count) of each caster in static_casters: the static map
            # is redrawn without a hidden body's (the leaving car's parked twin)
            sizes = np.array([len(v) for v in casters], dtype=np.int64)
            self._caster_ranges = list(zip(caster_bodies, np.r_[0, np.cumsum(sizes)[:-1]],
                                           sizes))
            self._hidden: frozenset = frozenset()
            self._agent_key: tuple = ((), ())
            self._agent_ranges: list[tuple[int, int, int]] = []  # (first, count, class)
            self._agent_data = None
            self._agent_vaos: dict = {}
            # Under a condition with its own sun (dusk) the poles cast map shadows too: the
            # geometry shadow boxes belong to the weather's sun and are undone then.
            self.pole_casters = self._vao(*indexed(np.vstack(poles)), shadow=True) \
                if poles else None
            self._cond_maps: dict = {}
            self._drops: dict = {}
            self._lamps = None
            self.ego_caster = self._vao(*indexed(self.ego_verts), shadow=True)
            sun = np.asarray(world.weather.sun_direction, dtype=np.float64)
            self.sun = sun
            cx, cy = (lot.LOT_X_MIN + lot.LOT_X_MAX) / 2, (lot.LOT_Y_MIN + lot.LOT_Y_MAX) / 2 + 3
            self.light_static = _ortho_light(sun, np.array([cx, cy, 0.0]), 42.0, 42.0, 120.0)
            self.map_static = ctx.depth_texture((SHADOW_MAP, SHADOW_MAP))
            self.map_ego = ctx.depth_texture((EGO_SHADOW_MAP, EGO_SHADOW_MAP))
            for t in (self.map_static, self.map_ego):
                t.compare_func = "<="
                t.repeat_x = t.repeat_y = False
                t.filter = (ctx.LINEAR, ctx.LINEAR)  # 2 x 2 percentage-closer filtering
            self.fbo_static = ctx.framebuffer(depth_attachment=self.map_static)
            self.fbo_ego = ctx.framebuffer(depth_attachment=self.map_ego)
            self.fbo_static.use()
            self.fbo_static.clear(depth=1.0)
            ctx.enable(ctx.DEPTH_TEST)
            self._draw_static_map()
            self._targets: dict = {}
            self._cam_mats: dict = {}
            self._ego_light_pose = None
            self.light_ego = np.eye(4)
        t = lot.slot(world.spec.target_slot)
        self.target = (t.x, t.y, t.length / 2, t.width / 2)

    def _host(self) -> tuple | None:
        """The world's pybullet plugin context (scenarios.sim.eglcontext)."""
        return getattr(self.world, "egl_handles", None)

    def _upload(self, verts: np.ndarray, index: np.ndarray) -> tuple:
        buf = self.ctx.buffer(np.ascontiguousarray(verts, dtype=np.float32).tobytes())
        ib = self.ctx.buffer(np.ascontiguousarray(index, dtype=np.uint32).tobytes())
        self._buffers += [buf, ib]
        return buf, ib

    def _vao(self, verts: np.ndarray, index: np.ndarray, shadow: bool = False):
        buf, ib = self._upload(verts, index)
        return self.ctx.vertex_array(self.shadow_prog, [(buf, "3f 32x", "in_pos")], ib, 4)

    def _use_program(self, shadows: bool, cond=None):
        """Select the lit or flat program (with a condition's shading or noon's) and its
        vertex arrays (made on first use). Each condition compiles only the features it uses
        (fog, wet ground, analytic lights): llvmpipe pays for every instruction per pixel."""
        kind = "lit" if shadows else "flat"
        if cond is not None and not cond.is_default:
            features = [name for name, on in (("FOG", cond.fog > 0), ("WET", cond.wet > 0),
                                              ("LAMPS", cond.lamps > 0),
                                              ("SATURATION", cond.saturation != 1.0),
                                              ("HEADLIGHTS", cond.headlights > 0)) if on]
            kind += "+cond:" + ",".join(features)
        if kind not in self._vaos:
            prog = _program(self.ctx, kind)
            fmt = (["3f 3f 3f 2f", "in_pos", "in_nrm", "in_col", "in_mat"])
            self._vaos[kind] = (prog, *(self.ctx.vertex_array(prog, [(buf, *fmt)], ib, 4)
                                        for buf, ib in (self._static_data, self._ego_data)))
        self.prog, self.static, self.ego = self._vaos[kind]
        self.agents_vao = self._agents_vao(kind)

    # ------------------------------------------------------------- per-render state
    def _condition(self):
        from scenarios.core.conditions import condition

        return condition(getattr(self.world, "condition", None))

    def _sun_maps(self, cond) -> tuple:
        """(sun, world -> static map matrix, static map) under ``cond``: the weather's own
        for noon, else one made once per sun with the poles casting too."""
        if cond.is_default:
            return self.sun, self.light_static, self.map_static
        sun = cond.sun_direction(self.sun)
        key = tuple(np.round(sun, 9))
        if key not in self._cond_maps:
            ctx = self.ctx
            cx, cy = (lot.LOT_X_MIN + lot.LOT_X_MAX) / 2, (lot.LOT_Y_MIN + lot.LOT_Y_MAX) / 2 + 3
            M = _ortho_light(sun, np.array([cx, cy, 0.0]), 42.0, 42.0, 120.0)
            tex = ctx.depth_texture((SHADOW_MAP, SHADOW_MAP))
            tex.compare_func = "<="
            tex.repeat_x = tex.repeat_y = False
            tex.filter = (ctx.LINEAR, ctx.LINEAR)
            fbo = ctx.framebuffer(depth_attachment=tex)
            fbo.use()
            fbo.clear(depth=1.0)
            ctx.enable(ctx.DEPTH_TEST)
            self.shadow_prog["light"].write(_mat(_tex_to_clip(M)))
            self.shadow_prog["model"].write(_mat(np.eye(4)))
            self._render_casters()
            if self.pole_casters is not None:
                self.pole_casters.render()
            self._cond_maps[key] = (sun, M, tex, fbo)
        return self._cond_maps[key][:3]

    def _draw_static_map(self) -> None:
        """The noon sun's shadow map of the static casters (bound, cleared, drawn)."""
        self.fbo_static.use()
        self.fbo_static.clear(depth=1.0)
        self.ctx.enable(self.ctx.DEPTH_TEST)
        if self.static_casters is not None:
            self.shadow_prog["light"].write(_mat(_tex_to_clip(self.light_static)))
            self.shadow_prog["model"].write(_mat(np.eye(4)))
            self._render_casters()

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

    # ------------------------------------------------------------- moving agents
    def _sync_agents(self) -> None:
        """Follow ``world.set_agents``: the agents' meshes (body frame, one buffer) are made
        again when the world's agent bodies change; when the hidden parked cars change, the
        sun's shadow maps are redrawn without them. Call inside the context."""
        world = self.world
        # pybullet may reuse a removed body's id: the agents themselves are in the key too
        key = (tuple(getattr(world, "agent_bodies", ())),
               tuple(id(a) for a in getattr(world, "agents", ())))
        if key != self._agent_key:
            for vao in self._agent_vaos.values():
                vao.release()
            for b in self._agent_data or ():
                self._buffers.remove(b)
                b.release()
            self._agent_vaos, self._agent_ranges, self._agent_data = {}, [], None
            visuals = getattr(world, "agent_visuals", [])
            if visuals:
                meshes = [body_mesh(shapes, (0.0, 0.0, 0.0), 0.0, cls, world_frame=False)
                          for _, shapes, cls in visuals]
                verts, index, first, base = [], [], 0, 0
                for (_, _, cls), v in zip(visuals, meshes):
                    u, i = indexed(v)
                    verts.append(u)
                    index.append(i + base)
                    self._agent_ranges.append((first, len(i), int(cls)))
                    first += len(i)
                    base += len(u)
                self._agent_data = self._upload(np.vstack(verts), np.concatenate(index))
            self._agent_key = key
        hidden = frozenset(int(b) for b in getattr(world, "hidden_bodies", ()))
        if hidden != self._hidden:
            self._hidden = hidden
            self._draw_static_map()
            for _, _, tex, fbo in self._cond_maps.values():
                fbo.release()
                tex.release()
            self._cond_maps = {}

    def _agents_vao(self, kind: str):
        """The agents' vertex array for the program ``kind`` (None without agents)."""
        if self._agent_data is None:
            return None
        if kind not in self._agent_vaos:
            buf, ib = self._agent_data
            self._agent_vaos[kind] = self.ctx.vertex_array(
                _program(self.ctx, kind), [(buf, "3f 3f 3f 2f", "in_pos", "in_nrm", "in_col",
                                            "in_mat")], ib, 4)
        return self._agent_vaos[kind]

    def _draw_agents(self, models) -> None:
        """Every visible agent at its pose at the world's time (``models``: its model
        matrix, from :meth:`_frame_models`)."""
        vao = self.agents_vao
        if vao is None:
            return
        for first, count, model in models:
            self.prog["model"].write(model)
            vao.render(first=first, vertices=count)

    def _frame_models(self, pose) -> tuple:
        """(the ego's model matrix or None, [(first, count, model matrix)] of the visible
        agents) as uniform bytes: the same for every camera of a render, made once."""
        ego = None if pose is None else _mat(self._ego_model(pose))
        agents = []
        if self._agent_ranges:
            for (first, count, _), (x, y, yaw, vis) in zip(self._agent_ranges,
                                                         self.world.agent_poses()):
                if vis > 0.5:
                    agents.append((first, count, _mat(ego_to_world_matrix(x, y, yaw))))
        return ego, agents

    def _camera_matrices(self, cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        """(T_ego_from_camera, clip matrix) of ``cam``, made once per camera."""
        mats = self._cam_mats.get(cam)
        if mats is None:
            mats = (cam.extrinsics(), _gl_projection(cam.intrinsics(), cam.width, cam.height,
                                                     cam.near, cam.far))
            for m in mats:
                m.flags.writeable = False
            if len(self._cam_mats) >= 64:  # a window resized over and over: stay small
                self._cam_mats.clear()
            self._cam_mats[cam] = mats
        return mats

    def _ego_model(self, pose) -> np.ndarray:
        return ego_to_world_matrix(pose.x, pose.y, pose.yaw)

    def _update_ego_shadow(self, pose, sun=None) -> None:
        sun = self.sun if sun is None else sun
        key = (pose.x, pose.y, pose.yaw, *map(float, sun))
        if key == self._ego_light_pose:
            return
        self.light_ego = _ortho_light(sun, np.array([pose.x, pose.y, 0.0]),
                                      EGO_SHADOW_HALF, EGO_SHADOW_HALF, 20.0)
        self.fbo_ego.use()
        self.fbo_ego.clear(depth=1.0)
        self.shadow_prog["light"].write(_mat(_tex_to_clip(self.light_ego)))
        self.shadow_prog["model"].write(_mat(self._ego_model(pose)))
        self.ego_caster.render()
        self._ego_light_pose = key

    def _draw(self, view: np.ndarray, proj: np.ndarray, pose, models=None, hide=()) -> None:
        """One camera's draws; ``models``: :meth:`_frame_models` of ``pose`` (made here when
        None); ``hide``: bodies not drawn."""
        ego_model, agent_models = self._frame_models(pose) if models is None else models
        prog = self.prog
        clip = proj @ view
        prog["view_proj"].write(_mat(clip))
        prog["view"].write(_mat(view))
        if "eye" in prog:
            prog["eye"].value = tuple(float(v) for v in np.linalg.inv(view)[:3, 3])
        if ego_model is not None:
            prog["model"].write(ego_model)
            self.ego.render()
        if self._agent_ranges:
            self._draw_agents(agent_models)
        prog["model"].write(_IDENTITY)
        for first, count in self._visible_ranges(clip, hide):
            self.static.render(first=first, vertices=count)

    def _visible_ranges(self, clip: np.ndarray, hide=()) -> list[tuple[int, int]]:
        """Contiguous vertex ranges of the chunks whose bounding spheres meet the frustum."""
        ch = self.chunks
        planes = np.stack([clip[3] + clip[0], clip[3] - clip[0], clip[3] + clip[1],
                           clip[3] - clip[1], clip[3] + clip[2], clip[3] - clip[2]])
        norms = np.linalg.norm(planes[:, :3], axis=1)
        dist = ch[:, 2:5] @ planes[:, :3].T + planes[:, 3]
        visible = (dist >= -ch[:, 5:6] * norms).all(axis=1)
        if not getattr(self.world, "shadows_visible", True):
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

    def _frame_uniforms(self, shadows: bool, cond=None, pose=None) -> None:
        """Every per-frame uniform; ``cond`` None or noon sets exactly noon's."""
        noon = cond is None or cond.is_default
        sun, light_static, map_static = (self.sun, self.light_static, self.map_static)
        if not noon:  # the sun's map is made (once) before the frame's target is bound
            sun, light_static, map_static = self._sun_maps(cond) if shadows else \
                (cond.sun_direction(self.sun), self.light_static, self.map_static)
        self._use_program(shadows, cond)
        ex, ey = self._ego_light_pose[:2] if self._ego_light_pose else (0.0, 0.0)
        reach = EGO_SHADOW_HALF
        if not noon and shadows:  # a low sun: the disc around the ego's shadow, not the ego
            h = math.hypot(sun[0], sun[1])
            length = 1.6 * h / max(sun[2], 0.1)  # how far the ego's shadow reaches
            if h > 1e-6:
                ex, ey = ex - sun[0] / h * length / 2, ey - sun[1] / h * length / 2
            reach = max(EGO_SHADOW_HALF, 2.6 + length / 2)
        values = {"sun": tuple(float(v) for v in sun),
                  "ego_xyr": (float(ex), float(ey), reach),
                  "target": tuple(float(v) for v in self.target), "ambient": AMBIENT,
                  "diffuse": DIFFUSE, "shadow_static": 0, "shadow_ego": 1}
        if not noon:
            values.update(self._condition_uniforms(cond, pose))
        for name, value in values.items():
            if name in self.prog:
                self.prog[name].value = value
        for name, M in (("light_static", light_static), ("light_ego", self.light_ego)):
            if name in self.prog:
                self.prog[name].write(_mat(M))
        if not noon:
            for name, rows in zip(("light_pos", "light_dir", "light_rgb"),
                                  self._lights(cond, pose)):
                if name in self.prog:
                    self.prog[name].write(rows.tobytes())
        map_static.use(location=0)
        self.map_ego.use(location=1)

    def _condition_uniforms(self, cond, pose) -> dict:
        from scenarios.sim.world import SHADOW_FACTOR

        out = {"ambient": cond.ambient, "diffuse": cond.diffuse,
               "sun_rgb": tuple(cond.diffuse * c for c in cond.sun_rgb),
               "amb_rgb": tuple(cond.ambient * c for c in cond.ambient_rgb),
               "sky_rgb": cond.sky_rgb, "fog": cond.fog,
               "fog_rgb": cond.fog_rgb, "wet": cond.wet, "saturation": cond.saturation,
               "geo_unshade": 1.0 / SHADOW_FACTOR}
        if cond.lamps > 0:
            x0, y0, sx, sy = LAMP_MAP_BOX
            self._lamp_map().use(location=3)
            out.update(lamp_map=3, lamp_box=(x0, y0, 1.0 / sx, 1.0 / sy),
                       lamp_rgb=tuple(cond.lamps * c for c in LAMP_RGB))
        return out

    def _lamp_map(self):
        """The streetlights' summed light vector on the ground, sum of e_i l_i over the
        lamps (e_i: a lamp's irradiance at a surface facing it, l_i: the unit vector to it),
        over LAMP_MAP_BOX: made once per scene, so any number of pools costs one texture
        read per pixel. dot(normal, that vector) is exact on the ground, and close enough on
        the low sides of the cars."""
        if self._lamps is None:
            x0, y0, sx, sy = LAMP_MAP_BOX
            n = LAMP_MAP_TEXELS
            gx, gy = np.meshgrid(x0 + (np.arange(n) + 0.5) * sx / n,
                                 y0 + (np.arange(n) + 0.5) * sy / n)
            acc = np.zeros((n, n, 3), np.float64)
            for s in lot.STREETLIGHTS:
                L = np.stack([s.x - gx, s.y - gy, np.full_like(gx, s.height)], axis=-1)
                d2 = (L * L).sum(axis=-1)
                lz = L[..., 2] / np.sqrt(d2)
                t = np.clip((lz - LAMP_CONE[0]) / (LAMP_CONE[1] - LAMP_CONE[0]), 0.0, 1.0)
                e = LAMP_POWER * t * t * (3 - 2 * t) / (d2 + 1.0)
                acc += L / np.sqrt(d2)[..., None] * e[..., None]
            tex = self.ctx.texture((n, n), 3, acc.astype(np.float32).tobytes(), dtype="f4")
            tex.repeat_x = tex.repeat_y = False
            tex.filter = (self.ctx.LINEAR, self.ctx.LINEAR)
            self._lamps = tex
        return self._lamps

    def _lights(self, cond, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position + strength, beam axis + cosine where it ends, colour + cosine where it
        is full) of the ego's two analytic beams: the headlights (one source between the
        two lamps) and the reversing lights. No shadows, no extra pass: a term each."""
        pos, axis, rgb = (np.zeros((2, 4), np.float32) for _ in range(3))
        if cond.headlights <= 0 or pose is None:
            return pos, axis, rgb
        half = self.world.ego_model.length / 2
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        beams = ((half, 0.65, 0.0, (0.80, 0.96), 0.3, 1.0, (1.0, 0.97, 0.9)),
                 (-half, 0.55, 0.35, (0.34, 0.906), 6.0, -1.0, (1.0, 1.0, 1.0)))
        for i, (x, z, tilt, cone, power, sign, col) in enumerate(beams):
            d = (sign * c * math.cos(tilt), sign * s * math.cos(tilt), -math.sin(tilt))
            pos[i] = (pose.x + c * x, pose.y + s * x, z, power * cond.headlights)
            axis[i] = (*d, cone[0])
            rgb[i] = (*col, cone[1])
        return pos, axis, rgb

    def _composite_drops(self, cameras, cond, width: int, height: int) -> None:
        """Blend the seeded lens drops over the colour attachment, alpha blended, drawn only
        over the 16 x 16 pixel tiles that hold a drop (a few per cent of the image: a full
        screen quad cost llvmpipe a fifth of a frame); depth and classes are not touched."""
        from scenarios.core.conditions import lens_drops

        key = (cond.name, tuple((c.width, c.height) for c in cameras), width)
        if key not in self._drops:
            seed = int(getattr(self.world.spec, "seed", 0))
            tex = np.zeros((height, width, 4), np.float32)
            y = 0
            for i, cam in enumerate(cameras):
                tex[y:y + cam.height, :cam.width] = lens_drops(seed, cam.width, cam.height,
                                                               cond.drops, i)
                y += cam.height
            rgba = np.round(np.clip(tex, 0.0, 1.0) * 255).astype(np.uint8)
            t = self.ctx.texture((width, height), 4, np.ascontiguousarray(rgba).tobytes())
            t.repeat_x = t.repeat_y = False
            quads = []
            for y0 in range(0, height, DROP_TILE):
                for x0 in range(0, width, DROP_TILE):
                    if rgba[y0:y0 + DROP_TILE, x0:x0 + DROP_TILE, 3].any():
                        x1, y1 = min(x0 + DROP_TILE, width), min(y0 + DROP_TILE, height)
                        a, b = 2 * x0 / width - 1, 2 * x1 / width - 1
                        c, d = 2 * y0 / height - 1, 2 * y1 / height - 1
                        quads += [a, c, b, c, b, d, a, c, b, d, a, d]
            prog = _program(self.ctx, "drops")
            buf = self.ctx.buffer(np.array(quads, np.float32).tobytes())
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
    def render_cameras(self, cameras: tuple[CameraSpec, ...], pose, shadows: bool = True,
                       rgb_only: bool = False, lens: bool = True, hide=()
                       ) -> list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]:
        """(rgb, depth, classes) of every camera on the ego at ``pose``, drawn in one pass.

        ``rgb_only``: draw into the colour attachment alone (no class or depth target to
        clear, write or read back); depth and classes are then None. The RGB is the same.
        The world's condition (scenarios.core.conditions) shades the RGB; under one without hard
        shadows ``shadows`` is ignored. ``lens`` False leaves out the lens drops (rain) for
        a view that is no camera lens (the window's chase view). ``hide``: bodies left out
        of this render's draws (not of the shadow maps): what stands between the window's
        chase camera and the car (collector/chase.py)."""
        width = max(c.width for c in cameras)
        height = sum(c.height for c in cameras)
        T_we = ego_to_world_matrix(pose.x, pose.y, pose.yaw)
        rgb = np.empty((height, width, 3), np.uint8)
        classes = None if rgb_only else np.empty((height, width), np.uint8)
        depth = None if rgb_only else np.empty((height, width), np.float32)
        cond = self._condition()
        shadows = shadows and cond.shadows
        with _context(self._host()):
            self._sync_agents()
            if shadows:
                self._update_ego_shadow(pose, None if cond.is_default
                                        else cond.sun_direction(self.sun))
                self._sun_maps(cond)
            fbo = self._clear(width, height, cameras[0].far, rgb_only, cond.sky_rgb)
            self._frame_uniforms(shadows, cond, pose)
            models = self._frame_models(pose)
            y = 0
            for cam in cameras:
                extrinsics, proj = self._camera_matrices(cam)
                view = np.linalg.inv(T_we @ extrinsics)
                fbo.viewport = (0, y, cam.width, cam.height)
                self._draw(view, proj, pose, models, hide)
                y += cam.height
            if cond.drops and lens:
                self._composite_drops(cameras, cond, width, height)
                fbo.use()
            fbo.viewport = (0, 0, width, height)
            fbo.read_into(rgb, components=3, attachment=0)
            if not rgb_only:
                fbo.read_into(classes, components=1, attachment=1)
                fbo.read_into(depth, components=1, attachment=2, dtype="f4")
        out, y = [], 0
        for cam in cameras:
            rows = slice(y, y + cam.height)
            frame = tuple(None if a is None else a[rows] for a in (rgb, depth, classes))
            if cam.width != width:
                frame = tuple(None if a is None else np.ascontiguousarray(a[:, :cam.width])
                              for a in frame)
            out.append(frame)
            y += cam.height
        return out

    def _clear(self, width: int, height: int, far: float, rgb_only: bool = False,
               sky=SKY_RGB):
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
        if rgb_only:
            self.ctx.enable(self.ctx.DEPTH_TEST)
            self.ctx.disable(self.ctx.CULL_FACE | self.ctx.BLEND)
            return f_rgb
        f_cls.use()
        f_cls.clear(0.0, 0.0, 0.0, 0.0)
        f_depth.use()
        f_depth.clear(far, 0.0, 0.0, 0.0)
        fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        self.ctx.disable(self.ctx.CULL_FACE | self.ctx.BLEND)
        return fbo

    def render_view(self, eye, target, up, width: int, height: int, vfov_deg: float,
                    pose=None, near: float = 0.05, far: float = 200.0,
                    shadows: bool = True) -> np.ndarray:
        """RGB (H, W, 3) of a free camera (e.g. the driver's chase view); ego at ``pose``.
        Shaded under the world's condition, without lens drops (it is no camera lens)."""
        pose = pose if pose is not None else self.world.state
        f = height / (2 * math.tan(math.radians(vfov_deg) / 2))
        K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
        cond = self._condition()
        shadows = shadows and cond.shadows
        with _context(self._host()):
            self._sync_agents()
            if shadows:
                self._update_ego_shadow(pose, None if cond.is_default
                                        else cond.sun_direction(self.sun))
                self._sun_maps(cond)
            fbo = self._clear(width, height, far, sky=cond.sky_rgb)
            self._frame_uniforms(shadows, cond, pose)
            fbo.viewport = (0, 0, width, height)
            self._draw(_look_at(eye, target, up), _gl_projection(K, width, height, near, far),
                       pose)
            rgb = np.empty((height, width, 3), np.uint8)
            fbo.read_into(rgb, components=3, attachment=0)
        return rgb

    def release(self) -> None:
        if self.ctx is None:
            return
        with _context(self._host()):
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


def scene_for(world) -> GLScene:
    """The world's GL scene, built on first use (released by ``ParkingWorld.close``)."""
    scene = getattr(world, "_gl_scene", None)
    if scene is None:
        scene = GLScene(world)
        world._gl_scene = scene
    return scene


def driver_view_rgb(world, cam: CameraSpec, pose=None) -> np.ndarray:
    """RGB (H, W, 3) uint8 of one camera mounted on the ego (e.g. the window's chase view).

    The drop-in twin of ``collector.window.driver_view_rgb`` on the GL renderer.
    """
    pose = pose if pose is not None else world.state
    return scene_for(world).render_cameras((cam,), pose)[0][0]


def render_view(world, eye, target, up, width: int, height: int, vfov_deg: float,
                pose=None) -> np.ndarray:
    """RGB (H, W, 3) uint8 of a free camera at ``eye`` looking at ``target``."""
    return scene_for(world).render_view(eye, target, up, width, height, vfov_deg, pose)


def warn_fallback(reason: str) -> None:
    if not _Shared.warned:
        warnings.warn(f"GL camera renderer unavailable ({reason}); falling back to pybullet's "
                      "renderer (slower)", RuntimeWarning, stacklevel=3)
        _Shared.warned = True


@dataclass
class RenderInfo:
    renderer: str
    gl_renderer: str | None


def info() -> RenderInfo:
    if not gl_available():
        return RenderInfo("pybullet", None)
    return RenderInfo("gl", _Shared.ctx.info.get("GL_RENDERER"))
