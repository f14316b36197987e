"""Sensor rendering after the drive: the scene is static, so every camera frame is a function
of the recorded pose. :func:`collector.dataset.rerender.render_route` rebuilds the route's
world, puts the ego at each recorded pose (``world.set_state``), renders the four cameras and
the BEV ground truth and writes them through :func:`collector.dataset.routewriter.open_for_sensors` (a ``.rendering`` copy,
published atomically), turning a ``drive_only`` file into a ``complete`` one.

:class:`RenderQueue` runs it in worker processes (``spawn``: no pygame, no parent pybullet
state) while the driver drives the next route; with 0 workers it renders inline. Workers
die with the collector (Linux ``PR_SET_PDEATHSIG``), so a killed run leaves at most a
``.rendering`` file, which the next run drops before it renders the route again.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

from collector.dataset.rerender import RenderResult, WorldCache, render_route
from scenarios.render.profiles import SensorProfile


def _worker_init(parent_pid: int) -> None:
    """In a worker: die with the parent, ignore the terminal's ctrl-c (the parent decides)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
    except (OSError, AttributeError):  # not Linux: orphans finish their route and exit
        pass
    if os.getppid() != parent_pid:  # the parent died while this worker was starting
        os._exit(0)
    # pybullet and its EGL plugin print banners on the C stdout and stderr; the parent's
    # terminal may hold the dashboard, and a worker's failures come back through its futures.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)


_WORLDS: dict[str, WorldCache] = {}  # per process and renderer: a worker's kept world


def render_kept(path: str, renderer: str = "auto",
                profile: SensorProfile | None = None) -> RenderResult:
    """:func:`render_route` with this process's kept world (its GL context, its renderer
    probe and, for routes of the same scene, the scene itself), as a render worker runs it."""
    cache = _WORLDS.get(renderer)
    if cache is None:
        cache = _WORLDS[renderer] = WorldCache(renderer)
    return render_route(path, renderer=renderer, profile=profile, world_cache=cache)


class RenderQueue:
    """Routes waiting for their sensors, rendered by ``workers`` processes (0 = inline)
    at ``profile`` (scenarios.render.profiles; None = the profile each file records)."""

    def __init__(self, workers: int = 1, renderer: str = "auto", on_done=None,
                 on_error=None, profile: SensorProfile | None = None) -> None:
        if workers < 0:
            raise ValueError("render workers must be >= 0")
        self.workers = workers
        self.renderer = renderer
        self.profile = profile
        self.on_done = on_done or (lambda r: None)
        self.on_error = on_error or (lambda path, exc: None)
        self._pool: ProcessPoolExecutor | None = None
        self._pending: dict[str, Future] = {}
        self._inline: list[str] = []
        self.frames_done = 0
        self.routes_done = 0
        self.failed: list[tuple[str, str]] = []
        self._t_first: float | None = None
        self._t_last: float | None = None

    def submit(self, path: str | os.PathLike) -> None:
        path = str(path)
        if self._t_first is None:
            self._t_first = time.perf_counter()
        if self.workers == 0:
            self._inline.append(path)
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_worker_init,
                                             initargs=(os.getpid(),))
        self._pending[path] = self._pool.submit(render_kept, path, self.renderer, self.profile)

    def __len__(self) -> int:
        return len(self._pending) + len(self._inline)

    @property
    def fps(self) -> float:
        """Recorded frames (4 cameras + BEV each) rendered per second of queue time."""
        if not self.frames_done or self._t_first is None:
            return 0.0
        return self.frames_done / max((self._t_last or time.perf_counter()) - self._t_first,
                                      1e-9)

    def _finished(self, path: str, result: RenderResult | None, exc: BaseException | None):
        self._t_last = time.perf_counter()
        if exc is not None:
            self.failed.append((path, f"{type(exc).__name__}: {exc}"))
            self.on_error(path, exc)
            return
        self.frames_done += result.frames
        self.routes_done += 1
        self.on_done(result)

    def poll(self) -> None:
        """Collect finished renders (call often; cheap). Inline work runs here."""
        while self._inline:
            path = self._inline.pop(0)
            try:
                res = render_kept(path, self.renderer, self.profile)
            except Exception as e:  # noqa: BLE001 - reported; the route stays drive_only
                self._finished(path, None, e)
            else:
                self._finished(path, res, None)
        for path, fut in list(self._pending.items()):
            if fut.done():
                del self._pending[path]
                exc = fut.exception()
                self._finished(path, None if exc else fut.result(), exc)

    def drain(self, on_wait=None, every_s: float = 0.05) -> None:
        """Wait for every queued route, calling ``on_wait`` every ``every_s`` seconds."""
        while len(self):
            self.poll()
            if len(self):
                if on_wait:
                    on_wait()
                time.sleep(every_s)

    def abort(self) -> int:
        """Stop now: cancel queued renders and end the workers (their routes stay
        drive_only; the next run renders them). Returns how many routes were left."""
        left = len(self)
        self._inline.clear()
        if self._pool is not None:
            for fut in self._pending.values():
                fut.cancel()
            for proc in list(getattr(self._pool, "_processes", {}).values()):
                proc.terminate()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._pending.clear()
        return left

    def close(self, wait: bool = True) -> None:
        if self._pool is not None:
            if not wait:
                for fut in self._pending.values():
                    fut.cancel()
            self._pool.shutdown(wait=wait, cancel_futures=not wait)
            self._pool = None


def fps_of(results: list[RenderResult]) -> float:
    seconds = sum(r.seconds for r in results)
    return sum(r.frames for r in results) / seconds if seconds else 0.0


def remove_unfinished(folder: Path, only: set[str] | None = None) -> list[Path]:
    """Drop ``.partial`` and ``.rendering`` leftovers of a killed run; return them.

    ``only``: route file names (``<id>.h5``) whose leftovers may go (a shard's own);
    None = all. Call it only while holding the dataset lock."""
    from collector.dataset.routefile import PARTIAL_SUFFIX, RENDERING_SUFFIX

    out = []
    for suffix in (PARTIAL_SUFFIX, RENDERING_SUFFIX):
        for p in sorted(folder.glob(f"*{suffix}")):
            if only is not None and p.name.removesuffix(suffix) not in only:
                continue
            p.unlink(missing_ok=True)
            out.append(p)
    return out
