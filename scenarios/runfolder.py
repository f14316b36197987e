"""What every command that writes an output folder shares: the folder's kind, the refusal
of a folder of another kind, and the signals that end a run.

**A folder says what made it.** ``parking-collect`` (a dataset), ``parking-train`` (a
training run), ``parking-eval`` (a closed-loop test), ``parking-pipeline`` (a recipe),
``parking-data render --out`` (a dataset) and ``parking-data export-carla`` (a CARLA
export) leave ``.parking-kind.json`` in the folder they write (``{"kind": ..., "program":
...}``) and, before they write anything, :func:`claim` the folder:

- a folder that does not exist, or holds nothing (a lock file aside), is theirs;
- a folder with their own marker, or (written before the marker) whose files are of their
  own kind, is theirs: resume and ``--overwrite`` are the command's own business;
- anything else (another kind's marker or files, or files no command of ours wrote) is
  refused in one line (:class:`FolderKindError`, a :class:`UsageError`: exit 2), and
  nothing in it is touched.

**Signals.** :func:`catch_signals` makes SIGINT and SIGTERM raise :class:`Interrupted` in
the main thread (exit code ``128 + signal``: 130, 143); the command records the run as
``interrupted`` on its way out.

It lives in the world package because every command's package imports it; it imports
nothing of ours but :mod:`scenarios.cliutil`.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

from scenarios.cliutil import UsageError, atomic_write

MARKER = ".parking-kind.json"
# kind -> (the command that writes it, what it is called in a refusal)
KINDS = {
    "dataset": ("parking-collect", "a dataset (route files)"),
    "train": ("parking-train", "a training run"),
    "eval": ("parking-eval", "a closed-loop test"),
    "pipeline": ("parking-pipeline", "a recipe's folder"),
    "carla-export": ("parking-data export-carla", "a CARLA export"),
}
# files a folder may hold and still count as empty: locks, write probes, the marker
_IGNORED = {MARKER, ".lock", ".manifest.lock", ".write_test", ".write-test"}


class FolderKindError(UsageError):
    """The folder holds something another command (or no command of ours) wrote."""


def _ignored(name: str) -> bool:
    return name in _IGNORED or name.startswith(".lock.shard-")


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def _has_routes(folder: Path) -> bool:
    """Route files or a manifest in ``folder`` or one level below (a dataset root holds a
    folder per recipe)."""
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
    """A folder a recipe makes, holding its own kind: OUT/data (a dataset), OUT/run-K (a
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


# --------------------------------------------------------------------------- signals
class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived during a run: the command records it and exits with
    ``128 + signum`` (130, 143)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def catch_signals():
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread; returns a function
    that puts the old handlers back and returns the one a program that called the command
    in-process had installed for ``signum`` (None for Python's defaults). Off the main
    thread nothing changes (the undo does nothing)."""
    def handler(signum, frame):
        raise Interrupted(signum)

    try:
        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        old = {}

    def restore(signum: int | None = None):
        for s, h in old.items():
            signal.signal(s, h)
        h = old.get(signum)
        return h if callable(h) and h is not signal.default_int_handler else None
    return restore


def ignore_signals() -> None:
    """After the first signal: one line, whatever comes next."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    except ValueError:
        pass


__all__ = ["FolderKindError", "Interrupted", "KINDS", "MARKER", "catch_signals", "check",
           "claim", "describe", "folder_kind", "ignore_signals", "infer_kind", "mark"]
