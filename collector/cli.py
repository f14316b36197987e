"""parking-collect: collect the routes of a scenario (a dataset preset, the test protocol,
or a custom TOML schedule) into HDF5 route files, resuming where an earlier run stopped.

Examples::

    parking-collect --scenario gen2b                                 # gamepad (or keyboard), window + dashboard
    parking-collect --scenario gen2b --driver expert --headless --no-tui --limit 2
    parking-collect --scenario gen2b --driver keyboard --split val   # only validation routes
    parking-collect --scenario gen2b --driver expert --shard 3/8     # machine 3 of 8
    parking-collect --schedule my_routes.toml --driver virtual --script drive.toml --fast
    parking-collect --scenario gen2b --list                          # per-slot table and totals
    parking-collect --scenario gen1c --list --json                   # one JSON object, every route
    parking-collect --scenario test --list                           # the closed-loop test protocol
    parking-collect --scenario gen2b --driver expert --takeover      # the expert drives, the pad takes over
    parking-collect --scenario gen2b --driver model --checkpoint runs/x/best.pt --takeover
    parking-collect --scenario gen2b --driver expert --headless --no-tui --ray   # Ray tasks

Files go to OUT/<scenario>/ (default ./data/<scenario>/): one <route id>.h5 per route and a
manifest.json. Run the same command again to resume (docs/collecting.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import warnings

from collector.command import PROG, RECORDED_KINDS, CollectConfig, load_schedule, run
from scenarios.cliutil import Parser, UsageError, add_image_size_option, add_renderer_option
from scenarios.presets import SCHEDULE_NAMES
from scenarios.routes import Schedule
from scenarios.runfolder import as_interrupted, graceful_sigint, signals
from scenarios.schedule_report import schedule_json, schedule_table

__all__ = ["CollectConfig", "RECORDED_KINDS", "build_parser", "collect", "load_schedule",
           "main", "parse_config", "run", "run_settings"]


def list_schedule(schedule: Schedule, as_json: bool = False, out=None) -> None:
    out = sys.stdout if out is None else out
    if as_json:
        out.write(json.dumps(schedule_json(schedule)) + "\n")
    else:
        out.write(schedule_table(schedule) + "\n")


def _non_negative_int(text: str) -> int:
    """argparse type of a count where 0 means something (none, inline, no bound)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative: give 0 or more")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog=PROG, description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog=__doc__.split("\n\n", 2)[2])
    ap.add_argument("--scenario", metavar="NAME",
                    help="built-in scenario: " + ", ".join(SCHEDULE_NAMES))
    ap.add_argument("--schedule", metavar="FILE.toml", dest="schedule_file",
                    help="custom schedule file (instead of --scenario)")
    ap.add_argument("--list", action="store_true", dest="list_only",
                    help="print the schedule (per-slot table and totals) and exit")
    ap.add_argument("--json", action="store_true", dest="as_json",
                    help="with --list: print one JSON object with every route")
    _add_collecting_options(ap.add_argument_group("collecting"))
    return ap


