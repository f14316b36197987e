"""The GL renderer's programs (scenarios/render/gl/programs.py): typed keys, the shaders as
package data, one definition of the classes the shaders test. No GL context needed."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from scenarios.core import conditions, drawing
from scenarios.render.gl import programs
from scenarios.render.gl.programs import DROPS, SHADOW, Feature, Pass, ProgramKey, scene_key


def test_every_shader_is_package_data_and_declared_in_pyproject():
    shaders = resources.files("scenarios.render.gl").joinpath("shaders")
    names = sorted(p.name for p in shaders.iterdir() if p.name.endswith(".glsl"))
    assert names == sorted(f"{base}_{stage}.glsl" for base in ("scene", "shadow", "drops")
                           for stage in ("vertex", "fragment"))
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert '"scenarios.render.gl" = ["shaders/*.glsl"]' in pyproject


def test_noon_compiles_no_condition_and_each_condition_only_its_features():
    assert scene_key(True, conditions.condition("noon")) == ProgramKey(Pass.LIT)
    assert scene_key(False, None) == ProgramKey(Pass.FLAT)
    night = scene_key(True, conditions.condition("night"))
    assert night.condition and night.features == (Feature.LAMPS, Feature.SATURATION,
                                                  Feature.HEADLIGHTS)
    assert scene_key(False, conditions.condition("fog")).features == (Feature.FOG,
                                                                       Feature.SATURATION)
    vs, fs = programs.sources(night)
    defines = re.findall(r"^#define (\w+)", fs, re.M)
    assert fs.startswith("#version 330\n") and vs.startswith("#version 330\n")
    assert defines[-5:] == ["SHADOWS", "CONDITION", "LAMPS", "SATURATION", "HEADLIGHTS"]
    _, noon_fs = programs.sources(ProgramKey(Pass.LIT))
    assert "#define CONDITION" not in noon_fs and "#define SHADOWS" in noon_fs
    assert programs.sources(SHADOW)[0].count("#define") == len(programs.CONSTANTS)
    assert "uniform sampler2D drops;" in programs.sources(DROPS)[1]


def test_the_shaders_take_the_classes_from_the_scene_description():
    _, fs = programs.sources(ProgramKey(Pass.FLAT))
    for name in ("GROUND", "ROAD", "EGO", "STATIC", "TARGET_SLOT", "GROUND_Z"):
        assert f"#define {name} {getattr(drawing, name)!r}\n" in fs
    body = programs.shader_file("scene_fragment")
    # no class id or the ground height written as a number in the shader's logic
    assert not re.search(r"cls == \d|cls = \d|z < 0\.03", body), "a hard-coded class or height"
