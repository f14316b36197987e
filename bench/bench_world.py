"""World benchmarks: state-only ticks per second, and four-camera frames per second.

    python bench/bench_world.py [--ticks 20000] [--frames 30]

State ticks: vehicle model + pose sync + pybullet collision query, the drive loop's
per-tick cost; baseline = the pure vehicle model alone (no pybullet), same run.
Camera frames: all four cameras (RGB + depth + classes) on a full scene while driving the
aisle, at 400 x 300 and at the model's 112 x 112: the moderngl renderer (scenarios/render/gl/,
with and without sun shadow maps) beside pybullet's EGL and TinyRenderer paths in the same run
(the baselines; ratios printed). Driver's chase view (480 x 360 RGB): GL against pybullet EGL.
Targets (2-core machine): >= 2000 state ticks/s; four cameras >= 50 frames/s at 400 x 300 and
>= 100 frames/s at 112 x 112 on GL; the chase view >= 30 frames/s.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

from dataclasses import replace  # noqa: E402

from scenarios.core import lot  # noqa: E402
from scenarios.render.cameras import CAMERAS  # noqa: E402
from scenarios.core.scene import generate_scene  # noqa: E402
from scenarios.render.sensors import CameraRig  # noqa: E402
from scenarios.core.vehicle import VehicleParams, VehicleState, step  # noqa: E402
from scenarios.sim.world import ParkingWorld  # noqa: E402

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


def camera_fps(world: ParkingWorld, renderer: str, frames: int, size=(400, 300),
               sun_shadows: bool = True) -> float:
    cams = tuple(replace(c, width=size[0], height=size[1]) for c in CAMERAS)
    rig = CameraRig(world, cams, renderer=renderer, sun_shadows=sun_shadows)
    world.reset(lot.Pose2D(lot.AISLE_X, 236.0, -1.5708))
    rig.render()  # warm-up
    t = time.perf_counter()
    for i in range(frames):
        world.set_state(VehicleState(x=lot.AISLE_X, y=236.0 - 0.5 * (i % 90), yaw=-1.5708))
        rig.render()
    return frames / (time.perf_counter() - t)


def chase_fps(world: ParkingWorld, renderer: str, frames: int) -> float:
    from collector.window import CHASE_CAMERA
    from scenarios.render.choice import driver_view_rgb

    def draw(world, cam):
        return driver_view_rgb(world, cam, renderer="gl" if renderer == "gl" else "pybullet",
                               shadows=True)
    world.reset(lot.Pose2D(lot.AISLE_X, 236.0, -1.5708))
    draw(world, CHASE_CAMERA)
    t = time.perf_counter()
    for i in range(frames):
        world.set_state(VehicleState(x=lot.AISLE_X, y=236.0 - 0.5 * (i % 90), yaw=-1.5708))
        draw(world, CHASE_CAMERA)
    return frames / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--frames", type=int, default=20, help="frames per pybullet measurement")
    ap.add_argument("--gl-frames", type=int, default=60, help="frames per GL measurement")
    a = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}")
    pure, world = state_ticks(a.ticks)
    print(f"state ticks/s: world {world:,.0f} (target >= 2000) | pure vehicle model {pure:,.0f}"
          f" | ratio world/pure {world / pure:.2f}")
    from scenarios.render import gl

    with ParkingWorld(SPEC, renderer="auto") as w:
        have_gl = gl.gl_available()
        pb = "egl" if w.use_egl else "tiny"
        for size, target in (((400, 300), 50), ((112, 112), 100)):
            tiny = camera_fps(w, "tiny", max(3, a.frames // 4), size)
            egl = camera_fps(w, "egl", a.frames, size) if w.use_egl else float("nan")
            line = f"4 cameras RGB+depth+classes {size[0]}x{size[1]} frames/s:"
            if have_gl:
                gl = camera_fps(w, "gl", a.gl_frames, size)
                flat = camera_fps(w, "gl", a.gl_frames, size, sun_shadows=False)
                line += (f" GL {gl:.1f} (target >= {target}) | GL without sun shadows "
                         f"{flat:.1f} |")
            line += f" pybullet EGL {egl:.1f} | TinyRenderer {tiny:.1f}"
            if have_gl:
                line += f" | ratio GL/EGL {gl / egl:.2f}, GL/Tiny {gl / tiny:.2f}"
            print(line)
        if have_gl:
            gl = chase_fps(w, "gl", a.gl_frames)
            old = chase_fps(w, pb, a.frames)
            print(f"driver chase view 480x360 RGB frames/s: GL {gl:.1f} (target >= 30) | "
                  f"pybullet {pb} {old:.1f} | ratio {gl / old:.2f}")
        else:
            print(f"no GL context ({gl.gl_error()}): GL rows skipped")


if __name__ == "__main__":
    main()
