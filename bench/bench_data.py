"""Throughput of parking-data import-carla, export-carla and verify, in frames/s, at the
paper's 400 x 300.

    python bench/bench_data.py [--frames 20] [--tasks 2] [--workers 2] [--repeat 3] [--smooth]

Writes a sample as the original CARLA generator writes it (tests/carla_sample.py: 4 cameras
RGBA PNG and depth-code PNG, measurement JSON, 500 x 500 top-down), then times

- baseline: decoding those files only (json + PNG), with PIL and with OpenCV;
- import-carla before: the same importer decoding with PIL, 1 process (the old decoder);
- import-carla after: OpenCV, 1 process, and OpenCV with ``--workers``;
- baseline: encoding the exported PNGs only, with PIL and with OpenCV; export-carla;
- baseline: reading every dataset of the route files back with plain h5py;
- verify (full) and verify --quick;

and prints each against its baseline measured in the same run. The decode baselines and
the three imports are run ``--repeat`` times, interleaved, and the best time of each kept
(on a machine shared with other jobs the best run is the least disturbed one).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import h5py
import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.dataset import carla as carla_io  # noqa: E402
from collector.dataset.carla import export_carla, find_tasks, import_carla  # noqa: E402
from collector.dataset.routefile import CAMERA_NAMES, RouteFile, list_routes  # noqa: E402
from collector.dataset.verify import verify_dataset  # noqa: E402
from tests.carla_sample import CAMS, write_task  # noqa: E402


def _frames(src: Path):
    for t in find_tasks(src):
        for m in sorted((t.path / "measurements").glob("*.json")):
            yield t.path, m


def decode_pil(src: Path) -> int:
    n = 0
    for task, m in _frames(src):
        json.loads(m.read_text())
        k = m.stem
        for c in CAMS:
            np.asarray(Image.open(task / f"rgb_{c}" / f"{k}.png").convert("RGB"))
            np.asarray(Image.open(task / f"depth_{c}" / f"{k}.png").convert("RGB"))
        np.asarray(Image.open(task / "topdown" / f"encoded_{k}.png").convert("L"))
        n += 1
    return n


def decode_cv2(src: Path) -> int:
    n = 0
    for task, m in _frames(src):
        json.loads(m.read_text())
        k = m.stem
        for c in CAMS:
            cv2.imread(str(task / f"rgb_{c}" / f"{k}.png"), cv2.IMREAD_COLOR)
            cv2.imread(str(task / f"depth_{c}" / f"{k}.png"), cv2.IMREAD_COLOR)
        cv2.imread(str(task / "topdown" / f"encoded_{k}.png"), cv2.IMREAD_COLOR)
        n += 1
    return n


def _pil_bgr(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.ascontiguousarray(np.asarray(im.convert("RGB"))[..., ::-1])


def import_pil(src: Path, dst: Path):
    """The importer as it was: PIL as its PNG decoder, decoding inline, one process."""
    orig = carla_io._read_bgr
    carla_io._read_bgr = _pil_bgr
    try:
        n = 0
        for t in find_tasks(src):
            out = dst / t.map_name / t.date / f"task{t.task}.h5"
            carla_io.import_task(t, out, decode_ahead=0)
            with RouteFile(out) as rf:
                n += rf.n_frames
        return carla_io.ConvertResult([], [], n)
    finally:
        carla_io._read_bgr = orig


def _export_images(root: Path):
    for p in list_routes(root):
        with RouteFile(p) as rf:
            for i in range(rf.n_frames):
                yield [rf.camera(c).rgb[i] for c in CAMERA_NAMES], \
                    [carla_io.encode_depth(rf.camera(c).depth[i].astype(np.float32))
                     for c in CAMERA_NAMES]


def encode(root: Path, out: Path, use_cv2: bool) -> int:
    """Encode-only baseline of export: the 8 camera PNGs of every frame (RGBA)."""
    out.mkdir(exist_ok=True)
    n = 0
    imgs = list(_export_images(root))  # decoded up front: only the encoding is timed
    t0 = time.perf_counter()
    for rgbs, depths in imgs:
        for j, a in enumerate(rgbs + depths):
            rgba = np.dstack([a, np.full(a.shape[:2], 255, np.uint8)])
            if use_cv2:
                cv2.imwrite(str(out / f"{j}.png"), cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA),
                            [cv2.IMWRITE_PNG_COMPRESSION, 1])
            else:
                Image.fromarray(rgba, "RGBA").save(out / f"{j}.png", compress_level=1)
        n += 1
    return n, time.perf_counter() - t0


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


def _cpu() -> float:
    """CPU seconds of this process (all threads) and its finished children."""
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                   resource.getrusage(resource.RUSAGE_CHILDREN)))


CPU: dict[str, float] = {}  # best-run CPU seconds of the repeated rows


def timed(fn, *a, **kw):
    t, c = time.perf_counter(), _cpu()
    out = fn(*a, **kw)
    timed.cpu = _cpu() - c
    return out, time.perf_counter() - t


def _spin(n: int) -> int:
    s = 0
    for i in range(n):
        s += i
    return s


def headroom(workers: int, n: int = 3_000_000) -> float:
    """How much faster ``workers`` processes finish ``workers`` pure-CPU jobs than one
    process does them in turn, right now: the parallel speed-up the machine has to give."""
    import multiprocessing as mp

    t0 = time.perf_counter()
    for _ in range(workers):
        _spin(n)
    t1 = time.perf_counter()
    with mp.get_context("spawn").Pool(workers) as pool:
        pool.map(_spin, [10] * workers)  # start-up, not timed
        t2 = time.perf_counter()
        pool.map(_spin, [n] * workers)
        t3 = time.perf_counter()
    return (t1 - t0) / (t3 - t2)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--tasks", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3, help="best of N for decode and import")
    ap.add_argument("--smooth", action="store_true", help="camera-like images, not noise")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "carla"
        for i in range(args.tasks):
            write_task(src / "Town04_Opt" / "01_01_00_00_00" / f"task{i}", args.frames, i,
                       h=300, w=400, smooth=args.smooth)
        dst = Path(tmp) / "routes"
        best = {k: float("inf") for k in ("dpil", "dcv", "ipil", "icv", "iw")}
        for r in range(args.repeat):
            for key, fn in (("dpil", decode_pil), ("dcv", decode_cv2)):
                n, t = timed(fn, src)
                if t < best[key]:
                    best[key], CPU[key] = t, timed.cpu
            for key, fn, kw in (("ipil", import_pil, {}), ("icv", import_carla, {"workers": 1}),
                                ("iw", import_carla, {"workers": args.workers})):
                out = dst if (key == "iw" and r == 0) else Path(tmp) / f"{key}{r}"
                res, t = timed(fn, src, out, **kw)
                assert not res.failed, res.failed
                if t < best[key]:
                    best[key], CPU[key] = t, timed.cpu
        head = headroom(args.workers)
        t_dpil, t_dcv, t_ipil, t_icv, t_iw = (best[k] for k in ("dpil", "dcv", "ipil", "icv",
                                                                "iw"))
        (_, t_epil) = encode(dst, Path(tmp) / "enc_pil", False)
        (_, t_ecv) = encode(dst, Path(tmp) / "enc_cv2", True)
        res, t_exp = timed(export_carla, dst, Path(tmp) / "exported")
        assert not res.failed, res.failed
        _, t_read = timed(read_all, dst)
        rep, t_ver = timed(verify_dataset, dst)
        assert rep.ok
        _, t_quick = timed(verify_dataset, dst, True)
    rows = [("decode JSON + PNG, PIL (baseline)", t_dpil, None, "dpil"),
            ("decode JSON + PNG, OpenCV", t_dcv, t_dpil, "dcv"),
            ("import-carla, PIL, 1 worker (before)", t_ipil, t_dpil, "ipil"),
            ("import-carla, OpenCV + decode thread, 1 worker", t_icv, t_dpil, "icv"),
            (f"import-carla, OpenCV, {args.workers} workers (after)", t_iw, t_dpil, "iw"),
            ("encode 8 camera PNGs, PIL (baseline)", t_epil, None),
            ("encode 8 camera PNGs, OpenCV", t_ecv, t_epil),
            ("export-carla (OpenCV)", t_exp, t_epil),
            ("h5py read of every dataset (baseline)", t_read, None),
            ("verify", t_ver, t_read),
            ("verify --quick", t_quick, t_read)]
    kind = "smooth" if args.smooth else "noise"
    print(f"{n} frames of 4 x 400x300 cameras ({kind}) + 500x500 top-down, {args.tasks} tasks, "
          f"best of {args.repeat}")
    rows = [r if len(r) == 4 else (*r, None) for r in rows]
    for name, t, base, key in rows:
        ratio = f"  x{t / base:.2f} of its baseline's time" if base else ""
        # (the workers' CPU is not counted: they are children of the fork server)
        cpu = f"  ({n / CPU[key]:.1f} frames per CPU-s)" if key in CPU and key != "iw" else ""
        print(f"{name:46s} {n / t:8.1f} frames/s{ratio}{cpu}")
    print(f"import after / before: x{t_ipil / t_iw:.2f} frames/s "
          f"(1 worker, OpenCV + decode thread: x{t_ipil / t_icv:.2f}); "
          f"{args.workers} workers / 1: x{t_icv / t_iw:.2f}")
    print(f"parallel headroom of this machine now: {args.workers} processes run pure-CPU "
          f"jobs x{head:.2f} as fast as 1 (x{args.workers} on idle cores)")


if __name__ == "__main__":
    main()
