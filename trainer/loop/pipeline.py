"""parking-pipeline: the pipeline that closes the loop in one ``--out`` folder: expert
collection, training, the closed-loop test, DAgger rounds and a report; every stage timed
and resumable.

Examples::

    parking-pipeline --scenario gen2b --config cpu --out runs/gen2b-cpu
    parking-pipeline --scenario gen2b --config cpu --out runs/gen2b-cpu --rounds 2 --held-out
    parking-pipeline --schedule my.toml --config cpu --epochs 1 --out runs/x --stop-after train
    parking-pipeline --scenario gen2b --config cpu --out runs/gen2b-cpu --rounds 2 --ray

Stages, in order: ``collect`` (the expert, into OUT/data), ``train-0`` (OUT/run-0),
``eval-0`` (OUT/eval-0), then per DAgger round k = 1..R: ``dagger-k`` (the policy of
round k-1 drives the routes of OUT/eval-(k-1)/failures.toml, or of the scenario when it
failed nothing, with the expert's label on every frame; the routes join the dataset under
OUT/data/dagger-k), ``train-k`` (fine-tuned from OUT/run-(k-1)/last.pt or from scratch, on
the labels) and ``eval-k``; with ``--held-out`` a ``held-out`` test of the last policy on
scenes no schedule may draw (OUT/held-out); last ``report`` (OUT/report.json,
OUT/report.md). OUT/pipeline.json records each stage's status and wall time when it starts
and when it ends, fails or is stopped: run the same command again to skip the finished
stages and continue the interrupted one (the collector, the trainer and the evaluator
resume their own work). It runs from an empty folder in one command.

The honest test (scenarios/tasks/split.py): training sees only the paper's training slots (the
even ones) and never a held-out seed (9000-9999). A schedule that breaks the rule is
refused before anything runs (exit 2); before every training stage, and before each DAgger
collection, a route that breaks it, or a test-protocol scene, is refused with one line
naming the routes (exit 1). Each stage calls its command through its typed API (a config
dataclass and the command's ``run`` function), not through its argv. SIGTERM (Ctrl-C)
stops the stage in progress, records it as interrupted with its wall time so far, and exits
143 (130) with one line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import signal
import sys
import time
from pathlib import Path

from scenarios.tools import runfolder
from scenarios.tools.cliutil import (Parser, UsageError, add_image_size_option,
                               add_renderer_option, atomic_write)
from trainer.loop.pipeline_config import (HELD_OUT_STAGE, PipelineConfig, PipelineError, make_config,
                                 schedule_problems, split_message, stage_names, test_scenes)

PROG = "parking-pipeline"
STATE_NAME = "pipeline.json"
# the options that define what the folder holds: a rerun must give the same ones
RECIPE_KEYS = ("scenario", "schedule", "config", "rounds", "dagger_mode", "image_size", "noise",
               "sensors", "extra", "targets")


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog=PROG, description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog=__doc__.split("\n\n", 2)[2])
    ap.add_argument("--scenario", metavar="NAME", help="built-in scenario (e.g. gen2b)")
    ap.add_argument("--schedule", metavar="FILE.toml", help="custom schedule (instead)")
    ap.add_argument("--out", required=True, metavar="DIR", help="the pipeline's folder")
    ap.add_argument("--stop-after", metavar="STAGE",
                    help="stop after this stage (collect, train, eval, dagger-1, train-1, ...;"
                         " train / eval mean train-0 / eval-0)")
    c = ap.add_argument_group("collect")
    c.add_argument("--limit", type=int, metavar="N", help="expert routes (default: all)")
    add_image_size_option(c)
    add_renderer_option(c, help="camera renderer of collection and test")
    c.add_argument("--noise", metavar="SPEC",
                   help="noise injection on the expert's executed command (DART): low, "
                        "medium, high or steer=S,throttle=T[,hold=H][,p=P] (docs/collecting.md)")
    c.add_argument("--extra", action="append", default=[], metavar="FILE.toml[@NOISE]",
                   help="another expert schedule collected beside the main one (into "
                        "OUT/data/<its name>), with noise injection when @NOISE is given "
                        "(e.g. recipes/dart.toml@medium); repeat for more")
    c.add_argument("--sensors", metavar="PROFILE",
                   help="what the collections record: model (what --config consumes, at "
                        "its size: docs/collecting.md; the default), full (the paper's rig at "
                        "--image-size; the default when --image-size is given), or a "
                        "profile name (scenarios.render.profiles)")
    t = ap.add_argument_group("train")
    t.add_argument("--config", default="cpu", help="cpu, paper or a .toml file (default cpu)")
    t.add_argument("--epochs", type=int, help="epochs of train-0 (default: the config's)")
    t.add_argument("--threads", type=int, help="torch threads of the trainer")
    t.add_argument("--cache-dir", help="the trainer's cache folder")
    t.add_argument("--targets", choices=("auto", "command", "label"), default="auto",
                   help="what train-0 learns: the executed commands or the expert's labels "
                        "(auto: labels when a collection injects noise, else commands; the "
                        "DAgger rounds always learn labels)")
    e = ap.add_argument_group("eval")
    e.add_argument("--eval-slots", help="comma-separated test slots (default: the 16)")
    e.add_argument("--eval-starts", type=int, default=6, help="starts per slot (default 6)")
    e.add_argument("--eval-epochs", type=int, default=1, help="test epochs (default 1)")
    e.add_argument("--time-limit", type=float, default=30.0, help="s per test task (30)")
    e.add_argument("--eval-workers", type=int,
                   help="test worker processes (default: one per core)")
    e.add_argument("--held-out", action="store_true",
                   help="also test the last policy on the held-out scenes (seeds from 9000; "
                        "stage held-out, OUT/held-out)")
    from scenarios.tools.rayutil import add_ray_option

    add_ray_option(ap, "pipeline's rollouts and tests (parking-collect --ray, parking-eval "
                       "--ray; training stays here, or under torchrun)")
    d = ap.add_argument_group("dagger")
    d.add_argument("--rounds", type=int, default=0, help="DAgger rounds (default 0)")
    d.add_argument("--dagger-mode", choices=("finetune", "scratch"), default="finetune",
                   help="fine-tune the previous checkpoint (default) or train from scratch")
    d.add_argument("--dagger-epochs", type=int,
                   help="epochs of each DAgger training (default: --epochs, else the config's)")
    d.add_argument("--dagger-limit", type=int, metavar="N", help="routes per round (default all)")
    d.add_argument("--dagger-time-limit", type=float, default=30.0,
                   help="s of sim time per model-driven route (default 30)")
    return ap


# --------------------------------------------------------------------------------------
# the state file
# --------------------------------------------------------------------------------------
STAGE_STATUSES = ("pending", "running", "done", "interrupted", "failed")


def _check_record(data) -> None:
    """ValueError unless ``data`` has the shape :class:`State` writes: a ``recipe`` object
    and ``stages`` of ``{"status": ..., "wall_s": s, "runs": n, ...}`` (read before anything
    is written, so that a damaged record is refused as it is)."""
    if not isinstance(data, dict) or not isinstance(data.get("recipe", {}), dict) \
            or not isinstance(data.get("stages", {}), dict):
        raise ValueError("not a pipeline record")
    for rec in data.get("stages", {}).values():
        if not isinstance(rec, dict) or rec.get("status") not in STAGE_STATUSES \
                or not isinstance(rec.get("wall_s"), (int, float)) \
                or isinstance(rec.get("wall_s"), bool) \
                or not isinstance(rec.get("runs", 0), int):
            raise ValueError("not a stage record")


class State:
    """OUT/pipeline.json: the pipeline's options and each stage's status and wall time."""

    def __init__(self, out: Path, recipe: dict) -> None:
        self.path = out / STATE_NAME
        if self.path.is_file():
            try:
                self.data = json.loads(self.path.read_text())
                _check_record(self.data)
            except (ValueError, UnicodeDecodeError):
                raise UsageError(f"{self.path} is damaged (cut short or not a pipeline's "
                                 "record): move it aside to start the pipeline again there, "
                                 "or use another --out") from None
            old = self.data.get("recipe", {})
            # a key the record lacks came after it was made: not compared
            diff = [k for k in RECIPE_KEYS if k in old and old.get(k) != recipe.get(k)]
            if diff:
                raise UsageError(f"{self.path} was made with other options ({', '.join(diff)}:"
                                 f" {', '.join(repr(old.get(k)) for k in diff)}); use another "
                                 "--out")
        else:
            self.data = {"recipe": recipe, "stages": {}}
        self.save()

    def stage(self, name: str) -> dict:
        return self.data["stages"].setdefault(name, {"status": "pending", "wall_s": 0.0,
                                                     "runs": 0})

    def done(self, name: str) -> bool:
        return self.stage(name)["status"] == "done"

    def save(self) -> None:
        atomic_write(self.path, json.dumps(self.data, indent=2))


def _fields(cfg) -> str:
    """The fields of a config that differ from its defaults: the log line of a stage."""
    out = []
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        default = f.default if f.default is not dataclasses.MISSING else object()
        if v != default:
            out.append(f"{f.name}={v}")
    return " ".join(out)


def _call(what: str, run, make_cfg, *args) -> None:
    """Build the command's config (a bad one is the pipeline's error) and run it: its exit
    code 0 goes on, 130 / 143 (the command stopped on a signal itself) stop the pipeline as
    that signal would, anything else is a PipelineError."""
    try:
        cfg = make_cfg()
    except Exception as e:  # noqa: BLE001 - the config's own check: one line
        raise PipelineError(f"{what}: {e}") from None
    print(f"{PROG}: {what} {_fields(cfg)}", file=sys.stderr, flush=True)
    try:
        rc = run(cfg, *args)
    except SystemExit as e:  # a tool that still exits from inside
        rc = e.code if isinstance(e.code, int) else 1
    if rc in (128 + signal.SIGINT, 128 + signal.SIGTERM):
        raise runfolder.Interrupted(runfolder.caught() or rc - 128)
    if rc:
        raise PipelineError(f"{what} exited with {rc}")


# --------------------------------------------------------------------------------------
# the honest test: the split and the held-out scenes (scenarios/tasks/split.py)
# --------------------------------------------------------------------------------------
def check_no_test_scene(data: Path, scenes: set[tuple[int, str]]) -> None:
    """Raise PipelineError naming the routes under ``data`` that training may not see: on a
    test slot, on a held-out seed, or a test-protocol scene (every route file, failed ones
    kept for their labels included)."""
    from collector.dataset.routefile import list_routes
    from trainer.training.data import split_problems

    bad = split_problems(list_routes(data, include_failed=True), scenes)
    if bad:
        raise PipelineError(f"{data}: {split_message([(p.name, why) for p, why in bad])}")


def data_stats(data: Path, include_failed: bool) -> dict:
    """Routes and frames the trainer reads: expert-driven frames and labelled others."""
    import numpy as np

    from collector.dataset.routefile import DRIVER_CODES, RouteFile, list_routes

    st = {"routes": 0, "frames": 0, "expert_frames": 0, "labelled_frames": 0,
          "model_routes": 0}
    for p in list_routes(data, include_failed=include_failed):
        with RouteFile(p) as rf:
            fr = rf.load_frames()  # a version-1 route gets its defaults (driver, no label)
            drv = fr["driver"]
            known = ~np.isnan(fr["label"]).any(axis=1)
        expert = drv == DRIVER_CODES["expert"]
        st["routes"] += 1
        st["frames"] += len(drv)
        st["expert_frames"] += int(expert.sum())
        st["labelled_frames"] += int((known & ~expert).sum())
        st["model_routes"] += int((drv == DRIVER_CODES["model"]).any())
    st["expert_frames_used"] = st["expert_frames"] + st["labelled_frames"]
    return st


# --------------------------------------------------------------------------------------
# the stages
# --------------------------------------------------------------------------------------
def _schedule_kw(cfg: PipelineConfig) -> dict:
    return {"schedule_file": cfg.schedule} if cfg.schedule else {"scenario": cfg.scenario}


def collect_options(cfg: PipelineConfig) -> dict:
    """Extra CollectConfig fields of the pipeline's collections (expert and DAgger): ``ray``
    (``--noise`` is the expert collection's alone: see run_collect)."""
    return {"ray": cfg.ray} if cfg.ray is not None else {}


def run_collect(cfg: PipelineConfig, out: Path, rec: dict) -> None:
    from collector.command import CollectConfig, run

    _call("parking-collect", run, lambda: CollectConfig(
        **_schedule_kw(cfg), driver="expert", headless=True, no_tui=True, out=str(out / "data"),
        image_size=cfg.image_size, renderer=cfg.renderer, limit=cfg.limit, noise=cfg.noise,
        sensors=cfg.sensors, render_workers=2, **collect_options(cfg)))
    for spec in cfg.extra:  # the extra schedules, each into OUT/data/<its name>
        path, _, noise = spec.partition("@")
        _call("parking-collect", run, lambda: CollectConfig(
            schedule_file=path, driver="expert", headless=True, no_tui=True,
            out=str(out / "data"), image_size=cfg.image_size, renderer=cfg.renderer,
            limit=cfg.limit, noise=noise or None, sensors=cfg.sensors, render_workers=2,
            **collect_options(cfg)))


def round_schedule(out: Path, k: int) -> Path | None:
    """DAgger round k's schedule: the failures of ``eval-{k-1}`` moved onto the training
    slots, on seeds of the round's own (from 1000 k: round 1 gets the seeds of the test's
    own failures.toml, round 2 those from 2000, ...), so that no two rounds drive the same
    scene. None when the test parked every task (or left no task log)."""
    from trainer.evaluation.failures import DEFAULT_SEED_OFFSET, write_failure_schedule

    log = out / f"eval-{k - 1}" / "tasks.jsonl"
    if not log.is_file():
        return None
    results = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    folder = out / f"dagger-{k}-schedule"
    folder.mkdir(parents=True, exist_ok=True)
    return write_failure_schedule(folder, results, DEFAULT_SEED_OFFSET * k)


def run_dagger(cfg: PipelineConfig, out: Path, k: int, rec: dict) -> None:
    from collector.command import CollectConfig, run
    from scenarios.tasks.presets import ScheduleError
    from scenarios.tasks.custom import load_custom_schedule
    failures = round_schedule(out, k)
    if failures is not None:  # the failures, moved onto the training slots beside them
        try:
            sched = load_custom_schedule(failures)  # refuses a held-out seed
        except ScheduleError as e:
            raise PipelineError(str(e).splitlines()[0]) from None
        bad = schedule_problems(sched, test_scenes(cfg))
        if bad:  # e.g. written by an older parking-eval, on the failed test slots
            raise PipelineError(f"{failures}: {split_message(bad)}")
        where = {"schedule_file": str(failures)}
    else:
        where = _schedule_kw(cfg)
    rec["schedule"] = next(iter(where.values()))
    _call("parking-collect", run, lambda: CollectConfig(
        **where, driver="model", checkpoint=str(out / f"run-{k - 1}" / "last.pt"),
        headless=True, no_tui=True, out=str(out / "data" / f"dagger-{k}"),
        image_size=cfg.image_size, renderer=cfg.renderer, max_attempts=1,
        time_limit=cfg.dagger_time_limit, limit=cfg.dagger_limit, sensors=cfg.sensors,
        render_workers=0, **collect_options(cfg)))


def _checkpoint_epoch(path: Path) -> int:
    """The epoch a checkpoint reached, read as data (a pickle that would run code, or a
    corrupt file, is refused in one line)."""
    from trainer.training.checkpoint import RESUME_KEYS, CheckpointError, load_checkpoint

    try:
        return int(load_checkpoint(path, RESUME_KEYS)["epoch"])
    except CheckpointError as e:
        raise PipelineError(str(e)) from None


def run_train(cfg: PipelineConfig, out: Path, k: int, rec: dict, save=lambda: None) -> None:
    from trainer.training.train import TrainRunConfig, run

    check_no_test_scene(out / "data", test_scenes(cfg))
    run_dir = out / f"run-{k}"
    epochs = cfg.epochs if k == 0 else (cfg.dagger_epochs or cfg.epochs)
    if k > 0 and cfg.dagger_mode == "finetune":
        if "seeded_from" not in rec:  # the previous policy, continued on the new data
            prev = out / f"run-{k - 1}" / "last.pt"
            run_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(prev, run_dir / "last.pt")
            from trainer.training.config import load_config

            more = epochs or load_config(cfg.config)[1].epochs
            rec["seeded_from"] = str(prev)
            rec["epochs_to"] = _checkpoint_epoch(run_dir / "last.pt") + more
            save()  # a kill from here on resumes the fine-tuning, never re-seeds it
        epochs = rec["epochs_to"]
    rec["data"] = data_stats(out / "data", include_failed=k > 0)
    _call("parking-train", run, lambda: TrainRunConfig(
        data=str(out / "data"), out=str(run_dir), config=cfg.config,
        resume=(run_dir / "last.pt").is_file(), cache_dir=cfg.cache_dir,
        targets="label" if k > 0 else cfg.targets),
        {"epochs": epochs} if epochs else {}, cfg.threads)


def _eval_config(cfg: PipelineConfig, checkpoint: Path, dest: Path, initial_seed: int = 0):
    from trainer.evaluation.evaluate import EvalConfig, default_workers

    return EvalConfig(
        checkpoint=str(checkpoint), out=str(dest), epochs=cfg.eval_epochs,
        slots=tuple(cfg.eval_slots.split(",")) if cfg.eval_slots else None,
        starts=cfg.eval_starts,
        time_limit_s=cfg.time_limit, renderer=cfg.renderer, initial_seed=initial_seed,
        workers=cfg.eval_workers or default_workers(),
        resume=(dest / "tasks.jsonl").is_file(), ray=cfg.ray)


def run_eval(cfg: PipelineConfig, out: Path, k: int, rec: dict) -> None:
    from trainer.evaluation.evaluate import run

    _call("parking-eval", run, lambda: _eval_config(cfg, out / f"run-{k}" / "last.pt",
                                                    out / f"eval-{k}"))


def run_held_out(cfg: PipelineConfig, out: Path, rec: dict) -> None:
    """The last policy on the held-out scenes: the same slots and starts, on seeds from 9000
    (parking-eval --initial-seed 9000), which no schedule of the pipeline may draw."""
    from scenarios.tasks.split import HELD_OUT_SEEDS
    from trainer.evaluation.evaluate import run

    rec["initial_seed"] = HELD_OUT_SEEDS.start
    _call("parking-eval", run, lambda: _eval_config(
        cfg, out / f"run-{cfg.rounds}" / "last.pt", out / HELD_OUT_STAGE, HELD_OUT_SEEDS.start))


def run_report(cfg: PipelineConfig, out: Path, state: State) -> dict:
    stages = state.data["stages"]
    cum, timeline = 0.0, []
    for name in stage_names(cfg.rounds, cfg.held_out)[:-1]:
        cum += stages[name]["wall_s"]
        timeline.append({"stage": name, "wall_s": round(stages[name]["wall_s"], 2),
                         "cumulative_s": round(cum, 2)})
    cum_at = {t["stage"]: t["cumulative_s"] for t in timeline}
    compute_at, c = {}, 0.0  # collection + training + DAgger: the tests are not compute
    for t in timeline:
        if not (t["stage"].startswith("eval") or t["stage"] == HELD_OUT_STAGE):
            c += t["wall_s"]
        compute_at[t["stage"]] = round(c, 2)
    rounds = []
    for k in range(cfg.rounds + 1):
        summary = json.loads((out / f"eval-{k}" / "summary.json").read_text())
        data = stages[f"train-{k}"].get("data", {})
        rounds.append({"round": k, "checkpoint": str(out / f"run-{k}" / "last.pt"),
                       "TSR": summary.get("TSR"), "CR": summary.get("CR"),
                       "tasks": summary["run"]["tasks"], "routes": data.get("routes"),
                       "expert_frames_used": data.get("expert_frames_used"),
                       "expert_frames": data.get("expert_frames"),
                       "labelled_frames": data.get("labelled_frames"),
                       "wall_s_to_here": cum_at[f"eval-{k}"],
                       "compute_s_to_here": compute_at[f"train-{k}"]})
    report = {"recipe": state.data["recipe"], "rounds": rounds, "stages": timeline,
              "total_wall_s": round(cum, 2)}
    held = None
    if cfg.held_out:
        hs = json.loads((out / HELD_OUT_STAGE / "summary.json").read_text())
        held = {"round": cfg.rounds, "TSR": hs.get("TSR"), "CR": hs.get("CR"),
                "tasks": hs["run"]["tasks"], "initial_seed": stages[HELD_OUT_STAGE].get(
                    "initial_seed")}
        report["held_out"] = held
    atomic_write(out / "report.json", json.dumps(report, indent=2))
    fmt = lambda v: "-" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))
    md = ["# parking-pipeline report", "",
          f"Pipeline: {json.dumps(state.data['recipe'])}", "",
          "| round | TSR % | CR % | test tasks | routes | expert frames used | wall s so far |",
          "|---|---|---|---|---|---|---|"]
    md += [f"| {r['round']} | {fmt(r['TSR'])} | {fmt(r['CR'])} | {r['tasks']} | "
           f"{fmt(r['routes'])} | {fmt(r['expert_frames_used'])} | {r['wall_s_to_here']:.1f} |"
           for r in rounds]
    if held:
        md += ["", f"Held-out scenes (seeds from {held['initial_seed']}, round {held['round']}'s"
               f" policy): TSR {fmt(held['TSR'])} %, CR {fmt(held['CR'])} %, "
               f"{held['tasks']} tasks."]
    md += ["", "| stage | wall s | cumulative s |", "|---|---|---|"]
    md += [f"| {t['stage']} | {t['wall_s']:.1f} | {t['cumulative_s']:.1f} |" for t in timeline]
    md += ["", "![TSR against compute and expert frames](report.png)"]
    atomic_write(out / "report.md", "\n".join(md) + "\n")
    from trainer.loop.learning_curves import plot_curves

    plot_curves([{"series": f"parking-pipeline ({cfg.dagger_mode})", "label": f"round {r['round']}",
                  "wall_s": r["compute_s_to_here"], "expert_frames": r["expert_frames_used"] or 0,
                  "TSR": r["TSR"] or 0.0, "tasks": r["tasks"]} for r in rounds],
                out / "report.png", title=f"parking-pipeline {out.name}")
    return report


