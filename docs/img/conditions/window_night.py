"""Renders docs/img/conditions/window_night.png: the driver window at night (GL chase view,
lit by the ego's headlights and the streetlights), to check a person can drive it.

    EGL_PLATFORM=surfaceless SDL_VIDEODRIVER=dummy python docs/img/conditions/window_night.py
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("EGL_PLATFORM", "surfaceless")

from collector.status import RouteStatus, Status  # noqa: E402
from collector.window import DriverWindow  # noqa: E402
from scenarios.core import lot  # noqa: E402
from scenarios.core.scene import generate_scene  # noqa: E402
from scenarios.sim.world import ParkingWorld  # noqa: E402

OUT = Path(__file__).resolve().parent


def main() -> None:
    spec = generate_scene(3, "3-9", 0, "night")
    with ParkingWorld(spec, renderer="gl") as world:
        world.reset(lot.start_pose("3-9", -4.8))
        status = Status(route=RouteStatus(route_id="gen2b-s003-3-9-w0-night-near-left",
                                          split="train", seed=3, target_slot="3-9",
                                          condition="night", start="near-left",
                                          goal_distance_m=6.2, goal_angle_deg=90.0,
                                          message="drive to the slot"))
        win = DriverWindow(size=(1280, 720), view="chase").open()
        try:
            win.view_period = 0.0
            win.draw(world, status)
            win.screenshot(OUT / "window_night.png")
        finally:
            win.close()


if __name__ == "__main__":
    main()
