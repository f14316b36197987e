"""The one headless OpenGL 3.3 context of the process (EGL, ``EGL_PLATFORM=surfaceless``:
Mesa llvmpipe here) and its compiled programs.

It coexists with pybullet's eglRenderer plugin: the plugin expects its own context to stay
current, so every use here makes the moderngl context current and puts back whatever EGL
context was current before (:func:`current`). A forked child makes its own on first use.
"""

from __future__ import annotations

import contextlib
import os

from scenarios.render.gl.programs import Programs
from scenarios.sim.eglcontext import EGL, shared_egl


class GLUnavailable(RuntimeError):
    """No OpenGL 3.3 context could be made (no EGL, no Mesa, no moderngl)."""


class _Shared:
    ctx = None
    egl: EGL | None = None
    mine: tuple | None = None  # our (display, draw, read, context)
    error: str | None = None
    programs: Programs | None = None


def _forget_after_fork() -> None:
    """A forked child cannot use its parent's context: it makes its own on first use."""
    _Shared.ctx = _Shared.egl = _Shared.mine = _Shared.programs = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_after_fork)


def create_context():
    """The process's moderngl context, made on first use; :class:`GLUnavailable` if none
    can be (tried once)."""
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
    _Shared.programs = Programs(ctx)
    return ctx


def programs() -> Programs:
    create_context()
    assert _Shared.programs is not None
    return _Shared.programs


def gl_available() -> bool:
    """Whether a headless GL context can be made in this process (tried once)."""
    try:
        create_context()
        return True
    except GLUnavailable:
        return False


def gl_error() -> str | None:
    return _Shared.error


@contextlib.contextmanager
def current(host: tuple | None = None):
    """Make the moderngl context current; restore the previously current one afterwards,
    or, where none was, ``host`` (a pybullet world's own plugin context)."""
    ctx = create_context()
    egl, mine = _Shared.egl, _Shared.mine
    assert egl is not None and mine is not None
    before = egl.current()
    if before[3] != mine[3]:
        egl.make_current(mine)
    try:
        yield ctx
    finally:
        if before[3] and before[3] != mine[3]:
            egl.make_current(before)
        elif not before[3] and host is not None:
            egl.make_current(host)
