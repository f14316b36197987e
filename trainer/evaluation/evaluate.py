"""parking-eval: the paper's closed-loop test with all eleven metrics, for a model or the expert.

Examples::

    parking-eval --driver expert --out eval_expert                 # 16 slots x 6 starts
    parking-eval --driver expert --epochs 4 --workers 2 --out eval_expert4
    parking-eval --checkpoint runs/cpu/last.pt --slots 2-1,3-9 --starts 2 --out eval_cpu
    parking-eval --checkpoint runs/cpu/last.pt --gt-target          # no online tracking
    parking-eval --checkpoint runs/cpu/last.pt --out eval_cpu --resume   # after a kill
    parking-eval --driver expert --ray --out eval_ray               # scenes as Ray tasks
    parking-eval --checkpoint runs/cpu/last.pt --ray head:6379      # on a Ray cluster
    parking-eval --driver expert --protocol parallel --out eval_parallel   # 4 slots x 4
    parking-eval --driver expert --protocol nose-in --out eval_nose_in     # 16 x 6, forwards

Protocols (``--protocol``, docs/evaluation.md): ``paper`` (the default, the paper's 16 test
slots x 6 aisle starts, reversed in), ``nose-in`` (the same tasks parked forwards) and
``parallel`` (the parallel test slots P-1, P-3, P-5, P-7 x 4 road-lane starts; ``--starts``
counts up to 4 there).

Writes to ``--out``: ``epoch_<k>.csv`` (original columns ``,TSR,TFR,NTSR,NTFR,CR,OR,TR,APE,
AOE,APT,AIT``: a row per slot and ``Avg``), ``mean.csv``, ``std.csv``, ``summary.json`` (the
``Avg`` values under those eleven names plus run info), ``report.md`` (a table like the
paper's), ``tasks.jsonl`` (one line per task: outcome, errors, 10 Hz trajectory) and
``trajectories.png`` (every trajectory on the lot's top view, coloured by outcome).
Episodes run in worker processes (default: one per core); results do not depend on
``--workers``. While the test runs, ``tasks.jsonl`` grows by one line per finished task;
``--resume`` continues an interrupted test from it (``trainer/evaluation/tasklog.py``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from scenarios.tools import runfolder
from scenarios.tools.cliutil import (
    RENDERERS,
    Parser,
    UsageError,
    add_renderer_option,
)
from scenarios.tools.runfolder import FolderKindError
from trainer.evaluation.reports import write_reports

PROG = "parking-eval"


@dataclass(frozen=True)
class EvalConfig:
    checkpoint: str | None = None
    driver: str | None = None  # "expert"
    epochs: int = 1
    slots: tuple[str, ...] | None = None
    starts: int = 6
    speed_limit_kmh: float | None = 7.5
    workers: int = 1
    out: str = "eval_out"
    initial_seed: int = 0
    track_target: bool = True
    time_limit_s: float = 30.0
    style: str = "gen2"  # expert parking style
    weather: int = 0  # the scenes' weather (scenarios/core/weather.py); the paper tests under 0
    condition: str = "noon"  # light and sky (scenarios/core/conditions.py); the paper's: noon
    renderer: str = "auto"  # the cameras' renderer (the world's option)
    view: str = "model"  # model: render the model view ("agent": the crop at its own
    #                      size; "full": whole cameras)
    resume: bool = False
    ensemble: float = 0.0  # model: temporal ensembling of the predicted 4-step chunks
    #                        (ACT), weight exp(-m k) of the chunk k decisions old; 0 = off
    track_gate: float = 0.0  # model: m the tracked target may move between decisions
    #                          (a farther BEV centroid is ignored); 0 = off (the paper's)
    max_tasks: int | None = None  # run at most this many (new) tasks, then stop
    overwrite: bool = False  # discard a test already in --out (else --resume or refused)
    ray: str | None = None  # Ray tasks instead of the pool: "local" or a cluster's address
    protocol: str = "paper"  # scenarios.tasks.presets.PROTOCOLS: paper, nose-in, parallel

    def __post_init__(self) -> None:
        from scenarios.tasks.presets import PROTOCOLS

        if self.protocol not in PROTOCOLS:
            raise ValueError(f"--protocol {self.protocol!r} unknown: use one of "
                             f"{', '.join(PROTOCOLS)}")
        if (self.checkpoint is None) == (self.driver is None):
            raise ValueError("give exactly one of --checkpoint PATH or --driver expert")
        if self.driver is not None and self.driver != "expert":
            raise ValueError(f"unknown driver {self.driver!r}: only 'expert'")
        if self.epochs < 1 or self.workers < 1 or not 1 <= self.starts <= 6:
            raise ValueError("--epochs and --workers must be >= 1, --starts 1..6")
        if self.speed_limit_kmh is not None and self.speed_limit_kmh <= 0:
            raise ValueError("--speed-limit must be positive (or 0 for none)")
        if not self.time_limit_s > 0:
            raise ValueError("--time-limit must be positive")
        from scenarios.core.weather import WEATHERS

        if self.weather not in WEATHERS:
            raise ValueError(f"--weather {self.weather}: known weathers are "
                             f"{', '.join(str(w) for w in WEATHERS)}")
        from scenarios.core.conditions import CONDITIONS, known

        if self.condition not in CONDITIONS:
            raise ValueError(f"--condition {self.condition!r}: known conditions are {known()}")
        if self.renderer not in RENDERERS:
            raise ValueError(f"--renderer must be one of {', '.join(RENDERERS)}")
        if self.view not in ("model", "agent", "full"):
            raise ValueError("--camera-view must be model, agent or full")
        if self.max_tasks is not None and self.max_tasks < 1:
            raise ValueError("--max-tasks must be >= 1")
        if self.ray is not None and not self.ray.strip():
            raise ValueError("--ray ADDRESS must not be empty (give --ray alone for a local "
                             "Ray instance)")


def default_workers() -> int:
    """One worker per core (each runs its model on one torch thread)."""
    return max(1, os.cpu_count() or 1)


# ------------------------------------------------------------------ running tasks
_DRIVERS: dict = {}  # per process: one driver per config (a model is loaded once)


def _make_driver(cfg: EvalConfig):
    key = (cfg.driver, cfg.checkpoint, cfg.style, cfg.track_target, cfg.view, cfg.renderer,
           cfg.ensemble, cfg.track_gate)
    if key in _DRIVERS:
        return _DRIVERS[key]
    if cfg.driver == "expert":
        from controls.expert.driver import ExpertDriver

        driver = ExpertDriver(cfg.style)
    else:
        # one torch thread per worker unless PARKING_TORCH_THREADS says otherwise
        # (trainer.evaluation.episode.policy_threads): fair when several workers share cores
        from trainer.evaluation.episode import ModelDriver

        driver = ModelDriver(cfg.checkpoint, track_target=cfg.track_target, view=cfg.view,
                             ensemble=cfg.ensemble, track_gate=cfg.track_gate)
    _DRIVERS.clear()
    _DRIVERS[key] = driver
    return driver


def _iter_group(cfg: EvalConfig, tasks_json: list[str]):
    """All tasks of one scene (one slot and epoch), reusing the world; yields each result."""
    from scenarios.tasks.taskspec import TaskSpec
    from trainer.evaluation.episode import make_world, run_episode

    tasks = [TaskSpec.from_json(t) for t in tasks_json]
    driver = _make_driver(cfg)
    world = make_world(tasks[0], cfg.renderer)
    try:
        for t in tasks:
            yield run_episode(t, driver, world, cfg.time_limit_s).to_dict()
    finally:
        world.close()


_RESULTS = None  # worker: the queue each finished task goes to


def _init_worker(results) -> None:
    global _RESULTS
    _RESULTS = results
    # Ctrl-C reaches the whole process group: the parent alone answers it (one line) and
    # ends the pool; a worker's SIGTERM (the pool's terminate) ends it at once
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _ray_group(cfg: EvalConfig, tasks_json: list[str]) -> list[dict]:
    """Ray task: one scene's tasks, their results returned together (a retried task starts
    the scene again, so no result is sent twice)."""
    return list(_iter_group(cfg, tasks_json))


def _run_group(args) -> int:
    """Worker: one scene's tasks, each result sent to the parent as it finishes."""
    cfg, tasks_json = args
    n = 0
    for r in _iter_group(cfg, tasks_json):
        _RESULTS.put(r)
        n += 1
    return n


