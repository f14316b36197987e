"""Cost of the collector's views: the pygame driver window and the textual dashboard.

    python bench/bench_views.py                       # timings
    python bench/bench_views.py --screenshots docs/img  # also write the docs' screenshots

Window (SDL dummy driver, a real pybullet world): one draw with the driver's view reused
(map + HUD), the same with the static map rebuilt every draw (the baseline the cache
replaces), one driver-view render at the window's reduced size against the recorded
front camera (CameraRig.render_camera: 400 x 300 with depth and classes), and the
average draw when called at 30 Hz with the driver view re-rendered at 10 Hz.
Dashboard (App.run_test, 120 x 40): one refresh from a changed snapshot.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("EGL_PLATFORM", "surfaceless")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.dashboard import CollectorDashboard  # noqa: E402
from collector.status import Requests, RouteStatus, Status, StatusBoard  # noqa: E402
from collector.window import DriverWindow  # noqa: E402
from scenarios.render.choice import driver_view_rgb  # noqa: E402
from scenarios.core import lot  # noqa: E402
from scenarios.render.cameras import CAMERAS  # noqa: E402
from scenarios.core.scene import generate_scene  # noqa: E402
from scenarios.render.sensors import CameraRig  # noqa: E402
from scenarios.core.vehicle import VehicleState  # noqa: E402
from scenarios.sim.world import ParkingWorld, quiet_stdout  # noqa: E402

TARGET = "2-10"


def sample_status(**route) -> Status:
    """A mid-run status with every field filled, for timings and screenshots."""
    counts = {s: ((i * 5) % 7, 6) for i, s in enumerate(lot.TRAIN_SLOTS)}
    counts.update({s: (i % 3, 2) for i, s in enumerate(lot.TEST_SLOTS)})
    r = dict(route_id="train-0041", split="train", seed=4, target_slot=TARGET, weather=0,
             start="middle-left", attempt=2, discarded=1, sim_time_s=6.3, speed_kmh=4.3, gear=1,
             throttle=0.2, brake=0.0, steer=-0.1, goal_distance_m=7.3, goal_angle_deg=-30.0,
             message="Drive past slot 2-10, stop, then reverse in")
    r.update(route)
    log = tuple(f"12:{10 + i:02d}:05  train-{30 + i:04d} parked in 2-{2 + (i % 8) * 2}: "
                f"position error 0.{18 + i} m, {15 + i * 0.7:.1f} s" for i in range(9))
    log += ("12:19:40  train-0040 attempt 1 discarded: collision with car 2-9",)
    return Status(scenario="gen2b", driver="gamepad", total={"train": 248, "val": 104},
                  done={"train": 37, "val": 12}, slot_counts=counts, route=RouteStatus(**r),
                  routes_this_run=12, discarded_attempts=3, render_queue=2, render_fps=11.5,
                  rendered_routes=10, disk_bytes=3_400_000_000, eta_s=9300.0, elapsed_s=1520.0,
                  log=log)


def timed(fn, n: int) -> float:
    """Median ms of n calls after one warm-up."""
    fn()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000


def bench_window(world, n: int, shots: Path | None) -> dict:
    status = sample_status()
    win = DriverWindow(view="chase").open()
    try:
        win.draw(world, status)
        win.view_period = math.inf  # reuse the driver's view: map + HUD only
        out = {"draw_cached_view": timed(lambda: win.draw(world, status), n)}

        def rebuild():
            win._map_cache = None
            win.draw(world, status)

        out["draw_map_rebuilt"] = timed(rebuild, n)
        out["view_render"] = timed(lambda: win._to_surface(driver_view_rgb(world, win.camera),
                                                           win.layout.view[2:]), max(3, n // 4))
        with quiet_stdout():
            rig = CameraRig(world)
        out["front_camera_recorded"] = timed(lambda: rig.render_camera(CAMERAS[0]),
                                             max(3, n // 4))
        # 30 Hz calls with the view re-rendered at 10 Hz: the average a drive loop pays
        win.view_period = 0.1
        st = world.state
        t0 = time.perf_counter()
        ticks = 60
        for i in range(ticks):
            world.set_state(VehicleState(x=st.x, y=st.y - 0.05 * i, yaw=st.yaw))
            win.draw(world, status)
            time.sleep(max(0.0, t0 + (i + 1) / 30 - time.perf_counter()))
        renders0 = win.view_renders
        t0 = time.perf_counter()
        busy = 0.0
        for i in range(ticks):
            world.set_state(VehicleState(x=st.x, y=st.y - 0.05 * (ticks + i), yaw=st.yaw))
            t = time.perf_counter()
            win.draw(world, status)
            busy += time.perf_counter() - t
            time.sleep(max(0.0, t0 + (i + 1) / 30 - time.perf_counter()))
        out["draw_30hz_mean"] = busy / ticks * 1000
        out["view_renders_per_s"] = (win.view_renders - renders0) / (time.perf_counter() - t0)
        world.set_state(st)
        if shots is not None:
            win.view_period = 0.0
            win._view_pose = None
            win.draw(world, status)
            win.screenshot(shots / "window.png")
    finally:
        win.close()
    return out


def bench_view_rate(world, renderer: str, seconds: float = 3.0) -> dict:
    """The driver's view frame rate with the window open, at a 30 Hz drive loop: the
    window's default period for ``renderer`` ("pybullet": 10 Hz cap, "gl": 30 Hz)."""
    status = sample_status()
    win = DriverWindow(view="chase").open()
    try:
        win.view_renderer = renderer
        win.view_period = 1.0 / (30.0 if renderer == "gl" else 10.0)
        one = timed(lambda: driver_view_rgb(world, win.camera, renderer=renderer), 10)
        st = world.state
        ticks = int(seconds * 30)
        r0, t0, busy = win.view_renders, time.perf_counter(), 0.0
        for i in range(ticks):
            world.set_state(VehicleState(x=st.x, y=st.y - 0.02 * i, yaw=st.yaw))
            t = time.perf_counter()
            win.draw(world, status)
            busy += time.perf_counter() - t
            time.sleep(max(0.0, t0 + (i + 1) / 30 - time.perf_counter()))
        rate = (win.view_renders - r0) / (time.perf_counter() - t0)
        world.set_state(st)
    finally:
        win.close()
    return {"one_view_ms": one, "views_per_s": rate, "draw_mean_ms": busy / ticks * 1000}


