"""parking-data: the tools for a dataset once it exists, and the bridge to the CARLA data.

Examples::

    parking-data inspect data/gen2b                 # routes, lengths, commands, precision
    parking-data inspect data/gen2b --json          # the same as one JSON object
    parking-data verify data/gen2b                  # exit 0 only when every file holds
    parking-data repair data/gen2b                  # rebuild manifest.json from the files
    parking-data delete data/gen2b ROUTE_ID...      # move routes to data/gen2b/trash
    parking-data restore data/gen2b ROUTE_ID...     # bring them back unchanged
    parking-data video data/gen2b/ROUTE.h5 --out r.mp4   # cameras, top view, HUD at 10 fps
    parking-data video --all data/gen2b --out videos/    # every route, with a progress bar
    parking-data plot data/gen2b --out plots/       # top view of the routes + contact sheet
    parking-data render data/gen2b --cameras cams.toml --out data/gen2b_cams
    parking-data render data/gen2b --cameras cams.toml --in-place
    parking-data import-carla ~/e2e_parking/dataset data/carla   # original layout -> HDF5
    parking-data export-carla data/gen2b ~/e2e_parking/ours      # HDF5 -> original layout
    parking-data export-lerobot data/gen2b exports/gen2b  # LeRobot v3.0 dataset (resumes)
    parking-data view data/gen2b/ROUTE.h5                # the route in Rerun's viewer
    parking-data view data/gen2b/ROUTE.h5 --save r.rrd   # ... or as a Rerun recording

Exit codes: 0 success, 1 a check or conversion failed, 2 usage (bad path, bad option).
See docs/data-tools.md; export-lerobot and view: docs/interop.md (pip install -e '.[lerobot]').
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scenarios.tools import runfolder
from scenarios.tools.cliutil import Parser, UsageError

PROG = "parking-data"


@dataclass(frozen=True)
class DataConfig:
    verb: str  # inspect | verify | plot | render | import-carla | export-carla
    src: str  # dataset folder or one route file (CARLA root for import-carla)
    dst: str | None = None  # output folder (import/export; render --out; plot --out)
    as_json: bool = False  # inspect: one JSON object
    quick: bool = False  # verify: skip reading sensor values
    frame: int | None = None  # plot: contact-sheet frame (None = middle)
    cameras: str | None = None  # render: camera TOML
    profile: str | None = None  # render: sensor profile (instead of cameras)
    in_place: bool = False  # render: rewrite the files
    hfov_deg: float = 100.0  # import-carla: the images' horizontal FOV, deg
    overwrite: bool = False  # import-carla: replace existing route files
    workers: int = 1  # import-carla: processes converting tasks in parallel
    topdown_ppm: float | None = None  # import-carla: top-down px/m (None: from its size)
    route_ids: tuple[str, ...] = ()  # delete / restore
    video_all: bool = False  # video: src is a dataset, one video per route
    split: str | None = None  # export-lerobot: only this split
    limit: int | None = None  # export-lerobot: at most this many routes
    pix_fmt: str = "yuv444p"  # export-lerobot: the videos' pixel format
    include_failed: bool = False  # export-lerobot: also failed routes kept for labels
    license: str = "mit"  # export-lerobot: the dataset card's licence
    save: str | None = None  # view: write this .rrd instead of opening a viewer


def _json_safe(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog=PROG, description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog=__doc__.split("\n\n", 1)[1])
    sub = ap.add_subparsers(dest="verb", required=True, metavar="VERB")
    p = sub.add_parser("inspect", help="summary of a dataset (or one route file)")
    p.add_argument("path")
    p.add_argument("--json", action="store_true", dest="as_json", help="one JSON object")
    p = sub.add_parser("verify", help="check every route file; exit 0 only if all hold")
    p.add_argument("path")
    p.add_argument("--quick", action="store_true",
                   help="schema, frames and sensor presence only (no sensor values read)")
    p = sub.add_parser("repair", help="rebuild a dataset's manifest from its route files")
    p.add_argument("path")
    p = sub.add_parser("delete", help="move routes to the dataset's trash (driven again later)")
    p.add_argument("path", help="the dataset folder (holds manifest.json)")
    p.add_argument("route_ids", nargs="+", metavar="ROUTE_ID")
    p = sub.add_parser("restore", help="bring routes back from the dataset's trash unchanged")
    p.add_argument("path", help="the dataset folder (holds manifest.json)")
    p.add_argument("route_ids", nargs="+", metavar="ROUTE_ID")
    p = sub.add_parser("video", help="MP4 of a route: cameras, top view, HUD (10 fps)")
    p.add_argument("path", help="a route file (or, with --all, a dataset folder)")
    p.add_argument("--all", action="store_true", dest="video_all",
                   help="PATH is a dataset: one video per route (progress bar)")
    p.add_argument("--out", default=None,
                   help="FILE.mp4 (default ROUTE.mp4 beside it); with --all a folder "
                        "(default DATASET/videos)")
    p = sub.add_parser("plot", help="top-view PNG of the trajectories + a contact sheet")
    p.add_argument("path")
    p.add_argument("--out", default="plots", help="output folder (default ./plots)")
    p.add_argument("--frame", type=int, default=None, help="contact-sheet frame (default: middle)")
    p = sub.add_parser("render", help="re-render the sensors at another camera config")
    p.add_argument("path")
    w = p.add_mutually_exclusive_group(required=True)
    w.add_argument("--cameras", help="camera TOML (docs/data-tools.md)")
    w.add_argument("--profile", help="a sensor profile: full, cpu, paper or view... "
                                     "(docs/collecting.md, \"Sensors at the model's view\")")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--out", default=None, help="new output folder (default PATH_rendered)")
    g.add_argument("--in-place", action="store_true", help="rewrite the files atomically")
    p = sub.add_parser("import-carla", help="original CARLA layout -> HDF5 route files")
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--hfov", type=float, default=100.0, dest="hfov_deg",
                   help="horizontal FOV of the source cameras, deg (default 100)")
    p.add_argument("--overwrite", action="store_true", help="replace existing route files")
    p.add_argument("--workers", type=int, default=1,
                   help="processes converting tasks in parallel (default 1; 2 on 2 cores)")
    p.add_argument("--topdown-ppm", type=float, default=None, dest="topdown_ppm",
                   help="top-down raster px per metre (default: from its size; the original "
                        "writes 500x500 at 5)")
    p = sub.add_parser("export-carla", help="HDF5 route files -> original CARLA layout")
    p.add_argument("src")
    p.add_argument("dst")
    p = sub.add_parser("export-lerobot",
                       help="route files -> a LeRobot v3.0 dataset (one episode per route)")
    p.add_argument("src", metavar="DATASET")
    p.add_argument("dst", metavar="OUT", help="a new or empty folder (or the same OUT to "
                                              "resume an interrupted export)")
    p.add_argument("--split", choices=("train", "val"), help="only this split's routes")
    p.add_argument("--limit", type=_positive_int, metavar="N",
                   help="at most N routes (train first, then val, by route id)")
    p.add_argument("--workers", type=_positive_int, default=1, metavar="N",
                   help="processes exporting routes side by side (default 1; 2 on 2 cores)")
    p.add_argument("--pix-fmt", choices=("yuv444p", "yuv420p"), default="yuv444p",
                   dest="pix_fmt", help="the videos' pixel format: yuv444p (default, "
                   "colours as recorded) or yuv420p (what browsers play; odd sizes padded)")
    p.add_argument("--include-failed", action="store_true", dest="include_failed",
                   help="also export failed routes kept for their labels")
    p.add_argument("--license", default="mit", help="the dataset card's licence (default mit)")
    p = sub.add_parser("view", help="a route in Rerun: cameras, classes, depth, BEV, top "
                                    "view, commands (pip install -e '.[lerobot]')")
    p.add_argument("path", metavar="ROUTE.h5")
    p.add_argument("--save", metavar="FILE.rrd", default=None,
                   help="write a Rerun recording instead of opening the viewer")
    return ap


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive whole number")
    return v


def config_from_args(ns: argparse.Namespace) -> DataConfig:
    src = getattr(ns, "path", None) or ns.src
    return DataConfig(verb=ns.verb, src=src, dst=getattr(ns, "dst", None) or getattr(ns, "out", None),
                      as_json=getattr(ns, "as_json", False), quick=getattr(ns, "quick", False),
                      frame=getattr(ns, "frame", None), cameras=getattr(ns, "cameras", None),
                      profile=getattr(ns, "profile", None),
                      in_place=getattr(ns, "in_place", False),
                      hfov_deg=getattr(ns, "hfov_deg", 100.0),
                      overwrite=getattr(ns, "overwrite", False),
                      workers=getattr(ns, "workers", 1),
                      topdown_ppm=getattr(ns, "topdown_ppm", None),
                      route_ids=tuple(getattr(ns, "route_ids", ()) or ()),
                      video_all=getattr(ns, "video_all", False),
                      split=getattr(ns, "split", None), limit=getattr(ns, "limit", None),
                      pix_fmt=getattr(ns, "pix_fmt", "yuv444p"),
                      include_failed=getattr(ns, "include_failed", False),
                      license=getattr(ns, "license", "mit"), save=getattr(ns, "save", None))


def _need_path(path: str, what: str = "dataset") -> Path:
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{path}: no such file or folder (give a {what} folder or a route file)")
    return p


def _report_conversion(res, verb: str, seconds: float) -> int:
    for src, why in res.failed:
        print(f"FAIL  {src}: {why}", file=sys.stderr)
    rate = res.n_frames / seconds if seconds > 0 else 0.0
    print(f"{verb}: {len(res.written)} written, {len(res.failed)} failed, {res.n_frames} frames "
          f"in {seconds:.1f} s ({rate:.1f} frames/s)")
    return 1 if res.failed or not res.written else 0


Handler = Callable[[DataConfig], int]
VERBS: dict[str, Handler] = {}  # verb -> its handler (the exit code); filled by @verb


def verb(*names: str) -> Callable[[Handler], Handler]:
    """Register the decorated function as the handler of ``names``; each verb is one small
    function, so that a new verb is one more function rather than one more branch."""
    def register(fn: Handler) -> Handler:
        for name in names:
            VERBS[name] = fn
        return fn
    return register


@verb("inspect")
def _inspect(cfg: DataConfig) -> int:
    from collector.dataset.inspect import format_summary, inspect_dataset

    summary = inspect_dataset(_need_path(cfg.src))
    if not summary["routes"]:
        print(f"{cfg.src}: no finished route files (*.h5) found", file=sys.stderr)
        return 1
    if cfg.as_json:
        print(json.dumps(_json_safe(summary), indent=1))
    else:
        print(format_summary(summary))
    return 0 if summary["routes"] and not summary["unreadable"] else 1


@verb("verify")
def _verify(cfg: DataConfig) -> int:
    from collector.dataset.verify import format_report, verify_dataset

    rep = verify_dataset(_need_path(cfg.src), quick=cfg.quick)
    print(format_report(rep))
    if not rep.files:
        print(f"{cfg.src}: no route files (*.h5) found", file=sys.stderr)
        return 1
    return 0 if rep.ok else 1


@verb("repair")
def _repair(cfg: DataConfig) -> int:
    from collector.dataset.lock import LockedError
    from collector.dataset.repair import RepairError, repair_dataset

    try:
        res = repair_dataset(_need_path(cfg.src))
    except (RepairError, LockedError) as exc:
        print(f"{PROG} repair: {exc}", file=sys.stderr)
        return 1
    for p, why in res.skipped:
        print(f"skipped {p}: {why}", file=sys.stderr)
    kept = f"; the old one is {res.backup.name}" if res.backup else ""
    print(f"wrote {res.manifest} from {res.routes} route file(s){kept}")
    return 1 if res.skipped else 0


@verb("delete", "restore")
def _trash(cfg: DataConfig) -> int:
    from collector.dataset.lock import LockedError
    from collector.dataset.manifest import ManifestError
    from collector.dataset.trash import TrashError, delete_routes, restore_routes

    fn = delete_routes if cfg.verb == "delete" else restore_routes
    src = _need_path(cfg.src)
    if not src.is_dir():
        raise UsageError(f"{cfg.src}: give the dataset folder (it holds manifest.json)")
    try:
        res = fn(src, list(cfg.route_ids))
    except (TrashError, LockedError, ManifestError) as exc:
        print(f"{PROG} {cfg.verb}: {exc}", file=sys.stderr)
        return 1
    for rid, why in res.failed:
        print(f"{PROG} {cfg.verb}: {rid}: {why}", file=sys.stderr)
    where = "to the trash" if cfg.verb == "delete" else "back from the trash"
    print(f"{cfg.verb}: {len(res.moved)} route(s) moved {where}"
          + (f", {len(res.failed)} failed" if res.failed else ""))
    return 1 if res.failed else 0


@verb("video")
def _video(cfg: DataConfig) -> int:
    from collector.dataset.video import VideoError, video_dataset, write_video

    src = _need_path(cfg.src, "dataset" if cfg.video_all else "route")
    try:
        if cfg.video_all:
            if not src.is_dir():
                raise UsageError(f"{cfg.src}: --all needs a dataset folder")
            res = video_dataset(src, cfg.dst)
            for p, why in res.failed:
                print(f"FAIL  {p}: {why}", file=sys.stderr)
            print(f"video: {len(res.written)} written, {len(res.failed)} failed, "
                  f"{res.n_frames} frames")
            return 1 if res.failed or not res.written else 0
        if src.is_dir():
            raise UsageError(f"{cfg.src} is a folder: give a route file, or --all")
        out, n = write_video(src, cfg.dst)
    except VideoError as exc:
        print(f"{PROG} video: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out} ({n} frames)")
    return 0


@verb("plot")
def _plot(cfg: DataConfig) -> int:
    from collector.dataset.plot import plot_dataset

    try:
        for p in plot_dataset(_need_path(cfg.src), cfg.dst or "plots", cfg.frame):
            print(f"wrote {p}")
    except ValueError as exc:
        print(f"{PROG} plot: {exc}", file=sys.stderr)
        return 1
    return 0


@verb("render")
def _render(cfg: DataConfig) -> int:
    from collector.dataset.rerender import (CameraConfigError, load_cameras,
                                            render_dataset)

    from scenarios.render.profiles import ProfileError, get_profile

    src = _need_path(cfg.src)
    cams = profile = None
    try:
        if cfg.profile is not None:
            profile = get_profile(cfg.profile)
        else:
            cams = load_cameras(cfg.cameras)
    except (CameraConfigError, ProfileError) as exc:
        raise UsageError(str(exc)) from None
    out = None if cfg.in_place else (cfg.dst or str(src).rstrip("/") + "_rendered")
    if out is not None and Path(out).resolve() == src.resolve():
        raise UsageError("--out is the source itself: use --in-place to rewrite it")
    if out is not None:  # a new folder of route files: a dataset (scenarios/tools/runfolder.py)
        runfolder.claim(out, "dataset")
    t0 = time.perf_counter()
    res = render_dataset(src, cams, out=out, in_place=cfg.in_place, progress=print,
                         profile=profile)
    return _report_conversion(res, "render", time.perf_counter() - t0)


@verb("import-carla")
def _import_carla(cfg: DataConfig) -> int:
    from collector.dataset.carla import CarlaFormatError, import_carla

    src = _need_path(cfg.src, "CARLA dataset")
    runfolder.claim(cfg.dst, "dataset", "DST")  # a folder another command wrote: exit 2
    t0 = time.perf_counter()
    try:
        res = import_carla(src, cfg.dst, cfg.hfov_deg, cfg.overwrite, workers=cfg.workers,
                           topdown_ppm=cfg.topdown_ppm)
    except CarlaFormatError as exc:
        raise UsageError(str(exc)) from None
    return _report_conversion(res, "import-carla", time.perf_counter() - t0)


@verb("export-carla")
def _export_carla(cfg: DataConfig) -> int:
    from collector.dataset.carla import CarlaFormatError, export_carla

    src = _need_path(cfg.src)
    runfolder.claim(cfg.dst, "carla-export", "DST")  # a folder another command wrote: exit 2
    t0 = time.perf_counter()
    try:
        res = export_carla(src, cfg.dst)
    except CarlaFormatError as exc:
        raise UsageError(str(exc)) from None
    return _report_conversion(res, "export-carla", time.perf_counter() - t0)


@verb("export-lerobot")
def _export_lerobot(cfg: DataConfig) -> int:
    from collector.dataset.lerobot import export_lerobot
    from collector.dataset.lerobot_format import ExportError, ExportOptions, MissingDependency

    src = _need_path(cfg.src)
    opts = ExportOptions(split=cfg.split, limit=cfg.limit, workers=cfg.workers,
                         pix_fmt=cfg.pix_fmt, include_failed=cfg.include_failed,
                         license=cfg.license)
    t0 = time.perf_counter()
    try:
        res = export_lerobot(src, cfg.dst, opts, progress=print)
    except MissingDependency as exc:
        raise UsageError(f"export-lerobot {exc}") from None
    except ExportError as exc:
        raise UsageError(str(exc)) from None
    seconds = time.perf_counter() - t0
    for p, why in res.skipped:
        print(f"skipped {p}: {why}", file=sys.stderr)
    for p, why in res.failed:
        print(f"FAIL  {p}: {why}", file=sys.stderr)
    if not res.episodes and not res.failed:
        print(f"{cfg.src}: no route to export ({len(res.skipped)} skipped)", file=sys.stderr)
        return 1
    rate = res.frames / seconds if seconds > 0 and res.written else 0.0
    state = ("complete" if res.complete else
             f"incomplete: {len(res.failed)} failed; run the same command again to retry")
    print(f"export-lerobot: {res.episodes} episode(s) ({res.written} written, {res.resumed} "
          f"already there), {res.frames} frames, {len(res.skipped)} route(s) skipped, "
          f"{len(res.failed)} failed in {seconds:.1f} s ({rate:.1f} frames/s); {cfg.dst} "
          f"{state}")
    return 0 if res.complete and not res.failed else 1


@verb("view")
def _view(cfg: DataConfig) -> int:
    from collector.dataset.lerobot_format import MissingDependency
    from collector.dataset.rerunview import ViewError, view_route

    src = _need_path(cfg.src, "route")
    if src.is_dir():
        raise UsageError(f"{cfg.src} is a folder: give one route file")
    try:
        summary = view_route(src, save=cfg.save)
    except MissingDependency as exc:
        raise UsageError(f"view {exc}") from None
    except ViewError as exc:
        print(f"{PROG} view: {exc}", file=sys.stderr)
        return 1
    if cfg.save:
        print(f"wrote {cfg.save} ({summary['frames']} frames, {len(summary['entities'])} "
              "entities)")
    return 0


def run(cfg: DataConfig) -> int:
    """Run the verb's handler; returns its exit code."""
    handler = VERBS.get(cfg.verb)
    if handler is None:
        raise UsageError(f"unknown verb {cfg.verb!r}")
    return handler(cfg)


def main(argv: list[str] | None = None) -> int:
    try:
        ns = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    except UsageError as exc:  # a bad option: one line
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    try:
        return run(config_from_args(ns))
    except UsageError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `parking-data inspect ... | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