def _add_collecting_options(g) -> None:
    from controls.drivers import driver_kinds
    from scenarios.routes import SPLITS

    g.add_argument("--driver", metavar="KIND",
                   help="who drives: " + ", ".join(driver_kinds()) + " (default: gamepad "
                        "when one is connected, else keyboard; model: a trained policy, "
                        "from the trainer's parking-collect)")
    g.add_argument("--checkpoint", metavar="FILE.pt", help="--driver model: the checkpoint")
    g.add_argument("--takeover", action="store_true",
                   help="the pad or keyboard takes over from the driver at any input; its "
                        "hand-back button (pad X, key H) gives the car back")
    g.add_argument("--takeover-device", choices=("gamepad", "keyboard", "virtual"),
                   help="with --takeover: the device (default: gamepad when one is connected, "
                        "else keyboard; virtual plays --script)")
    g.add_argument("--no-labels", action="store_true",
                   help="do not compute the expert's label per frame (stored as NaN)")
    g.add_argument("--noise", metavar="SPEC",
                   help="--driver expert: perturb the executed command, DART-style, seeded per "
                        "route; the label stays the expert's for the state reached: low, "
                        "medium, high or steer=S,throttle=T[,hold=H][,p=P] "
                        "(docs/collecting.md)")
    g.add_argument("--script", metavar="FILE.toml", help="the virtual driver's script")
    g.add_argument("--out", metavar="DIR", default="data",
                   help="dataset root (default ./data); files go to DIR/<scenario>/")
    g.add_argument("--limit", type=_non_negative_int, metavar="N",
                   help="drive at most N new routes in this run")
    g.add_argument("--split", choices=SPLITS, help="collect only this split")
    g.add_argument("--shard", default="1/1", metavar="K/N",
                   help="take the K-th of N interleaved shares of the schedule")
    g.add_argument("--headless", action="store_true", help="no pygame window")
    g.add_argument("--no-tui", action="store_true",
                   help="plain progress lines instead of the dashboard (logs, CI)")
    g.add_argument("--fast", action="store_true",
                   help="do not pace a virtual/human driver to real time")
    g.add_argument("--realtime", action="store_true",
                   help="pace the expert (--driver expert) to real time")
    g.add_argument("--render-workers", type=_non_negative_int, default=1, metavar="N",
                   help="sensor-rendering processes (default 1; 0 = inline after each route)")
    g.add_argument("--time-limit", type=float, default=60.0, metavar="S",
                   help="seconds per attempt before it restarts (default 60)")
    g.add_argument("--max-attempts", type=_non_negative_int, metavar="N",
                   help="attempts before a route is given up (0 = no bound; default: "
                        "3 for the expert, no bound for humans)")
    add_image_size_option(g, help="recorded camera resolution (the paper's)")
    g.add_argument("--sensors", default="full", metavar="PROFILE",
                   help="what the sensors record: full (the paper's rig, default), cpu or "
                        "paper (what that model config consumes: the crop's field of view "
                        "at the model's pixel size, BEV at its grid), or none (drive only; "
                        "render later with parking-data render --profile, or a later run)")
    g.add_argument("--view", choices=("chase", "front"), default="chase",
                   help="the window's driver view")
    g.add_argument("--review", type=float, metavar="S",
                   help="seconds of the review screen after a parked route: A keep, B / R "
                        "discard and drive again (default 4 for humans, 0 = none; never for "
                        "the expert)")
    g.add_argument("--driver-name", dest="person", metavar="NAME",
                   help="who drives: stored with every route, per-driver statistics in the "
                        "dashboard and parking-data inspect (default: the driver kind)")
    g.add_argument("--condition", metavar="NAME",
                   help="every route under this light and weather: noon (the paper's), "
                        "dusk, night, overcast, rain or fog (default: as the schedule says)")
    g.add_argument("--no-rumble", action="store_true",
                   help="no controller rumble (collision, parked, discarded)")
    add_renderer_option(g, help="camera renderer for the sensors (auto = moderngl where a GL "
                                "context can be made, else pybullet's EGL when it loads, else "
                                "TinyRenderer)")
    from scenarios.rayutil import add_ray_option

    add_ray_option(g, "routes (one route per task, drive and sensors; the folder must be "
                      "one every node can see)")


