"""Moving agents: scripted per task (deterministic, in a fresh process too), contacts judged
by the standing rule in the real pybullet world, recorded per frame in the route file and
read back by verify and inspect, asked for by TOML blocks, presets and the dynamic
protocol; the paper's tasks stay agent-free."""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import h5py
import numpy as np
import pytest
from collector_helpers import write_schedule

from collector.cli import main as collect_main
from collector.dataset.inspect import inspect_dataset
from collector.dataset.routefile import RouteFile, list_routes
from collector.dataset.schemacheck import validate_route_file
from scenarios.core import agents as ag
from scenarios.core import lot
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.core.types import Decision, Stop
from scenarios.tasks.presets import PROTOCOLS, ScheduleError, get_schedule, protocol_schedule
from scenarios.tasks.custom import parse_custom_schedule
from scenarios.core.scene import generate_scene
from scenarios.sim.world import ParkingWorld

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

DYN = protocol_schedule("dynamic")


def _digest(agents) -> str:
    h = hashlib.sha256()
    for a in agents:
        h.update(json.dumps(a.to_dict(), sort_keys=True).encode())
        h.update(np.ascontiguousarray(a.track).tobytes())
    return h.hexdigest()


def test_the_same_task_moves_its_agents_the_same_way_in_a_fresh_process():
    task = DYN.routes[7]
    spec = generate_scene(task.seed, task.target_slot)
    first = ag.for_task(task, spec)
    assert [a.role for a in first] == ["aisle", "leaving", "crossing", "waiting", "crossing",
                                       "waiting"]
    assert _digest(first) == _digest(ag.for_task(task, spec))
    code = ("import sys; sys.path.insert(0, 'tests');"
            "from test_agents import DYN, _digest; from scenarios.core import agents as ag;"
            "from scenarios.core.scene import generate_scene; t = DYN.routes[7];"
            "print(_digest(ag.for_task(t, generate_scene(t.seed, t.target_slot))))")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert out.stdout.strip().splitlines()[-1] == _digest(first)
    # another task draws other motion; the paper's task (no agents) has none
    other = DYN.routes[8]
    assert _digest(ag.for_task(other, generate_scene(other.seed, other.target_slot))) != \
        _digest(first)
    assert ag.for_task(protocol_schedule("paper").routes[7], spec) == ()


def test_scripts_keep_clear_of_the_scene_each_other_and_the_start():
    for task in DYN.routes[::12]:
        spec = generate_scene(task.seed, task.target_slot)
        agents = ag.for_task(task, spec)
        assert 1 <= len(agents) <= 6
        p = task.start_pose
        assert not ag._problem(list(agents), ag._static_boxes(spec),
                               np.array([[p.x, p.y, p.yaw, 2.45, 1.03]]))
        for a in agents:
            if a.kind == ag.PEDESTRIAN:  # walking pace, across the aisle
                v = np.hypot(*np.diff(a.track[:, :2], axis=0).T) / ag.GRID_S
                assert v.max() <= 1.5 + 1e-6 and v.max() >= 1.0 - 1e-6
                xs = a.track[a.track[:, 3] > 0.5, 0]
                assert xs.min() < lot.AISLE_X_MIN and xs.max() > lot.AISLE_X_MAX
            if a.role == "leaving":  # it starts in its slot and leaves along the aisle
                s = lot.slot(a.replaces)
                assert math.hypot(a.track[0, 0] - s.x, a.track[0, 1] - s.y) < 1e-6
                assert a.track[-1, 3] == 0.0 and not lot.in_lot(*a.track[-1, :2])


class Hold:
    """Stands on the brake (or drives a constant command from ``go_at`` s)."""

    name, ticks_per_act = "hold", 3

    def __init__(self, go_at: float = math.inf, command=Stop(throttle=0.4)) -> None:
        self.go_at, self.command = go_at, command

    def reset(self, task, world) -> None: ...

    def act(self, obs) -> Decision:
        return Decision(self.command if obs.t >= self.go_at else Stop(brake=1.0))


def _crossing(task, t_at_ego: float, x_from: float = lot.MEDIAN_34_X) -> ag.Agent:
    """A pedestrian walking across the aisle through the ego's start at 1.2 m/s, at the
    ego's centre line at ``t_at_ego``."""
    p = task.start_pose
    t = np.arange(0.0, ag.SCRIPT_S, ag.GRID_S)
    x = np.clip(p.x + (t - t_at_ego) * 1.2, x_from, lot.MEDIAN_12_X)
    track = np.column_stack([x, np.full_like(t, p.y), np.zeros_like(t), np.ones_like(t)])
    return ag.Agent("pedestrian 1", ag.PEDESTRIAN, "crossing", 0.25, 0.3, 1.75,
                    (0.8, 0.2, 0.2), track=track)


