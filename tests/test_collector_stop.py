"""Ending a driver's session while the dashboard runs, as a user does it: Ctrl-C (the
signal, and the key inside the textual dashboard) and SIGTERM, for a person mid-attempt
and for the expert.

``parking-collect`` runs as its own process in a pseudo-terminal (so its dashboard is the
real textual app, 160 x 45) with its window on a real X server (Xvfb); the person drives
with X key events. Each stop must end the process within 2 s with exit 130 / 143, one
``parking-collect:`` line, no traceback, no ``.partial`` file and a manifest that matches
the route files.
"""

import fcntl
import json
import os
import pty
import re
import signal
import struct
import subprocess
import sys
import termios
import threading
import time

import pytest

from collector.window import make_layout
from tests.xdisplay import xserver  # noqa: F401 - the fixture

COLLECT = [sys.executable, "-m", "collector.cli"]
STOP_WITHIN_S = 2.0
ANSI = re.compile(r"\x1b\[[0-9;?<>=]*[A-Za-z~]|\x1b[()][A-Z0-9]|\x1b[=>]|\x1b\][^\x07]*\x07")


class Terminal:
    """``parking-collect`` in a pseudo-terminal of ``cols`` x ``rows``; all it writes is
    kept (the dashboard draws on stderr, textual's way)."""

    def __init__(self, args, env, cols: int = 160, rows: int = 45) -> None:
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        self.proc = subprocess.Popen(COLLECT + args, stdin=slave, stdout=slave, stderr=slave,
                                     env={**env, "TERM": "xterm-256color"},
                                     start_new_session=True)
        os.close(slave)
        self.master = master
        self.output = bytearray()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.master, 65536)
            except OSError:  # the child closed the terminal
                return
            if not data:
                return
            self.output += data

    def text(self) -> str:
        return ANSI.sub("", self.output.decode("utf-8", "replace"))

    def press(self, data: bytes) -> None:
        os.write(self.master, data)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(5)
        os.close(self.master)


def wait_for_view(xserver, term: Terminal, timeout_s: float = 120.0) -> int:
    """The window's id once its driver's view shows a rendered scene."""
    wid = xserver.find_window("parking-collect", term.proc, timeout_s)
    deadline = time.monotonic() + timeout_s
    while True:
        shot = xserver.screenshot(wid)
        x, y, w, h = make_layout((shot.shape[1], shot.shape[0])).view
        if shot[y:y + h, x:x + w].astype(float).std() >= 20:
            return wid
        assert time.monotonic() < deadline and term.proc.poll() is None, \
            f"no rendered view:\n{term.text()[-2000:]}"
        time.sleep(0.25)


def check_stopped(term: Terminal, folder, rc: int | None, expected: int, took_s: float):
    text = term.text()
    assert rc == expected, \
        f"exit {rc} (wanted {expected}) after {took_s:.1f} s:\n{text[-3000:]}"
    assert took_s < STOP_WITHIN_S, f"took {took_s:.2f} s to stop"
    assert "Traceback" not in text, text[-3000:]
    said = [ln for ln in text.splitlines()
            if "parking-collect:" in ln and "warning" not in ln]
    assert len(said) == 1 and "stopping now; the attempt in progress is dropped" in said[0], \
        said
    assert not list(folder.glob("*.partial")), list(folder.iterdir())
    doc = json.loads((folder / "manifest.json").read_text())
    assert set(doc["routes"]) == {p.name[:-len(".h5")] for p in folder.glob("*.h5")}


STOPS = {  # how the stop is given: the signal to the process, or the key in the dashboard
    "SIGINT": (lambda t: t.proc.send_signal(signal.SIGINT), 130),
    "ctrl+c key": (lambda t: t.press(b"\x03"), 130),
    "SIGTERM": (lambda t: t.proc.send_signal(signal.SIGTERM), 143),
}


# the default suite takes one of each: a person's SIGINT and key, the expert's SIGTERM
@pytest.mark.parametrize("stop", ["SIGINT", "ctrl+c key",
                                  pytest.param("SIGTERM", marks=pytest.mark.slow)])
def test_a_person_mid_attempt_stops_at_once(xserver, tmp_path, stop):
    term = Terminal(["--scenario", "gen2b", "--driver", "keyboard", "--limit", "2",
                     "--out", str(tmp_path)], xserver.env())
    try:
        wid = wait_for_view(xserver, term)
        xserver.keys(wid, ("down", "w"), ("sleep", 1.5))  # driving: frames are recorded
        assert list((tmp_path / "gen2b").glob("*.partial")), "no attempt in progress"
        send, code = STOPS[stop]
        t0 = time.monotonic()
        send(term)
        rc = term.wait(30)
        took = time.monotonic() - t0
        xserver.run("xdotool", "keyup", "w", check=False)
        check_stopped(term, tmp_path / "gen2b", rc, code, took)
    finally:
        term.close()


@pytest.mark.parametrize("stop", [pytest.param("ctrl+c key", marks=pytest.mark.slow),
                                  "SIGTERM"])
def test_the_expert_stops_at_once(xserver, tmp_path, stop):
    term = Terminal(["--scenario", "gen2b", "--driver", "expert", "--realtime", "--limit", "2",
                     "--out", str(tmp_path)], xserver.env())
    try:
        wait_for_view(xserver, term)
        time.sleep(1.0)  # the expert is driving its first route (paced to real time)
        assert list((tmp_path / "gen2b").glob("*.partial")), "no attempt in progress"
        send, code = STOPS[stop]
        t0 = time.monotonic()
        send(term)
        rc = term.wait(30)
        check_stopped(term, tmp_path / "gen2b", rc, code, time.monotonic() - t0)
    finally:
        term.close()