def parse_config(argv: list[str] | None = None) -> CollectConfig:
    args = build_parser().parse_args(argv)
    return CollectConfig(**vars(args))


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
    """The renderer option to run with, after pybullet's EGL is probed in a child process.

    pybullet's EGL plugin ends the whole process from C when it cannot make its context
    current, so it is tried in a child (beside a hidden window when the driver's window
    will open) before this process relies on it. "egl" that cannot run is a
    :class:`RendererError`; "auto" and "gl" (moderngl cameras) go on, with one warning line,
    and pybullet's own views (the window's, a fallback camera) use TinyRenderer.
    """
    if asked == "tiny":
        return "tiny"
    from scenarios.glprobe import probe_egl

    ok, why = probe_egl()  # headless: the render workers (the answer is inherited)
    if ok and window:
        ok, why = probe_egl(window=True)
        why = f"beside the window: {why}" if not ok else why
    if ok:
        return asked
    if asked == "egl":
        raise RendererError(f"the EGL renderer cannot render here ({why}); install libegl1 "
                            "libgl1-mesa-dri, or pass --renderer tiny")
    warn(f"warning: EGL renderer unavailable ({why}); using TinyRenderer (slower) for "
         "pybullet's views")
    warnings.filterwarnings("ignore", message="pybullet EGL renderer unavailable")
    return asked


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
    from controls.drivers import DriverConfig, DriverError, kind_role

    try:
        dcfg = DriverConfig(kind, cfg.script, checkpoint=cfg.checkpoint, takeover=takeover,
                            rumble=not cfg.no_rumble, noise=cfg.noise)
    except DriverError as e:
        raise UsageError(str(e)) from None
    person = kind_role(kind) == "human"  # a person drives (not the expert or a model)
    max_attempts = cfg.max_attempts if cfg.max_attempts is not None else (
        0 if person else 3)
    model = dcfg.role == "model"
    labels = not cfg.no_labels
    # review after a parked route: for a person driving (not the expert or a model)
    review_s = (cfg.review if cfg.review is not None else DEFAULT_REVIEW_S) if person else 0.0
    rules = RouteRules(time_limit_s=cfg.time_limit, max_attempts=max_attempts, labels=labels,
                       keep_failed=model and labels,
                       test_protocol=model and dcfg.takeover is None, review_s=review_s)
    run_cfg = CollectionConfig(out=cfg.out,
                               driver_name=(RECORDED_KINDS.get(kind, kind)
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
    from scenarios.rayutil import RayError

    err = err or (lambda line: print(f"{PROG}: {line}", file=sys.stderr))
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
                             on_ctrl_c=lambda: err(collection.interrupt(dcfg.human)))
    except (DeviceError, CollectError, RayError) as e:
        err(str(e))
        return 1
    except KeyboardInterrupt as e:  # the second Ctrl-C, or a signal the caller turned
        sig = as_interrupted(e)
        err(f"interrupted by {sig.name}: the current attempt was dropped; complete routes "
            "are kept, and the same command resumes (renders what is left first)")
        return sig.exit_code
    except OSError as e:  # a full disk or an I/O error while writing a route
        err(f"cannot write the dataset ({_os_error(e)}): the route in progress was "
            "dropped, earlier routes are intact; free space (or fix the disk) and run the "
            "same command again")
        return 1
    finally:
        collection.close()
    for line in summary.lines():
        echo(line)
    if summary.interrupted:
        return 130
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

        return run_dashboard(board, requests, work)
    with graceful_sigint(on_ctrl_c):
        return work()


def _drive_on_ray(cfg: CollectConfig, collection, dcfg, err):
    """The prepared collection as Ray tasks (collector/raycollect.py), with the same
    graceful first Ctrl-C (no new routes are taken; the ones running are dropped)."""
    from collector.raycollect import run_on_ray

    with signals(), graceful_sigint(lambda: err(collection.interrupt(False))):
        return run_on_ray(collection, dcfg, cfg.ray)  # SIGTERM: Interrupted, exit 143


def _os_error(e: OSError) -> str:
    return os.strerror(e.errno) if e.errno else str(e).splitlines()[0][:120]


def main(argv: list[str] | None = None) -> int:
    try:
        cfg = parse_config(argv)
    except UsageError as e:  # bad arguments
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    return run(cfg)


if __name__ == "__main__":
    sys.exit(main())
