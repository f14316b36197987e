"""A real X server for window tests: Xvfb, window look-up, key events and screenshots.

Xvfb runs Mesa's llvmpipe behind GLX as a desktop would; key events come from the X
server itself (``xdotool`` through XTEST), so they reach the window exactly as a
keyboard's do. Screenshots are ``xwd`` dumps, read here with a few lines of struct code
(no ImageMagick needed).
"""

from __future__ import annotations

import os
import re
import shutil
import struct
import subprocess
import time

import numpy as np
import pytest

TOOLS = ("Xvfb", "xdotool", "xwd", "xwininfo")


def require_tools() -> None:
    """Skip without the X tools; in CI (CI=true) their absence is a failure."""
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        msg = (f"X window tests need {', '.join(missing)} "
               "(apt-get install xvfb xdotool x11-apps x11-utils)")
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)


class XServer:
    def __init__(self, size=(1400, 800)) -> None:
        r, w = os.pipe()
        self.proc = subprocess.Popen(
            ["Xvfb", "-displayfd", str(w), "-screen", "0", f"{size[0]}x{size[1]}x24",
             "-nolisten", "tcp"], pass_fds=(w,), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        os.close(w)
        with os.fdopen(r) as f:
            line = f.readline().strip()
        if not line.isdigit():
            self.proc.kill()
            raise RuntimeError("Xvfb did not start")
        self.display = f":{line}"

    def env(self, **extra) -> dict:
        env = dict(os.environ)
        env.pop("PARKING_EGL_PROBE", None)  # let the child probe its own display
        env.update(DISPLAY=self.display, SDL_VIDEODRIVER="x11", EGL_PLATFORM="surfaceless")
        env.update(extra)
        return env

    def run(self, *cmd: str, check: bool = True) -> str:
        p = subprocess.run(cmd, env=self.env(), capture_output=True, text=True, timeout=30)
        if check and p.returncode != 0:
            raise RuntimeError(f"{cmd[0]} failed: {p.stderr.strip()}")
        return p.stdout

    def find_window(self, name: str, proc=None, timeout_s: float = 60.0) -> int:
        """Id of the top-level window whose title is ``name`` (polled until it appears)."""
        end = time.monotonic() + timeout_s
        pattern = re.compile(r'^\s+(0x[0-9a-f]+) "([^"]*)"', re.M)
        while time.monotonic() < end:
            tree = self.run("xwininfo", "-root", "-children", check=False)
            for wid, title in pattern.findall(tree):
                if title == name:
                    return int(wid, 16)
            if proc is not None and proc.poll() is not None:
                said = proc.stderr.read() if proc.stderr is not None else ""
                said = said.decode(errors="replace") if isinstance(said, bytes) else said
                raise RuntimeError(f"the program ended (exit {proc.returncode}) before its "
                                   f"window {name!r} appeared; its stderr ends:\n"
                                   f"{(said or '(not captured)')[-3000:]}")
            time.sleep(0.1)
        raise TimeoutError(f"no window titled {name!r} in {timeout_s:g} s")

    def keys(self, window: int, *actions) -> None:
        """Key actions on a focused window: ("key", "q"), ("down", "w"), ("up", "w"),
        ("sleep", seconds)."""
        self.run("xdotool", "windowfocus", "--sync", str(window))
        for act, arg in actions:
            if act == "sleep":
                time.sleep(arg)
            else:
                self.run("xdotool", {"key": "key", "down": "keydown", "up": "keyup"}[act], arg)

    def screenshot(self, window: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB of one window, from the X server (``xwd``)."""
        data = subprocess.run(["xwd", "-silent", "-id", str(window)], env=self.env(),
                              capture_output=True, timeout=30, check=True).stdout
        return read_xwd(data)

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def read_xwd(data: bytes) -> np.ndarray:
    """RGB pixels of an X Window Dump (ZPixmap, 24/32 bits per pixel, TrueColor)."""
    fields = struct.unpack(">25I", data[:100])
    header_size, _, fmt, depth, width, height = fields[:6]
    byte_order, bpp, bytes_per_line = fields[7], fields[11], fields[12]
    red_mask, green_mask, blue_mask = fields[14:17]
    ncolors = fields[19]
    if fmt != 2 or bpp != 32 or depth not in (24, 32):
        raise ValueError(f"xwd dump format {fmt}/{bpp} bpp is not handled")
    start = header_size + 12 * ncolors
    rows = np.frombuffer(data, dtype=np.uint8, count=height * bytes_per_line, offset=start)
    px = rows.reshape(height, bytes_per_line)[:, :width * 4].reshape(height, width, 4)
    word = px.view("<u4" if byte_order == 0 else ">u4")[..., 0]

    def channel(mask: int) -> np.ndarray:
        shift = (mask & -mask).bit_length() - 1
        return ((word & mask) >> shift).astype(np.uint8)

    return np.stack([channel(red_mask), channel(green_mask), channel(blue_mask)], axis=-1)


@pytest.fixture(scope="module")
def xserver():
    """One Xvfb for the module's tests (skipped where Xvfb or xdotool is missing)."""
    require_tools()
    x = XServer()
    yield x
    x.close()
