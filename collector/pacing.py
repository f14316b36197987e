"""The fixed-rate loop: call ``tick(k)`` at ``hz``, paced to real time or as fast as possible.

Paced, each tick has a deadline ``start + (k + 1) / hz``; the loop sleeps until it, and a
tick that ends past its deadline is an *overrun*. A late loop never skips ticks (the
simulation and the recording follow ticks, not the wall clock): it runs the next ones
without sleeping until it has caught up, so the data is the same paced or not and a slow
tick only shows as lag. ``PacingStats`` reports the overruns and the worst lag.

A ``stop`` event (:attr:`collector.status.Requests.stopped`: Ctrl-C, SIGTERM, the
dashboard closed) ends the loop before its next tick, and a paced loop waits on it
instead of sleeping, so a stop is seen within one tick however the tick function is
busy with its own requests.

Collaborators come in as arguments (the tick function, the clock and the sleep), so the
loop is tested without pygame and without waiting.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from scenarios.core.clock import PHYSICS_HZ


@dataclass(frozen=True)
class PacingConfig:
    hz: float = PHYSICS_HZ  # ticks per second (scenarios.core.clock)
    paced: bool = True  # sleep to real time (human drivers) or run flat out (expert)

    def __post_init__(self) -> None:
        if not self.hz > 0:
            raise ValueError("PacingConfig.hz must be positive")


@dataclass
class PacingStats:
    ticks: int = 0
    overruns: int = 0  # paced ticks that ended after their deadline
    max_lag_s: float = 0.0  # worst lateness of a tick's end behind its deadline
    busy_s: float = 0.0  # time spent inside tick()
    wall_s: float = 0.0
    stopped: bool = False  # ended by the stop event, not by tick()

    @property
    def ticks_per_s(self) -> float:
        return self.ticks / self.wall_s if self.wall_s > 0 else 0.0

    def merge(self, other: "PacingStats") -> None:
        self.ticks += other.ticks
        self.overruns += other.overruns
        self.max_lag_s = max(self.max_lag_s, other.max_lag_s)
        self.busy_s += other.busy_s
        self.wall_s += other.wall_s


def run_fixed_rate(tick: Callable[[int], bool], config: PacingConfig, *,
                   clock: Callable[[], float] = time.perf_counter,
                   sleep: Callable[[float], None] = time.sleep,
                   max_ticks: int | None = None,
                   stop: threading.Event | None = None) -> PacingStats:
    """Call ``tick(k)`` for k = 0, 1, ... until it returns False (or ``max_ticks``, or
    ``stop`` is set: ``PacingStats.stopped``)."""
    if stop is not None and sleep is time.sleep:
        sleep = stop.wait  # a paced loop wakes at once when stopped
    period = 1.0 / config.hz
    stats = PacingStats()
    start = clock()
    k = 0
    try:
        while max_ticks is None or k < max_ticks:
            if stop is not None and stop.is_set():
                stats.stopped = True
                break
            t0 = clock()
            go_on = tick(k)
            t1 = clock()
            stats.busy_s += t1 - t0
            stats.ticks += 1
            k += 1
            if config.paced:
                deadline = start + k * period
                lag = t1 - deadline
                if lag > 0:
                    stats.overruns += 1
                    stats.max_lag_s = max(stats.max_lag_s, lag)
                elif go_on:
                    sleep(deadline - t1)
            if not go_on:
                break
    finally:
        stats.wall_s = clock() - start
    return stats
