"""Collector throughput: drive-loop ticks/s (headless, with the window), sensor rendering
frames/s (inline, 1 and 2 worker processes) and bytes per frame per codec on rendered images.

    python bench/bench_collector.py [--routes 2] [--image-size 400x300] [--skip-window]

Baselines measured in the same run: the bare physics + expert loop (no recording, no
status) for the drive loop; inline rendering (one process) for the workers; no
compression for the codecs.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import h5py  # noqa: E402

from controls.expert.driver import ExpertDriver  # noqa: E402
from collector.pacing import PacingConfig  # noqa: E402
from collector.dataset.rerender import parse_image_size  # noqa: E402
from collector.render_queue import RenderQueue  # noqa: E402
from collector.dataset.routefile import RouteFile  # noqa: E402
from collector.session import RouteRules, RouteSession  # noqa: E402
from collector.status import Requests, StatusBoard  # noqa: E402
from controls.expert import Expert  # noqa: E402
from scenarios.tasks.presets import get_schedule  # noqa: E402
from scenarios.core.scene import generate_scene  # noqa: E402
from scenarios.core.vehicle import VehicleParams  # noqa: E402
from scenarios.sim.world import ParkingWorld  # noqa: E402


def bare_loop(spec, scene) -> float:
    params = VehicleParams(speed_limit_kmh=spec.speed_limit_kmh)
    with ParkingWorld(scene, params, renderer="tiny") as w:
        w.reset(spec.start_pose)
        ex = Expert(scene, spec.target_slot, spec.start_pose, spec.style, spec.speed_limit_kmh,
                    params)
        ex.plan()
        t0, n = time.perf_counter(), 0
        cmd = None
        while n < 450 and not (ex.done and n % 3 == 0 and n > 30):
            if n % 3 == 0:
                cmd = ex.act(w.state)
            w.step(cmd)
            n += 1
        return n / (time.perf_counter() - t0)


def drive(spec, scene, path: Path, image_size: str, window=None):
    meta = {"route_id": spec.route_id, "preset": spec.preset, "split": spec.split,
            "driver": "auto", "image_size": image_size}
    s = RouteSession(spec, scene, path, ExpertDriver(), rules=RouteRules(),
                     loop=PacingConfig(30.0, paced=False), board=StatusBoard(),
                     requests=Requests(), meta=meta, window=window)
    res = s.run()
    assert res.path is not None, res.reasons
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--routes", type=int, default=2)
    ap.add_argument("--image-size", default="400x300")
    ap.add_argument("--skip-window", action="store_true")
    args = ap.parse_args()
    parse_image_size(args.image_size)
    routes = [r for r in get_schedule("gen2b").train if r.start == "near-left"][:args.routes]
    tmp = Path(tempfile.mkdtemp(prefix="bench-collector-"))
    try:
        spec = routes[0]
        scene = generate_scene(spec.seed, spec.target_slot, spec.weather)
        base = bare_loop(spec, scene)
        res = drive(spec, scene, tmp / "w.h5", args.image_size)
        head = res.loop.ticks_per_s
        print(f"drive loop, bare physics + expert (baseline): {base:9.0f} ticks/s")
        print(f"drive loop, headless (recording, status):     {head:9.0f} ticks/s "
              f"({head / base:.2f}x baseline, {head / 30:.0f}x real time)")
        if not args.skip_window:
            from collector.window import DriverWindow

            with DriverWindow() as win:
                (tmp / "w.h5").unlink()
                res = drive(spec, scene, tmp / "w.h5", args.image_size, window=win)
            wt = res.loop.ticks_per_s
            print(f"drive loop, with the window (dummy SDL):      {wt:9.0f} ticks/s "
                  f"({wt / base:.2f}x baseline, {wt / 30:.1f}x real time)")
        files = []
        for r in routes:
            sc = generate_scene(r.seed, r.target_slot, r.weather)
            p = tmp / f"{r.route_id}.h5"
            drive(r, sc, p, args.image_size)
            files.append(p)
        frames = sum(RouteFile(p).n_frames for p in files)
        rates = {}
        for workers in (0, 1, 2):
            copies = []
            for p in files:
                c = tmp / f"w{workers}-{p.name}"
                shutil.copyfile(p, c)
                copies.append(c)
            q = RenderQueue(workers)
            t0 = time.perf_counter()
            for c in copies:
                q.submit(c)
            q.drain()
            q.close()
            rates[workers] = frames / (time.perf_counter() - t0)
            label = "inline (baseline)" if workers == 0 else f"{workers} worker(s)"
            print(f"render {len(files)} routes, {frames} frames, {label:18s}: "
                  f"{rates[workers]:6.2f} frames/s ({rates[workers] / rates[0]:.2f}x)")
        from bench_codecs import CODECS

        with RouteFile(tmp / f"w2-{files[0].name}") as rf:
            n = min(rf.n_frames, 20)
            data = {f"{cam}/{k}": rf.h5["sensors"][cam][k][:n] for cam in
                    ("front", "left", "right", "rear") for k in ("rgb", "depth", "classes")}
            data["bev"] = rf.bev[:n]
        sizes = {}
        for name, opts in CODECS.items():
            p = tmp / f"codec-{name}.h5"
            t0 = time.perf_counter()
            with h5py.File(p, "w") as h5:
                for k, v in data.items():
                    h5.create_dataset(k, data=v, chunks=(1, *v.shape[1:]), **opts)
            ms = (time.perf_counter() - t0) / n * 1e3
            sizes[name] = p.stat().st_size / n
            print(f"codec {name:6s}: {sizes[name] / 1e3:8.1f} kB/frame "
                  f"({sizes[name] / sizes['none']:.3f}x none), write {ms:5.1f} ms/frame")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
