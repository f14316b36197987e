"""The sun's shadow maps: one orthographic 2048 x 2048 map of the static casters per sun
(noon's made with the scene, a condition's own sun's on first use, the poles casting too),
and one 512 x 512 map around the ego per render, sampled with 2 x 2 percentage-closer
filtering. Under noon's sun the streetlights' shadows are the geometry boxes of
:func:`scenarios.core.weather.shadow_boxes` instead (the weather settings' specification).
"""

from __future__ import annotations

import math

import numpy as np

from scenarios.core import lot
from scenarios.render.gl.matrices import matrix_bytes, ortho_light, tex_to_clip

SHADOW_MAP = 2048  # texels of a static sun-shadow map (square)
EGO_SHADOW_MAP = 512
EGO_SHADOW_HALF = 5.0  # m, half side of the ego's shadow map
LOT_CENTRE = np.array([(lot.LOT_X_MIN + lot.LOT_X_MAX) / 2,
                       (lot.LOT_Y_MIN + lot.LOT_Y_MAX) / 2 + 3, 0.0])
LOT_HALF = 42.0  # m, half side of the static maps around LOT_CENTRE
LOT_DEPTH = 120.0  # m along the sun of the static maps
EGO_DEPTH = 20.0


def depth_map(ctx, size: int):
    """(depth texture, framebuffer) of a square shadow map: compared (<=), clamped and
    linearly filtered (2 x 2 percentage-closer filtering)."""
    tex = ctx.depth_texture((size, size))
    tex.compare_func = "<="
    tex.repeat_x = tex.repeat_y = False
    tex.filter = (ctx.LINEAR, ctx.LINEAR)
    return tex, ctx.framebuffer(depth_attachment=tex)


def static_light(sun: np.ndarray) -> np.ndarray:
    """World -> [0, 1]^3 of the static map of ``sun``."""
    return ortho_light(sun, LOT_CENTRE, LOT_HALF, LOT_HALF, LOT_DEPTH)


def draw_map(ctx, prog, fbo, light: np.ndarray, model: bytes, draw) -> None:
    """Into the shadow map ``fbo``: bound, cleared, ``draw()`` seen by the sun ``light``."""
    fbo.use()
    fbo.clear(depth=1.0)
    ctx.enable(ctx.DEPTH_TEST)
    prog["light"].write(matrix_bytes(tex_to_clip(light)))
    prog["model"].write(model)
    draw()


def ego_light(sun: np.ndarray, x: float, y: float) -> np.ndarray:
    return ortho_light(sun, np.array([x, y, 0.0]), EGO_SHADOW_HALF, EGO_SHADOW_HALF, EGO_DEPTH)


def ego_reach(sun: np.ndarray, ex: float, ey: float, low_sun: bool
              ) -> tuple[float, float, float]:
    """(x, y, radius) of the disc the ego's shadow map covers: around the ego, or, under a
    condition's low sun, around the shadow it casts."""
    reach = EGO_SHADOW_HALF
    if low_sun:
        h = math.hypot(sun[0], sun[1])
        length = 1.6 * h / max(sun[2], 0.1)  # how far the ego's shadow reaches
        if h > 1e-6:
            ex, ey = ex - sun[0] / h * length / 2, ey - sun[1] / h * length / 2
        reach = max(EGO_SHADOW_HALF, 2.6 + length / 2)
    return float(ex), float(ey), reach
