"""A run's life cycle, written once for every command that writes an output folder: the
folder's kind, the refusal of a folder of another kind, ``--overwrite`` and ``--resume``
against what is there, the signals that end a run, and the state its record says.

**A folder says what made it.** ``parking-collect`` (a dataset), ``parking-train`` (a
training run), ``parking-eval`` (a closed-loop test), ``parking-pipeline`` (the pipeline: collect, train, test),
``parking-data render --out`` (a dataset) and ``parking-data export-carla`` (a CARLA
export) leave ``.parking-kind.json`` in the folder they write (``{"kind": ..., "program":
...}``) and, before they write anything, :func:`claim` the folder:

- a folder that does not exist, or holds nothing (a lock file aside), is theirs;
- a folder with their own marker, or (written before the marker) whose files are of their
  own kind, is theirs;
- anything else (another kind's marker or files, or files no command of ours wrote) is
  refused in one line (:class:`FolderKindError`, a :class:`UsageError`: exit 2), and
  nothing in it is touched.

**Overwrite and resume.** :func:`check_start` refuses, in one line, a folder of the
command's own kind that holds results (:data:`RESULTS`) unless ``--resume`` continues them
or ``--overwrite`` discards them (never both); :func:`discard` removes only the files that
kind writes (:data:`OWN_FILES`), nothing else in the folder.

**Signals and the record.** :func:`catch_signals` (or the :func:`signals` block) makes
SIGINT and SIGTERM raise :class:`Interrupted` in the main thread (exit code ``128 +
signal``: 130, 143; a forked child that inherited the handler dies of the signal as it
would have without it); :func:`interrupted` and :func:`failed` write the record's state
(:data:`RUNNING`, :data:`FINISHED`, :data:`INTERRUPTED`, :data:`FAILED`) and say the one
line on the way out.

It lives in the world package because every command's package imports it; it imports
nothing of ours but :mod:`scenarios.tools.cliutil`.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from contextlib import contextmanager, suppress
from pathlib import Path

from scenarios.tools.cliutil import UsageError, atomic_write

MARKER = ".parking-kind.json"
# kind -> (the command that writes it, what it is called in a refusal)
KINDS = {
    "dataset": ("parking-collect", "a dataset (route files)"),
    "train": ("parking-train", "a training run"),
    "eval": ("parking-eval", "a closed-loop test"),
    "pipeline": ("parking-pipeline", "a pipeline's folder"),
    "carla-export": ("parking-data export-carla", "a CARLA export"),
    "lerobot-export": ("parking-data export-lerobot", "a LeRobot export"),
}
EXPORT_PLAN = ".parking-export"  # export-lerobot's state folder (its plan): its marker
# files a folder may hold and still count as empty: locks, write probes, the marker
_IGNORED = {MARKER, ".lock", ".manifest.lock", ".write_test", ".write-test"}


class FolderKindError(UsageError):
    """The folder holds something another command (or no command of ours) wrote."""


def _ignored(name: str) -> bool:
    return name in _IGNORED or name.startswith((".lock.shard-", ".write-test-", ".write_test-"))


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def _has_routes(folder: Path) -> bool:
    """Route files or a manifest in ``folder`` or one level below (a dataset root holds a
    folder per pipeline)."""
    for d in (folder, *(p for p in folder.iterdir() if p.is_dir())):
        try:
            names = os.listdir(d)
        except OSError:
            continue
        if "manifest.json" in names or any(n.endswith((".h5", ".h5.partial")) for n in names):
            return True
        m = _json(d / MARKER) if MARKER in names else None
        if isinstance(m, dict) and m.get("kind") == "dataset":
            return True
    return False


def infer_kind(folder: Path) -> str | None:
    """The kind of a folder written before the marker, from the files only its kind writes
    (None when none of ours is recognised)."""
    names = set(os.listdir(folder))
    if EXPORT_PLAN in names:
        return "lerobot-export"
    if "pipeline.json" in names:
        return "pipeline"
    if "last.pt" in names or any(n.startswith("best-e") and n.endswith(".pt") for n in names):
        return "train"
    if names & {"tasks.jsonl", "tasks.jsonl.gz", "run.json"}:
        return "eval"
    if "summary.json" in names:
        s = _json(folder / "summary.json")
        if isinstance(s, dict) and "TSR" in s:
            return "eval"
        if isinstance(s, dict) and ("step" in s or "world_size" in s):
            return "train"
    if {"metrics.csv", "config.json"} <= names:
        return "train"
    if _has_routes(folder):
        return "dataset"
    if names and all(_pipeline_part(folder / n) for n in names):
        return "pipeline"
    return None


def _pipeline_part(path: Path) -> bool:
    """A folder a pipeline makes, holding its own kind: OUT/data (a dataset), OUT/run-K (a
    training run), OUT/eval-K and OUT/held-out (tests)."""
    name = path.name
    want = ("dataset" if name == "data" else "train" if name.startswith("run-")
            else "eval" if name.startswith("eval-") or name == "held-out" else None)
    return path.is_dir() and want is not None and folder_kind(path) in ("empty", want)


def folder_kind(folder: str | os.PathLike) -> str | None:
    """``"empty"`` (missing or holding nothing of note), the kind its marker names, the
    kind its files show, or None (files none of ours wrote)."""
    folder = Path(folder)
    if not folder.is_dir():
        return "empty"
    names = [n for n in os.listdir(folder) if not _ignored(n)]
    marker = _json(folder / MARKER) if (folder / MARKER).is_file() else None
    if isinstance(marker, dict) and marker.get("kind") in KINDS:
        return marker["kind"]
    if not names:
        return "empty"
    return infer_kind(folder)


def describe(kind: str | None) -> str:
    if kind is None:
        return "files that no command of this project wrote"
    what, prog = KINDS[kind][1], KINDS[kind][0]
    return f"{what} (made by {prog})"


def check(folder: str | os.PathLike, kind: str, option: str = "--out") -> str:
    """Refuse ``folder`` unless it is empty or of ``kind``: :class:`FolderKindError` with
    the one line. Returns ``"empty"`` or ``kind``. Writes nothing."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise FolderKindError(f"{option} {folder} exists and is not a folder")
    have = folder_kind(folder)
    if have in ("empty", kind):
        return have
    raise FolderKindError(f"{option} {folder} holds {describe(have)}, not "
                          f"{KINDS[kind][1]}: nothing there was touched; give an empty or "
                          f"new {option}")


