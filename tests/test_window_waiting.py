"""The driver's window keeps drawing while the run's last routes render (Xvfb).

A real collection (the expert, one gen2b route, its sensors rendered by a worker process)
runs in a child process with its window on a real X server; the window's frames are
timed as they are flipped. While the route renders, no frame may come later than 100 ms
after the one before, and the frames show the route's result and the rendering.
"""

import json
import subprocess
import sys

import pytest

from tests.xdisplay import xserver  # noqa: F401 - the fixture

MAX_GAP_S = 0.100

CHILD = r"""
import json, sys, time
from collector.command import CollectConfig, choose_renderer, load_schedule, run_settings
from collector.collect import Collection
from collector.window import DriverWindow
from controls.drivers import make_driver

frames = []

class TimedWindow(DriverWindow):
    def draw(self, world, status, frame=None):
        super().draw(world, status, frame)
        frames.append((time.perf_counter(), "drive", status.route.message))

    def draw_waiting(self, status):
        closed = super().draw_waiting(status)
        frames.append((time.perf_counter(), "wait", status.route.message))
        return closed

cfg = CollectConfig(scenario="gen2b", driver="expert", out=sys.argv[2], limit=1,
                    image_size="320x240")
renderer = choose_renderer(cfg.renderer, window=True, warn=print)
dcfg, run_cfg = run_settings(cfg, "expert", None)
run_cfg = type(run_cfg)(**{**run_cfg.__dict__, "renderer": renderer})
collection = Collection(load_schedule(cfg), run_cfg)
collection.prepare()
collection.window = TimedWindow().open()
try:
    summary = collection.run(make_driver(dcfg))
finally:
    collection.window.close()
    collection.close()
json.dump({"frames": frames, "rendered": summary.rendered}, open(sys.argv[1], "w"))
"""


def test_the_window_keeps_its_frame_rate_while_routes_render(xserver, tmp_path):
    out = tmp_path / "frames.json"
    p = subprocess.run([sys.executable, "-c", CHILD, str(out), str(tmp_path / "data")],
                       env=xserver.env(), capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(out.read_text())
    assert doc["rendered"] == 1
    frames = doc["frames"]
    first = next(i for i, f in enumerate(frames) if f[1] == "wait")
    waiting = frames[first - 1:]  # from the route's last frame to the end
    assert all(kind == "wait" for _, kind, _ in waiting[1:])
    times = [t for t, _, _ in waiting]
    assert times[-1] - times[0] > 1.0, "the render took no time: nothing was measured"
    gaps = [b - a for a, b in zip(times, times[1:])]
    late = max(gaps)
    at = gaps.index(late)
    assert late <= MAX_GAP_S, f"frame {at + 1} came {late * 1e3:.0f} ms after the one " \
                              f"before (of {len(gaps)} while rendering; 0 = the route's last)"
    assert "rendering the sensors: 1 route(s) left" in {m for _, _, m in waiting[1:]}