@pytest.fixture(scope="module")
def world():
    task = protocol_schedule("paper").routes[2]
    w = ParkingWorld(generate_scene(task.seed, task.target_slot), renderer="tiny")
    yield task, w
    w.close()


def _run(world, task, driver, agents, limit=12.0):
    runner = EpisodeRunner(world, task, driver, EpisodeRules(time_limit_s=limit))
    world.set_agents(agents)  # after the runner's own set_agents (the task has none)
    return runner, runner.run()


def test_a_pedestrian_walking_into_a_standing_ego_is_not_a_collision(world):
    task, w = world
    runner, verdict = _run(w, task, Hold(), [_crossing(task, 4.0)], limit=10.0)
    assert verdict.outcome == "TR"  # it walked through; the car stood: no CR
    assert runner.judge.excused and runner.judge.excused[0][1] == "pedestrian 1"
    assert 2.0 < runner.judge.excused[0][0] < 4.0


def test_driving_into_a_pedestrian_ends_the_attempt_as_a_collision(world):
    task, w = world
    # the pedestrian stands 5 m ahead of the ego in the aisle; the ego drives into it
    p = task.start_pose
    t = np.arange(0.0, ag.SCRIPT_S, ag.GRID_S)
    ahead = (p.x + 5.0 * math.cos(p.yaw), p.y + 5.0 * math.sin(p.yaw))
    track = np.column_stack([np.full_like(t, ahead[0]), np.full_like(t, ahead[1]),
                             np.zeros_like(t), np.ones_like(t)])
    ped = ag.Agent("pedestrian 1", ag.PEDESTRIAN, "waiting", 0.25, 0.3, 1.75, (0.2, 0.3, 0.8),
                   track=track)
    runner, verdict = _run(w, task, Hold(go_at=0.0), [ped])
    assert verdict.outcome == "CR" and verdict.collided_with == "pedestrian 1"
    assert not runner.judge.excused
    # the same drive without the pedestrian goes on (so it was the pedestrian)
    runner, verdict = _run(w, task, Hold(go_at=0.0), [], limit=3.0)
    assert verdict.outcome == "TR"


def test_the_leaving_car_replaces_its_parked_twin_and_comes_back_after(world):
    task = DYN.routes[7]
    w = ParkingWorld(generate_scene(task.seed, task.target_slot), renderer="tiny")
    try:
        w.reset(task.start_pose)
        agents = ag.for_task(task, w.spec)
        leaving = next(a for a in agents if a.role == "leaving")
        w.set_agents(agents)
        twin = next(b for b, o in w.body_obstacle.items() if o.name == f"car {leaving.replaces}")
        assert twin in w.hidden_bodies
        assert w.client.getBasePositionAndOrientation(twin)[0][2] == ag.GONE_Z
        assert len(w.agent_bodies) == len(agents)
        w.set_agents(())
        assert not w.hidden_bodies and not w.agent_bodies
        assert w.client.getBasePositionAndOrientation(twin)[0][2] == 0.0
    finally:
        w.close()