def schedule_for(cfg: EvalConfig):
    from scenarios.tasks.presets import test_protocol

    if cfg.protocol != "paper":
        from scenarios.tasks.presets import protocol_schedule
        from scenarios.tasks.taskspec import PARALLEL_POSITIONS

        starts = cfg.starts if cfg.protocol != "parallel" else min(cfg.starts,
                                                                    len(PARALLEL_POSITIONS))
        return protocol_schedule(cfg.protocol, epochs=cfg.epochs, initial_seed=cfg.initial_seed,
                                 slots=cfg.slots, starts=starts, style=cfg.style,
                                 weather=cfg.weather, condition=cfg.condition,
                                 speed_limit_kmh=cfg.speed_limit_kmh).routes
    return test_protocol(epochs=cfg.epochs, initial_seed=cfg.initial_seed,
                         slots=cfg.slots, starts=cfg.starts, style=cfg.style,
                         weather=cfg.weather, condition=cfg.condition,
                         speed_limit_kmh=cfg.speed_limit_kmh).routes


def run_protocol(cfg: EvalConfig, progress=None, done: dict | None = None,
                 on_result=None) -> list[dict]:
    """Every task's result in schedule order. ``done``: results already at hand by route id
    (a resumed test): those tasks are not run. ``on_result(result)`` is called in this
    process as each task finishes (the per-task log). With ``cfg.max_tasks`` it stops after
    that many new tasks and returns what is done."""
    routes = schedule_for(cfg)
    done = dict(done or {})
    groups: dict[tuple, list[str]] = {}
    for t in routes:
        if t.route_id not in done:
            groups.setdefault((t.epoch, t.target_slot), []).append(t.to_json())
    jobs = [(cfg, tasks) for tasks in groups.values()]
    results: list[dict] = list(done.values())
    limit = cfg.max_tasks if cfg.max_tasks is not None else len(routes)

    def take(r) -> bool:
        results.append(r)
        if on_result:
            on_result(r)
        if progress:
            progress(len(results), len(routes))
        return len(results) - len(done) < limit

    workers = min(cfg.workers, len(jobs))
    if cfg.ray is not None:
        _run_on_ray(cfg, jobs, limit, take)
    elif workers <= 1:
        for job in jobs:
            if not all(take(r) for r in _iter_group(*job)):
                break
    else:
        ctx = mp.get_context("spawn")
        inbox = ctx.Queue()
        expected = sum(len(tasks) for _, tasks in jobs)
        with ctx.Pool(workers, initializer=_init_worker, initargs=(inbox,)) as pool:
            pending = [pool.apply_async(_run_group, (job,)) for job in jobs]
            pids = {p.pid for p in pool._pool}  # a Pool silently replaces a dead worker
            got = 0
            while got < expected:
                try:
                    r = inbox.get(timeout=0.5)
                except queue.Empty:
                    for p in pending:
                        if p.ready() and not p.successful():
                            p.get()  # a worker's exception, raised here
                    if {p.pid for p in pool._pool} != pids:  # its job would never return
                        raise RuntimeError("a worker process died (killed, or out of memory)")
                    continue
                got += 1
                if not take(r):
                    break
    order = {t.route_id: i for i, t in enumerate(routes)}
    return sorted(results, key=lambda r: order[r["route_id"]])


