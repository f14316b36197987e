"""What the world and its renderers say on the console: pybullet's banners on the C-level
stdout silenced, and each of their warnings said once a process (one memory for all:
pybullet's EGL falling back to TinyRenderer, the GL renderer falling back to pybullet's,
a condition pybullet's renderers draw as noon)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
import os
import sys
import warnings


class _Said:
    keys: set[str] = set()


def warn_once(key: str, message: str, stacklevel: int = 3) -> None:
    """A RuntimeWarning ``message``, unless the warning ``key`` was said in this process."""
    if key not in _Said.keys:
        _Said.keys.add(key)
        warnings.warn(message, RuntimeWarning, stacklevel=stacklevel)


def mark_said(key: str) -> None:
    """The warning ``key`` was said another way (a command's own line): not again."""
    _Said.keys.add(key)


def forget_warnings() -> None:
    """Say every warning again (tests that check one)."""
    _Said.keys.clear()


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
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
