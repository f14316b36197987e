"""The cost of the route file's content checksum (``content_sha256``) against no checksum,
both measured in this run: writing a route with it (``checksum.seal`` at finalize, as
RouteWriter does) against the same write with the seal left out (a route as written
before checksums), and reading a route with the check (``checksum.check_digest``, what
``parking-data verify``, the training cache and ``render`` add) against the read of every
sensor chunk alone (what verify did before).

    python bench/bench_checksum.py [--frames 60] [--size 400x300] [--repeat 3]

Writes synthetic complete routes (tests/synthroutes.py's frames, lzf as the writers use)
and prints the best of ``--repeat`` runs in ms per route and per frame, and the ratios.
Not run in CI.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import h5py

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from collector.dataset import routefile  # noqa: E402
from collector.dataset import checksum as checksum_mod  # noqa: E402
from synthroutes import make_route  # noqa: E402

SENSORS = [f"sensors/{c}/{f}" for c in ("front", "left", "right", "rear")
           for f in ("rgb", "depth", "classes")] + ["sensors/bev"]


def _write(path: Path, n: int, h: int, w: int, checksum: bool) -> float:
    path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    if checksum:
        make_route(path, n_frames=n, h=h, w=w)
    else:  # the baseline: the seal left out, as before checksums (flushed all the same)
        with mock.patch.object(routefile, "seal", lambda h5: h5.flush()):
            make_route(path, n_frames=n, h=h, w=w)
    return time.perf_counter() - t0


def _read(path: Path, checksum: bool) -> float:
    t0 = time.perf_counter()
    with h5py.File(path, "r") as h5:
        for name in SENSORS:  # every sensor chunk decompressed: verify's read
            h5[name][()]
        if checksum:
            assert checksum_mod.check_digest(h5) is None
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="400x300")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.split("x"))
    n = a.frames
    best = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "route.h5"
        for _ in range(a.repeat):  # interleaved, so that load on the machine hits both
            for ck in (False, True):
                best[("write", ck)] = min(best.get(("write", ck), 1e9),
                                          _write(path, n, h, w, ck))
            for ck in (False, True):
                best[("read", ck)] = min(best.get(("read", ck), 1e9), _read(path, ck))
        size = path.stat().st_size
    print(f"route: {n} frames at {w}x{h}, {size / 1e6:.1f} MB; best of {a.repeat}")
    for (what, ck), s in sorted(best.items()):
        label = f"{what} {'with the checksum' if ck else 'without (baseline)'}"
        print(f"{label:32s} {s * 1e3:9.1f} ms  {s * 1e3 / n:7.2f} ms/frame")
    for what in ("write", "read"):
        print(f"{what}: with / without = {best[(what, True)] / best[(what, False)]:.2f}x")


if __name__ == "__main__":
    main()
