"""parking-collect: collect the routes of a scenario (a dataset preset, the test protocol,
or a custom TOML schedule).

So far this lists a schedule; the collection loop lands here next.

Examples::

    parking-collect --scenario gen2b --list            # per-slot table and totals
    parking-collect --scenario gen1c --list --json     # one JSON object, every route
    parking-collect --scenario test --list             # the closed-loop test protocol
    parking-collect --schedule my_routes.toml --list   # a custom schedule (docs/scenarios.md)
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass

from scenarios.presets import SCHEDULE_NAMES, ScheduleError, get_schedule, load_custom_schedule
from scenarios.routes import Schedule
from scenarios.schedule_report import schedule_json, schedule_table

PROG = "parking-collect"


class UsageError(Exception):
    """A command-line mistake: one line, exit code 2."""


@dataclass(frozen=True)
class CollectConfig:
    scenario: str | None = None  # a built-in scenario name (SCHEDULE_NAMES)
    schedule_file: str | None = None  # a custom TOML schedule instead of a scenario
    list_only: bool = False  # print the schedule and exit
    as_json: bool = False  # with list_only: JSON instead of the table

    def __post_init__(self) -> None:
        if (self.scenario is None) == (self.schedule_file is None):
            raise UsageError("give exactly one of --scenario NAME or --schedule FILE.toml")
        if self.as_json and not self.list_only:
            raise UsageError("--json only applies to --list")


def load_schedule(cfg: CollectConfig) -> Schedule:
    """The schedule the config names. Raises ScheduleError (unknown name, bad TOML)."""
    if cfg.schedule_file is not None:
        return load_custom_schedule(cfg.schedule_file)
    return get_schedule(cfg.scenario)


def list_schedule(schedule: Schedule, as_json: bool = False, out=None) -> None:
    out = sys.stdout if out is None else out
    if as_json:
        out.write(json.dumps(schedule_json(schedule)) + "\n")
    else:
        out.write(schedule_table(schedule) + "\n")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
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
    return ap


def parse_config(argv: list[str] | None = None) -> CollectConfig:
    args = build_parser().parse_args(argv)
    return CollectConfig(**vars(args))


def main(argv: list[str] | None = None) -> int:
    try:
        cfg = parse_config(argv)
        if not cfg.list_only:
            raise UsageError("collection is not available yet in this build; use --list")
        schedule = load_schedule(cfg)
    except (UsageError, ScheduleError) as e:  # bad arguments or a bad schedule file
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    list_schedule(schedule, as_json=cfg.as_json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
