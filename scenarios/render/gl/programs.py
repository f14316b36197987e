"""The GL programs: which ones there are (a typed key), their GLSL sources (package data,
``scenarios/render/gl/shaders/*.glsl``) and one compiled program per key and context.

A program of the scene is lit (sun shadow maps) or flat (diffuse only); under a condition
other than noon (:mod:`scenarios.core.conditions`) it is compiled with ``CONDITION`` and
the features that condition uses (fog, wet ground, lamps, muted colours, the ego's
lights): llvmpipe pays for every instruction per pixel. Noon's programs have neither.
Every source is given the scene's class ids and ``GROUND_Z`` (:mod:`scenarios.core.drawing`)
as defines, so the shaders and Python share one definition of them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import cache
from importlib import resources

from scenarios.core import drawing


class Pass(enum.Enum):
    LIT = "lit"  # the scene, with sun shadow maps
    FLAT = "flat"  # the scene, diffuse only
    SHADOW = "shadow"  # depth only: a shadow map
    DROPS = "drops"  # the lens drops' composite


class Feature(enum.Enum):
    """A condition's shading feature; its value is the define the shaders test."""

    FOG = "FOG"
    WET = "WET"
    LAMPS = "LAMPS"
    SATURATION = "SATURATION"
    HEADLIGHTS = "HEADLIGHTS"


@dataclass(frozen=True)
class ProgramKey:
    """One program: its pass, whether it shades a condition, and the features it uses
    (in :class:`Feature` order)."""

    pass_: Pass
    condition: bool = False
    features: tuple[Feature, ...] = ()

    def defines(self) -> list[str]:
        out = ["SHADOWS"] if self.pass_ is Pass.LIT else []
        if self.condition:
            out += ["CONDITION"] + [f.value for f in self.features]
        return out


SHADOW = ProgramKey(Pass.SHADOW)
DROPS = ProgramKey(Pass.DROPS)


def scene_key(shadows: bool, cond=None) -> ProgramKey:
    """The scene's program under ``cond`` (None or noon: noon's own)."""
    pass_ = Pass.LIT if shadows else Pass.FLAT
    if cond is None or cond.is_default:
        return ProgramKey(pass_)
    on = {Feature.FOG: cond.fog > 0, Feature.WET: cond.wet > 0, Feature.LAMPS: cond.lamps > 0,
          Feature.SATURATION: cond.saturation != 1.0, Feature.HEADLIGHTS: cond.headlights > 0}
    return ProgramKey(pass_, True, tuple(f for f in Feature if on[f]))


CONSTANTS = {"GROUND": drawing.GROUND, "ROAD": drawing.ROAD, "EGO": drawing.EGO,
             "STATIC": drawing.STATIC, "TARGET_SLOT": drawing.TARGET_SLOT,
             "GROUND_Z": drawing.GROUND_Z}
_FILES = {Pass.LIT: "scene", Pass.FLAT: "scene", Pass.SHADOW: "shadow", Pass.DROPS: "drops"}


@cache
def shader_file(name: str) -> str:
    """The text of ``shaders/<name>.glsl`` (package data)."""
    return resources.files(__package__).joinpath("shaders", f"{name}.glsl").read_text()


def sources(key: ProgramKey) -> tuple[str, str]:
    """(vertex, fragment) source of ``key``: the version, the defines, the file's text."""
    head = ["#version 330"] + [f"#define {k} {v!r}" for k, v in CONSTANTS.items()] + \
        [f"#define {d}" for d in key.defines()]
    base, top = _FILES[key.pass_], "\n".join(head) + "\n"
    return top + shader_file(f"{base}_vertex"), top + shader_file(f"{base}_fragment")


class Programs:
    """The compiled programs of one context, by key."""

    def __init__(self, ctx) -> None:
        self.ctx = ctx
        self._compiled: dict[ProgramKey, object] = {}

    def get(self, key: ProgramKey):
        prog = self._compiled.get(key)
        if prog is None:
            vs, fs = sources(key)
            prog = self._compiled[key] = self.ctx.program(vertex_shader=vs, fragment_shader=fs)
        return prog
