"""The dataset manifest: ``<out>/<scenario>/manifest.json``, one per dataset folder.

The route files are the truth; the manifest is their index (schema version, preset, one
entry per route with its status), rewritten atomically (``scenarios.tools.cliutil.atomic_write``)
after every route event, so a reader never sees half a manifest. On a rerun the collector
rebuilds it from the files, so folders of several shards merge by copying: the next run
in the merged folder (``parking-collect ... --limit 0``) rewrites the manifest.

Format::

    {"manifest_version": 1, "schema_version": 1, "preset": "gen2b", "updated": "...",
     "routes": {"<route id>": {"status": "complete", "split": "train", "n_frames": 143,
                               "discarded_attempts": 1, "driver": "auto",
                               "outcome": "TSR", "condition": "night"}, ...},
     "totals": {"complete": {"train": 2, "val": 0}, "drive_only": {...},
                "failed": {"train": 1}}}

``outcome`` is "TSR" for a parked route and "CR" / "TR" for a failed model route kept for
its labels (schema 2); those count in ``totals.failed`` as well as under their status.
Entries of earlier manifests have no ``outcome``: they read as "TSR". ``condition`` (the
light and sky, scenarios.core.conditions) is written only when it is not noon: an entry
without it is a noon route. A folder whose
manifest names an earlier readable schema version is still collected into (the
collector writes version-2 files beside the version-1 ones; every reader reads both).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from collector.dataset.routefile import READABLE_VERSIONS, SCHEMA_VERSION, STATUSES
from scenarios.tools.cliutil import atomic_write
from scenarios.core.goal import Outcome

MANIFEST_NAME = "manifest.json"
MANIFEST_VERSION = 1


class ManifestError(ValueError):
    """The folder holds a dataset this run must not touch (one line, user-facing)."""


class UnreadableManifest(ManifestError):
    """``manifest.json`` exists but cannot be read: rebuild it from the route files."""


DEFAULT_PARKING_KIND = "perpendicular reverse-in"  # a route file or manifest from before kinds


def parking_kind(route_spec_json) -> str:
    """The kind of a stored task spec ("perpendicular reverse-in" when it has none)."""
    try:
        d = json.loads(route_spec_json)
        from scenarios.core.lot import slot_kind

        return f"{slot_kind(d['target_slot'])} {d.get('manoeuvre', 'reverse-in')}"
    except (TypeError, ValueError, KeyError):
        return DEFAULT_PARKING_KIND


@dataclass(frozen=True)
class RouteEntry:
    status: str  # routefile.STATUS_COMPLETE | STATUS_DRIVE_ONLY
    split: str
    n_frames: int
    discarded_attempts: int = 0
    driver: str = ""
    review_discards: int = 0  # of discarded_attempts: parked, then discarded at review
    driver_name: str = ""  # who drove (--driver-name; default: the driver kind)
    outcome: str = Outcome.TSR.value  # the judge's Outcome: TSR parked; else a failed route kept
    condition: str = "noon"  # light and sky (scenarios.core.conditions); absent = noon
    kind: str = DEFAULT_PARKING_KIND  # the route's slot kind and manoeuvre (TaskSpec.kind)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"route status {self.status!r} not one of {STATUSES}")
        if self.outcome not in set(Outcome):
            raise ValueError(f"route outcome {self.outcome!r} not one of "
                             f"{', '.join(Outcome)}")
        object.__setattr__(self, "outcome", Outcome(self.outcome).value)  # plain text

    @property
    def failed(self) -> bool:
        return self.outcome != Outcome.TSR


@dataclass
class Manifest:
    preset: str
    schema_version: int = SCHEMA_VERSION
    routes: dict[str, RouteEntry] = field(default_factory=dict)

    def totals(self) -> dict[str, dict[str, int]]:
        out: dict[str, dict[str, int]] = {s: {} for s in (*STATUSES, "failed")}
        for e in self.routes.values():
            out[e.status][e.split] = out[e.status].get(e.split, 0) + 1
            if e.failed:
                out["failed"][e.split] = out["failed"].get(e.split, 0) + 1
        return out

    def kinds(self) -> dict[str, int]:
        """Routes per kind (slot kind and manoeuvre)."""
        out: dict[str, int] = {}
        for e in self.routes.values():
            out[e.kind] = out.get(e.kind, 0) + 1
        return dict(sorted(out.items()))

    def to_json(self) -> str:
        doc = {
            "manifest_version": MANIFEST_VERSION,
            "schema_version": self.schema_version,
            "preset": self.preset,
            "updated": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "routes": {rid: _entry_json(e) for rid, e in sorted(self.routes.items())},
            "totals": self.totals(),
            "kinds": self.kinds(),
        }
        return json.dumps(doc, indent=1)

    def save(self, folder: str | os.PathLike) -> Path:
        """Write ``folder/manifest.json`` atomically."""
        folder = Path(folder)
        atomic_write(folder / MANIFEST_NAME, self.to_json())
        return folder / MANIFEST_NAME


def _entry_json(e: RouteEntry) -> dict:
    """A route's entry; ``condition`` only when not noon (noon manifests read as before)."""
    d = dict(vars(e))
    if d.get("condition") == "noon":
        del d["condition"]
    return d


