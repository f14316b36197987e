"""The closed-loop test's per-task log, for ``parking-eval --resume``.

While a test runs, ``<out>/tasks.jsonl`` gets one JSON line per task as the task finishes
(appended, flushed and fsync'd, so a kill loses at most the line being written), and
``<out>/run.json`` names the test: every setting that decides its results (not the worker
count) and the checkpoint's SHA-256. ``--resume`` reads both back: a test with other
settings is refused, a torn last line is dropped, and the finished tasks are not run
again. When every task is done, the reports are written from all lines in schedule order,
and ``tasks.jsonl`` is rewritten in that order: what an uninterrupted test writes.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from scenarios.tools.cliutil import atomic_write

LOG = "tasks.jsonl"
IDENTITY = "run.json"
RECORD_KEYS = ("status", "wall_s", "signal", "error")  # in run.json beside the identity: how it went


class ResumeError(ValueError):
    """The folder holds another test, or a damaged log: one line for the user."""


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def identity(cfg) -> dict:
    """What decides a test's results: the settings, and the checkpoint's content."""
    return {"driver": cfg.driver, "checkpoint": cfg.checkpoint,
            "checkpoint_sha256": file_sha256(cfg.checkpoint) if cfg.checkpoint else None,
            "epochs": cfg.epochs, "slots": list(cfg.slots) if cfg.slots else None,
            "starts": cfg.starts, "speed_limit_kmh": cfg.speed_limit_kmh,
            "initial_seed": cfg.initial_seed, "track_target": cfg.track_target,
            "time_limit_s": cfg.time_limit_s, "style": cfg.style, "renderer": cfg.renderer,
            "weather": cfg.weather, "condition": getattr(cfg, "condition", "noon"),
            "protocol": getattr(cfg, "protocol", "paper"),
            "view": getattr(cfg, "view", "model")}


class TaskLog:
    """Appends finished tasks to ``<out>/tasks.jsonl``; :meth:`open` starts or resumes."""

    def __init__(self, out: Path, done: dict[str, dict], ident: dict | None = None,
                 wall_before: float = 0.0) -> None:
        self.path = Path(out) / LOG
        self.done = done  # route_id -> result, in the order they were logged
        self.ident, self.wall_before = ident, wall_before
        self._f = open(self.path, "a")  # noqa: SIM115 - open for the test's whole run

    def mark(self, status: str, wall_s: float, **extra) -> None:
        """run.json says how the test went: ``running``, ``interrupted`` (with the signal),
        ``stopped`` (--max-tasks), ``failed`` (with the error's line) or ``finished``, and its wall time over every run."""
        if self.ident is None:
            return
        rec = {**self.ident, "status": status,
               "wall_s": round(self.wall_before + wall_s, 2), **extra}
        atomic_write(self.path.parent / IDENTITY, json.dumps(rec, indent=2) + "\n")

    @classmethod
    def open(cls, out: str | Path, cfg, route_ids: list[str], resume: bool) -> TaskLog:
        """A fresh log (``resume`` False: any earlier log is discarded), or the earlier one
        read back. Raises :class:`ResumeError` when it belongs to another test."""
        out = Path(out)
        ident = identity(cfg)
        done: dict[str, dict] = {}
        wall_before = 0.0
        if resume and (out / LOG).exists():
            if not (out / IDENTITY).is_file():
                raise ResumeError(f"{out / LOG} has no {IDENTITY} beside it: not a test "
                                  "this version can resume; start it again without --resume")
            try:
                before = json.loads((out / IDENTITY).read_text())
                if not isinstance(before, dict):
                    raise ValueError("not a test's record")
            except ValueError:  # UnicodeDecodeError included
                raise ResumeError(f"{out / IDENTITY} is damaged; start again without "
                                  "--resume") from None
            before.setdefault("weather", 0)  # a log from before --weather: weather 0
            before.setdefault("condition", "noon")  # ... and from before --condition
            before.setdefault("protocol", "paper")  # and from before --protocol
            # a log from before the view was recorded cannot tell which it used
            before.setdefault("view", ident["view"])
            wall_before = float(before.get("wall_s") or 0.0)
            for k in RECORD_KEYS:
                before.pop(k, None)
            diff = sorted(k for k in set(ident) | set(before) if ident.get(k) != before.get(k))
            if diff:
                raise ResumeError(f"--resume: {out} holds a test with other settings "
                                  f"({', '.join(diff)}); use the same options or another "
                                  "--out")
            done = read_log(out / LOG, set(route_ids))
        if not done:
            wall_before = 0.0
            atomic_write(out / LOG, "")
        else:  # drop a torn last line before appending after it
            atomic_write(out / LOG, "".join(json.dumps(r) + "\n" for r in done.values()))
        log = cls(out, done, ident, wall_before)
        log.mark("running", 0.0)
        return log

    def append(self, result: dict) -> None:
        self.done[result["route_id"]] = result
        self._f.write(json.dumps(result) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


NUMBER_FIELDS = ("time_s", "apt_s", "ape_m", "aoe_deg", "ait_s")  # a number or null


def _bad_field(r: dict) -> str | None:
    """What is wrong with a parsed task result (None when it reads as one)."""
    from scenarios.core.goal import Outcome

    if r.get("outcome") not in {o.value for o in Outcome}:
        return f"has outcome {r.get('outcome')!r}, not one of {', '.join(o.value for o in Outcome)}"
    for k in NUMBER_FIELDS:
        v = r.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            return f"has {k} {v!r}, not a number"
    return None


def read_log(path: Path, route_ids: set[str]) -> dict[str, dict]:
    """Finished tasks of a log by route id. The last line may be torn (the process was
    killed while writing it): it is dropped. Any other bad line is an error."""
    lines = path.read_text().splitlines()
    done: dict[str, dict] = {}
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            rid = r["route_id"]
        except (ValueError, KeyError, TypeError):
            if n == len(lines):
                break  # a torn last line
            raise ResumeError(f"{path}: line {n} is not a task result; the log is damaged, "
                              "start again without --resume") from None
        bad = _bad_field(r)
        if bad:
            raise ResumeError(f"{path}: line {n} {bad}; the log is damaged, start again "
                              "without --resume (or with --overwrite)")
        if rid not in route_ids:
            raise ResumeError(f"{path}: line {n} is task {rid}, which this test does not "
                              "have; use the same options or another --out")
        done.setdefault(rid, r)
    return done


__all__ = ["IDENTITY", "LOG", "ResumeError", "TaskLog", "identity", "read_log"]
