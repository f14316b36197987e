"""The screenshots of docs/views.md ("What a driver sees"): the driver's window on gen2b
(the 2-2 park end, the pole in front faded), at night, in the dynamic scenario, in a
parallel bay and on the review screen, and the dashboard at 160 x 45 and 100 x 30.

    EGL_PLATFORM=surfaceless SDL_VIDEODRIVER=dummy python docs/img/views/make_views.py docs/img/views

Each window picture is a real world (GL renderer) with the ego placed where the expert's
route has it at a fraction of the way, and the status the drive loop would show there
(the next-step hint from the expert's command at that state). The dashboard is the real
textual app under ``run_test``, saved as SVG and as PNG (its cells drawn with Pillow).
"""

from __future__ import annotations

import asyncio
import io
import math
import sys
from pathlib import Path

from collector import viewfmt
from collector.dashboard import CollectorDashboard
from collector.status import Requests, RouteStatus, Status, StatusBoard
from collector.window import DriverWindow
from controls.drivers import DriverConfig, make_driver
from scenarios.core import lot
from scenarios.sim.episode import EpisodeRules, EpisodeRunner, Trajectory
from scenarios.tasks.presets import get_schedule
from scenarios.tasks.taskspec import with_condition
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams
from scenarios.sim.world import ParkingWorld

# (file, schedule, route index, fraction of the route's ticks, condition or None)
CASES = (("window_gen2b.png", "gen2b", 0, 1.0, None),
         ("window_night.png", "gen2b", 1, 0.55, "night"),
         ("window_dynamic.png", "dynamic", 0, 0.45, None),
         ("window_parallel.png", "parallel", 0, 0.7, None))


def drive_to(spec, fraction: float):
    """(world, runner, expert decision) with the expert ``fraction`` of the way along."""
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather, spec.condition)
    params = VehicleParams(speed_limit_kmh=spec.speed_limit_kmh)
    with ParkingWorld(scene, params, renderer="tiny") as world:
        total = EpisodeRunner(world, spec, make_driver(DriverConfig("expert")),
                              EpisodeRules(time_limit_s=60.0)).run()
    stop_at = int(total.time_s / params.dt * fraction) - 1
    world = ParkingWorld(scene, params, renderer="gl")
    runner = EpisodeRunner(world, spec, make_driver(DriverConfig("expert")),
                           EpisodeRules(time_limit_s=60.0), hooks=[Trajectory()])
    while runner.physics_ticks < stop_at and runner.tick():
        pass
    return world, runner


