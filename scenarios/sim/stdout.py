"""Silence the C-level stdout that pybullet and its EGL plugin print banners on."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def quiet_stdout():
    """Silence C-level stdout (pybullet and its EGL plugin print banners on fd 1).

    Works on file descriptor 1 itself, not on ``sys.stdout`` (which a TUI or a test
    runner may have replaced); where fd 1 cannot be duplicated it silences nothing.
    """
    try:
        sys.stdout.flush()
    except (AttributeError, OSError, ValueError):
        pass
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        _libc_fflush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _libc_fflush() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass
