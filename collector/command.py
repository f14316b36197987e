"""parking-collect as a typed API: :class:`CollectConfig` (every option of the command,
checked in ``__post_init__``) and :func:`run`, which ``parking-collect`` (collector/cli.py,
argv to a config) and ``parking-pipeline`` (a config built in Python) both call; then
:func:`collect`, the run of a loaded schedule: the driver and renderer chosen, the
collection prepared and driven in the window, the dashboard, plain lines or on Ray.

Example::

    from collector.command import CollectConfig, run
    rc = run(CollectConfig(scenario="gen2b", driver="expert", headless=True, no_tui=True,
                           limit=2, out="data"))
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from dataclasses import dataclass

from scenarios.tools.cliutil import UsageError
from scenarios.tasks.presets import ScheduleError, get_schedule
from scenarios.tasks.custom import load_custom_schedule
from scenarios.tasks.taskspec import Schedule
from scenarios.tools.runfolder import graceful_sigint
from scenarios.tasks.schedule_report import schedule_json, schedule_table

PROG = "parking-collect"

# the kind a route file's "driver" attribute (and the manifest) records: the expert's has
# always been "auto", and the data on disk keeps that name (routefile reads it as the expert)
RECORDED_DRIVER_KINDS = {"expert": "auto"}


@dataclass(frozen=True)
class CollectConfig:
    scenario: str | None = None  # a built-in scenario name (SCHEDULE_NAMES)
    schedule_file: str | None = None  # a custom TOML schedule instead of a scenario
    list_only: bool = False  # print the schedule and exit
    as_json: bool = False  # with list_only: JSON instead of the table
    driver: str | None = None  # gamepad | keyboard | virtual | expert (alias auto) | a
    #                            registered kind (model); None = gamepad if one
    #                            is connected, else keyboard (needs the window)
    script: str | None = None  # virtual driver's script file (or the virtual takeover pad's)
    checkpoint: str | None = None  # --driver model: the trained policy
    takeover: bool = False  # a pad / keyboard may take over from the driver
    takeover_device: str | None = None  # gamepad | keyboard | virtual; None = as --driver's default
    no_labels: bool = False  # do not compute the expert's per-frame label
    noise: str | None = None  # --driver expert: perturb the executed command (controls/noise.py)
    out: str = "data"  # dataset root; files go to out/<scenario>/
    limit: int | None = None  # routes driven in this run
    split: str | None = None  # only this split
    shard: str = "1/1"  # K/N: the K-th of N interleaved shares of the schedule
    headless: bool = False  # no pygame window
    no_tui: bool = False  # plain progress lines instead of the textual dashboard
    fast: bool = False  # human-style drivers unpaced (scripted runs, tests)
    realtime: bool = False  # the expert paced to real time (to watch it)
    render_workers: int = 1  # sensor-rendering processes; 0 = inline after each route
    time_limit: float = 60.0  # s of sim time per attempt before it restarts
    max_attempts: int | None = None  # attempts per route before it is given up; 0 = no
    #                                  bound; None = 3 for the expert and the virtual pad,
    #                                  no bound for a person
    image_size: str = "400x300"  # px of every recorded camera
    sensors: str = "full"  # what the sensors record: a profile (scenarios.render.profiles) or none
    view: str = "chase"  # window's driver view: chase | front
    renderer: str = "auto"  # camera renderer of the sensors: auto | gl | egl | tiny
    review: float | None = None  # s of the review screen after a parked route; None = 4
    #                              for human drivers, 0 (none) for the expert
    person: str | None = None  # --driver-name: who drives (stored with every route)
    no_rumble: bool = False  # no rumble pulses on the pad
    condition: str | None = None  # every route under this light and sky
    #                               (scenarios.core.conditions); None = as the schedule says
    ray: str | None = None  # one route per Ray task: "local" or a Ray cluster's address

    def __post_init__(self) -> None:
        from controls.drivers import canonical_driver_kind

        if self.driver is not None:  # "auto" is the expert's old name: silently the expert
            object.__setattr__(self, "driver", canonical_driver_kind(self.driver))
        if (self.scenario is None) == (self.schedule_file is None):
            raise UsageError("give exactly one of --scenario NAME or --schedule FILE.toml")
        if self.as_json and not self.list_only:
            raise UsageError("--json only applies to --list")
        from collector.collect import check_counts

        try:
            check_counts(self.limit, self.render_workers)
        except ValueError as e:
            raise UsageError(str(e)) from None
        if not self.time_limit > 0:
            raise UsageError("--time-limit must be a positive number of seconds")
        if self.max_attempts is not None and self.max_attempts < 0:
            raise UsageError("--max-attempts must be >= 0 (0 = no bound)")
        if self.review is not None and not (self.review >= 0 and self.review < 1e6):
            raise UsageError("--review must be >= 0 seconds (0 = no review)")
        if self.person is not None and not self.person.strip():
            raise UsageError("--driver-name must not be empty")
        if self.fast and self.realtime:
            raise UsageError("--fast and --realtime exclude each other")
        virtual = self.driver == "virtual" or self.takeover_device == "virtual"
        if virtual != (self.script is not None):
            raise UsageError("--driver virtual (or --takeover-device virtual) needs --script "
                             "FILE (and --script needs one of them)")
        if self.takeover_device is not None and not self.takeover:
            raise UsageError("--takeover-device goes with --takeover")
        if self.noise is not None:
            if self.driver not in ("expert", "auto") or self.takeover:
                raise UsageError("--noise goes with --driver expert (or auto), without "
                                 "--takeover")
            from controls.noise import NoiseSpec, NoiseSpecError

            try:
                NoiseSpec.parse(self.noise)
            except NoiseSpecError as e:
                raise UsageError(f"--{e}") from None
        from controls.drivers import driver_kinds

        if self.driver is not None and self.driver not in driver_kinds():
            hint = (": the model driver is the trainer's plugin (entry point group "
                    "parking.drivers): pip install -e . installs it" if self.driver == "model"
                    else "")
            raise UsageError(f"--driver {self.driver!r} unknown: use one of "
                             f"{', '.join(driver_kinds())}{hint}")
        if self.takeover and self.driver in (None, "gamepad", "keyboard", "virtual"):
            raise UsageError("--takeover is for a driver that is not a person: --driver expert "
                             "or --driver model")
        if (self.driver == "model") != (self.checkpoint is not None):
            raise UsageError("--driver model needs --checkpoint FILE (and --checkpoint needs it)")
        if self.takeover_device == "keyboard" and self.headless:
            raise UsageError("--takeover-device keyboard reads the window's keys; drop "
                             "--headless")
        if self.driver == "keyboard" and self.headless:
            raise UsageError("--driver keyboard reads the window's keys; drop --headless")
        if self.ray is not None:
            self._check_ray()
        self.shard_pair  # validates
        self.image_wh
        self.profile
        if self.condition is not None:
            from scenarios.core.conditions import UnknownConditionError, check

            try:
                check(self.condition)
            except UnknownConditionError as e:
                raise UsageError(f"--condition: {e}") from None

    def _check_ray(self) -> None:
        """--ray drives on workers with no window, pad or keyboard: the expert or a model."""
        if not self.ray.strip():
            raise UsageError("--ray ADDRESS must not be empty (give --ray alone for a local "
                             "Ray instance)")
        if self.driver not in ("expert", "model") or self.takeover or not self.headless:
            raise UsageError("--ray drives routes on Ray workers: it goes with --driver "
                             "expert (or auto) or --driver model, --headless, and no "
                             "--takeover")

    @property
    def shard_pair(self) -> tuple[int, int]:
        try:
            k, n = (int(v) for v in self.shard.split("/"))
        except ValueError:
            raise UsageError(f"--shard {self.shard!r} must look like K/N, e.g. 2/4") from None
        if not (n >= 1 and 1 <= k <= n):
            raise UsageError(f"--shard {self.shard}: need 1 <= K <= N")
        return k, n

    @property
    def image_wh(self) -> tuple[int, int]:
        from collector.dataset.rerender import parse_image_size

        try:
            return parse_image_size(self.image_size)
        except ValueError as e:
            raise UsageError(f"--image-size: {e}") from None


    @property
    def profile(self):
        """The sensor profile to record (None: drive only)."""
        if self.sensors == "none":
            return None
        from scenarios.render.profiles import ProfileError, get_profile

        try:
            p = get_profile(self.sensors)
        except ProfileError as e:
            raise UsageError(f"--sensors: {e}") from None
        if not p.is_full and self.image_size != "400x300":
            raise UsageError("--image-size sizes the full rig; a model view (--sensors "
                             f"{self.sensors}) has its own size: drop one of them")
        return p


def load_schedule(cfg: CollectConfig) -> Schedule:
    """The schedule the config names. Raises ScheduleError (unknown name, bad TOML)."""
    schedule = load_custom_schedule(cfg.schedule_file) if cfg.schedule_file is not None \
        else get_schedule(cfg.scenario)
    if cfg.condition is None:
        return schedule
    from dataclasses import replace

    from scenarios.tasks.taskspec import with_condition

    # routes that differ only in their condition become one route (the first)
    routes: dict[str, object] = {}
    for r in schedule:
        c = with_condition(r, cfg.condition)
        routes.setdefault(c.route_id, c)
    return Schedule(schedule.name, tuple(replace(r, index=i)
                                         for i, r in enumerate(routes.values())))


def list_schedule(schedule: Schedule, as_json: bool = False, out=None) -> None:
    out = sys.stdout if out is None else out
    if as_json:
        out.write(json.dumps(schedule_json(schedule)) + "\n")
    else:
        out.write(schedule_table(schedule) + "\n")


def _pad_or_keyboard(explicit: str | None, headless: bool, no_pad: str) -> str:
    """The device asked for, else a connected game controller, else the keyboard (which
    needs the window: ``no_pad`` is the one line when --headless leaves none)."""
    if explicit is not None:
        return explicit
    from controls.drivers import gamepad_connected

    if gamepad_connected():
        return "gamepad"
    if headless:
        raise UsageError(no_pad)
    return "keyboard"


def _choose_takeover_device(cfg: CollectConfig) -> str | None:
    if not cfg.takeover:
        return None
    return _pad_or_keyboard(cfg.takeover_device, cfg.headless,
                            "--takeover: no game controller found and --headless leaves no "
                            "keyboard: plug a controller in or drop --headless")


def _choose_driver(cfg: CollectConfig) -> str:
    return _pad_or_keyboard(cfg.driver, cfg.headless,
                            "no game controller found and --headless leaves no keyboard: plug "
                            "a controller in, or pass --driver expert / --driver virtual")


def no_display_reason() -> str | None:
    """Why a pygame window cannot be shown here, or None (Linux: X11 / Wayland / a forced
    SDL video driver such as ``dummy``)."""
    if not sys.platform.startswith("linux"):
        return None
    if any(os.environ.get(k) for k in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")):
        return None
    return "no display for the pygame window (DISPLAY is not set)"


class RendererError(RuntimeError):
    """No renderer that was asked for can run here."""


def choose_renderer(asked: str, window: bool, warn) -> str:
    """The renderer option to run with (:func:`scenarios.render.choice.preflight`: pybullet's
    EGL probed in a child process, beside a hidden window when the driver's window will
    open). "egl" that cannot run is a :class:`RendererError`; "auto" and "gl" go on with one
    warning line, and pybullet's own views use TinyRenderer."""
    from scenarios.render.choice import preflight

    try:
        renderer, why = preflight(asked, window)
    except RuntimeError as exc:
        raise RendererError(str(exc)) from None
    if why is not None:
        warn(f"warning: EGL renderer unavailable ({why}); using TinyRenderer (slower) for "
             "pybullet's views")
    return renderer


def run_settings(cfg: CollectConfig, kind: str, takeover: str | None):
    """The rules of a run: the driver's and the collection's settings that follow from the
    config, the driver kind and the takeover device chosen (no I/O, so testable alone).

    A person driving gets no attempt bound and the review screen; the expert three attempts
    and no review; a model keeps its failed routes when they carry labels and drives the
    test protocol's rules unless someone may take over. Returns ``(DriverConfig,
    CollectionConfig)``; a driver setting that cannot go together is a UsageError.
    """
    from collector.collect import CollectionConfig
    from collector.review import DEFAULT_REVIEW_S
    from collector.session import RouteRules
    from controls.drivers import DriverConfig, DriverError, driver_kind_role

    try:
        dcfg = DriverConfig(kind, cfg.script, checkpoint=cfg.checkpoint, takeover=takeover,
                            rumble=not cfg.no_rumble, noise=cfg.noise)
    except DriverError as e:
        raise UsageError(str(e)) from None
    person = driver_kind_role(kind) == "human"  # a person drives (not the expert or a model)
    # a person has no bound; a script (the virtual pad) replays the same attempt: as the
    # expert's, three are enough
    max_attempts = cfg.max_attempts if cfg.max_attempts is not None else (
        0 if person and kind != "virtual" else 3)
    model = dcfg.role == "model"
    labels = not cfg.no_labels
    # review after a parked route: for a person driving (not the expert or a model)
    review_s = (cfg.review if cfg.review is not None else DEFAULT_REVIEW_S) if person else 0.0
    rules = RouteRules(time_limit_s=cfg.time_limit, max_attempts=max_attempts, labels=labels,
                       keep_failed=model and labels,
                       test_protocol=model and dcfg.takeover is None, review_s=review_s)
    run_cfg = CollectionConfig(out=cfg.out,
                               driver_name=(RECORDED_DRIVER_KINDS.get(kind, kind)
                                            + ("+takeover" if cfg.takeover else "")),
                               person=(cfg.person or "").strip(),
                               paced=(dcfg.human and not cfg.fast) or cfg.realtime,
                               limit=cfg.limit, split=cfg.split, shard=cfg.shard_pair,
                               rules=rules, render_workers=cfg.render_workers,
                               image_size=cfg.image_wh, renderer=cfg.renderer,
                               profile=cfg.profile)
    return dcfg, run_cfg


