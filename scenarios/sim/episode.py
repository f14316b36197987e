"""One episode runner for every driver: the tick loop, the judge, the time limit and hooks.

Every place that drives the car uses this loop: the collector's route attempts (human
devices, the scripted pad, the expert), the closed-loop test (the expert or a trained
model), the expert's route check in the kinematic model and the Gymnasium env::

    runner = EpisodeRunner(world, task, driver, EpisodeRules(), hooks=[recorder])
    verdict = runner.run()             # unpaced; or call runner.tick() from a paced loop

One ``tick()`` is one physics tick of ``scenarios.core.clock``. The driver is asked for a
decision every ``driver.ticks_per_act`` ticks (3 = 10 Hz for the expert and a model, 1
for human devices) and its command is held in between. What the decision says:

- ``Decision.command``: applied to the world;
- ``Decision.freeze``: no physics and no frame this tick (pause; a lost controller after
  the car has stopped); the episode clock stands still;
- ``Decision.end``: the episode ends now with this reason (restart, skip, quit).

After each physics step :class:`scenarios.core.goal.EpisodeJudge`, the only judge, decides:
collision, time limit, out of the lot, parked in the target or a wrong slot, stopped in a
failure window. Its verdict, a :class:`~scenarios.core.goal.EpisodeResult`, ends the episode.

Hooks (any object with some of these methods) see the loop without changing it:
``on_control(runner, decision)`` at every control tick before the step (the recorder's
10 Hz frame, a trajectory sample), ``on_tick(runner, step)`` after each physics step, and
``on_end(runner, verdict)`` once. The runner imports nothing outside ``scenarios``: a
command is anything with ``throttle, brake, steer, reverse, hand_brake``. The types it
speaks (``Decision``, ``Observation``, ``Driver``, ``World``, ``Stop``) are
:mod:`scenarios.core.types`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from scenarios.core import goal, lot
from scenarios.core.agents import for_task
from scenarios.core.clock import TICKS_PER_CONTROL
from scenarios.core.types import Decision, Driver, Observation, Stop, World

# The closed-loop test protocol (docs/original-pipeline.md, "Closed-loop test")
START_HOLD_S = 1.0  # zero control for the first second
STALL_STEPS = 10  # control steps of standstill before the boost
BOOST_STEPS = 10
BOOST_THROTTLE = 0.3
STALL_SPEED_KMH = 2.0


@dataclass(frozen=True)
class EpisodeRules:
    time_limit_s: float = goal.EPISODE_TIME_LIMIT_S  # s of episode time
    hold_s: float = goal.HOLD_TIME_S  # s stopped in a window to be judged
    out_of_lot_s: float = goal.OUT_OF_LOT_LIMIT_S
    failure_window: bool = True  # a stop in a failure window ends the episode
    start_hold_s: float = 0.0  # zero control this long before the driver takes over
    stall_boost: bool = False  # the closed-loop test's anti-stall rule

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError("time limit must be positive (seconds)")
        if self.hold_s < 0 or self.out_of_lot_s < 0 or self.start_hold_s < 0:
            raise ValueError("hold, out-of-lot and start-hold times must be >= 0")


TEST_PROTOCOL = EpisodeRules(start_hold_s=START_HOLD_S, stall_boost=True)


@dataclass
class EndedBy:
    """The end of an episode that the judge did not decide (the driver or the caller)."""

    reason: str
    time_s: float
    outcome: goal.Outcome | None = None  # no judge outcome


class StallBoost:
    """The original's anti-stall rule, as a pure state machine over control steps."""

    def __init__(self) -> None:
        self.still = 0
        self.boost_left = 0

    def apply(self, cmd, speed_kmh: float):
        if cmd.brake > 0.05:
            self.boost_left = 0
            self.still = 0
            return cmd
        if self.boost_left > 0:
            self.boost_left -= 1
            return _boosted(cmd)
        if cmd.throttle < 0.05 and speed_kmh < STALL_SPEED_KMH:
            self.still += 1
            if self.still > STALL_STEPS:
                self.still = 0
                self.boost_left = BOOST_STEPS - 1
                return _boosted(cmd)
        else:
            self.still = 0
        return cmd


def _boosted(cmd):
    try:
        return type(cmd)(BOOST_THROTTLE, 0.0, cmd.steer, cmd.reverse, cmd.hand_brake)
    except TypeError:
        return Stop(BOOST_THROTTLE, 0.0, cmd.steer, cmd.reverse, cmd.hand_brake)


