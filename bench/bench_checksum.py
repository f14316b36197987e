"""The cost of the route file's content checksum (``content_sha256``): what finalising a
route costs with it (``routefile.seal``), what ``parking-data verify`` adds to check it
(``routefile.check_digest``), against the read of every sensor chunk that verify already
does (today's cost).

    python bench/bench_checksum.py [--frames 60] [--size 400x300]

Writes one synthetic complete route (tests/synthroutes.py's frames, lzf as the writers
use) and prints ms per route and per frame for: writing it (with the checksum, as
RouteWriter does now), computing the checksum alone, and decompressing every sensor
chunk (verify's value read). Not run in CI.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from collector.dataset.routefile import content_digest  # noqa: E402
from synthroutes import make_route  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="400x300")
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "route.h5"
        t0 = time.perf_counter()
        make_route(path, n_frames=a.frames, h=h, w=w)
        write_s = time.perf_counter() - t0
        with h5py.File(path, "r") as h5:
            t0 = time.perf_counter()
            content_digest(h5)
            digest_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            for name in ("front", "left", "right", "rear"):
                for f in ("rgb", "depth", "classes"):
                    h5["sensors"][name][f][()]
            h5["sensors/bev"][()]
            read_s = time.perf_counter() - t0
        size = path.stat().st_size
    n = a.frames
    print(f"route: {n} frames at {w}x{h}, {size / 1e6:.1f} MB")
    for what, s in (("write (synthetic frames, with the checksum)", write_s),
                    ("checksum alone (seal / verify)", digest_s),
                    ("decompress every sensor chunk (verify today)", read_s)):
        print(f"{what:48s} {s * 1e3:9.1f} ms  {s * 1e3 / n:7.2f} ms/frame")
    print(f"checksum / write: {digest_s / write_s:.1%}; checksum / verify's read: "
          f"{digest_s / read_s:.1%}")


if __name__ == "__main__":
    main()
