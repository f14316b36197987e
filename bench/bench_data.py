"""Throughput of parking-data import-carla and verify, in frames/s, at the paper's 400 x 300.

    python bench/bench_data.py [--frames 20] [--tasks 2]

Writes a sample in the original CARLA layout (tests/carla_sample.py: 4 cameras RGB and
depth PNG, measurement JSON, top-down raster), then times

- baseline: decoding those files only (PIL + json, what any importer must do);
- import-carla: decode + convert + write the HDF5 route (lzf);
- baseline: reading every dataset of the route files back with plain h5py;
- verify (full): schema, frames, grid, chunk presence, every sensor value;
- verify --quick: schema, frames, grid, chunk presence (no sensor values read);

and prints each against its baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.dataset.carla import find_tasks, import_carla  # noqa: E402
from collector.dataset.routefile import list_routes  # noqa: E402
from collector.dataset.verify import verify_dataset  # noqa: E402
from tests.carla_sample import CAMS, write_task  # noqa: E402


def decode_only(src: Path) -> int:
    n = 0
    for t in find_tasks(src):
        for m in sorted((t.path / "measurements").glob("*.json")):
            json.loads(m.read_text())
            k = m.stem
            for c in CAMS:
                np.asarray(Image.open(t.path / f"rgb_{c}" / f"{k}.png").convert("RGB"))
                np.asarray(Image.open(t.path / f"depth_{c}" / f"{k}.png").convert("RGB"))
            np.asarray(Image.open(t.path / "topdown" / f"encoded_{k}.png").convert("L"))
            n += 1
    return n


def read_all(root: Path) -> int:
    n = 0
    for p in list_routes(root):
        with h5py.File(p, "r") as h5:
            def read(_, obj):
                if isinstance(obj, h5py.Dataset):
                    obj[()]
            h5.visititems(read)  # visititems stops at the first non-None return
            n += int(h5.attrs["n_frames"])
    return n


def timed(fn, *a):
    t = time.perf_counter()
    out = fn(*a)
    return out, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--tasks", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "carla", Path(tmp) / "routes"
        for i in range(args.tasks):
            write_task(src / "Town04_Opt" / "01_01_00_00_00" / f"task{i}", args.frames, i,
                       h=300, w=400)
        n, t_dec = timed(decode_only, src)
        res, t_imp = timed(import_carla, src, dst)
        assert not res.failed, res.failed
        _, t_read = timed(read_all, dst)
        rep, t_ver = timed(verify_dataset, dst)
        assert rep.ok
        _, t_quick = timed(verify_dataset, dst, True)
    rows = [("decode PNG + JSON only (baseline)", t_dec, None),
            ("import-carla", t_imp, t_dec),
            ("h5py read of every dataset (baseline)", t_read, None),
            ("verify", t_ver, t_read),
            ("verify --quick", t_quick, t_read)]
    print(f"{n} frames of 4 x 400x300 cameras ({args.tasks} tasks)")
    for name, t, base in rows:
        ratio = f"  x{t / base:.2f} of its baseline's time" if base else ""
        print(f"{name:40s} {n / t:8.1f} frames/s{ratio}")


if __name__ == "__main__":
    main()
