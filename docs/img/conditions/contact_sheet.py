"""Renders the contact sheet of docs/world.md: the four cameras and the chase view under
every condition (scenarios.core.conditions), one pose, the GL renderer.

    EGL_PLATFORM=surfaceless python docs/img/conditions/contact_sheet.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from collector.window import CHASE_CAMERA
from scenarios.render.choice import gl_scene
from scenarios.core import lot
from scenarios.render.cameras import CAMERAS
from scenarios.core.conditions import NAMES
from scenarios.core.scene import generate_scene
from scenarios.render.sensors import CameraRig
from scenarios.sim.world import ParkingWorld

OUT = Path(__file__).resolve().parent
SEED, SLOT, OFFSET = 3, "3-9", -4.8


def small(a: np.ndarray, w: int) -> np.ndarray:
    h = round(a.shape[0] * w / a.shape[1])
    return np.asarray(Image.fromarray(a).resize((w, h), Image.BILINEAR))


def main() -> None:
    rows = []
    with ParkingWorld(generate_scene(SEED, SLOT, 0), renderer="gl") as w:
        w.reset(lot.start_pose(SLOT, OFFSET))
        rig = CameraRig(w, renderer="gl")
        for name in NAMES:
            w.set_condition(name)
            frames = rig.render()
            chase = gl_scene(w).render_cameras((CHASE_CAMERA,), w.moment(), False,
                                               rgb_only=True, lens=False)[0][0]
            tiles = [small(frames[c.name].rgb, 200) for c in CAMERAS] + [small(chase, 200)]
            row = np.hstack([np.pad(t, ((0, 0), (0, 3), (0, 0)), constant_values=255)
                             for t in tiles])
            label = Image.new("RGB", (70, row.shape[0]), "white")
            ImageDraw.Draw(label).text((4, row.shape[0] // 2 - 6), name, fill="black")
            rows.append(np.hstack([np.asarray(label), row]))
            rows.append(np.full((3, rows[-1].shape[1], 3), 255, np.uint8))
    head = Image.new("RGB", (rows[0].shape[1], 16), "white")
    d = ImageDraw.Draw(head)
    for i, t in enumerate([c.name for c in CAMERAS] + ["chase view"]):
        d.text((74 + i * 203, 2), t, fill="black")
    sheet = np.vstack([np.asarray(head)] + rows[:-1])
    Image.fromarray(sheet).save(OUT / "contact_sheet.png", optimize=True)


if __name__ == "__main__":
    main()
