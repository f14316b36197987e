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
import sys

from collector.command import (PROG, RECORDED_DRIVER_KINDS, CollectConfig, collect, load_schedule,
                               run, run_settings)
from scenarios.tools.cliutil import Parser, UsageError, add_image_size_option, add_renderer_option
from scenarios.tasks.presets import SCHEDULE_NAMES

# the typed API lives in collector/command.py; these names stay importable from here
__all__ = ["CollectConfig", "RECORDED_DRIVER_KINDS", "build_parser", "collect", "load_schedule",
           "main", "parse_config", "run", "run_settings"]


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
    from scenarios.tasks.taskspec import SPLITS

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
                        "3 for the expert and the virtual pad, no bound for a person)")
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
                   help="every route under this light and sky: noon (the paper's), "
                        "dusk, night, overcast, rain or fog (default: as the schedule says)")
    g.add_argument("--no-rumble", action="store_true",
                   help="no controller rumble (collision, parked, discarded)")
    add_renderer_option(g, help="camera renderer for the sensors (auto = moderngl where a GL "
                                "context can be made, else pybullet's EGL when it loads, else "
                                "TinyRenderer)")
    from scenarios.tools.rayutil import add_ray_option

    add_ray_option(g, "routes (one route per task, drive and sensors; the folder must be "
                      "one every node can see)")


def parse_config(argv: list[str] | None = None) -> CollectConfig:
    args = build_parser().parse_args(argv)
    return CollectConfig(**vars(args))


def main(argv: list[str] | None = None) -> int:
    try:
        cfg = parse_config(argv)
    except UsageError as e:  # bad arguments
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    return run(cfg)


if __name__ == "__main__":
    sys.exit(main())