def collect(cfg: CollectConfig, schedule: Schedule, echo=print, err=None) -> int:
    """The collection run of a parsed config (after --list handling). Returns the exit code."""
    if not cfg.headless and (reason := no_display_reason()):
        raise UsageError(f"{reason}: run it on a desktop, or collect without a window with "
                         "--driver expert --headless")
    from collector.collect import CollectError, Collection
    from collector.status import Requests, StatusBoard
    from controls.device import DeviceError
    from controls.drivers import DriverError, make_driver
    from scenarios.tools.rayutil import RayError

    err = err or (lambda line: print(f"{PROG}: {line}", file=sys.stderr))
    held: list[str] = []  # a line said while the dashboard holds the terminal, shown after
    try:
        renderer = choose_renderer(cfg.renderer, window=not cfg.headless, warn=err)
    except RendererError as e:
        err(str(e))
        return 1
    cfg = dataclasses.replace(cfg, renderer=renderer)
    dcfg, run_cfg = run_settings(cfg, _choose_driver(cfg), _choose_takeover_device(cfg))
    board, requests = StatusBoard(), Requests()
    use_tui = not cfg.no_tui and sys.stdout.isatty() and cfg.ray is None
    collection = Collection(schedule, run_cfg, board, requests,
                            echo=None if use_tui else echo)
    said = held.append if use_tui else err
    try:
        collection.prepare()
        driver = make_driver(dcfg)
    except (CollectError, DriverError) as e:
        collection.close()
        err(str(e))
        return 1
    except OSError as e:
        collection.close()
        err(f"cannot write the dataset ({_os_error(e)}); nothing was changed: free space (or "
            "fix the disk) and run the same command again")
        return 1
    try:
        if cfg.ray is not None:  # the driver here was built to check it; workers build theirs
            getattr(driver, "close", lambda: None)()
            summary = _drive_on_ray(cfg, collection, dcfg, err)
        else:
            summary = _drive(cfg, collection, driver, board, requests, use_tui,
                             on_ctrl_c=lambda signum: said(collection.interrupt(signum)))
    except (DeviceError, CollectError, RayError) as e:
        err(str(e))
        return 1
    except KeyboardInterrupt:
        err(held[0] if held else "interrupted: the current attempt was dropped; complete "
            "routes are kept, and the same command resumes (renders what is left first)")
        return 128 + collection.summary.signum
    except OSError as e:  # a full disk or an I/O error while writing a route
        err(f"cannot write the dataset ({_os_error(e)}): the route in progress was "
            "dropped, earlier routes are intact; free space (or fix the disk) and run the "
            "same command again")
        return 1
    finally:
        collection.close()
    for line in held:
        err(line)
    for line in summary.lines():
        echo(line)
    if summary.interrupted:
        return 128 + summary.signum
    return 1 if summary.render_failures else 0


