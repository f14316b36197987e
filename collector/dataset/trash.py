"""``parking-data delete`` / ``restore``: move routes into the dataset's trash and back.

    parking-data delete data/gen2b gen2b-train-0003 gen2b-train-0007
    parking-data restore data/gen2b gen2b-train-0003

A deleted route's file is renamed (never copied, never rewritten) to
``<dataset>/trash/<route id>.h5.trashed`` and its manifest entry is kept beside it as
``<route id>.entry.json``; the entry leaves the manifest. The ``.trashed`` suffix keeps it
out of every ``*.h5`` listing (the trainer's and ``list_routes`` search recursively), so
for every tool the route is gone, and the next ``parking-collect`` run on the dataset
drives it again. ``restore`` renames the file back, byte for byte, and puts its entry back.

Both run under the dataset lock (never beside a collector writing the folder); each route
moves with one ``os.replace`` (atomic), and the manifest is rewritten atomically after
each move, so a kill leaves every route either in the dataset or in the trash, with a
manifest that at worst lists one route too many or too few (``parking-data repair``
rebuilds it from the files; ``verify`` says so).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from collector.dataset.lock import FolderLock, manifest_lock
from collector.dataset.manifest import (Manifest, RouteEntry, entries_from_files,
                                        read_entries, read_manifest_header)
from collector.dataset.routefile import ROUTE_SUFFIX, RouteFile, RouteFileError

TRASH_DIR = "trash"
TRASHED_SUFFIX = ".h5.trashed"
ENTRY_SUFFIX = ".entry.json"


class TrashError(RuntimeError):
    """The request cannot be done as asked (one line, nothing changed for that route)."""


@dataclass
class TrashResult:
    moved: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (route id, why)


def trash_dir(folder: str | os.PathLike) -> Path:
    return Path(folder) / TRASH_DIR


def trashed_ids(folder: str | os.PathLike) -> list[str]:
    """Route ids in the dataset's trash, sorted."""
    t = trash_dir(folder)
    if not t.is_dir():
        return []
    return sorted(p.name[:-len(TRASHED_SUFFIX)] for p in t.glob(f"*{TRASHED_SUFFIX}"))


def _preset(folder: Path) -> str:
    head = read_manifest_header(folder)  # UnreadableManifest (a ManifestError) if damaged
    if head is not None:
        return head["preset"]
    files = sorted(folder.glob(f"*{ROUTE_SUFFIX}"))
    if not files:
        raise TrashError(f"{folder}: no manifest and no route files: give the dataset folder "
                         "that holds manifest.json, e.g. data/gen2b")
    for f in files:  # the first file that reads (a corrupt one may be what is deleted)
        try:
            with RouteFile(f) as rf:
                return str(rf.attrs["preset"])
        except (OSError, RouteFileError, KeyError):
            continue
    raise TrashError(f"{folder}: no manifest and no readable route file to name the preset; "
                     "run parking-data repair first")


def _entry_from_file(path: Path, rid: str) -> RouteEntry | None:
    """The manifest entry a route file implies; None for a file that is not a readable
    route (a corrupt or foreign ``.h5``: it moves to the trash all the same)."""
    try:
        return entries_from_files([path]).get(rid)
    except (OSError, RouteFileError, KeyError, ValueError, TypeError):
        return None


def _save(folder: Path, preset: str, change) -> None:
    """Read the manifest's entries, apply ``change(entries)``, write it atomically."""
    with manifest_lock(folder):
        entries = read_entries(folder)
        change(entries)
        Manifest(preset, routes=entries).save(folder)


def _each_route(folder: str | os.PathLike, route_ids: list[str], verb: str, move,
                after=None) -> TrashResult:
    """The frame of a delete and a restore: the folder's writer lock, then
    ``move(folder, preset, trash, rid)`` per route (returns why it could not, or "") and
    ``after(trash)`` once, still under the lock."""
    folder = Path(folder)
    if not folder.is_dir():
        raise TrashError(f"{folder}: no such dataset folder")
    res = TrashResult()
    with FolderLock(folder, f"parking-data {verb}"):
        preset = _preset(folder)
        t = trash_dir(folder)
        for rid in route_ids:
            why = move(folder, preset, t, rid)
            if why:
                res.failed.append((rid, why))
            else:
                res.moved.append(rid)
        if after is not None:
            after(t)
    return res


def _delete_one(folder: Path, preset: str, t: Path, rid: str) -> str:
    src = folder / f"{rid}{ROUTE_SUFFIX}"
    dst = t / f"{rid}{TRASHED_SUFFIX}"
    if not src.is_file():
        why = "already in the trash" if dst.exists() else "no such route file"
        return f"{why} ({src.name})"
    if dst.exists():
        return f"the trash already holds a route {rid}; restore or remove {dst} first"
    t.mkdir(exist_ok=True)
    entry = read_entries(folder).get(rid)
    if entry is None:  # not in the manifest: derive it from the file, if it reads
        entry = _entry_from_file(src, rid)
    record = vars(entry) if entry is not None else {"unreadable": True}
    (t / f"{rid}{ENTRY_SUFFIX}").write_text(json.dumps(record, indent=1))
    os.replace(src, dst)
    _save(folder, preset, lambda e: e.pop(rid, None))
    return ""


def _restore_one(folder: Path, preset: str, t: Path, rid: str) -> str:
    src = t / f"{rid}{TRASHED_SUFFIX}"
    dst = folder / f"{rid}{ROUTE_SUFFIX}"
    if not src.is_file():
        return "not in the trash"
    if dst.exists():
        return (f"the dataset holds {dst.name} again (driven again after the delete); "
                "delete that one first to restore the old drive")
    ep = t / f"{rid}{ENTRY_SUFFIX}"
    try:
        entry = RouteEntry(**json.loads(ep.read_text()))
    except (OSError, ValueError, TypeError):
        entry = None
    os.replace(src, dst)
    if entry is None:
        entry = _entry_from_file(dst, rid)

    def put(e):
        if entry is not None:  # a file that is not a readable route has no entry
            e[rid] = entry

    _save(folder, preset, put)
    ep.unlink(missing_ok=True)
    return ""


def _remove_if_empty(t: Path) -> None:
    if t.is_dir() and not any(t.iterdir()):
        t.rmdir()


def delete_routes(folder: str | os.PathLike, route_ids: list[str]) -> TrashResult:
    return _each_route(folder, route_ids, "delete", _delete_one)


def restore_routes(folder: str | os.PathLike, route_ids: list[str]) -> TrashResult:
    return _each_route(folder, route_ids, "restore", _restore_one, after=_remove_if_empty)
