"""One runner, one judge: the env, the collector and the closed-loop test agree.

A scripted route (a :class:`controls.drivers.ReplayDriver` of fixed 10 Hz commands) is
driven through the Gymnasium env, a collector route attempt and the closed-loop test's
episode, in the real pybullet world, and each reports the same verdict.
"""

import subprocess
import sys

import numpy as np
import pytest

from collector.pacing import PacingConfig
from collector.session import RouteRules, RouteSession
from collector.status import Requests, StatusBoard
from controls.drivers import ReplayDriver
from controls.expert.driver import ExpertDriver
from controls.expert import simulate_route
from scenarios.core import lot
from scenarios.core.clock import PHYSICS_HZ, TICKS_PER_CONTROL
from scenarios.env import E2EParkingEnv, EnvConfig
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.core.types import Stop
from scenarios.core.goal import Outcome
from scenarios.sim.kinematic import KinematicWorld
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.scene import generate_scene
from trainer.evaluation.episode import run_episode

SEED, TARGET, OFFSET = 0, "2-4", -4.8  # 2-3 and 2-5 are free in this scene


def task(target=TARGET) -> TaskSpec:
    return TaskSpec(f"t-{target}", "test", "test", SEED, target, 0, "middle-left",
                     lot.start_pose(TARGET, OFFSET))


def expert_commands(slot: str) -> list:
    """The expert's 10 Hz commands to park in ``slot`` from the task's start."""
    spec = generate_scene(SEED, TARGET, 0)
    assert slot in spec.free_slots()
    r = simulate_route(spec, slot, lot.start_pose(TARGET, OFFSET))
    assert r.outcome is Outcome.TSR, r.message
    return r.commands


def out_of_lot_commands() -> list:
    """Back out of the lot onto the road past column 1, brake, and stand there."""
    back = [(0.5, 0.0, 0.0, 1.0, 0.0)] * 70  # about 14 m at the 7.5 km/h governor
    return back + [(0.0, 1.0, 0.0, 1.0, 0.0)] * 10


def via_env(commands) -> str:
    env = E2EParkingEnv(EnvConfig(time_limit_s=30.0))
    try:
        env.reset(options=dict(target_slot=TARGET, start_offset=OFFSET, scene_seed=SEED,
                               weather=0))
        info = {}
        for k in range(400):
            c = commands[k] if k < len(commands) else (0.0, 1.0, 0.0, commands[-1][3], 0)
            _, _, term, trunc, info = env.step(np.array(c[:4], np.float32))
            if term or trunc:
                return info["outcome"]
        return info.get("outcome", "")
    finally:
        env.close()


def via_collector(commands, tmp_path) -> str:
    spec = task()
    session = RouteSession(spec, generate_scene(SEED, TARGET, 0), tmp_path / "r.h5",
                           ReplayDriver(commands), rules=RouteRules(time_limit_s=30.0,
                                                                    max_attempts=1),
                           loop=PacingConfig(PHYSICS_HZ, paced=False), board=StatusBoard(),
                           requests=Requests(),
                           meta=dict(route_id=spec.route_id, preset="test", split="test",
                                     driver="replay"))
    result = session.run()
    return result.reasons[0] if result.reasons else result.end.value


def via_eval(commands) -> str:
    return run_episode(task(), ReplayDriver(commands)).result.outcome


def as_tuples(commands):
    return [c.as_tuple() if hasattr(c, "as_tuple") else c for c in commands]


def test_wrong_slot_is_the_same_verdict_everywhere(tmp_path):
    cmds = as_tuples(expert_commands("2-5"))
    assert via_env(cmds) == "NTSR"
    assert via_eval(cmds) == "NTSR"
    assert via_collector(cmds, tmp_path) == "parked in the wrong slot 2-5"
    assert not (tmp_path / "r.h5").exists()  # a discarded attempt leaves no file


def test_out_of_lot_is_the_same_verdict_everywhere(tmp_path):
    cmds = out_of_lot_commands()
    assert via_env(cmds) == "OR"
    assert via_eval(cmds) == "OR"
    assert via_collector(cmds, tmp_path) == "out of the lot"


def test_parked_is_the_same_verdict_everywhere(tmp_path):
    cmds = as_tuples(expert_commands(TARGET))
    assert via_env(cmds) == "TSR"
    assert via_eval(cmds) == "TSR"
    assert via_collector(cmds, tmp_path) == "parked"
    assert (tmp_path / "r.h5").exists()


def test_runner_in_the_kinematic_world_matches_the_expert_check():
    spec = generate_scene(SEED, TARGET, 0)
    start = lot.start_pose(TARGET, OFFSET)
    r = simulate_route(spec, TARGET, start)
    world = KinematicWorld(spec)
    runner = EpisodeRunner(world, task(), ExpertDriver())
    v = runner.run()
    assert v.outcome is Outcome.TSR and v.time_s == pytest.approx(r.time_s)
    assert (world.state.x, world.state.y) == pytest.approx(tuple(r.trajectory[-1, 1:3]))


def test_freeze_stops_physics_and_end_ends_the_episode():
    class Pauser:
        name, ticks_per_act = "p", 1

        def reset(self, task, world):
            self.k = 0

        def act(self, obs):
            from scenarios.core.types import Decision

            self.k += 1
            if self.k <= 5:
                return Decision(Stop(0.5), freeze=True)
            return Decision(Stop(0.5), end="restart" if self.k > 9 else "")

    world = KinematicWorld(generate_scene(SEED, TARGET, 0))
    runner = EpisodeRunner(world, task(), Pauser(), EpisodeRules())
    v = runner.run()
    assert v.reason == "restart"
    assert runner.loop_ticks == 10 and runner.physics_ticks == 4
    assert runner.time == pytest.approx(4 / PHYSICS_HZ)


def test_control_hook_runs_at_10_hz():
    calls = []

    class Hook:
        def on_control(self, runner, d):
            calls.append(runner.physics_ticks)

    world = KinematicWorld(generate_scene(SEED, TARGET, 0))
    EpisodeRunner(world, task(), ReplayDriver([(0, 0, 0, 0, 0)]),
                  EpisodeRules(time_limit_s=2.0), hooks=[Hook()]).run()
    assert calls[:4] == [0, TICKS_PER_CONTROL, 2 * TICKS_PER_CONTROL, 3 * TICKS_PER_CONTROL]


def test_parking_eval_with_the_expert_imports_no_torch(tmp_path):
    code = ("import sys\n"
            "from trainer.evaluation import evaluate\n"
            f"rc = evaluate.main(['--driver', 'expert', '--slots', '2-4', '--starts', '1', "
            f"'--out', {str(tmp_path)!r}])\n"
            "print('RESULT', rc, sorted(m for m in sys.modules if m.split('.')[0] == 'torch'))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert "RESULT 0 []" in p.stdout, p.stdout + p.stderr
