"""Renders the side-by-side images of docs/world.md: pybullet EGL (old) against moderngl (new).

    EGL_PLATFORM=surfaceless python docs/img/gl/render_comparison.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image

from collector.window import CHASE_CAMERA
from scenarios.render.choice import driver_view_rgb
from scenarios.core import lot
from scenarios.render.cameras import CAMERAS
from scenarios.core.scene import generate_scene
from scenarios.render.sensors import CameraRig, colourise_classes
from scenarios.core.vehicle import VehicleState
from scenarios.sim.world import ParkingWorld

OUT = Path(__file__).resolve().parent


def half(a: np.ndarray) -> np.ndarray:
    return np.asarray(Image.fromarray(a).resize((a.shape[1] // 2, a.shape[0] // 2),
                                                Image.BILINEAR))


def gap(h: int, w: int = 4) -> np.ndarray:
    return np.full((h, w, 3), 255, np.uint8)


def main() -> None:
    spec = generate_scene(3, "3-9", 0)
    with ParkingWorld(spec, renderer="auto") as w:
        w.reset(lot.start_pose("3-9", -4.8))
        old = CameraRig(w, renderer="egl").render()
        new = CameraRig(w, renderer="gl").render()
        rows = []
        for cam in CAMERAS:
            o, n = old[cam.name], new[cam.name]
            rows.append(np.hstack([half(o.rgb), gap(150), half(n.rgb), gap(150),
                                   half(colourise_classes(o.classes)), gap(150),
                                   half(colourise_classes(n.classes))]))
            rows.append(np.full((4, rows[-1].shape[1], 3), 255, np.uint8))
        Image.fromarray(np.vstack(rows[:-1])).save(OUT / "cameras_old_new.png", optimize=True)
        a = driver_view_rgb(w, CHASE_CAMERA)
        b = driver_view_rgb(w, CHASE_CAMERA, renderer="gl", shadows=True)
        Image.fromarray(np.hstack([half(a), gap(180), half(b)])).save(OUT / "chase_old_new.png",
                                                                      optimize=True)
    # Shadows: weather 1 (streetlight shadow on 3-10), the left camera over row 3.
    t = lot.slot("3-10")
    with ParkingWorld(generate_scene(3, "3-10", 1), renderer="auto") as w:
        w.set_state(VehicleState(x=lot.AISLE_X, y=t.y + 1.0, yaw=math.pi / 2))
        left = CAMERAS[1]
        o = CameraRig(w, (left,), renderer="egl").render()["left"].rgb
        flat = CameraRig(w, (left,), renderer="gl", sun_shadows=False).render()["left"].rgb
        lit = CameraRig(w, (left,), renderer="gl").render()["left"].rgb
        Image.fromarray(np.hstack([half(o), gap(150), half(flat), gap(150), half(lit)])).save(
            OUT / "shadows_old_new.png", optimize=True)


if __name__ == "__main__":
    main()
