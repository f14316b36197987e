"""SIGKILL mid-render and mid-route, then the same command again: nothing completed is lost,
no partial attempt counts, the schedule resumes at the right route, every file opens."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np

from collector.dataset.routefile import RouteFile, list_routes
from collector.dataset.schemacheck import validate_route_file
from scenarios.tasks.custom import load_custom_schedule
from collector_helpers import FAST_ARGS, write_schedule


def start(tmp_path, *extra):
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "EGL_PLATFORM": "surfaceless"}
    cmd = [sys.executable, "-m", "collector.cli", "--schedule", str(tmp_path / "tiny.toml"),
           "--driver", "auto", "--out", str(tmp_path / "out"), *FAST_ARGS, *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=os.path.dirname(os.path.dirname(__file__)))


def kill_when(proc, cond, timeout=60.0):
    t0 = time.monotonic()
    while not cond():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "never reached the crash point"
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def test_sigkill_mid_render_and_mid_route_then_resume(tmp_path):
    sched = load_custom_schedule(write_schedule(tmp_path))
    r0, r1, r2 = sched.routes
    folder = tmp_path / "out" / "tiny"
    f0 = folder / f"{r0.route_id}.h5"

    # 1. killed while route 0's sensors are being rendered by the worker
    p = start(tmp_path, "--limit", "1", "--render-workers", "1")
    kill_when(p, lambda: (folder / f"{r0.route_id}.h5.rendering").exists())
    time.sleep(0.5)  # the orphaned worker dies with its parent (PR_SET_PDEATHSIG)
    assert validate_route_file(f0) == []
    with RouteFile(f0) as rf:
        assert rf.status == "drive_only"
        pose0, created0 = rf.frames["pose"][()], rf.attrs["created"]

    # 2. killed in the middle of driving route 1 (paced to real time, so it takes a while)
    p = start(tmp_path, "--realtime", "--render-workers", "1")
    kill_when(p, lambda: (folder / f"{r1.route_id}.h5.partial").exists())
    time.sleep(0.5)
    assert not (folder / f"{r1.route_id}.h5").exists()
    for f in folder.glob("*.h5"):
        assert validate_route_file(f) == []

    # 3. the same command again runs to the end
    p = start(tmp_path, "--render-workers", "0")
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, out + err
    assert "dropped" in out and "unfinished file" in out
    assert f"{r0.route_id}: drive recorded earlier" in out or "dropped" in out
    driven = [ln.split()[1] for ln in out.splitlines() if ln.startswith("[")]
    assert driven == [r1.route_id, r2.route_id]  # resumes at the right route
    files = list_routes(folder)
    assert [f.stem for f in files] == sorted(r.route_id for r in sched.routes)
    assert not list(folder.glob("*.partial")) and not list(folder.glob("*.rendering"))
    for f in files:
        assert validate_route_file(f, require_complete=True) == []
        with h5py.File(f, "r"):
            pass
    with RouteFile(f0) as rf:  # route 0's drive was kept, not driven again
        assert rf.is_complete and rf.attrs["created"] == created0
        assert np.array_equal(rf.frames["pose"][()], pose0)
    assert "this run: 2 driven, 3 rendered, 0 attempts discarded" in out
