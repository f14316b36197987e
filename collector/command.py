"""parking-collect as a typed API: :class:`CollectConfig` (every option of the command,
checked in ``__post_init__``) and :func:`run`, which ``parking-collect`` (collector/cli.py,
argv to a config) and ``parking-pipeline`` (a config built in Python) both call.

Example::

    from collector.command import CollectConfig, run
    rc = run(CollectConfig(scenario="gen2b", driver="expert", headless=True, no_tui=True,
                           limit=2, out="data"))
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from scenarios.cliutil import UsageError
from scenarios.presets import ScheduleError, get_schedule, load_custom_schedule
from scenarios.routes import Schedule

PROG = "parking-collect"

# the kind a route file's "driver" attribute (and the manifest) records: the expert's has
# always been "auto", and the data on disk keeps that name (routefile reads it as the expert)
RECORDED_KINDS = {"expert": "auto"}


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
    #                                  bound; None = 3 for the expert, no bound for humans
    image_size: str = "400x300"  # px of every recorded camera
    sensors: str = "full"  # what the sensors record: a profile (scenarios.profiles) or none
    view: str = "chase"  # window's driver view: chase | front
    renderer: str = "auto"  # camera renderer of the sensors: auto | gl | egl | tiny
    review: float | None = None  # s of the review screen after a parked route; None = 4
    #                              for human drivers, 0 (none) for the expert
    person: str | None = None  # --driver-name: who drives (stored with every route)
    no_rumble: bool = False  # no rumble pulses on the pad
    condition: str | None = None  # every route under this light and weather
    #                               (scenarios.conditions); None = as the schedule says
    ray: str | None = None  # one route per Ray task: "local" or a Ray cluster's address

    def __post_init__(self) -> None:
        from controls.drivers import canonical_kind

        if self.driver is not None:  # "auto" is the expert's old name: silently the expert
            object.__setattr__(self, "driver", canonical_kind(self.driver))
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
            from scenarios.conditions import UnknownConditionError, check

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
        from scenarios.profiles import ProfileError, get_profile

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

    from scenarios.routes import with_condition

    # routes that differ only in their condition become one route (the first)
    routes: dict[str, object] = {}
    for r in schedule:
        c = with_condition(r, cfg.condition)
        routes.setdefault(c.route_id, c)
    return Schedule(schedule.name, tuple(replace(r, index=i)
                                         for i, r in enumerate(routes.values())))


def run(cfg: CollectConfig) -> int:
    """The command for a config built in Python (parking-pipeline's way in): the schedule
    loaded, listed or collected; a mistake is one line on stderr. Returns the exit code."""
    if cfg.ray is not None and not cfg.list_only:
        from scenarios.rayutil import RayError, probe, require_ray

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
        from collector.cli import list_schedule

        list_schedule(schedule, as_json=cfg.as_json)
        return 0
    from scenarios.runfolder import FolderKindError, check

    try:  # a folder another command wrote is never collected into (scenarios/runfolder.py)
        check(cfg.out, "dataset")
    except FolderKindError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    try:
        from collector.cli import collect  # the drive loop's wiring (window, dashboard, Ray)

        return collect(cfg, schedule)
    except UsageError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2


__all__ = ["CollectConfig", "PROG", "RECORDED_KINDS", "load_schedule", "run"]
