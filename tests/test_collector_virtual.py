"""The virtual controller through the real pygame event queue: a route driven to a complete
HDF5 file, restarts and time limits, and a controller lost mid-route."""

import re
import threading
import time

import numpy as np
import pytest

from collector.cli import main
from controls.drivers import DriverConfig, make_driver
from collector.pacing import PacingConfig
from collector.dataset.routefile import RouteFile, list_routes
from collector.dataset.schemacheck import validate_route_file
from collector.session import RouteEnd, RouteRules, RouteSession
from collector.status import Requests, StatusBoard
from controls.command import FULL_BRAKE
from controls.expert import simulate_route
from scenarios.tasks.custom import load_custom_schedule
from scenarios.core.scene import generate_scene
from collector_helpers import FAST_ARGS, commands_to_script, write_schedule


@pytest.fixture
def route(tmp_path):
    sched = load_custom_schedule(write_schedule(tmp_path))
    spec = sched.routes[0]
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather)
    expert = simulate_route(scene, spec.target_slot, spec.start_pose, spec.style,
                            spec.speed_limit_kmh)
    assert expert.parked
    return sched, spec, scene, expert


def test_virtual_pad_drives_a_complete_route(capsys, tmp_path, route):
    sched, spec, scene, expert = route
    script = tmp_path / "replay.toml"
    script.write_text(commands_to_script(expert.commands))
    rc = main(["--schedule", str(tmp_path / "tiny.toml"), "--driver", "virtual", "--script",
               str(script), "--fast", "--limit", "1", "--render-workers", "0",
               "--out", str(tmp_path / "out"), *FAST_ARGS])
    out, err = capsys.readouterr()
    assert rc == 0, err
    [path] = list_routes(tmp_path / "out" / "tiny")
    assert validate_route_file(path, require_complete=True) == []
    with RouteFile(path) as rf:
        f = rf.load_frames()
        n = rf.n_frames
        assert rf.attrs["driver"] == "virtual"
        # the pad's quantised commands are the expert's, frame for frame
        assert np.allclose(f["command"], [c.as_tuple() for c in expert.commands[:n]])
        # and the raw input really came through the gamepad mapping (not quantised)
        assert not np.allclose(f["raw_input"][:, :3], f["command"][:, :3])
        assert np.allclose(f["raw_input"][:, :3], f["command"][:, :3], atol=0.01)
        assert rf.camera("rear").rgb.shape == (n, 36, 48, 3)
        assert rf.bev.shape == (n, 200, 200)
    assert "parked in" in out


def test_recording_starts_at_the_first_input(capsys, tmp_path, route):
    """A pad left untouched for 2 s: the world waits, nothing is recorded, the wait is
    reported; the route is frame for frame the one driven at once."""
    sched, spec, scene, expert = route
    script = tmp_path / "late.toml"
    script.write_text(re.sub(r"^t = ([0-9.]+)$", lambda m: f"t = {float(m[1]) + 2.0:.6f}",
                             commands_to_script(expert.commands), flags=re.M))
    rc = main(["--schedule", str(tmp_path / "tiny.toml"), "--driver", "virtual", "--script",
               str(script), "--fast", "--limit", "1", "--sensors", "none",
               "--out", str(tmp_path / "out"), *FAST_ARGS])
    out, err = capsys.readouterr()
    assert rc == 0, err
    routes = sorted((tmp_path / "out" / "tiny").glob("*.h5"))  # drive_only: no sensors
    assert len(routes) == 1, out
    with RouteFile(routes[0]) as rf:
        f = rf.load_frames()
        n = rf.n_frames
        assert f["time"][0] == 0.0  # the first frame is the first input's
        assert np.allclose(f["command"], [c.as_tuple() for c in expert.commands[:n]])
        assert rf.attrs["idle_s"] == pytest.approx(2.0, abs=0.02)
        assert rf.attrs["park_time_s"] == pytest.approx(expert.park_time_s, abs=0.2)
    assert "2.0 s idle before the first input (not recorded)" in out


def test_restart_and_time_limit_discard_attempts(capsys, tmp_path, route):
    script = tmp_path / "restart.toml"
    script.write_text('[[step]]\nt = 0\nrighttrigger = 0.6\n'
                      '[[step]]\nt = 1.0\ntap = ["y"]\n')  # Y = restart the route
    rc = main(["--schedule", str(tmp_path / "tiny.toml"), "--driver", "virtual", "--script",
               str(script), "--fast", "--limit", "1", "--max-attempts", "2",
               "--time-limit", "3", "--out", str(tmp_path / "out"), *FAST_ARGS])
    out, err = capsys.readouterr()
    assert rc == 0, err
    folder = tmp_path / "out" / "tiny"
    assert list(folder.glob("*.h5*")) == []  # no file: every attempt was discarded
    assert out.count("discarded (restart)") == 2
    assert "given up after 2 attempt(s)" in out and "2 attempts discarded" in out