def bench_dashboard(n: int, shots: Path | None) -> dict:
    board = StatusBoard(sample_status())

    async def go() -> float:
        app = CollectorDashboard(board, Requests(), refresh_s=3600)
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            times = []
            for i in range(n):
                board.update_route(speed_kmh=i * 0.1, sim_time_s=i * 0.2)
                t = time.perf_counter()
                app.refresh_status()
                times.append(time.perf_counter() - t)
            await pilot.pause()
            if shots is not None:
                board.update_route(speed_kmh=4.3, sim_time_s=6.3)
                app.refresh_status()
                await pilot.pause(0.2)
                app.save_screenshot("dashboard.svg", str(shots))
            return statistics.median(times) * 1000

    return {"dashboard_refresh": asyncio.run(go())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=40, help="repetitions per timing")
    ap.add_argument("--screenshots", type=Path, help="write window.png and dashboard.svg here")
    args = ap.parse_args(argv)
    if args.screenshots:
        args.screenshots.mkdir(parents=True, exist_ok=True)
    with quiet_stdout():
        world = ParkingWorld(generate_scene(4, TARGET, 0))
    try:
        world.set_state(VehicleState(x=lot.AISLE_X, y=lot.slot(TARGET).y + 7.0,
                                     yaw=-math.pi / 2, v=1.2))
        w = bench_window(world, args.n, args.screenshots)
        print(f"renderer: {'EGL' if world.use_egl else 'TinyRenderer'}")
        from scenarios.render import gl

        rates = {"pybullet": bench_view_rate(world, "pybullet")}
        if gl.gl_available():
            rates["gl"] = bench_view_rate(world, "gl")
        for name, r in rates.items():
            print(f"driver view, {name:8s} renderer: one view {r['one_view_ms']:6.2f} ms, "
                  f"{r['views_per_s']:5.1f} views/s with the window at a 30 Hz loop "
                  f"(draw mean {r['draw_mean_ms']:.1f} ms)")
        if "gl" in rates:
            print(f"driver view frame rate, GL / pybullet: "
                  f"x{rates['gl']['views_per_s'] / rates['pybullet']['views_per_s']:.2f}")
    finally:
        world.close()
    d = bench_dashboard(args.n, args.screenshots)
    print(f"window draw, driver view reused (map cached): {w['draw_cached_view']:6.2f} ms")
    print(f"window draw, static map rebuilt every draw:   {w['draw_map_rebuilt']:6.2f} ms  "
          f"(cache saves x{w['draw_map_rebuilt'] / w['draw_cached_view']:.1f})")
    print(f"driver view render, chase 480x360 + scale:    {w['view_render']:6.2f} ms")
    print(f"recorded front camera (400x300, depth+class): {w['front_camera_recorded']:6.2f} ms  "
          f"(driver view x{w['front_camera_recorded'] / w['view_render']:.2f} faster)")
    print(f"window draw at 30 Hz, view at <= 10 Hz, mean: {w['draw_30hz_mean']:6.2f} ms  "
          f"({w['view_renders_per_s']:.1f} view renders/s)")
    print(f"dashboard refresh from a new snapshot:        {d['dashboard_refresh']:6.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
