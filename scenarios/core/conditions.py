"""Light and sky conditions of a scene: noon, dusk, night, overcast, rain and fog.

A condition is a second axis next to the weathers of :mod:`scenarios.core.weather`: the weather
keeps placing the streetlights' geometry shadows (the paper's protocol, under ``noon``), the
condition says how the GL camera renderer (:mod:`scenarios.render.gl`) lights and shades the
scene. It changes RGB only: depth and the semantic classes are the scene's geometry and do
not depend on it. ``noon`` is the paper's look, drawn by exactly the programs that drew every
committed image; every other condition is drawn by the same single pass with a few uniforms
(fog, wet ground, analytic lights) and, for rain, one composite of a seeded lens-drop texture.

This module is the one definition of the names and their parameters; everything else (route
specs, schedules, the command lines, the manifest) refers to them through :func:`condition`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT = "noon"


@dataclass(frozen=True)
class Condition:
    """How one condition lights the scene (all values are the renderer's uniforms).

    ``sun_altitude_deg`` None keeps the weather's sun; ``shadows`` False draws no hard sun
    shadows (and un-shades the streetlights' geometry shadows); ``lamps`` is the streetlights'
    strength (0 = off), ``headlights`` the ego's headlights' and reversing lights' strength;
    ``fog`` the extinction per metre; ``wet`` how wet the ground is (0..1); ``drops`` the
    number of lens drops per camera.
    """

    name: str
    description: str
    ambient: float = 0.42
    diffuse: float = 0.62
    sun_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    sky_rgb: tuple[float, float, float] = (0.70, 0.78, 0.88)
    sun_altitude_deg: float | None = None
    shadows: bool = True
    lamps: float = 0.0
    headlights: float = 0.0
    fog: float = 0.0
    fog_rgb: tuple[float, float, float] = (0.75, 0.77, 0.80)
    wet: float = 0.0
    drops: int = 0
    saturation: float = 1.0

    @property
    def is_default(self) -> bool:
        return self.name == DEFAULT

    def sun_direction(self, weather_sun: np.ndarray) -> np.ndarray:
        """The sun under this condition: the weather's azimuth, this condition's altitude."""
        sun = np.asarray(weather_sun, dtype=np.float64)
        if self.sun_altitude_deg is None:
            return sun
        h = math.hypot(sun[0], sun[1])
        az = (sun[0] / h, sun[1] / h) if h > 1e-9 else (-1.0, 0.0)
        alt = math.radians(self.sun_altitude_deg)
        return np.array([az[0] * math.cos(alt), az[1] * math.cos(alt), math.sin(alt)])


CONDITIONS: dict[str, Condition] = {c.name: c for c in (
    Condition("noon", "sunny noon, the paper's look (the default)"),
    Condition("dusk", "low warm sun, long shadows",
              ambient=0.38, diffuse=0.85, sun_rgb=(1.0, 0.66, 0.40),
              ambient_rgb=(0.78, 0.72, 0.95), sky_rgb=(0.93, 0.62, 0.45),
              sun_altitude_deg=14.0),
    Condition("night", "dark sky, lit streetlights, the ego's head- and reversing lights",
              ambient=0.07, diffuse=0.0, ambient_rgb=(0.55, 0.65, 1.0),
              sky_rgb=(0.02, 0.03, 0.06), shadows=False, lamps=1.0, headlights=1.0,
              saturation=0.9),
    Condition("overcast", "flat grey light, no hard shadows",
              ambient=0.62, diffuse=0.30, sun_rgb=(0.95, 0.97, 1.0),
              ambient_rgb=(0.93, 0.95, 1.0), sky_rgb=(0.72, 0.74, 0.77),
              sun_altitude_deg=90.0, shadows=False, saturation=0.8),
    Condition("rain", "dim grey light, wet asphalt with the headlights' highlights, drops "
              "on the lenses",
              ambient=0.46, diffuse=0.22, sun_rgb=(0.9, 0.93, 1.0),
              ambient_rgb=(0.85, 0.88, 0.95), sky_rgb=(0.55, 0.58, 0.62),
              sun_altitude_deg=90.0, shadows=False, headlights=0.6,
              wet=1.0, drops=28, saturation=0.75),
    Condition("fog", "contrast falls with distance (about 40 m visibility)",
              ambient=0.58, diffuse=0.30, sky_rgb=(0.78, 0.80, 0.83),
              sun_altitude_deg=90.0, shadows=False, fog=0.075, fog_rgb=(0.78, 0.80, 0.83),
              saturation=0.85),
)}
NAMES = tuple(CONDITIONS)


class UnknownConditionError(ValueError):
    pass


def known() -> str:
    return ", ".join(NAMES)


def condition(name: str | None) -> Condition:
    """The condition called ``name`` (None = the default, noon); one clear line if unknown."""
    if name is None:
        return CONDITIONS[DEFAULT]
    try:
        return CONDITIONS[name]
    except (KeyError, TypeError):
        raise UnknownConditionError(
            f"unknown condition {name!r}: known conditions are {known()}") from None


def check(name) -> str:
    """``name`` if it is a known condition, else :class:`UnknownConditionError`."""
    return condition(name).name


DROP_SEED_SALT = 0x5EED_D409


def lens_drops(seed: int, width: int, height: int, n: int, camera: int = 0) -> np.ndarray:
    """(height, width, 4) float32 RGBA of rain drops and streaks on one camera's lens.

    Seeded by the scene seed and the camera index, so the same seed gives the same drops.
    Each drop is a soft disc: a brighter, slightly blue-grey body with a dark rim and a small
    highlight (what a drop out of focus on a lens looks like); a few are streaks that ran.
    The renderer blends it over the image in one draw, without touching depth or classes.
    """
    rng = np.random.default_rng([DROP_SEED_SALT, int(seed), int(camera), width, height])
    out = np.zeros((height, width, 4), np.float32)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    scale = width / 400.0
    for i in range(n):
        cx, cy = rng.uniform(0, width), rng.uniform(0, height)
        r = rng.uniform(3.0, 11.0) * scale
        stretch = rng.uniform(2.5, 5.0) if i % 5 == 0 else rng.uniform(1.0, 1.3)
        x0, x1 = int(max(cx - r - 2, 0)), int(min(cx + r + 2, width))
        y0, y1 = int(max(cy - r - 2, 0)), int(min(cy + r * stretch + 2, height))
        if x1 <= x0 or y1 <= y0:
            continue
        dx = (xx[y0:y1, x0:x1] - cx) / r
        dy = (yy[y0:y1, x0:x1] - cy) / r
        dy = np.where(dy > 0, dy / stretch, dy)  # streaks run down the lens
        d = np.sqrt(dx * dx + dy * dy)
        body = np.clip((1.0 - d) * 4.0, 0.0, 1.0)
        rim = np.clip(1.0 - np.abs(d - 0.85) * 8.0, 0.0, 1.0)
        spot = np.clip(1.0 - np.hypot(dx + 0.35, dy + 0.35) * 4.0, 0.0, 1.0)
        a = np.maximum(body * 0.55, rim * 0.7)
        grey = 0.62 * body - 0.45 * rim + 0.5 * spot
        tile = out[y0:y1, x0:x1]
        keep = a > tile[..., 3]
        for k, tint in enumerate((0.94, 0.97, 1.0)):
            tile[..., k] = np.where(keep, np.clip(grey * tint + 0.2, 0.0, 1.0), tile[..., k])
        tile[..., 3] = np.maximum(tile[..., 3], a)
    return out