def _drive(cfg: CollectConfig, collection, driver, board, requests, use_tui: bool, on_ctrl_c):
    """Drive the prepared collection: in the dashboard, or with plain lines and a graceful
    first Ctrl-C. Returns the run's summary."""
    def work():
        window = None
        if not cfg.headless:
            from collector.window import DriverWindow

            window = DriverWindow(view=cfg.view).open()
        collection.window = window
        try:
            return collection.run(driver)
        finally:
            if window is not None:
                window.close()

    if use_tui:
        from multiprocessing import resource_tracker

        from collector.dashboard import run_dashboard

        # Render workers need multiprocessing's resource tracker, which starts by passing
        # sys.stderr's descriptor on; inside the TUI sys.stderr is textual's capture
        # object, so start the tracker now, while it is still the real stream.
        resource_tracker.ensure_running()
        import pybullet  # noqa: F401 - its banner prints now, not over the dashboard

        with graceful_sigint(on_ctrl_c):
            return run_dashboard(board, requests, work, on_interrupt=on_ctrl_c)
    with graceful_sigint(on_ctrl_c):
        return work()


def _drive_on_ray(cfg: CollectConfig, collection, dcfg, err):
    """The prepared collection as Ray tasks (collector/raycollect.py), with the same
    graceful first Ctrl-C (no new routes are taken; the ones running are dropped)."""
    from collector.raycollect import run_on_ray

    with graceful_sigint(lambda signum: err(collection.interrupt(signum))):
        return run_on_ray(collection, dcfg, cfg.ray)


