"""Which renderer draws a world's cameras and views, chosen in one place.

- :func:`preflight`: before any world, whether pybullet's EGL can run here (probed in a
  child process) and so which option a command runs with;
- :func:`camera_renderer`: 'gl' (moderngl, :mod:`scenarios.render.gl`) where a headless GL
  context can be made, else pybullet's renderer of the world ('egl' when its plugin loaded,
  else 'tiny'), with one warning a process; 'gl' asked and no context is an error.
- :func:`view_renderer`: what draws the driver's window view ('gl' or 'pybullet').
- :func:`gl_scene`: a world's GL scene, made from the world's scene drawing on first use
  and released when the world closes; :func:`driver_view_rgb` and :func:`render_view` draw
  one view with whichever renderer was chosen.

The world's own option (``ParkingWorld(renderer=...)``) is what ``None`` means below. The
warnings are said once a process (:func:`scenarios.sim.console.warn_once`, the one memory
the world's EGL fallback shares).
"""

from __future__ import annotations

import numpy as np

from scenarios.render.cameras import CameraSpec, pybullet_view
from scenarios.sim.console import forget_warnings, quiet_stdout, warn_once

GL = "gl"
PYBULLET = "pybullet"


__all__ = ["preflight", "camera_renderer", "view_renderer", "noon_only", "gl_scene",
           "driver_view_rgb", "render_view", "forget_warnings"]


def preflight(asked: str, window: bool = False) -> tuple[str, str | None]:
    """(the renderer option to run with, why pybullet's EGL cannot run here or None), before
    any world is made.

    pybullet's EGL plugin ends the whole process from C when it cannot make its context
    current, so it is tried in a child (beside a hidden window when the driver's window will
    open) before this process relies on it. 'egl' that cannot run is a RuntimeError;
    'auto' and 'gl' go on (pybullet's own views then use TinyRenderer), and the world's own
    warning of it is not said again."""
    if asked == "tiny":
        return "tiny", None
    from scenarios.sim.console import mark_said
    from scenarios.sim.glprobe import probe_egl

    ok, why = probe_egl()  # headless: the render workers (the answer is inherited)
    if ok and window:
        ok, why = probe_egl(window=True)
        why = f"beside the window: {why}" if not ok else why
    if ok:
        return asked, None
    if asked == "egl":
        raise RuntimeError(f"the EGL renderer cannot render here ({why}); install libegl1 "
                           "libgl1-mesa-dri, or pass --renderer tiny")
    mark_said("egl")  # the caller says it in its own words
    return asked, why


def pybullet_renderer(world) -> str:
    """'egl' where the world's pybullet client loaded the EGL plugin, else 'tiny'."""
    return "egl" if world.use_egl else "tiny"


def camera_renderer(world, asked: str | None = None) -> str:
    """'gl', 'egl' or 'tiny': what draws the cameras of ``world``.

    ``asked`` (default: the world's own option) 'auto' takes GL where a context can be
    made, else pybullet's renderer with one warning; 'gl' requires GL; 'egl' / 'tiny' never
    touch GL."""
    asked = asked or getattr(world, "renderer", "auto")
    if asked in ("auto", GL):
        from scenarios.render.gl import gl_available, gl_error

        if gl_available():
            return GL
        if asked == GL:
            raise RuntimeError(f"the GL renderer was requested but {gl_error()}")
        warn_once("gl", f"GL camera renderer unavailable ({gl_error() or 'no context'}); "
                  "falling back to pybullet's renderer (slower)")
    return pybullet_renderer(world)


def view_renderer(world) -> str:
    """What draws the driver's window view of ``world``: 'gl' where the world's cameras
    are GL's, else 'pybullet'."""
    gl = getattr(world, "renderer", "auto") in ("auto", GL) and camera_renderer(world) == GL
    return GL if gl else PYBULLET


def noon_only(world) -> None:
    """pybullet's renderers draw noon whatever the world's condition: say so, once."""
    name = getattr(world, "condition", "noon")
    if name != "noon":
        warn_once("condition", f"condition {name!r} is drawn by the GL camera renderer only; "
                  f"pybullet's renderer ({pybullet_renderer(world)}) draws noon", stacklevel=4)


def gl_scene(world):
    """The world's GL scene (:class:`scenarios.render.gl.GLScene` of ``world.drawing``),
    made on first use, released by the world's ``close``."""
    from scenarios.render.gl import GLScene

    return world.keep("gl", lambda: GLScene(world.drawing, getattr(world, "egl_handles", None)))


def driver_view_rgb(world, cam: CameraSpec, pose=None, renderer: str = PYBULLET,
                    hide=(), shadows: bool = False) -> np.ndarray:
    """RGB (H, W, 3) uint8 of one camera on the ego: ``renderer`` 'gl' draws it with the GL
    renderer (by default with no sun shadow map: a few ms; a chase view is no lens: no
    rain drops), else the world's pybullet client renders it (tens of ms on a software
    renderer). ``hide``: bodies left out (GL only). Only the colour image."""
    pose = pose or world.state
    if renderer == GL:
        return gl_scene(world).render_cameras((cam,), world.moment(pose), shadows,
                                              lens=cam.name != "chase", hide=hide)[0][0]
    view = world.view_matrix(*pybullet_view(cam, pose))
    proj = world.projection_matrix(cam.vfov_deg, cam.width / cam.height, cam.near, cam.far)
    with quiet_stdout():  # the first EGL render prints its banner on fd 1
        rgba, _ = world.camera_image(cam.width, cam.height, view, proj)
    return np.ascontiguousarray(rgba[..., :3])


def render_view(world, eye, target, up, width: int, height: int, vfov_deg: float,
                pose=None) -> np.ndarray:
    """RGB (H, W, 3) uint8 of a free camera at ``eye`` looking at ``target`` (GL)."""
    return gl_scene(world).render_view(eye, target, up, width, height, vfov_deg,
                                       world.moment(pose))
