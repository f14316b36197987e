"""The EGL probe: pybullet's EGL plugin is tried in a child process, never in ours first."""

import os
import subprocess
import sys

import pytest

from scenarios.sim import glprobe

# libglvnd finds no EGL vendor library: the plugin then fails at its first render
NO_EGL = {"__EGL_VENDOR_LIBRARY_FILENAMES": "/dev/null"}


def run(args, **env):
    e = dict(os.environ)
    e.pop(glprobe.PROBE_ENV, None)
    e.update(env)
    return subprocess.run([sys.executable, *args], env=e, capture_output=True, text=True,
                          timeout=180, stdin=subprocess.DEVNULL)


def test_probe_answers_and_caches_in_the_environment(monkeypatch):
    monkeypatch.delenv(glprobe.PROBE_ENV, raising=False)
    monkeypatch.setattr(glprobe, "_cache", {})
    ok, why = glprobe.probe_egl()
    if not ok:
        pytest.skip(f"no EGL on this machine: {why}")
    assert why == "" and os.environ[glprobe.PROBE_ENV] == "ok"
    assert glprobe.probe_egl() == (True, "")  # cached: no second child


def test_a_failing_egl_is_one_reason_line_not_an_exit():
    p = run(["-c", "from scenarios.sim.glprobe import probe_egl; ok, why = probe_egl(); "
                   "print('RESULT', ok, why)"], **NO_EGL)
    assert p.returncode == 0, p.stderr
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT")][0]
    assert line.startswith("RESULT False ") and len(line) > len("RESULT False ") + 5


def test_world_falls_back_to_tiny_with_one_warning():
    code = ("import warnings; warnings.simplefilter('always')\n"
            "from scenarios.core.scene import generate_scene\n"
            "from scenarios.sim.world import ParkingWorld\n"
            "from scenarios.render.sensors import CameraRig\n"
            "w = ParkingWorld(generate_scene(1, '2-4', 0))\n"
            "w2 = ParkingWorld(generate_scene(2, '2-4', 0))\n"
            "f = CameraRig(w).render()['front']\n"
            "print('RESULT', w.use_egl, w2.use_egl, f.rgb.std() > 5)\n")
    p = run(["-W", "always", "-c", code], **NO_EGL)
    assert p.returncode == 0, p.stderr
    assert "RESULT False False True" in p.stdout
    assert p.stderr.count("falling back to TinyRenderer") == 1


def test_collect_with_egl_that_cannot_render_stops_with_one_line(tmp_path):
    p = run(["-m", "collector.cli", "--scenario", "gen2b", "--driver", "auto", "--headless",
             "--no-tui", "--limit", "1", "--renderer", "egl", "--out", str(tmp_path)], **NO_EGL)
    assert p.returncode == 1
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("parking-collect:")]
    assert len(lines) == 1 and "EGL renderer cannot render here" in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not list(tmp_path.rglob("*.h5"))


def test_collect_auto_falls_back_to_tiny_and_records(tmp_path):
    p = run(["-m", "collector.cli", "--scenario", "gen2b", "--driver", "auto", "--headless",
             "--no-tui", "--limit", "1", "--image-size", "64x48", "--out", str(tmp_path)],
            **NO_EGL)
    assert p.returncode == 0, p.stderr
    warn = [ln for ln in p.stderr.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "using TinyRenderer" in warn[0], p.stderr
    assert "1 rendered" in p.stdout