def _run_on_ray(cfg: EvalConfig, jobs: list[tuple], limit: int, take) -> None:
    """The scenes as Ray tasks (scenarios/tools/rayutil.py): with ``--max-tasks`` only the first
    ``limit`` tasks in schedule order are sent, so the same tasks run whatever the cluster
    size; results reach ``take`` (the log) a scene at a time, in schedule order within it."""
    from scenarios.tools.rayutil import ray_session, run_tasks

    sent, left = [], limit
    for c, tasks in jobs:
        if left <= 0:
            break
        sent.append((c, tasks[:left]))
        left -= len(sent[-1][1])
    with ray_session(cfg.ray, cfg.workers) as ray:
        results = run_tasks(ray, _ray_group, sent, name="scene")
        try:
            for group in results:
                if not all(take(r) for r in group):
                    break
        finally:
            results.close()


# ------------------------------------------------------------------ CLI
def parse_config(argv=None) -> EvalConfig:
    ap = Parser(prog=PROG, description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog=__doc__.split("\n\n", 1)[1])
    who = ap.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", metavar="PATH", help="trained model checkpoint (.pt)")
    who.add_argument("--driver", choices=("expert",), help="evaluate the automatic expert")
    ap.add_argument("--protocol", default="paper",
                    help="the test: paper (default), nose-in (the paper's tasks parked "
                         "forwards), parallel (the parallel slots) or dynamic (the paper's "
                         "tasks with moving agents)")
    ap.add_argument("--epochs", type=int, default=1, help="test epochs (paper: 4)")
    ap.add_argument("--slots", help="comma-separated test slots (default: the 16 test slots)")
    ap.add_argument("--starts", type=int, help="starts per slot (default: all: 6, parallel 4)")
    ap.add_argument("--speed-limit", type=float, default=7.5, dest="speed_limit_kmh",
                    help="km/h, both directions (0 = none; original: 12/10)")
    ap.add_argument("--workers", type=int, default=default_workers(),
                    help="parallel worker processes (default: one per core)")
    ap.add_argument("--out", default="eval_out", help="report folder")
    ap.add_argument("--initial-seed", type=int, default=0,
                    help="scene seed of the first test slot (default 0, the paper's test; "
                         "9000: the held-out scenes, scenarios/tasks/split.py)")
    ap.add_argument("--gt-target", action="store_true",
                    help="model: ground-truth target every step instead of online tracking")
    ap.add_argument("--style", choices=("gen1", "gen2"), default="gen2",
                    help="expert parking style")
    ap.add_argument("--weather", type=int, default=0,
                    help="the scenes' weather: 0 (default, the paper's test), 1 or 2 "
                         "(the sun moved: shadows on other slots)")
    ap.add_argument("--condition", default="noon", metavar="NAME",
                    help="light and sky of the scenes: noon (default, the paper's test), "
                         "dusk, night, overcast, rain or fog (the GL cameras)")
    ap.add_argument("--time-limit", type=float, default=30.0, dest="time_limit_s",
                    help="s per episode before a timeout (TR); the paper's is 30")
    ap.add_argument("--resume", action="store_true",
                    help="continue the test in --out from its tasks.jsonl (same options)")
    ap.add_argument("--overwrite", action="store_true",
                    help="discard the test already in --out and start again")
    ap.add_argument("--max-tasks", type=int, metavar="N",
                    help="stop after N more tasks (finish later with --resume)")
    add_renderer_option(ap)
    from scenarios.tools.rayutil import add_ray_option

    add_ray_option(ap, "test's scenes")
    ap.add_argument("--camera-view", choices=("model", "agent", "full"), default="model",
                    dest="view",
                    help="model: render the model's view, what it consumes at the size it "
                         "consumes (model, default: docs/collecting.md), each camera's crop at the "
                         "crop's size (agent), or the whole cameras (full: the slowest)")
    ap.add_argument("--ensemble", type=float, default=0.0, metavar="M",
                    help="model: execute the predicted 4-step chunks with temporal "
                         "ensembling (as ACT does): the mean of every chunk's step for now, "
                         "weighted exp(-M k) for a chunk k decisions old (M >= 0: 0.5 leans "
                         "on the newest; default: off, the newest chunk's first step)")
    ap.add_argument("--track-gate", type=float, default=0.0, metavar="M",
                    help="model: a gated target tracker: the predicted BEV's target centroid "
                         "is taken only within M m of the target tracked so far (the first: "
                         "the true slot), so the slot beside it never takes its place "
                         "(default: off, every centroid taken, as the paper tracks)")
    a = ap.parse_args(argv)
    given = runfolder.given_options(ap, sys.argv[1:] if argv is None else list(argv))
    if a.ensemble < 0 or a.track_gate < 0:
        raise ValueError("--ensemble and --track-gate must be >= 0 (0 = off)")
    slots = None
    if a.slots:
        from scenarios.core.lot import UnknownSlotError, slot

        try:
            slots = tuple(slot(s).id for s in a.slots.split(",") if s.strip())
        except UnknownSlotError as e:
            raise ValueError(str(e)) from None
    cfg = EvalConfig(a.checkpoint, a.driver, a.epochs, slots,
                     a.starts if a.starts is not None else _all_starts(a.protocol),
                     a.speed_limit_kmh or None, a.workers, a.out, a.initial_seed,
                     not a.gt_target, a.time_limit_s, style=a.style, weather=a.weather,
                     condition=a.condition,
                     renderer=a.renderer, view=a.view, resume=a.resume, max_tasks=a.max_tasks,
                     overwrite=a.overwrite, ray=a.ray, protocol=a.protocol,
                     ensemble=a.ensemble, track_gate=a.track_gate)
    return with_recorded(cfg, given) if cfg.resume else cfg


