"""Probe pybullet's EGL renderer in a child process before a process relies on it.

pybullet's ``eglRenderer`` plugin loads without complaint and fails only at its first
render, and then it calls ``exit()`` from C: the process ends with code 1 and only its
own line on stdout (``Failed to make context current (eglError: 12290)``). No Python
code can catch that, so the only safe test is to let a child process render first:

    ok, why = probe_egl()              # headless: load the plugin, render one camera
    ok, why = probe_egl(window=True)   # the same beside a hidden pygame window

``window=True`` opens a hidden pygame window with :data:`SDL_HINTS` first, as the
driver's window does, so the probe covers the one-process case of a window beside the
EGL renderer. Why that case failed, and what the hints change, is in docs/views.md:
SDL2 on X11 draws a window's surface through an OpenGL (GLX) texture by default, and a
GLX context current in the same thread makes the EGL plugin's make-current fail
(EGL_BAD_ACCESS), or, with EGL first, the next GLX make-current fail (X ``BadAccess``).

The headless result is cached for the process and, through the environment variable
:data:`PROBE_ENV`, for every child process started after it (the render workers).

Run by hand: ``python -m scenarios.sim.glprobe [--window]`` prints ``egl ok`` or the reason.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

# SDL hints for a pygame window that lives beside the EGL renderer: the window's surface
# is blitted with XShm (no GL context of SDL's own in this process).
SDL_HINTS = {"SDL_FRAMEBUFFER_ACCELERATION": "0"}

PROBE_ENV = "PARKING_EGL_PROBE"  # "ok" or "fail: <reason>", inherited by child processes
OK_LINE = "egl ok"
TIMEOUT_S = 60.0

_cache: dict[bool, tuple[bool, str]] = {}


def apply_sdl_hints() -> None:
    """Set :data:`SDL_HINTS` unless the user set them (call before the window opens)."""
    for k, v in SDL_HINTS.items():
        os.environ.setdefault(k, v)


def probe_egl(window: bool = False, timeout_s: float = TIMEOUT_S) -> tuple[bool, str]:
    """(works, reason) for pybullet's EGL renderer, tested in a child process.

    The reason is "" when it works, else one line: the child's last output line or its
    exit code. Cached per process and per ``window``; the headless answer is also taken
    from (and written to) the environment, so child processes do not probe again.
    """
    if window in _cache:
        return _cache[window]
    if not window:
        known = os.environ.get(PROBE_ENV)
        if known:
            res = (True, "") if known == "ok" else (False, known.removeprefix("fail: "))
            _cache[window] = res
            return res
    res = _run_child(window, timeout_s)
    _cache[window] = res
    if not window:
        os.environ[PROBE_ENV] = "ok" if res[0] else f"fail: {res[1]}"
    return res


def _run_child(window: bool, timeout_s: float) -> tuple[bool, str]:
    cmd = [sys.executable, "-m", "scenarios.sim.glprobe"] + (["--window"] if window else [])
    env = dict(os.environ)
    env.setdefault("EGL_PLATFORM", "surfaceless")
    env.pop(PROBE_ENV, None)
    try:
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s,
                           stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return False, f"the EGL probe did not answer in {timeout_s:g} s"
    except OSError as e:
        return False, f"the EGL probe could not start: {e}"
    lines = [ln.strip() for ln in (p.stdout + "\n" + p.stderr).splitlines() if ln.strip()]
    if p.returncode == 0 and OK_LINE in lines:
        return True, ""
    noise = ("pybullet build time", "pygame ", "Hello from the pygame")
    useful = [ln for ln in lines if not ln.startswith(noise)]
    last = useful[-1] if useful else f"exit code {p.returncode}"
    return False, last[:200]


def _child(window: bool) -> int:
    """Render one small image with the EGL plugin (after a hidden window when asked)."""
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    if window:
        apply_sdl_hints()
        import pygame

        pygame.display.init()
        pygame.display.set_mode((64, 48), pygame.HIDDEN)
        pygame.display.flip()
    import pkgutil

    import pybullet as p

    cid = p.connect(p.DIRECT)
    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        print("pybullet's eglRenderer plugin is not installed")
        return 1
    if p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=cid) < 0:
        print("pybullet's eglRenderer plugin did not load (install libegl1 libgl1-mesa-dri)")
        return 1
    box = p.createVisualShape(p.GEOM_BOX, halfExtents=[1, 1, 1], physicsClientId=cid)
    p.createMultiBody(baseVisualShapeIndex=box, basePosition=[0, 0, 0], physicsClientId=cid)
    view = p.computeViewMatrix([5, 0, 2], [0, 0, 0], [0, 0, 1], physicsClientId=cid)
    proj = p.computeProjectionMatrixFOV(60, 1.0, 0.1, 50, physicsClientId=cid)
    _, _, rgba, _, _ = p.getCameraImage(32, 32, view, proj, renderer=p.ER_BULLET_HARDWARE_OPENGL,
                                        physicsClientId=cid)
    if window:
        pygame.display.flip()  # the window's own blit still works after the render
        pygame.display.quit()
    sys.stdout.flush()
    print(OK_LINE, flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scenarios.sim.glprobe",
                                 description="render one image with pybullet's EGL plugin")
    ap.add_argument("--window", action="store_true",
                    help="open a hidden pygame window first, as the driver's window does")
    args = ap.parse_args(argv)
    return _child(args.window)


if __name__ == "__main__":
    sys.exit(main())
