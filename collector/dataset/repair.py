"""``parking-data repair DATASET``: rebuild a dataset's manifest from its route files.

The route files are the truth and the manifest is derived from them, so a manifest that
is damaged, missing or disagrees with the files (``parking-data verify`` says which) is
rewritten from them. The old manifest, when there is one, is kept beside it as
``manifest.json.damaged-<time>``. Runs under the dataset lock, so never beside a
collector writing the same folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from collector.dataset.lock import FolderLock
from collector.dataset.manifest import (MANIFEST_NAME, Manifest, back_up_damaged,
                                        entries_from_files)
from collector.dataset.routefile import ROUTE_SUFFIX, RouteFile
from collector.dataset.schemacheck import validate_route_file


class RepairError(RuntimeError):
    """The folder cannot be repaired as it is (one line)."""


@dataclass
class RepairResult:
    manifest: Path
    routes: int
    backup: Path | None
    skipped: list[tuple[Path, str]]  # route files left out (unreadable), with why


def repair_dataset(folder: str | Path) -> RepairResult:
    folder = Path(folder)
    files = sorted(folder.glob(f"*{ROUTE_SUFFIX}"))
    if not files:
        raise RepairError(f"{folder}: no route files (*{ROUTE_SUFFIX}); give the folder that "
                          "holds them, e.g. data/gen2b")
    with FolderLock(folder, "parking-data repair"):
        good, skipped, presets = [], [], set()
        for p in files:
            problems = validate_route_file(p)
            if problems:
                skipped.append((p, problems[0]))
                continue
            with RouteFile(p) as rf:
                presets.add(str(rf.attrs["preset"]))
            good.append(p)
        if len(presets) > 1:
            raise RepairError(f"{folder}: routes of several presets ({', '.join(sorted(presets))});"
                              " move each preset's routes into its own folder")
        if not good:
            raise RepairError(f"{folder}: no readable route file to rebuild the manifest from")
        backup = back_up_damaged(folder) if (folder / MANIFEST_NAME).exists() else None
        m = Manifest(presets.pop(), routes=entries_from_files(good))
        return RepairResult(m.save(folder), len(good), backup, skipped)