def read_manifest_header(folder: str | os.PathLike) -> dict | None:
    """The manifest's preset and schema version, or None when the folder has none.
    Raises ManifestError when the file exists but is not a manifest."""
    p = Path(folder) / MANIFEST_NAME
    if not p.exists():
        return None
    try:
        doc = json.loads(p.read_text())
        return {"preset": str(doc["preset"]), "schema_version": int(doc["schema_version"])}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise UnreadableManifest(f"{p}: not a readable dataset manifest ({type(e).__name__}); "
                                 "run `parking-data repair` on the folder") from None


def check_compatible(folder: str | os.PathLike, preset: str) -> None:
    """Refuse a folder whose manifest names another preset or schema version."""
    head = read_manifest_header(folder)
    if head is None:
        return
    if head["schema_version"] not in READABLE_VERSIONS:
        raise ManifestError(f"{folder} holds a dataset of schema version "
                            f"{head['schema_version']}, this collector writes {SCHEMA_VERSION}; "
                            "choose another --out")
    if head["preset"] != preset:
        raise ManifestError(f"{folder} holds a dataset of preset {head['preset']!r}, not "
                            f"{preset!r}; choose another --out")


def read_entries(folder: str | os.PathLike) -> dict[str, RouteEntry]:
    """The route entries of ``folder/manifest.json``; {} when it is missing or unreadable."""
    p = Path(folder) / MANIFEST_NAME
    try:
        doc = json.loads(p.read_text())
        return {str(rid): RouteEntry(**e) for rid, e in doc["routes"].items()}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def back_up_damaged(folder: str | os.PathLike) -> Path:
    """Move an unreadable manifest aside (``manifest.json.damaged-<time>``); return where."""
    p = Path(folder) / MANIFEST_NAME
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    dest = p.with_name(f"{MANIFEST_NAME}.damaged-{stamp}")
    n = 1
    while dest.exists():
        n += 1
        dest = p.with_name(f"{MANIFEST_NAME}.damaged-{stamp}-{n}")
    os.replace(p, dest)
    return dest


def entries_from_files(files) -> dict[str, RouteEntry]:
    """Manifest entries derived from route files (the truth)."""
    from collector.dataset.routefile import RouteFile

    out = {}
    for p in files:
        with RouteFile(p) as rf:
            a = rf.attrs
            out[str(a["route_id"])] = RouteEntry(rf.status, rf.split, rf.n_frames,
                                                 int(a.get("discarded_attempts", 0)),
                                                 str(a["driver"]),
                                                 int(a.get("review_discards", 0)),
                                                 str(a.get("driver_name", a["driver"])),
                                                 rf.outcome, rf.condition,
                                                 parking_kind(a.get("route_spec")))
    return out


def save_merged(folder: str | os.PathLike, preset: str, mine: dict[str, RouteEntry],
                owned: set[str]) -> Path:
    """Write the manifest: this run's entries for the routes it ``owned``, the entries on
    disk (written by other shards) for the rest. Serialised by the manifest lock."""
    from collector.dataset.lock import manifest_lock

    with manifest_lock(folder):
        merged = {rid: e for rid, e in read_entries(folder).items() if rid not in owned}
        for rid, e in mine.items():
            if rid in owned or rid not in merged:
                merged[rid] = e
        return Manifest(preset, routes=merged).save(folder)