def mark(folder: str | os.PathLike, kind: str) -> None:
    """Leave the marker of ``kind`` in ``folder`` (made if missing), unless it is there."""
    folder = Path(folder)
    m = folder / MARKER
    if m.is_file() and (_json(m) or {}).get("kind") == kind:
        return
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write(m, json.dumps({"kind": kind, "program": KINDS[kind][0]}) + "\n")


def claim(folder: str | os.PathLike, kind: str, option: str = "--out") -> str:
    """:func:`check`, then :func:`mark`: the folder is ``kind``'s from now on."""
    have = check(folder, kind, option)
    mark(folder, kind)
    return have


# ---------------------------------------------------------------- overwrite and resume
# kind -> the files of a run of that kind that a fresh run would overwrite (a training run
# stopped before its first checkpoint holds nothing worth keeping); an empty file is none
RESULTS = {"train": ("last.pt", "best-e*.pt"), "eval": ("summary.json", "tasks.jsonl")}
# kind -> the files --overwrite discards: what that kind writes, nothing else (a test's task
# log and run.json are started again by the test itself)
OWN_FILES = {"train": ("last.pt", "summary.json", "metrics.csv", "config.json", "best-e*.pt",
                       "tb"),
             "eval": ("summary.json", "report.md", "mean.csv", "std.csv", "trajectories.png",
                      "failures.toml", "epoch_*.csv")}
# kind -> what a refusal calls its results
_RESULT_WORD = {"train": "a run", "eval": "a test"}


def _matches(folder: Path, patterns) -> list[Path]:
    return sorted({p for pat in patterns for p in folder.glob(pat)})


def holds_results(folder: str | os.PathLike, kind: str) -> bool:
    """Whether ``folder`` holds results of a ``kind`` run (:data:`RESULTS`, not empty)."""
    folder = Path(folder)
    return folder.is_dir() and any(p.is_file() and p.stat().st_size > 0
                                   for p in _matches(folder, RESULTS[kind]))


def check_start(folder: str | os.PathLike, kind: str, *, resume: bool, overwrite: bool,
                option: str = "--out") -> str:
    """Every refusal before a run writes anything, in one line (:class:`FolderKindError`,
    exit 2): another kind's folder (:func:`check`), ``--resume`` with ``--overwrite``, and
    results of this kind that neither continues nor discards. Returns :func:`check`'s."""
    have = check(folder, kind, option)
    word = _RESULT_WORD.get(kind, "a run")
    if resume and overwrite:
        raise FolderKindError(f"--resume continues {word} in {option}, --overwrite discards "
                              "it: give one")
    if not resume and not overwrite and kind in RESULTS and holds_results(folder, kind):
        raise FolderKindError(f"{option} {folder} holds {word} already: add --resume to "
                              f"continue it, --overwrite to discard it, or give another "
                              f"{option}")
    return have


def discard(folder: str | os.PathLike, kind: str) -> list[Path]:
    """--overwrite: the files a ``kind`` run wrote in ``folder`` go (:data:`OWN_FILES`),
    so that none is mistaken for the new run's; nothing else there is touched. Returns
    what went (the command says so in one line)."""
    import shutil

    folder = Path(folder)
    gone = _matches(folder, OWN_FILES[kind]) if folder.is_dir() else []
    for p in gone:
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
    return gone


