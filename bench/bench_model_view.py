"""Sensors at the model's view against the full rig: frames/s of ``render_route`` (four
cameras with depth and classes, the BEV, written to the route file), issue 35.

    python bench/bench_model_view.py [--routes 2] [--profile cpu] [--repeat 3]
    python bench/bench_model_view.py --routes 1 --max-frames 8 --repeat 1   # smoke run

Drives ``--routes`` gen2b training routes with the expert (drive_only files), then renders
each one's sensors with :func:`collector.dataset.rerender.render_route` as a render worker
does (one :class:`WorldCache` kept across routes, so the world, its GL context and the
renderer probe are paid once and left out), at the full rig (400 x 300 cameras, the
200 x 200 BEV: the baseline) and at the model view ``--profile`` (the cpu profile: 48 px
cameras drawn at 96 px and reduced, the 50 x 50 BEV), interleaved, ``--repeat`` times, the
best of each kept (on a shared machine the best run is the least disturbed one). Prints the
frames/s of each, their ratio, the target (>= 150 frames/s at the model view), and where a
model-view frame's time goes (ms a frame: cameras, the BEV ground truth, the reduction, the
HDF5 writes; the issue asks that the BEV and the writes cost no more than the cameras).
The load average is printed with the figures: wall times carry whatever else runs.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.dataset import routewriter  # noqa: E402
from collector.dataset.rerender import WorldCache, render_route  # noqa: E402
from collector.pacing import PacingConfig  # noqa: E402
from collector.session import RouteRules, RouteSession  # noqa: E402
from collector.status import Requests, StatusBoard  # noqa: E402
from controls.expert.driver import ExpertDriver  # noqa: E402
from scenarios.render import profiles as profiles_mod  # noqa: E402
from scenarios.render import sensors  # noqa: E402
from scenarios.core.clock import CONTROL_HZ, PHYSICS_HZ  # noqa: E402
from scenarios.tasks.presets import get_schedule  # noqa: E402
from scenarios.render.profiles import FULL, get_profile  # noqa: E402
from scenarios.core.scene import generate_scene  # noqa: E402

TARGET_FPS = 150.0


def drive(spec, path: Path, max_frames: int | None) -> Path:
    """One expert route, drive_only (its sensors are what is timed)."""
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather)
    meta = {"route_id": spec.route_id, "preset": spec.preset, "split": spec.split,
            "driver": "auto", "image_size": "400x300"}
    rules = RouteRules() if max_frames is None else RouteRules(
        time_limit_s=(max_frames - 1) / CONTROL_HZ, max_attempts=1, keep_failed=True)
    res = RouteSession(spec, scene, path, ExpertDriver(), rules=rules,
                       loop=PacingConfig(PHYSICS_HZ, paced=False), board=StatusBoard(),
                       requests=Requests(), meta=meta).run()
    if res.path is None:
        sys.exit(f"{spec.route_id}: the expert did not keep the route ({res.end.value})")
    return res.path


class PartTimer:
    """Wall time of the parts of render_route, by wrapping the functions it calls."""

    def __init__(self) -> None:
        self.total = defaultdict(float)
        self._undo = []

    def wrap(self, owner, name: str, part: str) -> None:
        real = getattr(owner, name)

        def timed(*a, **kw):
            t = time.perf_counter()
            try:
                return real(*a, **kw)
            finally:
                self.total[part] += time.perf_counter() - t
        setattr(owner, name, timed)
        self._undo.append((owner, name, real))

    def __enter__(self):
        self.wrap(sensors.CameraRig, "render", "cameras")
        self.wrap(sensors, "bev_ground_truth", "BEV ground truth")
        self.wrap(profiles_mod.SensorProfile, "reduce", "reduce")
        self.wrap(routewriter.SensorWriter, "write_frames", "HDF5 writes")
        return self

    def __exit__(self, *exc) -> None:
        for owner, name, real in reversed(self._undo):
            setattr(owner, name, real)


def render_all(files, tmp: Path, profile, cache) -> tuple[float, int]:
    """(seconds, frames) of rendering every file's sensors at ``profile`` (fresh copies)."""
    copies = []
    for p in files:
        c = tmp / f"r-{p.name}"
        shutil.copyfile(p, c)
        copies.append(c)
    t0, frames = time.perf_counter(), 0
    for c in copies:
        frames += render_route(c, profile=profile, world_cache=cache).frames
    dt = time.perf_counter() - t0
    for c in copies:
        c.unlink()
    return dt, frames


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--routes", type=int, default=2)
    ap.add_argument("--profile", default="cpu", help="the model view (default: cpu)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-frames", type=int, default=None,
                    help="cut each route to this many frames (a smoke run)")
    args = ap.parse_args(argv)
    view = get_profile(args.profile)
    specs = [r for r in get_schedule("gen2b").train if r.start == "near-left"][:args.routes]
    tmp = Path(tempfile.mkdtemp(prefix="bench-model-view-"))
    cache = WorldCache()
    try:
        files = [drive(s, tmp / f"{s.route_id}.h5", args.max_frames) for s in specs]
        for p in (FULL, view):  # warm: each scene's world, GL context, programs, targets
            render_all(files[:1], tmp, p, cache)
        best = {FULL.name: 0.0, view.name: 0.0}
        frames = 0
        for _ in range(args.repeat):
            for p in (FULL, view):
                dt, frames = render_all(files, tmp, p, cache)
                best[p.name] = max(best[p.name], frames / dt)
        with PartTimer() as parts:
            dt, n = render_all(files, tmp, view, cache)
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        full, mv = best[FULL.name], best[view.name]
        print(f"{len(files)} route(s), {frames} frames, best of {args.repeat}, "
              f"load average {load:.1f} on {os.cpu_count()} CPUs")
        print(f"full rig  {FULL.describe()}: {full:7.1f} frames/s (baseline)")
        print(f"model view {view.describe()}: {mv:7.1f} frames/s "
              f"({mv / full:.1f}x the full rig; target >= {TARGET_FPS:.0f})")
        ms = {k: v / n * 1e3 for k, v in parts.total.items()}
        rest = dt / n * 1e3 - sum(ms.values())
        print(f"model view, ms a frame (one more pass, timed by part, "
              f"{n / dt:.1f} frames/s):")
        for k in ("cameras", "BEV ground truth", "reduce", "HDF5 writes"):
            print(f"  {k:18s} {ms.get(k, 0.0):6.2f}")
        print(f"  {'the rest':18s} {rest:6.2f}  (file copy and publish, poses, agents)")
        bev_w = ms.get("BEV ground truth", 0.0) + ms.get("HDF5 writes", 0.0)
        print(f"BEV + writes / cameras: {bev_w / max(ms.get('cameras', 1e-9), 1e-9):.2f} "
              "(target <= 1)")
    finally:
        cache.close()
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
