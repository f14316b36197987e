"""Compression of the per-frame sensor chunks: bytes per frame and write / read ms per frame.

    python bench/bench_codecs.py [--frames 20]

Writes the same frames (4 cameras 300x400: RGB, float16 depth, class ids; a 200x200 BEV)
with no compression (the baseline), gzip 1, gzip 4 and lzf, chunked one frame per chunk
exactly as collector.dataset.routefile does, and prints ratios against the baseline. The images are
synthetic (smooth gradients + edges + sensor noise); re-run on rendered frames for the
final choice.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

H, W = 300, 400
CODECS = {"none": {}, "gzip1": {"compression": "gzip", "compression_opts": 1},
          "gzip4": {"compression": "gzip", "compression_opts": 4}, "lzf": {"compression": "lzf"}}


def frame(rng: np.random.Generator, i: int):
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    rgb = np.empty((4, H, W, 3), np.float32)
    for c in range(4):
        for ch in range(3):
            rgb[c, ..., ch] = 110 + 70 * np.sin(xx / (40 + 7 * ch) + yy / 55 + i * 0.1 + c)
        for _ in range(6):  # boxes with hard edges: cars, lines
            y0, x0 = rng.integers(0, H - 60), rng.integers(0, W - 80)
            rgb[c, y0:y0 + rng.integers(10, 60), x0:x0 + rng.integers(10, 80)] = \
                rng.uniform(0, 255, 3)
    rgb += rng.normal(0, 4, rgb.shape)
    rgb = np.clip(rgb, 0, 255).astype(np.uint8)
    ground = 1.5 / np.maximum((yy - H / 2) / (H / 2) * math.tan(math.radians(50)), 0.015)
    depth = np.broadcast_to(np.minimum(ground, 100.0), (4, H, W)).astype(np.float16).copy()
    classes = (depth < 8).astype(np.uint8) + (rgb[..., 0] > 200)
    bev = np.zeros((200, 200), np.uint8)
    bev[60:110, 30:50] = 1
    bev[90:145, 120:151] = 2
    return rgb, depth, classes, bev


def run(codec: dict, frames: list, path: Path) -> tuple[float, float, float]:
    t0 = time.perf_counter()
    with h5py.File(path, "w") as h5:
        n = len(frames)
        ds = []
        for c in range(4):
            ds.append((h5.create_dataset(f"{c}/rgb", (n, H, W, 3), "u1", chunks=(1, H, W, 3),
                                         **codec),
                       h5.create_dataset(f"{c}/depth", (n, H, W), "f2", chunks=(1, H, W),
                                         **codec),
                       h5.create_dataset(f"{c}/classes", (n, H, W), "u1", chunks=(1, H, W),
                                         **codec)))
        bev = h5.create_dataset("bev", (n, 200, 200), "u1", chunks=(1, 200, 200), **codec)
        for i, (rgb, depth, classes, b) in enumerate(frames):
            for c in range(4):
                ds[c][0][i], ds[c][1][i], ds[c][2][i] = rgb[c], depth[c], classes[c]
            bev[i] = b
    write_ms = (time.perf_counter() - t0) * 1000 / len(frames)
    size = path.stat().st_size / len(frames)
    t0 = time.perf_counter()
    with h5py.File(path, "r") as h5:
        for i in range(len(frames)):
            for c in range(4):
                h5[f"{c}/rgb"][i], h5[f"{c}/depth"][i]
            h5["bev"][i]
    read_ms = (time.perf_counter() - t0) * 1000 / len(frames)
    return size, write_ms, read_ms


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    frames = [frame(rng, i) for i in range(args.frames)]
    raw = sum(a.nbytes for a in frames[0])
    print(f"{args.frames} frames, raw {raw / 1e6:.2f} MB/frame")
    with tempfile.TemporaryDirectory() as d:
        base = None
        print(f"{'codec':7s} {'KB/frame':>9s} {'size x':>7s} {'write ms':>9s} {'read ms':>8s}")
        for name, codec in CODECS.items():
            size, wms, rms = run(codec, frames, Path(d) / f"{name}.h5")
            base = base or size
            print(f"{name:7s} {size / 1e3:9.1f} {size / base:7.3f} {wms:9.2f} {rms:8.2f}")


if __name__ == "__main__":
    main()
