"""parking-pipeline's options as a config dataclass (:class:`PipelineConfig`),
checked before anything runs (:func:`make_config`), its stages, and the honest test's
checks on the schedules it trains on (scenarios/tasks/split.py). The stages themselves run in
trainer/loop/pipeline.py."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from scenarios.tools.cliutil import UsageError

HELD_OUT_STAGE = "held-out"


class PipelineError(RuntimeError):
    """A stage failed or refused its input: one line, exit 1."""


def stage_names(rounds: int, held_out: bool = False) -> list[str]:
    names = ["collect", "train-0", "eval-0"]
    for k in range(1, rounds + 1):
        names += [f"dagger-{k}", f"train-{k}", f"eval-{k}"]
    return names + ([HELD_OUT_STAGE] if held_out else []) + ["report"]


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """The pipeline's options, as parking-pipeline's command line gives them (made by :func:`make_config`,
    which checks it and makes its paths absolute)."""

    out: str  # the pipeline's folder
    scenario: str | None = None  # a built-in scenario, or
    schedule: str | None = None  # a custom TOML schedule (absolute once checked)
    stop_after: str | None = None  # the last stage to run (None: all)
    # collect
    limit: int | None = None  # expert routes (None: all)
    image_size: str = "400x300"  # px of the full rig's cameras
    renderer: str = "auto"  # camera renderer of collection and test
    noise: str | None = None  # DART noise on the expert's executed command
    extra: tuple[str, ...] = ()  # more expert schedules, FILE.toml[@NOISE] (absolute)
    sensors: str | None = None  # the profile the collections record (None: as the options say)
    # train
    config: str = "cpu"  # cpu, paper or a .toml file (absolute)
    epochs: int | None = None  # epochs of train-0 (None: the config's)
    threads: int | None = None  # torch threads of the trainer
    cache_dir: str | None = None  # the trainer's cache folder
    targets: str = "auto"  # command | label | auto (label when a collection injects noise)
    # eval
    eval_slots: str | None = None  # comma-separated test slots (None: the 16)
    eval_starts: int = 6  # starts per slot
    eval_epochs: int = 1  # test epochs
    time_limit: float = 30.0  # s per test task
    eval_workers: int | None = None  # test worker processes (None: one per core)
    held_out: bool = False  # also test the last policy on the held-out scenes
    ray: str | None = None  # rollouts and tests as Ray tasks: "local" or an address
    # dagger
    rounds: int = 0  # DAgger rounds
    dagger_mode: str = "finetune"  # finetune | scratch
    dagger_epochs: int | None = None  # epochs of each DAgger training (None: --epochs)
    dagger_limit: int | None = None  # routes per round (None: all)
    dagger_time_limit: float = 30.0  # s of sim time per model-driven route


def make_config(ns: argparse.Namespace) -> PipelineConfig:
    """The checked config of parsed options: a mistake is a UsageError (exit 2), a Ray
    address that does not answer a PipelineError (exit 1), before anything runs."""
    cfg = PipelineConfig(**{**vars(ns), "extra": tuple(ns.extra)})
    if (cfg.scenario is None) == (cfg.schedule is None):
        raise UsageError("give exactly one of --scenario NAME or --schedule FILE.toml")
    if cfg.ray is not None:  # before anything runs: the cluster answers, the extra is here
        from scenarios.tools.rayutil import RayError, probe, require_ray

        try:
            probe(cfg.ray)
        except RayError as e:
            raise PipelineError(str(e)) from None
        require_ray()
    _check_counts(cfg)
    cfg = dataclasses.replace(cfg, extra=_checked_extras(cfg), eval_slots=_eval_slots(cfg))
    _check_schedule(cfg)
    return _resolved(cfg)


def _check_counts(cfg: PipelineConfig) -> None:
    from controls.noise import NoiseSpec, NoiseSpecError

    if cfg.noise is not None:
        try:
            NoiseSpec.parse(cfg.noise)
        except NoiseSpecError as e:
            raise UsageError(f"--noise {cfg.noise!r}: {e}") from None
    if cfg.rounds < 0:
        raise UsageError("--rounds must be >= 0")
    for name in ("limit", "epochs", "dagger_epochs", "dagger_limit", "threads",
                 "eval_workers"):
        v = getattr(cfg, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
    if cfg.eval_starts < 1 or cfg.eval_starts > 6 or cfg.eval_epochs < 1:
        raise UsageError("--eval-starts must be 1..6 and --eval-epochs >= 1")
    if not (cfg.time_limit > 0 and cfg.dagger_time_limit > 0):
        raise UsageError("--time-limit and --dagger-time-limit must be > 0 s")


def _checked_extras(cfg: PipelineConfig) -> tuple[str, ...]:
    """--extra FILE.toml[@NOISE], each read and checked against the split; absolute."""
    from controls.noise import NoiseSpec, NoiseSpecError
    from scenarios.tasks.presets import ScheduleError
    from scenarios.tasks.custom import load_custom_schedule

    extras = []
    for spec in cfg.extra:
        path, _, noise = spec.partition("@")
        if noise:
            try:
                NoiseSpec.parse(noise)
            except NoiseSpecError as e:
                raise UsageError(f"--extra {spec}: {e}") from None
        try:
            extra = load_custom_schedule(path)
        except (ScheduleError, OSError, ValueError) as e:
            raise UsageError(f"--extra {spec}: {str(e).splitlines()[0]}") from None
        bad = schedule_problems(extra, test_scenes(cfg))
        if bad:
            raise UsageError(f"--extra {spec}: {split_message(bad)}")
        extras.append(f"{Path(path).resolve()}@{noise}" if noise else str(Path(path).resolve()))
    return tuple(extras)


def _eval_slots(cfg: PipelineConfig) -> str | None:
    if not cfg.eval_slots:
        return cfg.eval_slots
    from scenarios.core.lot import UnknownSlotError, slot

    try:
        return ",".join(slot(s).id for s in cfg.eval_slots.split(",") if s.strip())
    except UnknownSlotError as e:
        raise UsageError(f"--eval-slots: {e}") from None


def _check_schedule(cfg: PipelineConfig) -> None:
    """The pipeline's schedule reads (a held-out seed is refused there) and keeps the split."""
    from scenarios.tasks.presets import ScheduleError, get_schedule
    from scenarios.tasks.custom import load_custom_schedule

    what = f"--schedule {cfg.schedule}" if cfg.schedule else f"--scenario {cfg.scenario}"
    try:
        sched = (load_custom_schedule(cfg.schedule) if cfg.schedule
                 else get_schedule(cfg.scenario))
    except (ScheduleError, OSError, ValueError) as e:
        line = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UsageError(line if (cfg.schedule or cfg.scenario) in line else f"{what}: {line}") \
            from None
    bad = schedule_problems(sched, test_scenes(cfg))
    if bad:  # refused before anything is collected
        raise UsageError(f"{what}: {split_message(bad)}")