def test_a_dynamic_route_records_agent_poses_on_every_frame(tmp_path, capsys):
    sched = write_schedule(tmp_path, """\
name = "dyn"
[[block]]
slots = ["2-4"]
seeds = [1]
agents = 2
train = ["near-left"]
""", "dyn.toml")
    out = tmp_path / "data"
    rc = collect_main(["--schedule", str(sched), "--driver", "expert", "--headless", "--no-tui",
                       "--image-size", "48x36", "--render-workers", "0", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    (path,) = list_routes(out)
    assert path.name == "dyn-s001-2-4-w0-near-left-a2.h5"
    with RouteFile(path) as rf:
        poses, dicts, n = rf.agent_poses(), rf.agents, rf.n_frames
        spec = json.loads(rf.h5.attrs["route_spec"])
        t = rf.frames["time"][()]
    assert spec["agents"] == 2 and [d["kind"] for d in dicts] == ["pedestrian", "pedestrian"]
    assert poses.shape == (n, 2, 4) and np.isfinite(poses).all()
    # the recorded poses are the script's at each frame's time
    from scenarios.tasks.taskspec import TaskSpec

    script = ag.for_task(TaskSpec.from_dict(spec), generate_scene(1, "2-4"))
    for k in (0, n // 2, n - 1):
        assert np.allclose(poses[k], ag.poses_at(script, t[k]), atol=1e-9)
    assert validate_route_file(path) == []
    s = inspect_dataset(out)
    assert s["agents"] == {"routes": 1, "by_kind": {"pedestrian": 2}, "frames_with_poses": n}
    # a missing pose row is reported, in one line naming the dataset
    with h5py.File(path, "a") as h5:
        h5["agents"].resize(n - 1, axis=0)
    problems = validate_route_file(path)
    assert len(problems) == 1 and "/agents shape" in problems[0]


def test_agents_in_schedules_recipes_and_the_dynamic_protocol():
    s = parse_custom_schedule({"block": [{"slots": ["2-4"], "seeds": [1], "agents": 3,
                                          "train": ["near-left"]}]})
    assert s.routes[0].agents == 3 and s.routes[0].route_id.endswith("-a3")
    for bad in (9, -1, "six", True):
        with pytest.raises(ScheduleError, match=r"block\[0\]\.agents: .* 0\.\.8"):
            parse_custom_schedule({"block": [{"slots": ["2-4"], "seeds": [1], "agents": bad,
                                              "train": ["near-left"]}]})
    dyn = get_schedule("dynamic")
    g = get_schedule("gen2b")
    assert len(dyn) == len(g) and {r.agents for r in dyn} == {6}
    assert [r.route_id for r in dyn] == [r.route_id + "-a6" for r in g]
    assert "dynamic" in PROTOCOLS
    paper = protocol_schedule("paper")
    assert len(DYN) == len(paper) == 96 and {r.agents for r in paper} == {0}
    for a, b in zip(paper, DYN):
        assert replace(a, route_id=b.route_id, agents=6) == b
    # a paper route's spec serialises as it always did (no agents key)
    assert "agents" not in paper.routes[0].to_dict() and DYN.routes[0].to_dict()["agents"] == 6


def test_an_unknown_protocol_is_one_line_and_exit_2():
    out = subprocess.run([sys.executable, "-m", "trainer.evaluation.evaluate", "--driver",
                          "expert", "--protocol", "busy", "--out", "/tmp/never-written"],
                         capture_output=True, text=True)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "busy" in lines[0] and "dynamic" in lines[0], out.stderr


def test_a_failed_dynamic_task_comes_back_as_a_route_with_agents():
    import tomllib

    from trainer.evaluation.failures import failure_schedule

    text = failure_schedule([{"route_id": "test-e0-s000-2-1-w0-far-left-a6", "outcome": "CR",
                              "slot": "2-1", "start": "far-left", "seed": 0}])
    (route,) = parse_custom_schedule(tomllib.loads(text)).routes
    assert route.agents == 6 and route.route_id.endswith("-far-left-a6")
    paper = failure_schedule([{"route_id": "test-e0-s000-2-1-w0-far-left", "outcome": "CR",
                               "slot": "2-1", "start": "far-left", "seed": 0}])
    assert "agents" not in paper


def test_the_env_takes_agents_as_a_reset_option():
    from scenarios.env import EnvConfig, make_env

    env = make_env(config=EnvConfig(renderer="tiny"))
    try:
        _, info = env.reset(seed=0, options={"target_slot": "2-4", "start_offset": -8.0,
                                             "scene_seed": 1, "agents": 2})
        assert info["agents"].shape == (2, 4)
        for _ in range(5):  # standing on the brake: the agents follow their script
            _, _, term, trunc, info2 = env.step([0.0, 1.0, 0.0, 0.0])
        assert np.allclose(info2["agents"], ag.poses_at(env.world.agents, 0.5))
        _, info = env.reset(seed=0, options={"target_slot": "2-4", "scene_seed": 1})
        assert info["agents"].shape == (0, 4)
    finally:
        env.close()


def test_parking_scene_shows_a_tasks_agents_at_a_time(tmp_path, capsys):
    from scenarios.cli import main as scene_main

    out = tmp_path / "busy"
    assert scene_main(["--seed", "3", "--slot", "3-9", "--agents", "6", "--time", "5",
                       "--out", str(out)]) == 0
    doc = json.loads((out / "scene.json").read_text())
    assert doc["time_s"] == 5.0 and len(doc["agents"]) == 6
    assert {a["kind"] for a in doc["agents"]} == {"pedestrian", "car"}
    assert all(len(a["pose"]) == 4 for a in doc["agents"])
    assert scene_main(["--seed", "3", "--slot", "3-9", "--agents", "9", "--out",
                       str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--agents must be 0..8" in err[0]
    assert not (tmp_path / "no").exists()


def test_the_window_and_dashboard_line_names_the_agents():
    from collector.status import RouteStatus
    from collector.viewfmt import route_details

    assert "6 agents" in route_details(RouteStatus(route_id="r", seed=1, agents=6))
    assert "agents" not in route_details(RouteStatus(route_id="r", seed=1))