def status_at(spec, world, runner, schedule: str) -> Status:
    s, g, cmd = world.state, spec.goal, runner.command
    holding = runner.judge.holding
    in_window = holding is not None and holding[0] == "success"
    gear = -1 if cmd.reverse else 1
    hint = "hold still" if in_window else viewfmt.next_step(
        runner.decision.command.as_tuple(), gear, cmd.steer)
    route = RouteStatus(route_id=spec.route_id, split=spec.split, seed=spec.seed,
                        target_slot=spec.target_slot, weather=spec.weather,
                        condition=spec.condition, agents=getattr(spec, "agents", 0),
                        start=spec.start, sim_time_s=world.time, speed_kmh=s.speed_kmh,
                        gear=gear, throttle=cmd.throttle, brake=cmd.brake, steer=cmd.steer,
                        goal_distance_m=math.hypot(g.x - s.x, g.y - s.y),
                        goal_angle_deg=math.degrees(lot.wrap_angle(s.yaw - g.yaw)),
                        in_success_window=in_window,
                        hold_s=(world.time - holding[2]) if in_window else 0.0,
                        message=hint, frames=runner.physics_ticks // 3, driving="human")
    n = len(get_schedule(schedule))
    return Status(scenario=schedule, driver="gamepad", total={"train": n}, done={"train": 3},
                  slot_counts={spec.target_slot: (1, 6)}, route=route, routes_this_run=3,
                  discarded_attempts=1, render_queue=1, render_fps=9.4, rendered_routes=2,
                  disk_bytes=412 * 1024 ** 2, elapsed_s=151.0, eta_s=4.2 * 3600,
                  run_started=None, log=(f"{spec.route_id}: first input after 3.2 s idle; "
                                         "recording from here",))


def window_shots(out: Path) -> Status:
    last = None
    for name, schedule, index, fraction, condition in CASES:
        spec = get_schedule(schedule).routes[index]
        if condition:
            spec = with_condition(spec, condition)
        world, runner = drive_to(spec, fraction)
        try:
            status = status_at(spec, world, runner, schedule)
            win = DriverWindow().open()
            try:
                win.draw(world, status)
                win.screenshot(out / name)
                if name == "window_gen2b.png":
                    review_shot(win, world, runner, spec, status, out)
            finally:
                win.close()
            last = status if name == "window_gen2b.png" else last
        finally:
            world.close()
        print(f"wrote {out / name}")
    return last


def review_shot(win, world, runner, spec, status, out: Path) -> None:
    import numpy as np

    from collector.review import ReviewInfo, draw_review

    g, st = spec.goal, world.state
    poses = np.array([p[1:4] for p in runner.hooks[0].points])
    info = ReviewInfo(spec.route_id, 1, math.hypot(g.x - st.x, g.y - st.y),
                      math.degrees(lot.wrap_angle(st.yaw - g.yaw)), world.time, len(poses),
                      poses, spec.target_slot)
    route = RouteStatus(**{**status.route.__dict__, "message": "review: A keep, B discard"})
    draw_review(win, world, Status(**{**status.__dict__, "route": route}), info, 2.6, 4.0)
    win.screenshot(out / "window_review.png")
    print(f"wrote {out / 'window_review.png'}")


def screen_png(app, path: Path) -> None:
    """The app's screen as a PNG: each cell's background and glyph in its colours."""
    from PIL import Image, ImageDraw, ImageFont
    from rich.console import Console
    from rich.segment import ControlType

    w, h = app.size
    console = Console(width=w, height=h, file=io.StringIO(), force_terminal=True,
                      color_system="truecolor", record=True, legacy_windows=False,
                      safe_box=False)
    console.print(app.screen._compositor.render_update(full=True))
    font = ImageFont.truetype("/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf", 14)
    cw, ch = 9, 18
    img = Image.new("RGB", (w * cw, h * ch), (12, 12, 12))
    draw = ImageDraw.Draw(img)
    x = y = 0
    for seg in console._record_buffer:
        if seg.control:  # the compositor places each line with a cursor move
            for code in seg.control:
                if code[0] == ControlType.CURSOR_MOVE_TO:
                    x, y = code[1], code[2]
            continue
        style = seg.style
        fg = style.color.get_truecolor() if style and style.color else (220, 220, 220)
        bg = style.bgcolor.get_truecolor() if style and style.bgcolor else None
        if style and style.reverse:
            fg, bg = (bg or (12, 12, 12)), fg
        for c in seg.text:
            if c == "\n":
                x, y = 0, y + 1
                continue
            if bg is not None:
                draw.rectangle((x * cw, y * ch, (x + 1) * cw - 1, (y + 1) * ch - 1),
                               fill=tuple(bg))
            if c != " ":
                draw.text((x * cw, y * ch), c, font=font, fill=tuple(fg))
            x += 1
    img.save(path)


def dashboard_shots(status: Status, out: Path) -> None:
    for cols, rows in ((160, 45), (100, 30)):
        async def go():
            app = CollectorDashboard(StatusBoard(status), Requests())
            async with app.run_test(size=(cols, rows)) as pilot:
                await pilot.pause(0.5)
                app.save_screenshot(f"dashboard_{cols}x{rows}.svg", str(out))
                screen_png(app, out / f"dashboard_{cols}x{rows}.png")

        asyncio.run(go())
        print(f"wrote {out}/dashboard_{cols}x{rows}.svg and .png")


def main(argv=None) -> int:
    out = Path((argv or sys.argv[1:] or ["docs/img/views"])[0])
    out.mkdir(parents=True, exist_ok=True)
    status = window_shots(out)
    dashboard_shots(status, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