# option dest -> the run.json key (and EvalConfig field) a --resume takes from the record
# when the command line does not give it
RECORDED_OPTIONS = {"epochs": "epochs", "slots": "slots", "starts": "starts",
                    "speed_limit_kmh": "speed_limit_kmh", "initial_seed": "initial_seed",
                    "gt_target": "track_target", "time_limit_s": "time_limit_s",
                    "style": "style", "weather": "weather", "condition": "condition",
                    "renderer": "renderer", "view": "view", "protocol": "protocol"}


def with_recorded(cfg: EvalConfig, given: set[str]) -> EvalConfig:
    """--resume: the settings the command line leaves out come from --out's run.json (the
    test's record), not from today's defaults. No record, or a damaged one: as it is (the
    task log refuses it in one line)."""
    from trainer.evaluation.tasklog import IDENTITY

    try:
        rec = json.loads((Path(cfg.out) / IDENTITY).read_text())
    except (OSError, ValueError):
        return cfg
    if not isinstance(rec, dict):
        return cfg
    take = {key: rec[key] for dest, key in RECORDED_OPTIONS.items()
            if dest not in given and key in rec}
    if isinstance(take.get("slots"), list):
        take["slots"] = tuple(take["slots"])
    try:
        return replace(cfg, **take)
    except (TypeError, ValueError):
        raise ValueError(f"{Path(cfg.out) / IDENTITY} is damaged (its settings do not "
                         "read); start again without --resume") from None


