"""A collection run: the schedule's share for this run, resume from the folder, drive route
after route, render sensors in the background, keep the manifest, print a summary.

Folder: ``<out>/<scenario>/``, one ``<route id>.h5`` per route plus ``manifest.json``.
Resume rules (the files are the truth): ``.partial`` / ``.rendering`` leftovers are
dropped; ``complete`` routes are skipped; ``drive_only`` routes are queued for rendering
(they are never driven again); a file that does not validate stops the run before anything
is written (move it away). ``limit`` counts the routes *driven* in this run.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from collector.dataset.lock import FolderLock, LockedError
from collector.dataset.manifest import (
    MANIFEST_NAME,
    Manifest,
    ManifestError,
    RouteEntry,
    UnreadableManifest,
    back_up_damaged,
    check_compatible,
    entries_from_files,
    save_merged,
)
from collector.dataset.routefile import ROUTE_SUFFIX, STATUS_COMPLETE, STATUS_DRIVE_ONLY, RouteFile
from collector.dataset.schemacheck import validate_route_file
from collector.pacing import PacingConfig, PacingStats
from collector.dataset.rerender import RenderResult
from collector.render_queue import RenderQueue, remove_unfinished
from collector.session import RouteEnd, RouteRules, RouteSession
from collector.status import Requests, Status, StatusBoard
from scenarios.core.clock import PHYSICS_HZ
from scenarios.render.profiles import FULL, SensorProfile
from scenarios.tasks.taskspec import TaskSpec, Schedule
from scenarios.core.scene import generate_scene


class CollectError(RuntimeError):
    """A run cannot start or go on (one line for the user, exit code 1)."""


def check_counts(limit: int | None, render_workers: int) -> None:
    """The checks of the run's counts, shared by the CLI's config: ValueError, one line."""
    if limit is not None and limit < 0:
        raise ValueError("--limit must be >= 0")
    if render_workers < 0:
        raise ValueError("--render-workers must be >= 0")


@dataclass(frozen=True)
class CollectionConfig:
    out: Path  # the dataset root; files go to out / schedule name
    driver_name: str  # recorded in every file (the expert's kind as "auto", collector/command.py)
    paced: bool  # real time (humans) or flat out (expert)
    limit: int | None = None  # routes driven in this run; None = all
    split: str | None = None  # "train" | "val" | None = both
    shard: tuple[int, int] = (1, 1)  # K of N
    rules: RouteRules = RouteRules()
    render_workers: int = 1  # 0 = render inline after each route
    image_size: tuple[int, int] = (400, 300)  # px of every recorded camera
    renderer: str = "auto"  # pybullet renderer of the sensor workers
    # what the sensors record (scenarios.render.profiles); None: drive only, sensors rendered
    # later (parking-data render, or a later run with a profile). Default: the full rig
    # at image_size
    profile: SensorProfile | None = FULL
    person: str = ""  # --driver-name: who drove (file attr and manifest driver_name)

    def __post_init__(self) -> None:
        check_counts(self.limit, self.render_workers)
        if self.profile is not None and self.profile.is_full and \
                (self.profile.width, self.profile.height) != self.image_size:
            object.__setattr__(self, "profile", replace(
                self.profile, width=self.image_size[0], height=self.image_size[1]))

    @property
    def recorded_size(self) -> tuple[int, int]:
        p = self.profile
        return self.image_size if p is None or p.is_full else (p.width, p.height)


@dataclass
class Summary:
    folder: Path
    done: dict[str, int] = field(default_factory=dict)  # split -> complete routes (all runs)
    total: dict[str, int] = field(default_factory=dict)  # split -> routes in this share
    driven: int = 0  # routes parked in this run
    kept_failed: int = 0  # failed model routes kept for their labels in this run
    takeovers: int = 0  # --takeover: times the human took the car in this run
    rendered: int = 0
    discarded: int = 0
    gave_up: list[str] = field(default_factory=list)
    frames: int = 0
    dropped_leftovers: int = 0
    seconds: float = 0.0
    disk_bytes: int = 0
    render_failures: list[tuple[str, str]] = field(default_factory=list)
    loop: PacingStats = field(default_factory=PacingStats)
    stopped_early: bool = False
    interrupted: bool = False  # Ctrl-C or SIGTERM (exit code 128 + signum: 130, 143)
    signum: int = signal.SIGINT  # the signal that interrupted the run

    def lines(self) -> list[str]:
        splits = ", ".join(f"{s} {self.done.get(s, 0)}/{n}" for s, n in self.total.items())
        out = [f"routes complete: {splits or 'none scheduled'}",
               f"this run: {self.driven} driven, {self.rendered} rendered, {self.discarded} "
               f"attempts discarded, {self.frames} frames, {self.seconds:.1f} s"
               + (f", {self.kept_failed} failed route(s) kept" if self.kept_failed else "")
               + (f", {self.takeovers} takeover(s)" if self.takeovers else "")
               + (f", {self.loop.overruns} late ticks (worst {self.loop.max_lag_s * 1e3:.0f} ms)"
                  if self.loop.overruns else "")]
        if self.dropped_leftovers:
            out.append(f"dropped {self.dropped_leftovers} unfinished file(s) of an earlier run")
        if self.gave_up:
            out.append(f"given up (not recorded): {', '.join(self.gave_up)}")
        for path, msg in self.render_failures:
            out.append(f"render failed, route kept as drive_only: {Path(path).name}: {msg}")
        out.append(f"files: {self.folder} ({self.disk_bytes / 1e6:.1f} MB)")
        return out


def shown_driver(recorded: str) -> str:
    """The driver kind as the views say it: the expert's recorded "auto" is "expert"."""
    kind, plus, rest = recorded.partition("+")
    return ("expert" if kind == "auto" else kind) + plus + rest


