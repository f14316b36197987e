"""parking-pipeline: the recipe that closes the loop in one ``--out`` folder: expert
collection, training, the closed-loop test, DAgger rounds and a report; every stage timed
and resumable.

Examples::

    parking-pipeline --scenario gen2b --config cpu --out runs/gen2b-cpu
    parking-pipeline --scenario gen2b --config cpu --out runs/gen2b-cpu --rounds 2
    parking-pipeline --schedule my.toml --config cpu --epochs 1 --out runs/x --stop-after train

Stages, in order: ``collect`` (the expert, into OUT/data), ``train-0`` (OUT/run-0),
``eval-0`` (OUT/eval-0), then per DAgger round k = 1..R: ``dagger-k`` (the policy of
round k-1 drives the routes of OUT/eval-(k-1)/failures.toml, or of the scenario when it
failed nothing, with the expert's label on every frame; the routes join the dataset under
OUT/data/dagger-k), ``train-k`` (fine-tuned from OUT/run-(k-1)/last.pt or from scratch, on
the labels) and ``eval-k``; last ``report`` (OUT/report.json, OUT/report.md). OUT/pipeline.json
records each stage's status and wall time after it ends (or is interrupted): run the same
command again to skip the finished stages and continue the interrupted one (the collector,
the trainer and the evaluator resume their own work). Before every training stage the recipe
checks that no route in OUT/data is a test-protocol scene (seed, target slot).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from scenarios.cliutil import (
    Parser,
    UsageError,
    add_image_size_option,
    add_renderer_option,
    atomic_write,
)

PROG = "parking-pipeline"
STATE_NAME = "pipeline.json"
# the options that define what the folder holds: a rerun must give the same ones
RECIPE_KEYS = ("scenario", "schedule", "config", "rounds", "dagger_mode", "image_size")


class PipelineError(RuntimeError):
    """A stage failed: one line, exit 1."""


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
    t = ap.add_argument_group("train")
    t.add_argument("--config", default="cpu", help="cpu, paper or a .toml file (default cpu)")
    t.add_argument("--epochs", type=int, help="epochs of train-0 (default: the config's)")
    t.add_argument("--threads", type=int, help="torch threads of the trainer")
    t.add_argument("--cache-dir", help="the trainer's cache folder")
    e = ap.add_argument_group("eval")
    e.add_argument("--eval-slots", help="comma-separated test slots (default: the 16)")
    e.add_argument("--eval-starts", type=int, default=6, help="starts per slot (default 6)")
    e.add_argument("--eval-epochs", type=int, default=1, help="test epochs (default 1)")
    e.add_argument("--time-limit", type=float, default=30.0, help="s per test task (30)")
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


def stage_names(rounds: int) -> list[str]:
    names = ["collect", "train-0", "eval-0"]
    for k in range(1, rounds + 1):
        names += [f"dagger-{k}", f"train-{k}", f"eval-{k}"]
    return names + ["report"]


def check_args(a: argparse.Namespace) -> None:
    if (a.scenario is None) == (a.schedule is None):
        raise UsageError("give exactly one of --scenario NAME or --schedule FILE.toml")
    from scenarios.presets import ScheduleError, get_schedule, load_custom_schedule

    try:
        (load_custom_schedule(a.schedule) if a.schedule else get_schedule(a.scenario))
    except (ScheduleError, OSError, ValueError) as e:
        line = str(e).splitlines()[0] if str(e) else type(e).__name__
        what = f"--schedule {a.schedule}" if a.schedule else f"--scenario {a.scenario}"
        raise UsageError(line if (a.schedule or a.scenario) in line else f"{what}: {line}") \
            from None
    for name in ("rounds",):
        if getattr(a, name) < 0:
            raise UsageError(f"--{name} must be >= 0")
    for name in ("limit", "epochs", "dagger_epochs", "dagger_limit", "threads"):
        v = getattr(a, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
    if a.eval_starts < 1 or a.eval_starts > 6 or a.eval_epochs < 1:
        raise UsageError("--eval-starts must be 1..6 and --eval-epochs >= 1")
    if not (a.time_limit > 0 and a.dagger_time_limit > 0):
        raise UsageError("--time-limit and --dagger-time-limit must be > 0 s")
    if a.stop_after is not None:
        alias = {"train": "train-0", "eval": "eval-0"}
        a.stop_after = alias.get(a.stop_after, a.stop_after)
        if a.stop_after not in stage_names(a.rounds):
            raise UsageError(f"--stop-after {a.stop_after}: not a stage of this recipe "
                             f"({', '.join(stage_names(a.rounds))})")
    if a.schedule:
        a.schedule = str(Path(a.schedule).resolve())
    if a.config.endswith(".toml"):
        if not Path(a.config).is_file():
            raise UsageError(f"--config {a.config}: no such file")
        a.config = str(Path(a.config).resolve())


# --------------------------------------------------------------------------------------
# the state file
# --------------------------------------------------------------------------------------
class State:
    """OUT/pipeline.json: the recipe's options and each stage's status and wall time."""

    def __init__(self, out: Path, recipe: dict) -> None:
        self.path = out / STATE_NAME
        if self.path.is_file():
            self.data = json.loads(self.path.read_text())
            old = self.data.get("recipe", {})
            diff = [k for k in RECIPE_KEYS if old.get(k) != recipe.get(k)]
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


def _call(what: str, fn, argv: list[str]) -> None:
    print(f"{PROG}: {what} {' '.join(argv)}", file=sys.stderr, flush=True)
    try:
        rc = fn(argv)
    except SystemExit as e:  # argparse inside the tool
        rc = e.code if isinstance(e.code, int) else 1
    if rc:
        raise PipelineError(f"{what} exited with {rc}")


# --------------------------------------------------------------------------------------
# the dataset checks
# --------------------------------------------------------------------------------------
def test_scenes(a: argparse.Namespace) -> set[tuple[int, str]]:
    """The (seed, target slot) scenes of the test protocol (and of this recipe's test)."""
    from scenarios.presets import test_protocol

    scenes = {(r.seed, r.target_slot) for r in test_protocol(epochs=1).routes}
    slots = a.eval_slots.split(",") if a.eval_slots else None
    scenes |= {(r.seed, r.target_slot) for r in test_protocol(epochs=1, slots=slots).routes}
    return scenes


def check_no_test_scene(data: Path, scenes: set[tuple[int, str]]) -> None:
    """Raise PipelineError when a route file under ``data`` is a test scene."""
    from collector.dataset.routefile import RouteFile, list_routes

    for p in list_routes(data, include_failed=True):
        with RouteFile(p) as rf:
            spec = rf.route_spec
        key = (int(spec["seed"]), str(spec["target_slot"]))
        if key in scenes:
            raise PipelineError(f"route {p.name} is the test-protocol scene seed {key[0]}, "
                                f"slot {key[1]}: test scenes must never be trained on")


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
def _schedule_args(a) -> list[str]:
    return ["--schedule", a.schedule] if a.schedule else ["--scenario", a.scenario]


def run_collect(a, out: Path, rec: dict) -> None:
    from collector.cli import main as collect_main

    argv = _schedule_args(a) + ["--driver", "auto", "--headless", "--no-tui", "--out",
                                str(out / "data"), "--image-size", a.image_size,
                                "--renderer", a.renderer]
    if a.limit:
        argv += ["--limit", str(a.limit)]
    _call("parking-collect", collect_main, argv)


def run_dagger(a, out: Path, k: int, rec: dict) -> None:
    from collector.cli import main as collect_main
    from trainer.evaluation.failures import FAILURES_NAME

    failures = out / f"eval-{k - 1}" / FAILURES_NAME
    sched = ["--schedule", str(failures)] if failures.is_file() else _schedule_args(a)
    rec["schedule"] = sched[1]
    argv = sched + ["--driver", "model", "--checkpoint", str(out / f"run-{k - 1}" / "last.pt"),
                    "--headless", "--no-tui", "--out", str(out / "data" / f"dagger-{k}"),
                    "--image-size", a.image_size, "--renderer", a.renderer,
                    "--max-attempts", "1", "--time-limit", str(a.dagger_time_limit)]
    if a.dagger_limit:
        argv += ["--limit", str(a.dagger_limit)]
    _call("parking-collect", collect_main, argv)


def _checkpoint_epoch(path: Path) -> int:
    import torch

    return int(torch.load(path, map_location="cpu", weights_only=False)["epoch"])


def run_train(a, out: Path, k: int, rec: dict, save=lambda: None) -> None:
    from trainer.training.train import main as train_main

    check_no_test_scene(out / "data", test_scenes(a))
    run = out / f"run-{k}"
    argv = ["--data", str(out / "data"), "--config", a.config, "--out", str(run)]
    epochs = a.epochs if k == 0 else (a.dagger_epochs or a.epochs)
    if k > 0:
        argv += ["--targets", "label"]
        if a.dagger_mode == "finetune":
            if "seeded_from" not in rec:  # the previous policy, continued on the new data
                prev = out / f"run-{k - 1}" / "last.pt"
                run.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(prev, run / "last.pt")
                from trainer.training.config import load_config

                more = epochs or load_config(a.config)[1].epochs
                rec["seeded_from"] = str(prev)
                rec["epochs_to"] = _checkpoint_epoch(run / "last.pt") + more
                save()  # a kill from here on resumes the fine-tuning, never re-seeds it
            epochs = rec["epochs_to"]
    if epochs:
        argv += ["--epochs", str(epochs)]
    if (run / "last.pt").is_file():
        argv.append("--resume")
    if a.threads:
        argv += ["--threads", str(a.threads)]
    if a.cache_dir:
        argv += ["--cache-dir", a.cache_dir]
    rec["data"] = data_stats(out / "data", include_failed=k > 0)
    _call("parking-train", train_main, argv)


def run_eval(a, out: Path, k: int, rec: dict) -> None:
    from trainer.evaluation.evaluate import main as eval_main

    dest = out / f"eval-{k}"
    argv = ["--checkpoint", str(out / f"run-{k}" / "last.pt"), "--out", str(dest),
            "--epochs", str(a.eval_epochs), "--starts", str(a.eval_starts),
            "--time-limit", str(a.time_limit), "--renderer", a.renderer]
    if a.eval_slots:
        argv += ["--slots", a.eval_slots]
    if (dest / "tasks.jsonl").is_file():
        argv.append("--resume")
    _call("parking-eval", eval_main, argv)


def run_report(a, out: Path, state: State) -> dict:
    stages = state.data["stages"]
    cum, timeline = 0.0, []
    for name in stage_names(a.rounds)[:-1]:
        cum += stages[name]["wall_s"]
        timeline.append({"stage": name, "wall_s": round(stages[name]["wall_s"], 2),
                         "cumulative_s": round(cum, 2)})
    cum_at = {t["stage"]: t["cumulative_s"] for t in timeline}
    compute_at, c = {}, 0.0  # collection + training + DAgger: the tests are not compute
    for t in timeline:
        if not t["stage"].startswith("eval"):
            c += t["wall_s"]
        compute_at[t["stage"]] = round(c, 2)
    rounds = []
    for k in range(a.rounds + 1):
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
    (out / "report.json").write_text(json.dumps(report, indent=2))
    fmt = lambda v: "-" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))
    md = ["# parking-pipeline report", "",
          f"Recipe: {json.dumps(state.data['recipe'])}", "",
          "| round | TSR % | CR % | test tasks | routes | expert frames used | wall s so far |",
          "|---|---|---|---|---|---|---|"]
    md += [f"| {r['round']} | {fmt(r['TSR'])} | {fmt(r['CR'])} | {r['tasks']} | "
           f"{fmt(r['routes'])} | {fmt(r['expert_frames_used'])} | {r['wall_s_to_here']:.1f} |"
           for r in rounds]
    md += ["", "| stage | wall s | cumulative s |", "|---|---|---|"]
    md += [f"| {t['stage']} | {t['wall_s']:.1f} | {t['cumulative_s']:.1f} |" for t in timeline]
    md += ["", "![TSR against compute and expert frames](report.png)"]
    (out / "report.md").write_text("\n".join(md) + "\n")
    from trainer.loop.curves import plot_curves

    plot_curves([{"series": f"parking-pipeline ({a.dagger_mode})", "label": f"round {r['round']}",
                  "wall_s": r["compute_s_to_here"], "expert_frames": r["expert_frames_used"] or 0,
                  "TSR": r["TSR"] or 0.0, "tasks": r["tasks"]} for r in rounds],
                out / "report.png", title=f"parking-pipeline {out.name}")
    return report