def main(argv=None) -> int:
    try:
        cfg = parse_config(argv)
    except (UsageError, ValueError) as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    return run(cfg)


def run(cfg: EvalConfig) -> int:
    """The command for a config built in Python (parking-pipeline's way in): the test run in
    ``cfg.out`` under its lock; a mistake or a failure is one line on stderr. Returns the
    exit code. SIGINT / SIGTERM from the first check to the last report are one line and
    130 / 143 (scenarios/tools/runfolder.py), the Ray probe and connection included."""
    with runfolder.signals():
        try:
            code = _checked(cfg)
            return code if code is not None else _locked(cfg, Path(cfg.out))
        except KeyboardInterrupt as e:  # before the test's record exists: nothing to mark
            return runfolder.interrupted(runfolder.as_interrupted(e), PROG, lambda *a, **k: None,
                                         "before the test started; nothing was written")


def _refused(line: str, code: int = 2) -> int:
    print(f"{PROG}: {line}", file=sys.stderr)
    return code


def _checked(cfg: EvalConfig) -> int | None:
    """Every check that needs nothing written: the exit code of the first that fails (its
    one line said), or None."""
    if cfg.ray is not None:  # before anything is read or written: the extra is there
        from scenarios.tools.rayutil import RayError, probe, require_ray

        try:  # a cluster that does not answer: one line, before Ray is even imported
            probe(cfg.ray)
            require_ray()
        except UsageError as e:
            return _refused(str(e))
        except RayError as e:
            return _refused(str(e), 1)
    if cfg.checkpoint is not None and not Path(cfg.checkpoint).is_file():
        return _refused(f"checkpoint {cfg.checkpoint} does not exist; train one with "
                        "parking-train or pass --driver expert")
    try:  # another kind's folder, --resume with --overwrite, a test neither continues
        runfolder.check_start(cfg.out, "eval", resume=cfg.resume, overwrite=cfg.overwrite)
    except FolderKindError as e:
        return _refused(str(e))
    line = _protocol_problem(cfg)
    if line is not None:
        return _refused(line)
    if cfg.checkpoint is not None:  # read as data, checked, before anything is written
        from trainer.training.checkpoint import CheckpointError, load_checkpoint

        try:
            load_checkpoint(cfg.checkpoint)
        except CheckpointError as e:
            return _refused(str(e), 1)
    return None


def _all_starts(protocol: str) -> int:
    """How many starts per slot a protocol has (what ``--starts`` defaults to)."""
    from scenarios.tasks.taskspec import PARALLEL_POSITIONS

    return len(PARALLEL_POSITIONS) if protocol == "parallel" else 6