def disk_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.iterdir() if p.is_file())


def route_path(folder: Path, spec: TaskSpec) -> Path:
    return folder / f"{spec.route_id}{ROUTE_SUFFIX}"


class _StopRendering(Exception):
    """Ctrl-C while waiting for renders: stop waiting."""


class Collection:
    """One run over ``schedule`` (see the module docstring). ``prepare()`` checks and cleans
    the folder; ``run(driver)`` collects; both raise :class:`CollectError`."""

    def __init__(self, schedule: Schedule, cfg: CollectionConfig, board: StatusBoard | None = None,
                 requests: Requests | None = None, window=None, echo=None) -> None:
        self.schedule = schedule
        self.cfg = cfg
        self.folder = Path(cfg.out) / schedule.name
        self.board = board or StatusBoard()
        self.requests = requests or Requests()
        self.window = window
        self.echo = echo  # callable(line) for plain progress lines, or None
        share = schedule.shard(*cfg.shard)
        self.routes = [r for r in share if cfg.split is None or r.split == cfg.split]
        self.manifest = Manifest(schedule.name)
        self.owned = {r.route_id for r in share}  # this run's manifest entries
        self.lock: FolderLock | None = None
        self.interrupted = False
        self.summary = Summary(self.folder)
        self._t0 = time.perf_counter()

    @property
    def driver_label(self) -> str:
        """Who drives: --driver-name, else the driver kind as recorded (auto for the expert,
        gamepad, ...)."""
        return self.cfg.person or self.cfg.driver_name

    # ------------------------------------------------------------------ events
    def emit(self, line: str) -> None:
        self.board.log(line)
        if self.echo is not None:
            self.echo(line)

    # ------------------------------------------------------------------ prepare
    def prepare(self) -> None:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            probe = self.folder / f".write-test-{os.getpid()}"  # its own: shards share --out
            probe.write_bytes(b"")
            probe.unlink(missing_ok=True)
        except OSError as e:
            raise CollectError(f"cannot write to --out {self.cfg.out}: "
                               f"{e.strerror or e}") from None
        try:  # one writer per dataset (shards share it), held until close()
            self.lock = FolderLock(self.folder, "parking-collect", self.cfg.shard).acquire()
        except LockedError as e:
            raise CollectError(str(e)) from None
        try:
            from scenarios.tools.runfolder import mark

            mark(self.cfg.out, "dataset")  # the root says what it holds
            self._prepare_locked()
        except BaseException:
            self.close()
            raise

    def _prepare_locked(self) -> None:
        try:
            check_compatible(self.folder, self.schedule.name)
        except UnreadableManifest:
            # the manifest is derived state: the route files are rebuilt into a new one
            dest = back_up_damaged(self.folder)
            self.emit(f"warning: {self.folder / MANIFEST_NAME} was unreadable; moved to "
                      f"{dest.name} and rebuilt from the route files")
        except ManifestError as e:
            raise CollectError(str(e)) from None
        files = sorted(self.folder.glob(f"*{ROUTE_SUFFIX}"))
        for p in files:  # every check before anything is changed
            problems = validate_route_file(p)
            if problems:
                raise CollectError(f"{p}: corrupt route file ({problems[0]}); move it away "
                                   "or delete it, then run again")
            with RouteFile(p) as rf:
                preset = str(rf.attrs["preset"])
                if preset != self.schedule.name:
                    raise CollectError(f"{p}: a route of preset {preset!r}, not "
                                       f"{self.schedule.name!r}; choose another --out")
        # leftovers of a killed run: only this run's own routes (another shard may be
        # writing its own right now; the lock says no one else writes ours)
        mine = None if self.lock.shard is None else {
            route_path(self.folder, r).name for r in self.schedule.shard(*self.cfg.shard)}
        self.summary.dropped_leftovers = len(remove_unfinished(self.folder, mine))
        self.manifest.routes.update(entries_from_files(files))
        self._save_manifest()
        self._publish_driver_stats()
        self._publish()

    def _publish_driver_stats(self) -> None:
        """This driver's figures on the dataset beside the expert's (not for the expert)."""
        from collector.driverstats import driver_stats

        if self.cfg.driver_name == "auto" and not self.cfg.person:
            return
        try:
            self.board.update(driver_stats=driver_stats(self.folder, self.driver_label))
        except OSError as e:  # statistics are a nicety: never stop a run for them
            self.emit(f"warning: driver statistics unavailable ({e})")

    def _save_manifest(self) -> None:
        save_merged(self.folder, self.schedule.name, self.manifest.routes, self.owned)

    def close(self) -> None:
        """Release the dataset lock (idempotent)."""
        lock = getattr(self, "lock", None)
        if lock is not None:
            lock.release()
            self.lock = None

    # ------------------------------------------------------------------ status
    def _done_counts(self) -> tuple[dict, dict, dict]:
        total: dict[str, int] = {}
        done: dict[str, int] = {}
        slots: dict[str, tuple[int, int]] = {}
        for r in self.routes:
            total[r.split] = total.get(r.split, 0) + 1
            e = self.manifest.routes.get(r.route_id)
            ok = e is not None and e.status == STATUS_COMPLETE
            done[r.split] = done.get(r.split, 0) + int(ok)
            d, t = slots.get(r.target_slot, (0, 0))
            slots[r.target_slot] = (d + int(ok), t + 1)
        return total, done, slots

    def _publish(self, **extra) -> Status:
        total, done, slots = self._done_counts()
        self.summary.total, self.summary.done = total, done
        elapsed = time.perf_counter() - self._t0
        remaining = sum(total.values()) - sum(done.values())
        eta = None
        if self.summary.driven and remaining:
            eta = elapsed / self.summary.driven * remaining
        return self.board.update(total=total, done=done, slot_counts=slots,
                                 disk_bytes=disk_bytes(self.folder), elapsed_s=elapsed,
                                 eta_s=eta, routes_this_run=self.summary.driven,
                                 frames_this_run=self.summary.frames,
                                 loop_overruns=self.summary.loop.overruns, **extra)

    # ------------------------------------------------------------------ rendering
    def _rendered(self, r: RenderResult) -> None:
        old = self.manifest.routes[r.route_id]
        self.manifest.routes[r.route_id] = replace(old, status=STATUS_COMPLETE)
        self._save_manifest()
        self.summary.rendered += 1
        self.emit(f"{r.route_id}: sensors rendered ({r.frames} frames, "
                  f"{r.frames / max(r.seconds, 1e-9):.1f} frames/s)")

    def _render_failed(self, path: str, exc: BaseException) -> None:
        self.emit(f"{Path(path).name}: render failed ({type(exc).__name__}: {exc}); "
                  "it stays drive_only and is rendered again on the next run")

    def _poll_render(self, queue: RenderQueue) -> None:
        queue.poll()
        self.board.update(render_queue=len(queue), render_fps=queue.fps,
                          rendered_routes=queue.routes_done)

    # ------------------------------------------------------------------ run
    def interrupt(self, signum: int = signal.SIGINT) -> str:
        """The first Ctrl-C (SIGINT, the dashboard's key) or SIGTERM: the run stops now,
        for every driver (a person who wants to finish the route presses Esc first); the
        attempt in progress is dropped, pending renders are left to the next run. Returns
        the line to show."""
        self.interrupted = True
        self.summary.signum = signum
        self.requests.post("stop")
        name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
        line = (f"{name}: stopping now; the attempt in progress is dropped, complete routes "
                "are kept, routes waiting for their sensors are rendered on the next run; "
                "the same command resumes")
        self.board.log(line)
        return line

    def run(self, driver) -> Summary:
        cfg = self.cfg
        queue = RenderQueue(cfg.render_workers, cfg.renderer, on_done=self._rendered,
                            on_error=self._render_failed, profile=cfg.profile)
        submit = queue.submit if cfg.profile is not None else (lambda path: None)
        loop = PacingConfig(PHYSICS_HZ, cfg.paced)
        self.board.update(scenario=self.schedule.name, driver=shown_driver(cfg.driver_name),
                          run_started=self._t0)
        aborted = False
        try:
            for r in self.routes:  # drives done before an earlier crash: sensors first
                e = self.manifest.routes.get(r.route_id)
                if e is not None and e.status == STATUS_DRIVE_ONLY and cfg.profile is not None:
                    self.emit(f"{r.route_id}: drive recorded earlier, rendering its sensors")
                    queue.submit(route_path(self.folder, r))
            todo = [r for r in self.routes if r.route_id not in self.manifest.routes]
            if cfg.limit is not None:
                todo = todo[:cfg.limit]
            getattr(driver, "connect", lambda: None)()
            n_all = len(self.routes)
            position = {r.route_id: i for i, r in enumerate(self.routes, start=1)}
            for r in todo:
                if self.interrupted or self.requests.stopped.is_set():
                    break
                self._poll_render(queue)
                self.emit(f"[{position[r.route_id]}/{n_all}] {r.route_id} ({r.split}, slot "
                          f"{r.target_slot}, seed {r.seed}, weather {r.weather}, "
                          f"{r.condition}, {r.start})")
                result = self._drive(r, driver, loop, submit)
                if result.end is RouteEnd.QUIT or result.quit_after:
                    self.summary.stopped_early = True
                    self.emit("stopping as asked")
                    break
            if len(queue) and not self.interrupted:
                self.emit(f"waiting for {len(queue)} route(s) to render")
            # with a window: a frame every 20 ms or so (no frame later than 100 ms)
            queue.drain(on_wait=lambda: self._wait_render(queue),
                        every_s=0.02 if self.window is not None else 0.05)
            self._poll_render(queue)
        except _StopRendering:
            aborted = True
        except BaseException:
            aborted = True
            raise
        finally:
            try:
                getattr(driver, "close", lambda: None)()
                self.summary.takeovers = getattr(driver, "total_takeovers", 0)
            finally:
                if aborted or self.interrupted:
                    left = queue.abort()
                    if left:
                        self.emit(f"stopped: {left} route(s) still to render; the next run "
                                  "renders them")
                else:
                    queue.close(wait=True)
                self.summary.interrupted = self.interrupted
                self.summary.render_failures = list(queue.failed)
                self.summary.seconds = time.perf_counter() - self._t0
                self.summary.disk_bytes = disk_bytes(self.folder)
                self._save_manifest()
                self._publish(finished=True)
                self.close()
        return self.summary

    def _wait_render(self, queue: RenderQueue) -> None:
        if self.interrupted or self.requests.stopped.is_set():
            raise _StopRendering
        self._poll_render(queue)
        self.board.update_route(message=f"rendering the sensors: {len(queue)} route(s) left")
        if self.window is not None:  # the window stays alive while the routes render
            if self.window.draw_waiting(self.board.get()):
                self.emit("window closed: the routes left render on the next run")
                raise _StopRendering

    def _drive(self, r: TaskSpec, driver, loop: PacingConfig, submit):
        result = drive_route(r, self.folder, self.schedule.name, self.cfg, driver, loop,
                             board=self.board, requests=self.requests, window=self.window,
                             on_event=self.emit)
        self._record(r, result, submit)
        return result

    def _record(self, r: TaskSpec, result, submit) -> None:
        """The bookkeeping of a driven route: summary, manifest, progress lines; a recorded
        file goes to ``submit`` (the render queue) for its sensors."""
        self.summary.discarded += result.discarded
        self.summary.loop.merge(result.loop)
        path = route_path(self.folder, r)
        if result.end is RouteEnd.PARKED:
            self.summary.driven += 1
            self.summary.frames += result.n_frames
            self.manifest.routes[r.route_id] = RouteEntry(STATUS_DRIVE_ONLY, r.split,
                                                          result.n_frames, result.discarded,
                                                          self.cfg.driver_name,
                                                          result.review_discards,
                                                          self.driver_label,
                                                          condition=r.condition, kind=r.kind)
            self._save_manifest()
            self._publish_driver_stats()
            self.emit(f"{r.route_id}: parked in {result.park_time_s:.1f} s, position error "
                      f"{result.position_error_m:.3f} m, orientation error "
                      f"{result.orientation_error_deg:.2f} deg, {result.n_frames} frames, "
                      f"{result.attempts} attempt(s)"
                      + (f", {result.idle_s:.1f} s idle before the first input (not recorded)"
                         if result.idle_s > 0 else ""))
            submit(path)
        elif result.end is RouteEnd.KEPT_FAILED:
            self.summary.kept_failed += 1
            self.summary.frames += result.n_frames
            self.manifest.routes[r.route_id] = RouteEntry(
                STATUS_DRIVE_ONLY, r.split, result.n_frames, result.discarded,
                self.cfg.driver_name, result.review_discards, self.driver_label,
                result.failed_as.value, condition=r.condition, kind=r.kind)
            self._save_manifest()
            self.board.update(kept_failed=self.summary.kept_failed)
            self.emit(f"{r.route_id}: failed ({result.reasons[-1]}), kept with its labels "
                      f"({result.n_frames} frames)")
            submit(path)
        elif result.end is RouteEnd.GAVE_UP:
            self.summary.gave_up.append(r.route_id)
            self.emit(f"{r.route_id}: given up after {result.attempts} attempt(s) "
                      f"({'; '.join(result.reasons[-1:])})")
        elif result.end is RouteEnd.SKIPPED:
            self.emit(f"{r.route_id}: skipped")
        self._publish()


