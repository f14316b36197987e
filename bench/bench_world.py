"""World benchmarks: state-only ticks per second, and four-camera frames per second.

    python bench/bench_world.py [--ticks 20000] [--frames 30]

State ticks: vehicle model + pose sync + pybullet collision query, the drive loop's
per-tick cost; baseline = the pure vehicle model alone (no pybullet), same run.
Camera frames: all four cameras (RGB + depth + classes) on the EGL path against
TinyRenderer in the same run (the baseline), on a full scene while driving the aisle.
Targets (2-core machine): >= 2000 state ticks/s; >= 10 four-camera frames/s on EGL.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

from scenarios import lot  # noqa: E402
from scenarios.scene import generate_scene  # noqa: E402
from scenarios.sensors import CameraRig  # noqa: E402
from scenarios.vehicle import VehicleParams, VehicleState, step  # noqa: E402
from scenarios.world import ParkingWorld  # noqa: E402

SPEC = generate_scene(3, "3-9", 0)  # 58 parked cars: a crowded lot


def state_ticks(n: int) -> tuple[float, float]:
    p = VehicleParams(speed_limit_kmh=7.5)
    s = VehicleState(x=lot.AISLE_X, y=236.0, yaw=-1.5708)
    t = time.perf_counter()
    for i in range(n):
        s = step(p, s, 0.3, 0.0, 0.05 if (i // 300) % 2 else -0.05, False)
        if s.y < 182:
            s = VehicleState(x=lot.AISLE_X, y=236.0, yaw=-1.5708)
    pure = n / (time.perf_counter() - t)
    with ParkingWorld(SPEC, VehicleParams(speed_limit_kmh=7.5)) as w:
        start = lot.Pose2D(lot.AISLE_X, 236.0, -1.5708)
        w.reset(start)
        t = time.perf_counter()
        for i in range(n):
            r = w.step(throttle=0.3, steer=0.05 if (i // 300) % 2 else -0.05)
            if w.state.y < 182 or r.collided:
                w.reset(start)
        world = n / (time.perf_counter() - t)
    return pure, world


def camera_fps(renderer: str, frames: int) -> tuple[float, bool]:
    with ParkingWorld(SPEC, renderer=renderer) as w:
        rig = CameraRig(w)
        w.reset(lot.Pose2D(lot.AISLE_X, 236.0, -1.5708))
        rig.render()  # warm-up
        t = time.perf_counter()
        for i in range(frames):
            w.set_state(VehicleState(x=lot.AISLE_X, y=236.0 - 0.5 * i, yaw=-1.5708))
            rig.render()
        return frames / (time.perf_counter() - t), w.use_egl


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--frames", type=int, default=30)
    a = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}")
    pure, world = state_ticks(a.ticks)
    print(f"state ticks/s: world {world:,.0f} (target >= 2000) | pure vehicle model {pure:,.0f}"
          f" | ratio world/pure {world / pure:.2f}")
    tiny, _ = camera_fps("tiny", a.frames)
    egl, used_egl = camera_fps("auto", a.frames)
    label = "EGL" if used_egl else "auto (no EGL: TinyRenderer)"
    print(f"4-camera frames/s: {label} {egl:.1f} (target >= 10) | TinyRenderer {tiny:.1f} | "
          f"ratio {egl / tiny:.2f}")


if __name__ == "__main__":
    main()