def _run_stage(cfg: PipelineConfig, out: Path, state: State, name: str, rec: dict) -> None:
    kind, _, k = name.partition("-")
    if name == "collect":
        run_collect(cfg, out, rec)
    elif name == HELD_OUT_STAGE:
        run_held_out(cfg, out, rec)
    elif kind == "dagger":
        run_dagger(cfg, out, int(k), rec)
    elif kind == "train":
        run_train(cfg, out, int(k), rec, state.save)
    elif kind == "eval":
        run_eval(cfg, out, int(k), rec)
    else:
        run_report(cfg, out, state)


def run(cfg: PipelineConfig) -> int:
    out = Path(cfg.out)
    runfolder.check(out, "pipeline")  # another kind's folder, or files not ours: exit 2
    out.mkdir(parents=True, exist_ok=True)
    out = out.resolve()
    # as JSON gives them back (a tuple is a list there)
    recipe = {k: list(v) if isinstance(v, tuple) else v
              for k, v in ((k, getattr(cfg, k)) for k in RECIPE_KEYS)}
    state = State(out, recipe)
    runfolder.mark(out, "pipeline")
    ran = False  # a stage ran in this invocation: the report is made again
    for name in stage_names(cfg.rounds, cfg.held_out):
        rec = state.stage(name)
        if rec["status"] == "done" and not (name == "report" and ran):
            print(f"{PROG}: {name}: done ({rec['wall_s']:.1f} s), skipped", file=sys.stderr)
        else:
            ran = True
            rec["status"], rec["runs"] = "running", rec["runs"] + 1
            rec.pop("stopped_by", None)
            rec.pop("error", None)
            state.save()
            t0 = time.perf_counter()
            try:
                _run_stage(cfg, out, state, name, rec)
                if runfolder.caught() is not None:  # the raise was swallowed on its way
                    raise runfolder.Interrupted(runfolder.caught())
                rec["status"] = "done"
            except PipelineError as e:  # the record says so, with the line
                rec["status"], rec["error"] = runfolder.FAILED, str(e)
                raise
            except KeyboardInterrupt as e:  # a signal, or SIGINT in a tool that let it by
                sig = runfolder.as_interrupted(e)
                rec["stopped_by"] = sig.name
                raise sig from None
            finally:  # the record survives an exception and a signal alike
                rec["wall_s"] += time.perf_counter() - t0
                if rec["status"] not in ("done", runfolder.FAILED):
                    rec["status"] = runfolder.INTERRUPTED
                state.save()
            print(f"{PROG}: {name}: done in {rec['wall_s']:.1f} s", file=sys.stderr)
        if name == cfg.stop_after:
            print(f"{PROG}: stopped after {name}; run the same command to go on",
                  file=sys.stderr)
            return 0
    print(f"{PROG}: report in {out / 'report.md'}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """SIGTERM (SIGINT) stops the stage in progress; its record says interrupted
    (scenarios/tools/runfolder.py)."""
    cfg = None
    with runfolder.signals():
        try:
            cfg = make_config(build_parser().parse_args(argv))
            return run(cfg)
        except UsageError as e:
            print(f"{PROG}: {e}", file=sys.stderr)
            return 2
        except PipelineError as e:
            print(f"{PROG}: {e}", file=sys.stderr)
            return 1
        except KeyboardInterrupt as e:
            where = f"in {Path(cfg.out) / STATE_NAME} " if cfg is not None else ""
            return runfolder.interrupted(
                runfolder.as_interrupted(e), PROG, lambda *_, **__: None,
                f"while a stage ran: it is recorded as interrupted {where}with its wall "
                "time; run the same command to go on")


if __name__ == "__main__":
    sys.exit(main())