def drive_route(r: TaskSpec, folder: Path, preset: str, cfg: CollectionConfig, driver,
                loop: PacingConfig, board: StatusBoard | None = None,
                requests: Requests | None = None, window=None, on_event=None):
    """One route's session, from its scene to a recorded file (``<route>.h5``, drive_only,
    when kept): the part of a collection that runs where the driver is (this process, or
    a Ray worker: collector/raycollect.py). Returns the session's RouteResult."""
    scene = generate_scene(r.seed, r.target_slot, r.weather, r.condition)
    board = board or StatusBoard()
    board.update_route(route_id=r.route_id, split=r.split, seed=r.seed,
                       target_slot=r.target_slot, weather=r.weather,
                       condition=r.condition, agents=r.agents, start=r.start, attempt=1,
                       discarded=0)
    meta = {"route_id": r.route_id, "preset": preset, "split": r.split,
            "driver": cfg.driver_name, "driver_name": cfg.person or cfg.driver_name,
            "image_size": "x".join(map(str, cfg.recorded_size)),
            "shard": f"{cfg.shard[0]}/{cfg.shard[1]}",
            "condition": r.condition}  # light and sky (scenarios.core.conditions)
    noise = getattr(driver, "noise_spec", "")  # controls/noise.py: a noisy expert
    if noise:
        meta["noise"] = noise
    session = RouteSession(r, scene, route_path(folder, r), driver, rules=cfg.rules,
                           loop=loop, board=board, requests=requests or Requests(),
                           meta=meta, window=window, on_event=on_event,
                           renderer=cfg.renderer)
    return session.run()