def run(a: argparse.Namespace) -> int:
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    out = out.resolve()
    recipe = {k: getattr(a, k) for k in RECIPE_KEYS}
    state = State(out, recipe)
    for name in stage_names(a.rounds):
        rec = state.stage(name)
        if rec["status"] == "done":
            print(f"{PROG}: {name}: done ({rec['wall_s']:.1f} s), skipped", file=sys.stderr)
        else:
            rec["status"], rec["runs"] = "running", rec["runs"] + 1
            state.save()
            t0 = time.perf_counter()
            try:
                kind, _, k = name.partition("-")
                if name == "collect":
                    run_collect(a, out, rec)
                elif kind == "dagger":
                    run_dagger(a, out, int(k), rec)
                elif kind == "train":
                    run_train(a, out, int(k), rec, state.save)
                elif kind == "eval":
                    run_eval(a, out, int(k), rec)
                else:
                    run_report(a, out, state)
                rec["status"] = "done"
            finally:
                rec["wall_s"] += time.perf_counter() - t0
                if rec["status"] != "done":
                    rec["status"] = "interrupted"
                state.save()
            print(f"{PROG}: {name}: done in {rec['wall_s']:.1f} s", file=sys.stderr)
        if name == a.stop_after:
            print(f"{PROG}: stopped after {name}; run the same command to go on",
                  file=sys.stderr)
            return 0
    print(f"{PROG}: report in {out / 'report.md'}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        a = build_parser().parse_args(argv)
        check_args(a)
        return run(a)
    except UsageError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except PipelineError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