class EpisodeRunner:
    """Drives one episode of ``task`` (a :class:`scenarios.tasks.taskspec.TaskSpec`) in ``world``.

    ``world`` is a :class:`scenarios.core.types.World`: the pybullet
    :class:`scenarios.sim.world.ParkingWorld` or the kinematic world of
    :mod:`scenarios.sim.kinematic`. ``reset_world=False`` keeps the world's current pose.
    """

    def __init__(self, world: World, task, driver: Driver, rules: EpisodeRules = EpisodeRules(),
                 hooks=(), reset_world: bool = True) -> None:
        self.world = world
        self.task = task
        self.driver = driver
        self.rules = rules
        self.hooks = list(hooks)
        if reset_world:
            world.reset(task.start_pose)
        world.set_agents(for_task(task, world.spec))  # its moving people and cars, from t = 0
        self.judge = goal.EpisodeJudge(task.target_slot, world.spec.free_slots(),
                                       rules.time_limit_s, rules.out_of_lot_s, rules.hold_s,
                                       rules.failure_window,
                                       getattr(task, "manoeuvre", lot.REVERSE_IN))
        self.boost = StallBoost() if rules.stall_boost else None
        self.loop_ticks = 0  # every tick(), frozen ones included
        self.physics_ticks = 0
        self.decision = Decision()
        self.command = Stop()  # the command applied now (after the hold and the boost)
        self.verdict: goal.EpisodeResult | EndedBy | None = None
        self.act_wall_s: list[float] = []  # wall time of each driver.act (AIT)
        driver.reset(task, world)

    # ------------------------------------------------------------------ the loop
    @property
    def time(self) -> float:
        """Episode time (s): physics ticks so far."""
        return self.physics_ticks * self.world.params.dt

    @property
    def done(self) -> bool:
        return self.verdict is not None

    def stop(self, reason: str) -> None:
        """End the episode from outside (a window closed, a skip request)."""
        if self.verdict is None:
            self._finish(EndedBy(reason, self.time))

    def tick(self) -> bool:
        """One loop tick. Returns False once the episode has ended."""
        if self.verdict is not None:
            return False
        k = self.loop_ticks
        self.loop_ticks += 1
        t = k * self.world.params.dt - self.rules.start_hold_s
        if k % self.driver.ticks_per_act == 0:
            if t < -1e-9:
                self.decision = Decision()
            else:
                w0 = time.perf_counter()
                self.decision = self.driver.act(Observation(self.world, self.world.state, t))
                self.act_wall_s.append(time.perf_counter() - w0)
                cmd = self.decision.command
                if self.boost is not None:
                    cmd = self.boost.apply(cmd, self.world.state.speed_kmh)
                self.command = cmd
        d = self.decision
        if t < -1e-9:
            self.command = Stop()
        if d.end:
            self._finish(EndedBy(d.end, self.time))
            return False
        if d.freeze:
            return True
        if self.physics_ticks % TICKS_PER_CONTROL == 0:
            for h in self.hooks:
                if hasattr(h, "on_control"):
                    h.on_control(self, d)
        step = self.world.step(self.command)
        self.physics_ticks += 1
        for h in self.hooks:
            if hasattr(h, "on_tick"):
                h.on_tick(self, step)
        s = step.state
        verdict = self.judge.update(self.time, s.x, s.y, s.yaw, s.speed_kmh,
                                    self.command.throttle, self.command.reverse,
                                    step.collisions, step.in_lot)
        if verdict is not None:
            self._finish(verdict)
            return False
        return True

    def run(self):
        """Tick until the episode ends (unpaced). Returns the verdict."""
        while self.tick():
            pass
        return self.verdict

    def _finish(self, verdict) -> None:
        self.verdict = verdict
        for h in self.hooks:
            if hasattr(h, "on_end"):
                h.on_end(self, verdict)

    @property
    def mean_act_s(self) -> float:
        return sum(self.act_wall_s) / len(self.act_wall_s) if self.act_wall_s else math.nan


@dataclass
class Trajectory:
    """Hook: the pose at every control tick with the decision's command, [t, x, y, yaw,
    speed, throttle, brake, steer, reverse], and the last pose, [t, x, y, yaw, speed]."""

    points: list = field(default_factory=list)

    def on_control(self, runner: EpisodeRunner, decision: Decision) -> None:
        self.points.append(_point(runner.time, runner.world.state) + _command(decision))

    def on_end(self, runner: EpisodeRunner, verdict) -> None:
        self.points.append(_point(verdict.time_s, runner.world.state))


def _command(decision: Decision) -> list[float]:
    """[throttle, brake, steer, reverse] of a decision's command (what the driver chose)."""
    c = decision.command
    return [round(float(getattr(c, "throttle", 0.0)), 3), round(float(getattr(c, "brake", 0.0)), 3),
            round(float(getattr(c, "steer", 0.0)), 3), float(bool(getattr(c, "reverse", False)))]


def _point(t: float, s) -> list[float]:
    """[t s, x m, y m, yaw rad, speed km/h], rounded to what a plot or a check needs."""
    return [round(t, 3), round(s.x, 4), round(s.y, 4), round(s.yaw, 5), round(s.speed_kmh, 3)]
