"""``parking-data export-lerobot DATASET OUT``: route files -> a LeRobot v3.0 dataset.

One episode per route at the routes' 10 frames/s (docs/interop.md has the layout, the
features and the lines that load it). The layout, as LeRobot's v3.0 readers expect it::

    OUT/meta/info.json                       codebase_version "v3.0", fps, features, splits
    OUT/meta/stats.json                      per feature: min, max, mean, std, count
    OUT/meta/tasks.parquet                   one row per task text: task (the index), task_index
    OUT/meta/episodes/chunk-000/file-000.parquet   one row per episode (below)
    OUT/data/chunk-CCC/file-FFF.parquet      the frames of one episode
    OUT/videos/observation.images.<camera>/chunk-CCC/file-FFF.mp4   one stream per camera
    OUT/README.md                            the dataset card (the Hub's YAML header)

Each episode has its own data file and its own four video files (file index = episode
index modulo 1000, chunk index = episode index // 1000): an episode's files are written
alone, under a temporary name, and renamed when whole, so an interrupted export resumes
where it stopped and ``--workers N`` export routes side by side. The metadata files under
``meta/`` and the card are written once every episode is there.

``OUT/.parking-export/`` keeps the export's plan (the routes in episode order and the
options) and one record per finished episode (its stats and metadata): a rerun with the
same selection resumes from them; a folder that holds anything else is refused.

The export is four modules: this one (the plan, resume, the workers),
:mod:`collector.dataset.lerobot_format` (the layout's paths and names, the options),
:mod:`collector.dataset.lerobot_episode` (one episode's data file, videos and stats) and
:mod:`collector.dataset.lerobot_meta` (``meta/`` and the dataset card).

The optional packages (pyarrow, av) are imported in these modules only, inside the functions that
need them: without them the command says what to install and exits 2.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from collector.dataset.lerobot_episode import export_episode
from collector.dataset.lerobot_format import (FPS, PIX_FMTS, PLAN_VERSION, STATE_DIR,
                                              VIDEO_KEYS, ExportError, ExportOptions,
                                              data_file, record_path, require, video_file)
from collector.dataset.lerobot_meta import finish
from collector.dataset.routefile import (STATUS_COMPLETE, STATUS_DRIVE_ONLY, RouteFile,
                                         RouteFileError, list_routes)
from scenarios.tools.cliutil import atomic_write

def task_text(route_spec: dict) -> str:
    """The episode's task in words: "reverse into slot 2-2", "drive nose-in into slot
    3-5", "parallel park in bay P-3"."""
    from scenarios.core import lot

    slot = str(route_spec.get("target_slot", "?"))
    manoeuvre = str(route_spec.get("manoeuvre", lot.REVERSE_IN))
    try:
        kind = lot.slot_kind(slot)
    except ValueError:
        kind = lot.PERPENDICULAR
    if kind == lot.PARALLEL:
        return f"parallel park in bay {slot}"
    if manoeuvre == lot.NOSE_IN:
        return f"drive nose-in into slot {slot}"
    return f"reverse into slot {slot}"


@dataclass
class ExportResult:
    out: Path
    episodes: int = 0  # in the export (done now or before)
    written: int = 0  # episodes written by this run
    resumed: int = 0  # episodes already there from an earlier run
    frames: int = 0
    skipped: list[tuple[Path, str]] = field(default_factory=list)  # not exported, and why
    failed: list[tuple[Path, str]] = field(default_factory=list)  # broke while exporting
    complete: bool = False  # meta/ and the card are written


