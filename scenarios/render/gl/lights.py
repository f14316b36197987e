"""The light of a condition (:mod:`scenarios.core.conditions`) as the GL renderer's uniforms:
the sun's and the sky's colours, fog and wet ground, the streetlights as one baked ground
light map, the ego's two beams as analytic spots, and the seeded lens drops of rain.

Noon is the condition's defaults: its programs read only ``ambient`` and ``diffuse``.
"""

from __future__ import annotations

import math

import numpy as np

from scenarios.core import lot
from scenarios.core.bodies import SHADOW_FACTOR
from scenarios.core.conditions import Condition, lens_drops

# The streetlights at night: a warm sodium-like colour, each lamp's strength (irradiance x
# distance^2 straight below it) and its beam's cone (the cosines from the vertical where it
# ends and where it is full); baked into one ground map over LAMP_MAP_BOX.
LAMP_RGB = (1.0, 0.86, 0.62)
LAMP_POWER = 150.0
LAMP_CONE = (0.47, 0.94)
LAMP_MAP_BOX = (lot.LOT_X_MIN - 30.0, lot.LOT_Y_MIN - 30.0,
                lot.LOT_X_MAX - lot.LOT_X_MIN + 60.0, lot.LOT_Y_MAX - lot.LOT_Y_MIN + 60.0)
LAMP_MAP_TEXELS = 512
LAMP_UNIT = 3  # the texture unit of the lamp map
DROP_TILE = 16  # px: the lens drops are drawn over the tiles that hold one
# The ego's beams: (x along the car from its centre, in half lengths; height; tilt down;
# cone (cosines where it ends, where it is full); power; direction along the car; colour)
BEAMS = ((1.0, 0.65, 0.0, (0.80, 0.96), 0.3, 1.0, (1.0, 0.97, 0.9)),
         (-1.0, 0.55, 0.35, (0.34, 0.906), 6.0, -1.0, (1.0, 1.0, 1.0)))


def condition_uniforms(cond: Condition) -> dict:
    """The uniforms of a condition's programs (the lamp map's besides: :func:`lamp_uniforms`)."""
    return {"sun_rgb": tuple(cond.diffuse * c for c in cond.sun_rgb),
            "amb_rgb": tuple(cond.ambient * c for c in cond.ambient_rgb),
            "sky_rgb": cond.sky_rgb, "fog": cond.fog,
            "fog_rgb": cond.fog_rgb, "wet": cond.wet, "saturation": cond.saturation,
            "geo_unshade": 1.0 / SHADOW_FACTOR}


def lamp_uniforms(cond: Condition) -> dict:
    x0, y0, sx, sy = LAMP_MAP_BOX
    return {"lamp_map": LAMP_UNIT, "lamp_box": (x0, y0, 1.0 / sx, 1.0 / sy),
            "lamp_rgb": tuple(cond.lamps * c for c in LAMP_RGB)}


def lamp_map(ctx):
    """The streetlights' summed light vector on the ground, sum of e_i l_i over the lamps
    (e_i: a lamp's irradiance at a surface facing it, l_i: the unit vector to it), over
    LAMP_MAP_BOX: made once per scene, so any number of pools costs one texture read per
    pixel. dot(normal, that vector) is exact on the ground, and close enough on the low
    sides of the cars."""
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
    tex = ctx.texture((n, n), 3, acc.astype(np.float32).tobytes(), dtype="f4")
    tex.repeat_x = tex.repeat_y = False
    tex.filter = (ctx.LINEAR, ctx.LINEAR)
    return tex


def beams(cond: Condition, pose, ego_length: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position + strength, beam axis + cosine where it ends, colour + cosine where it
    is full) of the ego's two analytic beams: the headlights (one source between the
    two lamps) and the reversing lights. No shadows, no extra pass: a term each."""
    pos, axis, rgb = (np.zeros((2, 4), np.float32) for _ in range(3))
    if cond.headlights <= 0 or pose is None:
        return pos, axis, rgb
    half = ego_length / 2
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    for i, (along, z, tilt, cone, power, sign, col) in enumerate(BEAMS):
        x = along * half
        d = (sign * c * math.cos(tilt), sign * s * math.cos(tilt), -math.sin(tilt))
        pos[i] = (pose.x + c * x, pose.y + s * x, z, power * cond.headlights)
        axis[i] = (*d, cone[0])
        rgb[i] = (*col, cone[1])
    return pos, axis, rgb


def drops_rgba(seed: int, cameras, cond: Condition, width: int, height: int) -> np.ndarray:
    """(height, width, 4) uint8: each camera's seeded lens drops in its rows."""
    tex = np.zeros((height, width, 4), np.float32)
    y = 0
    for i, cam in enumerate(cameras):
        tex[y:y + cam.height, :cam.width] = lens_drops(seed, cam.width, cam.height,
                                                       cond.drops, i)
        y += cam.height
    return np.round(np.clip(tex, 0.0, 1.0) * 255).astype(np.uint8)


def drop_tiles(rgba: np.ndarray) -> np.ndarray:
    """Clip-space triangles (two per tile) of the DROP_TILE-pixel tiles that hold a drop
    (a few per cent of the image: a full screen quad cost llvmpipe a fifth of a frame)."""
    height, width = rgba.shape[:2]
    quads: list[float] = []
    for y0 in range(0, height, DROP_TILE):
        for x0 in range(0, width, DROP_TILE):
            if rgba[y0:y0 + DROP_TILE, x0:x0 + DROP_TILE, 3].any():
                x1, y1 = min(x0 + DROP_TILE, width), min(y0 + DROP_TILE, height)
                a, b = 2 * x0 / width - 1, 2 * x1 / width - 1
                c, d = 2 * y0 / height - 1, 2 * y1 / height - 1
                quads += [a, c, b, c, b, d, a, c, b, d, a, d]
    return np.array(quads, np.float32)
