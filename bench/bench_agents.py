"""What moving agents cost a physics tick, as a ratio against the same ticks without them.

    python bench/bench_agents.py [--rounds 5]

One dynamic task (6 agents, the dynamic protocol's task 7): the expert's commands for it
are recorded once in the kinematic world (with the agents: it yields to them), then
replayed in one pybullet
world twice per round: with no agents (``set_agents(())``) and with the task's six. Each
replay times ``world.step`` (the vehicle, the ego body, pybullet's collision queries)
plus ``EpisodeJudge.update`` over the whole route, the judge's verdict ignored. The
ego drives past the agents, so the near-ego contact tests run too. The issue's target:
with 6 agents a tick costs no more than 1.3x a tick without agents.
"""

from __future__ import annotations

import argparse
import time

from scenarios.core import agents as ag
from scenarios.core import goal
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.sim.kinematic import KinematicWorld
from scenarios.tasks.presets import protocol_schedule
from scenarios.core.scene import generate_scene
from scenarios.sim.world import ParkingWorld

TASK = protocol_schedule("dynamic").routes[7]


def expert_commands() -> list:
    """The expert's applied command at every physics tick of TASK (kinematic world)."""
    from controls.expert.driver import ExpertDriver

    class Log:
        def __init__(self) -> None:
            self.commands = []

        def on_tick(self, runner, step) -> None:
            self.commands.append(runner.command)

    spec = generate_scene(TASK.seed, TASK.target_slot)
    log = Log()
    with KinematicWorld(spec) as w:
        EpisodeRunner(w, TASK, ExpertDriver(), EpisodeRules(), hooks=[log]).run()
    return log.commands


def replay(world, commands, agents) -> float:
    world.reset(TASK.start_pose)
    world.set_agents(agents)
    j = goal.EpisodeJudge(TASK.target_slot, world.spec.free_slots(), 1e9)
    t0 = time.perf_counter()
    for k, c in enumerate(commands):
        r = world.step(c)
        s = r.state
        j.update((k + 1) * world.params.dt, s.x, s.y, s.yaw, s.speed_kmh, c.throttle,
                 c.reverse, r.collisions, r.in_lot)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    rounds = ap.parse_args().rounds
    commands = expert_commands()
    spec = generate_scene(TASK.seed, TASK.target_slot)
    agents = ag.for_task(TASK, spec)
    with ParkingWorld(spec, renderer="tiny") as world:
        replay(world, commands, agents)  # warm up
        without, with_ = [], []
        for _ in range(rounds):  # interleaved, so a slower moment hits both
            without.append(replay(world, commands, ()))
            with_.append(replay(world, commands, agents))
    n = len(commands)
    b, a = min(without), min(with_)
    print(f"task {TASK.route_id}: {n} physics ticks, {len(agents)} agents")
    print(f"no agents  {b / n * 1e6:7.1f} us/tick ({n / b:7.0f} ticks/s)")
    print(f"6 agents   {a / n * 1e6:7.1f} us/tick ({n / a:7.0f} ticks/s)")
    print(f"ratio      {a / b:.2f}x a tick without agents (target <= 1.30x)")


if __name__ == "__main__":
    main()