def _resolved(cfg: PipelineConfig) -> PipelineConfig:
    """The stage to stop after, absolute paths, the sensor profile and the targets."""
    stop = cfg.stop_after
    if stop is not None:
        stop = {"train": "train-0", "eval": "eval-0"}.get(stop, stop)
        if stop not in stage_names(cfg.rounds, cfg.held_out):
            raise UsageError(f"--stop-after {stop}: not a stage of this pipeline "
                             f"({', '.join(stage_names(cfg.rounds, cfg.held_out))})")
    config = cfg.config
    if config.endswith(".toml"):
        if not Path(config).is_file():
            raise UsageError(f"--config {config}: no such file")
        config = str(Path(config).resolve())
    targets = cfg.targets
    if targets == "auto":
        targets = "label" if cfg.noise or any("@" in e for e in cfg.extra) else "command"
    cfg = dataclasses.replace(
        cfg, stop_after=stop, config=config, targets=targets,
        schedule=str(Path(cfg.schedule).resolve()) if cfg.schedule else None)
    return dataclasses.replace(cfg, sensors=sensors_name(cfg))


def sensors_name(cfg: PipelineConfig) -> str:
    """The profile the pipeline's collections record (``model``: the config's own view; no
    --sensors: model at the default --image-size, else full)."""
    from scenarios.render.profiles import ProfileError, get_profile

    sensors = cfg.sensors
    if sensors is None:
        sensors = "model" if cfg.image_size == "400x300" else "full"
    if sensors == "model":
        from trainer.training.config import load_config
        from trainer.training.observation import view_profile

        try:
            return view_profile(load_config(cfg.config)[0]).name
        except ValueError as e:
            raise UsageError(f"--config {cfg.config}: {e}") from None
    try:
        p = get_profile(sensors)
    except ProfileError as e:
        raise UsageError(f"--sensors: {e}") from None
    if not p.is_full and cfg.image_size != "400x300":
        raise UsageError("--image-size sizes the full rig; drop it or use --sensors full")
    return p.name


# --------------------------------------------------------------------------------------
# the honest test: the split and the held-out scenes (scenarios/tasks/split.py)
# --------------------------------------------------------------------------------------
def test_scenes(cfg: PipelineConfig) -> set[tuple[int, str]]:
    """The (seed, target slot) scenes of the test protocol (and of this pipeline's test)."""
    from scenarios.tasks.presets import test_protocol

    scenes = {(r.seed, r.target_slot) for r in test_protocol(epochs=1).routes}
    slots = cfg.eval_slots.split(",") if cfg.eval_slots else None
    scenes |= {(r.seed, r.target_slot) for r in test_protocol(epochs=1, slots=slots).routes}
    return scenes


def split_message(bad: list[tuple[str, str]]) -> str:
    """One line for the routes that break the honest test: how many, the first few, why."""
    from scenarios.tasks.split import HELD_OUT_TEXT, name_some

    return (f"{len(bad)} route{'s' if len(bad) != 1 else ''} may not be trained on: "
            + name_some([f"{name} ({why})" for name, why in bad])
            + f" (the paper's split trains on the even slots only; seeds {HELD_OUT_TEXT} and "
              "test scenes are the test's)")


def schedule_problems(schedule, scenes: set[tuple[int, str]]) -> list[tuple[str, str]]:
    """(route id, why) for each route of a schedule that training may not see: on a test
    slot, on a held-out seed, or a test-protocol scene."""
    from scenarios.tasks.split import split_problem

    return [(r.route_id, why) for r in schedule.routes
            if (why := split_problem(r.seed, r.target_slot, scenes))]


__all__ = ["HELD_OUT_STAGE", "PipelineConfig", "PipelineError", "make_config",
           "schedule_problems", "sensors_name", "split_message", "stage_names", "test_scenes"]