def given_options(parser, argv: list[str]) -> set[str]:
    """The ``dest`` of every option ``argv`` gives (``--opt``, ``--opt=V`` or an
    abbreviation argparse accepts): what ``--resume`` takes from the command line; every
    other setting comes from the run's record, never from today's defaults."""
    opts = {o: a.dest for a in parser._actions for o in a.option_strings if o.startswith("--")}
    given = set()
    for token in argv:
        if not token.startswith("--"):
            continue
        name = token.split("=", 1)[0]
        hits = [name] if name in opts else [o for o in opts if o.startswith(name)]
        if len(hits) == 1:
            given.add(opts[hits[0]])
    return given


# ------------------------------------------------------------------ signals and the record
RUNNING, FINISHED, INTERRUPTED, FAILED = "running", "finished", "interrupted", "failed"


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived during a run: the command records it and exits with
    ``128 + signum`` (130, 143). A BaseException, so that no ``except Exception`` on its
    way up swallows it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


# The last signal caught, kept beside the raise: an Interrupted raised while Python runs a
# weakref callback or a __del__ is printed and dropped, and the run would go on.
_caught: list[int] = []


def caught() -> int | None:
    """The signal caught since the handlers went in (None when none came)."""
    return _caught[-1] if _caught else None


def as_interrupted(exc: KeyboardInterrupt) -> Interrupted:
    """The :class:`Interrupted` a KeyboardInterrupt stands for: a library that catches our
    raise in its C code (Ray's ``ray.wait``) raises a plain KeyboardInterrupt instead; the
    signal caught is the one that came (SIGINT when none was)."""
    if isinstance(exc, Interrupted):
        return exc
    return Interrupted(caught() or signal.SIGINT)


def catch_signals():
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread; returns a function
    that puts the old handlers back and returns the one a program that called the command
    in-process had installed for ``signum`` (None for Python's defaults). A forked child (a
    loader or render worker) that inherits the handler dies of the signal as it would have
    without it. Off the main thread nothing changes (the undo does nothing)."""
    pid = os.getpid()

    def handler(signum, frame):
        if os.getpid() != pid:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        _caught.append(signum)
        ignore_signals()  # a second signal must not cut the record short
        raise Interrupted(signum)

    try:
        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        old = {}
    _caught.clear()

    def restore(signum: int | None = None):
        for s, h in old.items():
            signal.signal(s, h)
        h = old.get(signum)
        return h if callable(h) and h is not signal.default_int_handler else None
    return restore


@contextmanager
def signals():
    """The block under :func:`catch_signals`; the old handlers come back after it."""
    restore = catch_signals()
    try:
        yield restore
    finally:
        restore()


@contextmanager
def graceful_sigint(first):
    """SIGINT or SIGTERM in the block: the first calls ``first(signum)`` (stop now,
    cleanly: the run ends its work in hand and says so), a second raises
    :class:`Interrupted` (stop at once). The previous handlers come back afterwards; off
    the main thread nothing changes."""
    presses = []

    def handler(signum, frame):
        presses.append(signum)
        if len(presses) == 1:
            first(signum)
        else:
            _caught.append(signum)
            raise Interrupted(signum)

    try:
        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread: leave Ctrl-C as it is
        yield
        return
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def ignore_signals() -> None:
    """After the first signal: one line, whatever comes next."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    except ValueError:
        pass


def interrupted(exc: Interrupted, prog: str, record, line: str) -> int:
    """The way out of a run a signal stopped: no second signal cuts it short, ``record(
    INTERRUPTED, signal=NAME)`` writes the record's state (a full disk leaves it as it
    was), and ``prog: interrupted by NAME LINE`` is the one line. Returns the exit code."""
    ignore_signals()
    with suppress(OSError):
        record(INTERRUPTED, signal=exc.name)
    print(f"\n{prog}: interrupted by {exc.name} {line}", file=sys.stderr)
    return exc.exit_code


def failed(prog: str, record, line: str, code: int = 1) -> int:
    """The way out of a run that failed: ``record(FAILED, error=LINE)`` (a full disk
    leaves it as it was) and the one line. Returns ``code``."""
    with suppress(OSError):
        record(FAILED, error=line)
    print(f"\n{prog}: {line}", file=sys.stderr)
    return code


__all__ = ["FAILED", "FINISHED", "FolderKindError", "INTERRUPTED", "Interrupted", "KINDS",
           "MARKER", "OWN_FILES", "RESULTS", "RUNNING", "as_interrupted", "catch_signals",
           "caught", "check", "check_start", "claim", "describe", "discard", "failed",
           "folder_kind", "given_options", "graceful_sigint", "holds_results",
           "ignore_signals", "infer_kind", "interrupted", "mark", "signals"]