# --------------------------------------------------------------------------------------
# the plan: which routes, in which episode order
# --------------------------------------------------------------------------------------
def _route_entry(path: Path, src: Path) -> dict:
    """What the plan keeps of one route (read from its attributes, no frames)."""
    with RouteFile(path) as rf:
        a = rf.attrs
        spec = rf.route_spec
        hw = tuple(rf.camera("front").rgb.shape[1:3]) if rf.has_sensors else None
        agents = rf.agents
        entry = {
            "route_id": str(a["route_id"]), "path": str(path.relative_to(src))
            if path != src else path.name, "split": rf.split, "status": rf.status,
            "n_frames": rf.n_frames, "hz": int(a.get("hz", FPS)), "outcome": rf.outcome,
            "image_hw": list(hw) if hw else None, "task": task_text(spec),
            "preset": str(a.get("preset", "")), "seed": int(spec.get("seed", -1)),
            "slot": str(spec.get("target_slot", "")),
            "manoeuvre": str(spec.get("manoeuvre", "reverse-in")),
            "weather": int(spec.get("weather", 0)), "condition": rf.condition,
            "agents": len(agents), "agents_json": json.dumps(agents),
            "driver": str(a.get("driver", "")),
            "driver_name": str(a.get("driver_name") or a.get("driver", "")),
            "sensor_profile": str(a.get("sensor_profile", "full")),
            "start": str(spec.get("start", "")), "noise": str(a.get("noise", "")),
        }
    from scenarios.core.lot import slot_kind

    try:
        entry["kind"] = f"{slot_kind(entry['slot'])} {entry['manoeuvre']}"
    except ValueError:
        entry["kind"] = entry["manoeuvre"]
    return entry


def plan_export(src: str | os.PathLike, opts: ExportOptions) -> tuple[list[dict],
                                                                       list[tuple[Path, str]]]:
    """(episodes in order, skipped routes with why). Episodes: the train routes then the
    val ones (each by route id), so that each split is one range of episode indices;
    every entry has ``episode_index`` and ``from_index`` (its first frame's global
    index). Skipped: unreadable files, drive-only routes (no sensors yet), failed
    routes (unless ``include_failed``), other splits, a camera size or frame rate other
    than the export's, routes past ``limit``."""
    src = Path(src)
    bad: list = []
    paths = [src] if src.is_file() else list_routes(src, include_drive_only=True,
                                                    unreadable=bad)
    skipped: list[tuple[Path, str]] = [(Path(p), f"unreadable: {why}") for p, why in bad]
    entries = []
    base = src.parent if src.is_file() else src
    for p in paths:
        try:
            e = _route_entry(Path(p), base)
        except (RouteFileError, OSError, KeyError, ValueError) as exc:
            skipped.append((Path(p), f"unreadable: {exc}"))
            continue
        if e["status"] == STATUS_DRIVE_ONLY or e["image_hw"] is None:
            skipped.append((Path(p), "drive-only: its sensors are not rendered yet "
                                     "(parking-data render, or the collector's render workers)"))
        elif e["status"] != STATUS_COMPLETE:
            skipped.append((Path(p), f"status {e['status']}"))
        elif e["outcome"] != "TSR" and not opts.include_failed:
            skipped.append((Path(p), f"failed {e['outcome']}, kept for its labels "
                                     "(--include-failed exports it)"))
        elif opts.split and e["split"] != opts.split:
            continue  # not asked for: not a skip
        elif e["hz"] != FPS:
            skipped.append((Path(p), f"recorded at {e['hz']} Hz, the export is {FPS} fps"))
        else:
            entries.append(e)
    order = {"train": 0, "val": 1}
    entries.sort(key=lambda e: (order.get(e["split"], 2), e["split"], e["route_id"]))
    if opts.limit is not None:
        entries = entries[:opts.limit]
    if entries:  # one camera size per export (one feature shape)
        hw = entries[0]["image_hw"]
        keep = []
        for e in entries:
            if e["image_hw"] != hw:
                skipped.append((base / e["path"], f"cameras {e['image_hw'][1]}x"
                                f"{e['image_hw'][0]}, the export's are {hw[1]}x{hw[0]} "
                                "(export them into another folder)"))
            else:
                keep.append(e)
        entries = keep
    start = 0
    tasks = sorted({e["task"] for e in entries})
    for i, e in enumerate(entries):
        e["episode_index"] = i
        e["from_index"] = start
        e["task_index"] = tasks.index(e["task"])
        start += e["n_frames"]
    return entries, skipped