def _os_error(e: OSError) -> str:
    return os.strerror(e.errno) if e.errno else str(e).splitlines()[0][:120]


def run(cfg: CollectConfig) -> int:
    """The command for a config built in Python (parking-pipeline's way in): the schedule
    loaded, listed or collected; a mistake is one line on stderr. Returns the exit code."""
    if cfg.ray is not None and not cfg.list_only:
        from scenarios.tools.rayutil import RayError, probe, require_ray

        try:  # a cluster that does not answer: one line, before Ray is even imported
            probe(cfg.ray)
            require_ray()
        except UsageError as e:
            print(f"{PROG}: {e}", file=sys.stderr)
            return 2
        except RayError as e:
            print(f"{PROG}: {e}", file=sys.stderr)
            return 1
    try:
        schedule = load_schedule(cfg)
    except ScheduleError as e:  # a bad schedule file, a held-out seed
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    if cfg.list_only:
        list_schedule(schedule, as_json=cfg.as_json)
        return 0
    from scenarios.tools.runfolder import FolderKindError, check

    try:  # a folder another command wrote is never collected into (scenarios/tools/runfolder.py)
        check(cfg.out, "dataset")
    except FolderKindError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    try:
        return collect(cfg, schedule)
    except UsageError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2


__all__ = ["CollectConfig", "PROG", "RECORDED_DRIVER_KINDS", "RendererError", "choose_renderer",
           "collect", "list_schedule", "load_schedule", "no_display_reason", "run",
           "run_settings"]
