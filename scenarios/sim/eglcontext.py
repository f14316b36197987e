"""The thread's current EGL context, through ctypes: shared by pybullet's eglRenderer plugin
(one context per world) and the moderngl camera renderer (one per process).

A world remembers the context its plugin made current as it loaded (:func:`egl_handles`)
and puts it back where none is current (:func:`make_current_if_none`): closing another
world leaves none, and then the plugin's GL calls (adding or removing bodies, rendering)
would land in whatever context is made current next, the moderngl one (they freed its
buffers: a crash as the moving agents were added). Imports nothing of ours, loads no GL
library until asked.
"""

from __future__ import annotations

import ctypes


class EGL:
    """ctypes access to the EGL current-context calls (to share the thread with pybullet)."""

    def __init__(self) -> None:
        lib = ctypes.CDLL("libEGL.so.1")
        for name in ("eglGetCurrentContext", "eglGetCurrentDisplay"):
            getattr(lib, name).restype = ctypes.c_void_p
        lib.eglGetCurrentSurface.restype = ctypes.c_void_p
        lib.eglGetCurrentSurface.argtypes = [ctypes.c_int]
        lib.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
        lib.eglMakeCurrent.restype = ctypes.c_uint
        self.lib = lib

    def current(self) -> tuple:
        g = self.lib
        return (g.eglGetCurrentDisplay(), g.eglGetCurrentSurface(0x3059),  # EGL_DRAW
                g.eglGetCurrentSurface(0x305A), g.eglGetCurrentContext())  # EGL_READ

    def make_current(self, handles: tuple) -> None:
        if handles[0] and handles[3]:
            self.lib.eglMakeCurrent(*handles)


_EGL_ONE: list = []


def shared_egl() -> EGL:
    """The process's one :class:`EGL` (OSError without libEGL)."""
    if not _EGL_ONE:
        _EGL_ONE.append(EGL())
    return _EGL_ONE[0]


def egl_handles() -> tuple | None:
    """The EGL (display, draw, read, context) current on this thread; None without one or
    without libEGL."""
    try:
        handles = shared_egl().current()
    except OSError:
        return None
    return handles if handles[3] else None


def make_current_if_none(handles: tuple | None) -> None:
    """Make ``handles`` current where no context is (see the module's docstring)."""
    if handles is None or not _EGL_ONE:
        return
    if not _EGL_ONE[0].current()[3]:
        _EGL_ONE[0].make_current(handles)