def _protocol_problem(cfg: EvalConfig) -> str | None:
    """What is wrong with the test's starts, slots or schedule (None: nothing)."""
    from scenarios.core.lot import PARALLEL, slot
    from scenarios.tasks.presets import ScheduleError
    from scenarios.tasks.taskspec import PARALLEL_POSITIONS

    if cfg.protocol == "parallel" and cfg.starts > len(PARALLEL_POSITIONS):
        return (f"--starts {cfg.starts}: the parallel protocol has {len(PARALLEL_POSITIONS)} "
                f"starts per slot (1..{len(PARALLEL_POSITIONS)})")

    def kind(s):
        try:
            return slot(s).kind
        except ValueError:  # an unknown slot: the schedule below names it
            return None

    wrong = [s for s in (cfg.slots or ()) if kind(s) is not None and (
        kind(s) == PARALLEL) != (cfg.protocol == "parallel")]
    if wrong:  # else the expert fails late, task by task, with CannotDrive
        return f"--slots {wrong[0]}: " + (
            "a parallel slot: test it with --protocol parallel" if cfg.protocol != "parallel"
            else "not a parallel slot: --protocol parallel tests P-1 ... P-N")
    try:  # the tasks are made before anything is written: a bad slot or seed is one line
        schedule_for(cfg)
    except ScheduleError as e:
        return str(e).splitlines()[0]
    return None


def _locked(cfg: EvalConfig, out: Path) -> int:
    """The test in ``out`` (made if missing), under its lock."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write_test-{os.getpid()}"  # its own: two tests may meet here
        probe.write_text("")
        probe.unlink(missing_ok=True)
    except OSError as e:
        return _refused(f"cannot write to --out {out}: {e.strerror}", 1)
    from collector.dataset.lock import FolderLock, LockedError

    try:  # one test per --out
        lock = FolderLock(out, PROG).acquire()
    except LockedError as e:
        return _refused(str(e), 1)
    try:
        if cfg.overwrite:
            earlier = runfolder.holds_results(out, "eval")
            if runfolder.discard(out, "eval") or earlier:
                print(f"{PROG}: --overwrite: the earlier test's task log and reports in "
                      f"{out} are discarded (nothing else there)", file=sys.stderr)
        return _evaluate(cfg, out)
    except OSError as e:  # a full disk while writing the log or the reports
        print(f"\n{PROG}: cannot write the test's files in {out}: {e.strerror or e}"
              f"{f' ({e.filename})' if e.filename else ''}; the task log keeps what is "
              "done: free space and --resume", file=sys.stderr)
        return 1
    finally:
        lock.release()


def _evaluate(cfg: EvalConfig, out: Path) -> int:
    from trainer.evaluation.tasklog import ResumeError, TaskLog

    t0 = time.perf_counter()

    def progress(done, total):
        print(f"\r{done}/{total} tasks", end="", file=sys.stderr, flush=True)

    routes = schedule_for(cfg)
    try:
        log = TaskLog.open(out, cfg, [t.route_id for t in routes], cfg.resume)
    except ResumeError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    runfolder.mark(out, "eval")  # the folder says what it holds (scenarios/tools/runfolder.py)
    if cfg.resume:
        print(f"{PROG}: resuming: {len(log.done)}/{len(routes)} tasks done", file=sys.stderr)
    def record(status: str, **extra) -> None:  # run.json's state (scenarios/tools/runfolder.py)
        log.mark(status, time.perf_counter() - t0, **extra)

    try:
        results = run_protocol(cfg, progress, done=log.done, on_result=log.append)
        log.close()
        print("", file=sys.stderr)
        if len(results) < len(routes):
            record("stopped")
            print(f"{PROG}: stopped after --max-tasks {cfg.max_tasks}: {len(results)}/"
                  f"{len(routes)} tasks in {out / 'tasks.jsonl'}; finish with --resume",
                  file=sys.stderr)
            return 0
        summary = write_reports(cfg, results, time.perf_counter() - t0)
        record(runfolder.FINISHED)
    except KeyboardInterrupt as e:  # a signal while the tasks run or the reports are written
        log.close()
        return runfolder.interrupted(
            runfolder.as_interrupted(e), PROG, record,
            f"after {time.perf_counter() - t0:.1f} s: {len(log.done)}/{len(routes)} tasks in "
            f"{out / 'tasks.jsonl'}; finish with --resume")
    except OSError:
        raise  # a full disk: run's one line
    except Exception as e:  # noqa: BLE001 - a broken checkpoint etc.: one line, exit 1
        log.close()
        return runfolder.failed(PROG, record,
                                f"evaluation failed: {type(e).__name__}: {e}".splitlines()[0])
    finally:
        log.close()
    print((out / "report.md").read_text())
    print(f"reports in {out}/  (TSR {summary['TSR']:.2f} %, {len(results)} tasks, "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["EvalConfig", "run_protocol", "write_reports", "run", "main"]
