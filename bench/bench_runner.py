"""The episode runner's overhead against bare world steps, as a ratio.

    python bench/bench_runner.py [--ticks 3000]

Three loops over the same ticks and the same constant command, in one run:
- bare: ``world.step(cmd)`` only;
- bare + judge: the step and ``EpisodeJudge.update`` (what every loop needs anyway);
- runner: ``EpisodeRunner.tick()`` with a driver and a 10 Hz hook.
In the pybullet world (collisions by pybullet) and in the kinematic world (box checks).
"""

from __future__ import annotations

import argparse
import time

from scenarios.core import goal, lot
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.core.types import Decision, Stop
from scenarios.sim.kinematic import KinematicWorld
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.scene import generate_scene
from scenarios.sim.world import ParkingWorld

CMD = Stop(0.0, 0.0, 0.2, False)  # standing still, wheels turned: no verdict, no collision


class Constant:
    name, ticks_per_act = "constant", 3

    def reset(self, task, world) -> None: ...

    def act(self, obs) -> Decision:
        return Decision(CMD, CMD)


class Hook:
    n = 0

    def on_control(self, runner, d) -> None:
        self.n += 1


def bare(world, ticks: int, judge: bool) -> float:
    world.reset(TASK.start_pose)
    j = goal.EpisodeJudge(TASK.target_slot, world.spec.free_slots(), 1e9)
    t0 = time.perf_counter()
    for k in range(ticks):
        r = world.step(CMD)
        if judge:
            s = r.state
            j.update((k + 1) * world.params.dt, s.x, s.y, s.yaw, s.speed_kmh, CMD.throttle,
                     CMD.reverse, r.collisions, r.in_lot)
    return time.perf_counter() - t0


def runner(world, ticks: int) -> float:
    r = EpisodeRunner(world, TASK, Constant(), EpisodeRules(time_limit_s=1e9), hooks=[Hook()])
    t0 = time.perf_counter()
    for _ in range(ticks):
        r.tick()
    return time.perf_counter() - t0


TASK = TaskSpec("bench", "bench", "test", 3, "2-4", 0, "far-left", lot.start_pose("2-4", -8.0))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=3000)
    n = ap.parse_args().ticks
    spec = generate_scene(3, "2-4", 0)
    for name, world in (("pybullet", ParkingWorld(spec, renderer="tiny")),
                        ("kinematic", KinematicWorld(spec))):
        bare(world, 200, True)  # warm up
        b = min(bare(world, n, False) for _ in range(3))
        bj = min(bare(world, n, True) for _ in range(3))
        rn = min(runner(world, n) for _ in range(3))
        print(f"{name:9s} bare {n / b:8.0f} ticks/s | bare+judge {n / bj:8.0f} ticks/s | "
              f"runner {n / rn:8.0f} ticks/s | runner/bare-time {rn / b:.2f}x, "
              f"runner/(bare+judge) {rn / bj:.2f}x")
        world.close()


if __name__ == "__main__":
    main()
