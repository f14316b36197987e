"""The expert's labels of a route, inside the drive loop or beside it.

Every recorded frame carries the label of a labelling :class:`controls.expert.Expert` built
for the attempt: ``Expert.label(state, world)`` on the true state, called once per frame in
frame order. A label may re-plan (the car left the plan's tube), and a re-plan of a
parallel bay takes long enough to freeze a paced window, so a paced loop (a person, a
model at real time) hands the states to a worker process instead:

- :class:`InlineLabels` calls the expert in the loop and answers at once (flat-out runs:
  no loop to hold up, and no process to start per route);
- :class:`BesideLabels` sends each frame's state and sim time to a worker process (spawned
  once per collector process, kept for its routes, at a lower CPU priority than the loop)
  that runs the same expert on the same sequence of states, and answers later;
  :meth:`BesideLabels.ready` collects what has come back without waiting,
  :attr:`BesideLabels.pending` counts the frames still to label (the window and the
  dashboard show it) and :meth:`BesideLabels.wait` waits for them: a route is not
  finalised until its labels are written.

The label depends only on the sequence of (state, sim time) and on the route's scene,
spec and agents (the expert has no clock and no RNG; the agents follow their scripts in
sim time), so a worker's labels equal the loop's frame by frame (tests/test_labels.py).
"""

from __future__ import annotations

import atexit
import math
import multiprocessing as mp
import os
import queue

NO_LABEL = (math.nan,) * 5
WORKER_NICE = 10  # the label worker's niceness above the collector's


def labelling_expert(scene_spec, spec, params):
    """The expert that labels an attempt of route ``spec`` (a fresh one per attempt)."""
    from controls.expert import Expert
    from scenarios.core import lot

    return Expert(scene_spec, spec.target_slot, spec.start_pose, style=spec.style,
                  speed_limit_kmh=spec.speed_limit_kmh, params=params,
                  manoeuvre=getattr(spec, "manoeuvre", lot.REVERSE_IN))


class _AgentsAt:
    """What ``Expert.label`` reads of a world: the moving agents and the sim time."""

    def __init__(self, agents) -> None:
        self.agents = tuple(agents)
        self.time = 0.0


class InlineLabels:
    """The labels computed in the drive loop, one expert call per frame."""

    beside = False

    def __init__(self) -> None:
        self.expert = None

    def start(self, scene_spec, spec, params, agents=()) -> None:
        self.expert = labelling_expert(scene_spec, spec, params)

    def feed(self, index: int, state, world) -> tuple[float, ...] | None:
        return self.expert.label(state, world).as_tuple()

    def ready(self) -> list[tuple[int, tuple[float, ...]]]:
        return []

    @property
    def pending(self) -> int:
        return 0

    def wait(self, timeout: float) -> list[tuple[int, tuple[float, ...]]]:
        return []


def background() -> None:
    """Lower this process below the drive loop: nice +10, and on Linux the idle scheduling
    class, which stays below the loop however nice the collector itself runs (a collector
    under ``nice -n 19`` would leave a nice +10 worker at its own 19, sharing the cores
    evenly with the loop and the window)."""
    os.nice(WORKER_NICE)
    if hasattr(os, "SCHED_IDLE"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        except OSError:  # a sandbox that refuses it: nice alone
            pass


def _serve(inbox, outbox, current) -> None:
    """The worker: one expert per attempt (``start``), a label per ``state`` in order; the
    states of an attempt that is no longer ``current`` are dropped unlabelled."""
    background()
    from controls.expert.kernels import warm

    warm()  # the search's compiled kernels loaded (or compiled) before the first label
    expert = world = None
    epoch = -1
    while True:
        msg = inbox.get()
        if msg is None:
            return
        if msg[0] == "start":
            _, epoch, scene_spec, spec, params, agents = msg
            expert = labelling_expert(scene_spec, spec, params)
            world = _AgentsAt(agents)
            continue
        _, ep, index, state, t = msg
        if ep != epoch or ep != current.value:
            continue
        world.time = t
        outbox.put((ep, index, expert.label(state, world).as_tuple()))


class _Worker:
    """The label process and its two queues (one per collector process, see :func:`worker`)."""

    def __init__(self) -> None:
        ctx = mp.get_context("spawn")  # no fork of a process holding GL and pygame
        self.inbox, self.outbox = ctx.Queue(), ctx.Queue()
        self.current = ctx.Value("l", -1, lock=False)
        self.process = ctx.Process(target=_serve, args=(self.inbox, self.outbox, self.current),
                                   name="labels", daemon=True)
        self.process.start()
        self.epochs = 0

    def close(self) -> None:
        if self.process.is_alive():
            self.inbox.put(None)
            self.process.join(timeout=5)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(timeout=5)


_WORKER: _Worker | None = None


def worker() -> _Worker:
    """The collector process's label worker, started on first use, ended at exit."""
    global _WORKER
    if _WORKER is None or not _WORKER.process.is_alive():
        _WORKER = _Worker()
        atexit.register(_WORKER.close)
    return _WORKER


class BesideLabels:
    """The labels computed beside the drive loop, by the label worker."""

    beside = True

    def __init__(self) -> None:
        self.worker = worker()
        self.epoch = -1
        self.fed = 0
        self.done = 0

    def start(self, scene_spec, spec, params, agents=()) -> None:
        w = self.worker
        w.epochs += 1
        self.epoch, self.fed, self.done = w.epochs, 0, 0
        w.current.value = self.epoch
        w.inbox.put(("start", self.epoch, scene_spec, spec, params, tuple(agents)))

    def feed(self, index: int, state, world) -> tuple[float, ...] | None:
        self.worker.inbox.put(("state", self.epoch, index, state, float(world.time)))
        self.fed += 1
        return None

    def _take(self, block: bool, timeout: float | None = None) -> list:
        out = []
        while self.done < self.fed:
            try:
                ep, index, label = self.worker.outbox.get(block, timeout)
            except queue.Empty:
                break
            block = False
            if ep == self.epoch:
                out.append((index, label))
                self.done += 1
        return out

    def ready(self) -> list[tuple[int, tuple[float, ...]]]:
        """The labels that have come back, without waiting."""
        return self._take(False)

    @property
    def pending(self) -> int:
        """Frames fed and not labelled yet."""
        return self.fed - self.done

    def wait(self, timeout: float) -> list[tuple[int, tuple[float, ...]]]:
        """The labels that come back within ``timeout`` s (at least one if any does)."""
        if not self.worker.process.is_alive():
            raise RuntimeError("the label worker died: run again, or collect with --no-labels")
        return self._take(True, timeout)


def make_labels(beside: bool):
    return BesideLabels() if beside else InlineLabels()
