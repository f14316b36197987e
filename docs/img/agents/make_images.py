"""The pictures of docs/world.md "Moving agents in the sensors": the first task of the
dynamic protocol at t = 6 s, ego at its start: the front camera (RGB and classes), a chase
view, and the video's top view with the agents.

    PYTHONPATH=$PWD EGL_PLATFORM=surfaceless python docs/img/agents/make_images.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scenarios.render.choice import render_view
from scenarios.core.agents import for_task
from scenarios.tasks.presets import protocol_schedule
from scenarios.core.scene import generate_scene
from scenarios.render.sensors import CameraRig, colourise_classes
from scenarios.sim.world import ParkingWorld

OUT = Path(__file__).resolve().parent


def main() -> None:
    import cv2

    from collector.dataset import video

    r = protocol_schedule("dynamic").routes[0]
    w = ParkingWorld(generate_scene(r.seed, r.target_slot))
    w.reset(r.start_pose)
    w.set_agents(for_task(r, w.spec))
    w.time = 6.0
    f = CameraRig(w, renderer="gl").render()["front"]
    both = np.hstack([f.rgb, colourise_classes(f.classes)])
    cv2.imwrite(str(OUT / "front_rgb_classes.png"), both[..., ::-1])
    p = r.start_pose
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    eye = [p.x - 7.0 * c, p.y - 7.0 * s, 4.0]
    chase = render_view(w, eye, [p.x + 6.0 * c, p.y + 6.0 * s, 0.5], [0, 0, 1], 640, 360, 60)
    cv2.imwrite(str(OUT / "chase.png"), chase[..., ::-1])
    bg = video.top_view_background(w.spec.to_dict(), r.target_slot, w.agents)
    ego = np.zeros((1, 6))
    ego[0, :2], ego[0, 5] = (p.x, p.y), p.yaw
    top = video.draw_top_view(bg, ego, 0, w.agents, w.agent_poses()[None])
    cv2.imwrite(str(OUT / "top_view.png"), top)
    w.close()


if __name__ == "__main__":
    main()