def _prepare_out(out: Path, src: Path, plan: list[dict], opts: ExportOptions) -> None:
    """Refuse a folder that holds something else; write or check the plan."""
    state = out / STATE_DIR / "plan.json"
    doc = {"plan_version": PLAN_VERSION, "source": str(src.resolve()),
           "options": opts.plan_key(),
           "episodes": [{k: e[k] for k in ("route_id", "path", "n_frames")} for e in plan]}
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out} is a file: give a new or empty folder")
    if out.is_dir() and any(out.iterdir()):
        if not state.is_file():
            first = sorted(p.name for p in out.iterdir())[0]
            raise ExportError(f"{out} holds other files ({first}, ...), not an export of "
                              "this command: give a new or empty folder")
        try:
            old = json.loads(state.read_text())
        except (OSError, ValueError):
            raise ExportError(f"{state} is unreadable: delete {out} and export again") from None
        if old.get("episodes") != doc["episodes"] or old.get("options") != doc["options"]:
            n = len(old.get("episodes") or [])
            raise ExportError(f"{out} holds an export of another selection ({n} route(s), "
                              f"options {old.get('options')}): give another folder, or the "
                              "same routes and options to resume it")
        return
    (out / STATE_DIR / "episodes").mkdir(parents=True, exist_ok=True)
    atomic_write(state, json.dumps(doc, indent=1))


def _leftovers(out: Path) -> None:
    """Temporary files of an interrupted run (never read; written again)."""
    for top in ("data", "videos"):
        for p in (out / top).rglob("*.partial") if (out / top).is_dir() else ():
            p.unlink(missing_ok=True)


def _episode_done(out: Path, e: dict) -> dict | None:
    rec = record_path(out, e["episode_index"])
    if not rec.is_file():
        return None
    try:
        doc = json.loads(rec.read_text())
    except (OSError, ValueError):
        return None
    files = [data_file(out, e["episode_index"])] + [video_file(out, e["episode_index"], k)
                                                    for k in VIDEO_KEYS]
    if doc.get("route_id") != e["route_id"] or not all(f.is_file() for f in files):
        return None
    return doc


# --------------------------------------------------------------------------------------
# the whole export
# --------------------------------------------------------------------------------------
def export_lerobot(src: str | os.PathLike, out: str | os.PathLike,
                   opts: ExportOptions = ExportOptions(),
                   progress: Callable[[str], None] | None = None) -> ExportResult:
    """Export the routes under ``src`` into ``out`` (resuming an interrupted export)."""
    require("pyarrow", "av")
    src, out = Path(src), Path(out)
    if opts.pix_fmt not in PIX_FMTS:
        raise ExportError(f"pixel format {opts.pix_fmt!r}: use one of {', '.join(PIX_FMTS)}")
    plan, skipped = plan_export(src, opts)
    res = ExportResult(out=out, skipped=skipped)
    if not plan:
        return res
    _prepare_out(out, src, plan, opts)
    _leftovers(out)
    base = src.parent if src.is_file() else src
    records: dict[int, dict] = {}
    todo = []
    for e in plan:
        doc = _episode_done(out, e)
        if doc is None:
            todo.append(e)
        else:
            records[e["episode_index"]] = doc
    res.resumed = len(records)
    say = progress or (lambda _m: None)
    if res.resumed:
        say(f"resuming: {res.resumed} of {len(plan)} episode(s) already exported")

    def done(e: dict, rec: dict) -> None:
        records[e["episode_index"]] = rec
        res.written += 1
        say(f"[{len(records)}/{len(plan)}] episode {e['episode_index']}: {e['route_id']} "
            f"({rec['length']} frames)")

    def failed(e: dict, exc: BaseException) -> None:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        res.failed.append((base / e["path"], why))

    if opts.workers > 1 and len(todo) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(opts.workers, mp_context=mp.get_context("spawn")) as pool:
            futs = {pool.submit(export_episode, str(base), str(out), e, opts.pix_fmt,
                                opts.crf): e for e in todo}
            try:
                for f in as_completed(futs):
                    try:
                        done(futs[f], f.result())
                    except (RouteFileError, ExportError, OSError, KeyError, ValueError) as exc:
                        failed(futs[f], exc)
            except KeyboardInterrupt:
                for f in futs:
                    f.cancel()
                raise
    else:
        for e in todo:
            try:
                done(e, export_episode(str(base), str(out), e, opts.pix_fmt, opts.crf))
            except (RouteFileError, ExportError, OSError, KeyError, ValueError) as exc:
                failed(e, exc)
    res.episodes = len(records)
    res.frames = sum(r["length"] for r in records.values())
    if len(records) == len(plan):
        finish(out, plan, [records[e["episode_index"]] for e in plan], opts)
        res.complete = True
    return res
