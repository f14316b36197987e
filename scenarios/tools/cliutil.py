"""What every command shares: the usage error, one-line argument errors, the renderer and
image-size options, and the atomic write.

Every console script (``parking-collect``, ``parking-data``, ``parking-scene``,
``parking-train``, ``parking-eval``, ``parking-pipeline``) takes these from here, so that a
mistake reads the same everywhere (one line, exit 2) and every file a command writes is
either the old one or the complete new one. It lives in the world package because that is
the one package every other imports; it imports nothing of ours.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

RENDERERS = ("auto", "gl", "egl", "tiny")  # the camera renderers (scenarios.sim.world)
EXIT_USAGE = 2


class UsageError(Exception):
    """A command-line mistake or bad input: one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors raise :class:`UsageError` (one line, exit 2) instead of
    printing the usage block."""

    def error(self, message: str):
        raise UsageError(message)


def add_renderer_option(p, help: str = "camera renderer (auto: GL where available)") -> None:
    p.add_argument("--renderer", choices=RENDERERS, default="auto", help=help)


def parse_size(text: str, what: str = "--image-size") -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)``; anything else is a :class:`UsageError`."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise UsageError(f"{what} {text!r}: expected WxH, for example 400x300") from None
    if w < 8 or h < 8 or w > 4096 or h > 4096:
        raise UsageError(f"{what} {text!r}: each side must be 8..4096 pixels")
    return w, h


def add_image_size_option(p, default: str = "400x300",
                          help: str = "recorded camera resolution WxH") -> None:
    p.add_argument("--image-size", default=default, metavar="WxH",
                   help=f"{help} (default {default})")


def atomic_write(path: str | os.PathLike, data: bytes | str | Callable[[Path], None], *,
                 mode: int | None = None, suffix: str = ".tmp") -> Path:
    """Write ``path`` so that it is either the old file or the complete new one.

    ``data`` is bytes, text (UTF-8) or a function that writes the temporary path it is given
    (for writers such as ``torch.save``). The temporary file sits beside ``path``, is
    fsync'd, renamed over ``path`` and the folder fsync'd; on any error (a full disk
    included) it is removed and the error raised, so nothing half-written is ever left.
    ``mode`` defaults to the umask's ordinary file mode. ``suffix`` ends the temporary
    file's name, for writers that pick the format from it (OpenCV's video writer).
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    tmp = Path(name)
    try:
        if callable(data):
            os.close(fd)
            fd = -1
            data(tmp)
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
        else:
            with os.fdopen(fd, "wb") as f:
                fd = -1
                f.write(data.encode() if isinstance(data, str) else data)
                f.flush()
                os.fsync(f.fileno())
        if mode is None:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        if fd >= 0:
            os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
    return path