def session(spec, scene, path, script_text, tmp_path, requests=None, frames=None, events=None):
    script = tmp_path / "s.toml"
    script.write_text(script_text)
    driver = make_driver(DriverConfig("virtual", str(script)))
    driver.connect()
    board = StatusBoard()
    s = RouteSession(spec, scene, path, driver, rules=RouteRules(time_limit_s=40, max_attempts=1),
                     loop=PacingConfig(30.0, paced=False), board=board,
                     requests=requests or Requests(), meta={"route_id": spec.route_id,
                                                            "preset": "tiny", "split": "train",
                                                            "driver": "virtual"},
                     on_event=(events.append if events is not None else None),
                     on_frame=(frames.append if frames is not None else None))
    return s, driver


def test_controller_lost_pauses_the_route_and_resumes(tmp_path, route):
    """Unplugged while standing at the gear change: the route pauses (loop ticks run, no
    physics, no frames) and resumes on reconnection; the drive is the expert's exactly."""
    sched, spec, scene, expert = route
    tr = expert.trajectory
    k = next(i for i in range(5, len(expert.commands)) if abs(tr[3 * i, 4]) * 3.6 < 0.1)
    pause = 2.0  # s the controller is away
    cmds = expert.commands
    text = commands_to_script(cmds[:k + 1], extra={k: ["unplug = true"]})
    rest = commands_to_script(cmds, name="x").split("[[step]]")[1:]  # steps 0..N-1
    out = [text]
    for i in range(k, len(cmds)):  # step k again (plugged back), then the rest, all shifted
        lines = [ln for ln in rest[i].strip().splitlines() if not ln.startswith("tap")
                 or i != k]
        lines[0] = f"t = {i * 0.1 + pause:.6f}"
        if i == k:  # plugged back one tick before the drive goes on
            out.append(f"[[step]]\nt = {i * 0.1 + pause - 1 / 30 - 0.001:.6f}\nplug = true\n")
        out.append("[[step]]\n" + "\n".join(lines) + "\n")
    events, frames = [], []
    path = tmp_path / "r.h5"
    s, driver = session(spec, scene, path, "".join(out), tmp_path, frames=frames, events=events)
    try:
        res = s.run()
    finally:
        driver.close()
    assert res.end is RouteEnd.PARKED, res.reasons
    assert any("controller lost" in e for e in events)
    assert any("controller back" in e for e in events)
    with RouteFile(path) as rf:
        f = rf.load_frames()
        n = rf.n_frames
    assert np.allclose(np.diff(f["time"]), 0.1)  # no frame while paused, none missing
    assert np.allclose(f["command"], [c.as_tuple() for c in cmds[:n]])
    physics_ticks = 3 * (n - 1) + 1
    assert res.loop.ticks - physics_ticks >= int(pause * 30) - 3  # the loop ran on, paused


def test_controller_lost_while_moving_brakes_then_pauses(tmp_path, route):
    sched, spec, scene, expert = route
    requests = Requests()
    frames = []
    text = ('[[step]]\nt = 0\nrighttrigger = 0.8\n'
            '[[step]]\nt = 2.0\nunplug = true\n')
    s, driver = session(spec, scene, tmp_path / "m.h5", text, tmp_path, requests=requests,
                        frames=frames)
    done = threading.Event()

    def skip_once_paused():  # wall clock: the route stays paused while the loop runs on
        while not done.is_set() and not (frames and frames[-1]["time"] >= 2.0):
            time.sleep(0.02)  # on a loaded machine the drive itself may take seconds
        if not done.wait(1.5):
            requests.post("skip")

    poster = threading.Thread(target=skip_once_paused, daemon=True)
    poster.start()
    try:
        res = s.run()
    finally:
        done.set()
        poster.join()
        driver.close()
    assert res.end is RouteEnd.SKIPPED
    t = np.array([fr["time"] for fr in frames])
    speed = np.array([fr["speed_kmh"] for fr in frames])
    cmd = np.array([fr["command"] for fr in frames])
    lost = t >= 2.0 - 1e-9
    assert speed[~lost].max() > 3  # it was driving
    assert np.allclose(cmd[lost], FULL_BRAKE.as_tuple())  # then full brake
    # full brake from 7.5 km/h stops within 0.3 s: a few braking frames, slowing down
    assert 1 <= lost.sum() <= 4 and np.all(np.diff(speed[lost]) < 0)
    assert t[-1] < 3.5  # then paused: no more frames though the loop ran on for 1.5 s wall
    assert res.loop.ticks > 3 * len(frames) + 300
    assert not (tmp_path / "m.h5").exists() and not (tmp_path / "m.h5.partial").exists()
