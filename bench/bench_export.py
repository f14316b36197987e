"""Throughput of ``parking-data export-lerobot`` in frames/s, against a baseline measured in
the same run.

    python bench/bench_export.py DATASET [--limit N] [--workers N] [--repeat 1]

- baseline: reading the same routes' four camera streams (and the frames) from the route
  files alone, block by block as the export reads them: what any export must pay;
- the export: ``export_lerobot`` of the same routes into a temporary folder (H.264 of the
  four cameras, the parquet files, the stats, ``meta/``), with ``--workers`` processes.

Prints both, the export's share of the baseline's speed, and the projected time for
gen2b's 352 routes at this export's frames per route (the issue's target: <= 10 min on
this project's 2-core machine). With ``--repeat`` the best run of each is kept.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.dataset import lerobot as lr  # noqa: E402
from collector.dataset import lerobot_format  # noqa: E402
from collector.dataset.routefile import CAMERA_NAMES, RouteFile  # noqa: E402

GEN2B_ROUTES = 352


def read_only(base: Path, plan: list[dict]) -> int:
    """Read every frame's four cameras as the export does; returns the frames read."""
    n_total = 0
    for e in plan:
        with RouteFile(base / e["path"]) as rf:
            rf.load_frames()
            n = rf.n_frames
            for lo in range(0, n, lerobot_format.READ_BLOCK):
                for cam in CAMERA_NAMES:
                    rf.camera(cam).rgb[lo:min(n, lo + lerobot_format.READ_BLOCK)]
            n_total += n
    return n_total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--limit", type=int, default=None, help="routes (default: all)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args(argv)
    lerobot_format.require("pyarrow", "av")
    src = Path(a.dataset)
    opts = lerobot_format.ExportOptions(limit=a.limit, workers=a.workers)
    plan, skipped = lr.plan_export(src, opts)
    if not plan:
        print(f"{src}: no route to export ({len(skipped)} skipped)", file=sys.stderr)
        return 1
    base = src.parent if src.is_file() else src
    h, w = plan[0]["image_hw"]
    frames = sum(e["n_frames"] for e in plan)
    print(f"{len(plan)} route(s), {frames} frames, cameras {w}x{h}, workers {a.workers}")
    best_read = best_export = float("inf")
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        read_only(base, plan)
        best_read = min(best_read, time.perf_counter() - t0)
        with tempfile.TemporaryDirectory(prefix="bench_export_") as tmp:
            t0 = time.perf_counter()
            res = lr.export_lerobot(src, Path(tmp) / "out", opts)
            best_export = min(best_export, time.perf_counter() - t0)
            if not res.complete:
                print(f"export incomplete: {res.failed}", file=sys.stderr)
                return 1
    r_fps, e_fps = frames / best_read, frames / best_export
    print(f"baseline: read the routes' cameras only  {best_read:7.2f} s  {r_fps:8.1f} frames/s")
    print(f"export-lerobot                           {best_export:7.2f} s  {e_fps:8.1f} frames/s"
          f"  ({e_fps / r_fps:.2f} x the baseline's speed)")
    per_route = frames / len(plan)
    print(f"gen2b ({GEN2B_ROUTES} routes of {per_route:.0f} frames at this size): "
          f"{GEN2B_ROUTES * per_route / e_fps / 60:.1f} min projected")
    return 0


if __name__ == "__main__":
    sys.exit(main())
