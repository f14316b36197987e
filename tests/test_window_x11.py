"""The driver's window on a real X server (Xvfb + Mesa), as a driver at a desktop sees it.

SDL's dummy video driver (the rest of the suite) opens no GL of its own and so hides the
clash between the window and pybullet's EGL renderer; these tests run ``parking-collect``
itself, as a separate process, under ``SDL_VIDEODRIVER=x11`` with key events from the X
server. See docs/views.md ("On a real X display").
"""

import re
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from collector.window import make_layout
from tests.keytimeline import PARALLEL_PARK, PARALLEL_PARK_SCHEDULE
from tests.xdisplay import xserver  # noqa: F401 - the fixture

TITLE = "parking-collect"
COLLECT = [sys.executable, "-m", "collector.cli"]
VIRTUAL = ["--scenario", "gen2b", "--driver", "virtual", "--script", "forward_then_reverse",
           "--no-tui", "--limit", "1", "--max-attempts", "1", "--fast"]
ALIGNED_SCHEDULE = """name = "practice"
[[block]]
slots = ["2-2"]
seeds = [0]
train = ["aligned"]
"""


def start(xserver, args, **env):
    return subprocess.Popen(COLLECT + args, env=xserver.env(**env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def finish(proc, timeout=120):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"parking-collect did not end in {timeout} s:\n{out}\n{err}")
    return proc.returncode, out, err


def back_into_aligned_slot(xserver, tmp_path, schedule: str, out_dir, tap_first=False):
    """parking-collect with the keyboard on a schedule whose one route starts "aligned"
    (3.5 m in front of its slot): reverse gear, back up, brake, wait, as X key events (the
    first 3 s: the program may still be starting its episode on a loaded machine).
    ``tap_first``: a steering tap before those 3 s, the first input, so the scene (its
    moving agents) starts then, as it did before recording waited for the first input.
    Returns (rc, stdout, stderr)."""
    sched = tmp_path / "aligned.toml"
    sched.write_text(schedule)
    proc = start(xserver, ["--schedule", str(sched), "--driver", "keyboard", "--no-tui",
                           "--limit", "1", "--time-limit", "30", "--max-attempts", "2",
                           "--out", str(out_dir)])
    wid = xserver.find_window(TITLE, proc)
    # the keys wait for a rendered view (a slow first frame makes the loop run ticks flat
    # out to catch up, collector/pacing.py), then 3 s more, so they meet a paced loop
    deadline = time.monotonic() + 90
    while view_pixels(xserver.screenshot(wid)).astype(float).std() < 20:
        assert time.monotonic() < deadline and proc.poll() is None, "no rendered view"
        time.sleep(0.25)
    if tap_first:
        xserver.keys(wid, ("key", "a"))
    xserver.keys(wid, ("sleep", 3.0), ("key", "q"), ("sleep", 0.3), ("down", "w"),
                 ("sleep", 2.2), ("up", "w"), ("down", "s"), ("sleep", 1.2), ("up", "s"))
    return finish(proc)


def view_pixels(shot: np.ndarray) -> np.ndarray:
    x, y, w, h = make_layout((shot.shape[1], shot.shape[0])).view
    return shot[y:y + h, x:x + w]


def test_issue_command_opens_the_window_drives_and_exits_0(xserver, tmp_path):
    proc = start(xserver, VIRTUAL + ["--time-limit", "20", "--out", str(tmp_path)])
    wid = xserver.find_window(TITLE, proc)
    shot = xserver.screenshot(wid)
    rc, out, err = finish(proc)
    assert rc == 0, err
    assert shot.shape == (720, 1280, 3)
    assert "warning" not in err and "Failed" not in out + err
    assert "given up after 1 attempt(s) (time limit 20 s)" in out


@pytest.mark.parametrize("renderer", ["egl", "tiny"])
def test_window_shows_the_driver_view_with_each_renderer(xserver, tmp_path, renderer):
    paced = [a for a in VIRTUAL if a != "--fast"]  # real time: the window stays up 5 s
    proc = start(xserver, paced + ["--time-limit", "5", "--renderer", renderer,
                                   "--out", str(tmp_path)])
    wid = xserver.find_window(TITLE, proc)
    views = []  # shots 0.25 s apart until one shows a rendered view (a loaded machine
    while proc.poll() is None:  # may take seconds before the first frame)
        try:
            views.append(view_pixels(xserver.screenshot(wid)).astype(float))
        except subprocess.CalledProcessError:  # the window closed: the run is over
            break
        if views[-1].std() > 20:
            break
        time.sleep(0.25)
    rc, out, err = finish(proc)
    assert rc == 0, err
    assert views, "no screenshot of the window"
    best = max(views, key=lambda v: v.std())
    assert best.std() > 20  # a rendered lot, not a flat panel
    # sky at the top of the chase view, asphalt in the lower half
    assert best[:10].mean(axis=(0, 1))[2] > best[-100:].mean(axis=(0, 1))[2]


def test_keyboard_driven_by_x_key_events_records_a_route(xserver, tmp_path):
    out_dir = tmp_path / "data"
    rc, out, err = back_into_aligned_slot(xserver, tmp_path, ALIGNED_SCHEDULE, out_dir)
    assert rc == 0, err
    assert "practice-s000-2-2-w0-aligned: parked" in out
    path = out_dir / "practice" / "practice-s000-2-2-w0-aligned.h5"
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "complete"
        gear = f["frames/gear"][()]
        cmd = f["frames/command"][()]
        n = len(gear)
        assert n > 20 and f["sensors/front/rgb"].shape[0] == n
    assert (gear == -1).sum() > n // 2  # the driver put it in reverse and backed in
    assert cmd[:, 0].max() > 0.3  # throttle from the held W key
    assert cmd[:, 1].max() > 0.5  # brake from the held S key
    v = subprocess.run([sys.executable, "-m", "collector.dataset.cli", "verify", str(path)],
                       capture_output=True, text=True)
    assert v.returncode == 0, v.stdout + v.stderr


def test_egl_that_fails_beside_the_window_falls_back_with_one_line(xserver, tmp_path):
    # SDL's GL-texture window surface (its default on X11) is what broke EGL: force it back.
    bad = {"SDL_FRAMEBUFFER_ACCELERATION": "1"}
    probe = subprocess.run([sys.executable, "-m", "scenarios.sim.glprobe", "--window"],
                           env=xserver.env(**bad), capture_output=True, text=True)
    if probe.returncode == 0:
        pytest.skip("this display's GL runs EGL beside SDL's GL window surface")
    proc = start(xserver, VIRTUAL + ["--time-limit", "4", "--out", str(tmp_path / "a")], **bad)
    rc, out, err = finish(proc)
    assert rc == 0, err
    warnings = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "using TinyRenderer" in warnings[0], err
    assert "beside the window" in warnings[0]

    proc = start(xserver, VIRTUAL + ["--renderer", "egl", "--out", str(tmp_path / "b")], **bad)
    rc, out, err = finish(proc)
    assert rc == 1
    lines = [ln for ln in err.splitlines() if ln.startswith("parking-collect:")]
    assert len(lines) == 1 and "--renderer tiny" in lines[0], err
    assert "Traceback" not in err


PARALLEL_SCHEDULE = """name = "kerb"
[[block]]
kind = "parallel"
slots = ["P-1"]
seeds = [0]
train = ["aligned"]
"""


def test_keyboard_parks_a_parallel_bay_and_review_and_verify_accept_it(xserver, tmp_path):
    """A human's keys (X events) park bay P-1, the first of the road's parallel bays: the
    car stands in the bay's line 3.5 m in front of it (no car parks there), reverse gear,
    back in between the kerb and the lane, brake; the judge (the parallel window, reverse
    gear) parks it, the review screen shows it and keeps it, verify accepts the file."""
    sched = tmp_path / "kerb.toml"
    sched.write_text(PARALLEL_SCHEDULE)
    out_dir = tmp_path / "data"
    proc = start(xserver, ["--schedule", str(sched), "--driver", "keyboard", "--no-tui",
                           "--limit", "1", "--time-limit", "30", "--max-attempts", "2",
                           "--review", "2", "--out", str(out_dir)])
    wid = xserver.find_window(TITLE, proc)
    xserver.keys(wid, ("sleep", 3.0), ("key", "q"), ("sleep", 0.3), ("down", "w"),
                 ("sleep", 2.2), ("up", "w"), ("down", "s"), ("sleep", 1.2), ("up", "s"))
    rc, out, err = finish(proc)  # the review (2 s) keeps the route unless told otherwise
    assert rc == 0, err
    assert "kerb-s000-P-1-w0-aligned: parked" in out
    path = out_dir / "kerb" / "kerb-s000-P-1-w0-aligned.h5"
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "complete"
        gear = f["frames/gear"][()]
        pose = f["frames/pose"][()]
        assert '"P-1"' in f.attrs["route_spec"]
    assert (gear == -1).sum() > len(gear) // 2 and gear[-1] == -1
    from scenarios.core import goal, lot

    s = lot.slot("P-1")
    err_ = goal.parking_error(pose[-1, 0], pose[-1, 1], pose[-1, 5], "P-1")
    assert goal.PARALLEL_SUCCESS_WINDOW.contains(err_) and abs(pose[-1, 1] - s.y) < 0.35
    v = subprocess.run([sys.executable, "-m", "collector.dataset.cli", "verify", str(path)],
                       capture_output=True, text=True)
    assert v.returncode == 0, v.stdout + v.stderr


@pytest.mark.slow
def test_keyboard_parallel_parks_p4_with_a_reverse_s_from_the_lane(xserver, tmp_path):
    """A human's keys (X events) parallel park bay P-4 between the parked cars of P-3 and
    P-5: the car starts in the road lane beside P-3 ("ahead"), reverse gear, back with right
    lock, straight, left lock (a reverse S), brake (tests.keytimeline.PARALLEL_PARK, checked
    offline in tests/test_keyboard_parallel.py); the judge (the parallel window, reverse
    gear) parks it, the review screen shows it and keeps it, verify accepts the file. Labels
    on: the labeller's parallel re-plans run beside the loop, which keeps its rate (at most
    5 late ticks, none over 100 ms), and every frame has its label."""
    sched = tmp_path / "kerb.toml"
    sched.write_text(PARALLEL_PARK_SCHEDULE)
    out_dir = tmp_path / "data"
    proc = start(xserver, ["--schedule", str(sched), "--driver", "keyboard", "--no-tui",
                           "--limit", "1", "--time-limit", "40", "--max-attempts", "1",
                           "--review", "2", "--out", str(out_dir)])  # labels on
    wid = xserver.find_window(TITLE, proc)
    # the loop catches up after a slow first frame by running ticks flat out (collector/
    # loop.py): the keys wait for a rendered view, then 3 s more, so they meet a paced loop
    deadline = time.monotonic() + 90
    while view_pixels(xserver.screenshot(wid)).astype(float).std() < 20:
        assert time.monotonic() < deadline and proc.poll() is None, "no rendered view"
        time.sleep(0.25)
    xserver.keys(wid, ("sleep", 3.0), *PARALLEL_PARK)
    rc, out, err = finish(proc)  # the review (2 s) keeps the route unless told otherwise
    assert rc == 0, err
    # key holds are wall-clock seconds: a loop far behind real time (a loaded machine)
    # turns them into other tick counts, and the line with "late ticks" says so
    assert "kerb-s000-P-4-w0-ahead: parked" in out, out
    # the labeller re-plans the parallel manoeuvre beside the loop (collector/labels.py):
    # the window keeps its rate
    late = re.search(r"(\d+) late ticks \(worst (\d+) ms\)", out)
    assert late is None or (int(late[1]) <= 5 and int(late[2]) <= 100), late[0]
    path = out_dir / "kerb" / "kerb-s000-P-4-w0-ahead.h5"
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "complete"
        gear = f["frames/gear"][()]
        pose = f["frames/pose"][()]
        cmd = f["frames/command"][()]
        label = f["frames/label"][()]
        assert '"P-4"' in f.attrs["route_spec"]
    assert not np.isnan(label).any()  # every frame labelled before the route was complete
    from scenarios.core import goal, lot

    assert abs(pose[0, 1] - lot.PARALLEL_LANE_Y) < 0.05  # started in the lane
    assert (gear == -1).sum() > len(gear) // 2 and gear[-1] == -1
    assert cmd[:, 2].min() <= -0.7 and cmd[:, 2].max() >= 0.7  # right lock, then left lock
    turned = np.abs(np.angle(np.exp(1j * (pose[:, 5] - np.pi))))
    assert turned.max() > np.radians(30)  # a reverse S, not a straight reverse
    err_ = goal.parking_error(pose[-1, 0], pose[-1, 1], pose[-1, 5], "P-4")
    assert goal.PARALLEL_SUCCESS_WINDOW.contains(err_)
    v = subprocess.run([sys.executable, "-m", "collector.dataset.cli", "verify", str(path)],
                       capture_output=True, text=True)
    assert v.returncode == 0, v.stdout + v.stderr


DYNAMIC_SCHEDULE = """name = "busy"
[[block]]
slots = ["2-2"]
seeds = [0]
agents = 2
train = ["aligned"]
"""


def test_keyboard_drives_a_dynamic_route_and_it_verifies_with_agent_poses(xserver, tmp_path):
    """A human's keys (X events) back the car into 2-2 while two pedestrians cross the aisle
    (one of them stops at its edge first), labels on as for any person: the route is
    parked, its /agents dataset holds both agents' poses on every frame and they moved,
    one came within 8 m of the car, and verify accepts the file."""
    out_dir = tmp_path / "data"
    rc, out, err = back_into_aligned_slot(xserver, tmp_path, DYNAMIC_SCHEDULE, out_dir,
                                          tap_first=True)
    assert rc == 0, err
    assert "busy-s000-2-2-w0-aligned-a2: parked" in out, out
    path = out_dir / "busy" / "busy-s000-2-2-w0-aligned-a2.h5"
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "complete"
        n = int(f.attrs["n_frames"])
        poses = f["agents"][()]
        ego = f["frames/pose"][()]
        kinds = [a["kind"] for a in __import__("json").loads(f.attrs["agents_json"])]
    assert kinds == ["pedestrian", "pedestrian"]
    assert poses.shape == (n, 2, 4) and np.isfinite(poses).all()
    assert (np.abs(np.diff(poses[:, :, 0], axis=0)).sum(axis=0) > 1.0).all()  # both walked
    gap = np.hypot(poses[:, :, 0] - ego[:, None, 0], poses[:, :, 1] - ego[:, None, 1])
    assert gap.min() < 8.0
    v = subprocess.run([sys.executable, "-m", "collector.dataset.cli", "verify", str(path)],
                       capture_output=True, text=True)
    assert v.returncode == 0, v.stdout + v.stderr
    assert "all good" in v.stdout
