"""``parking-data plot``: a top view of the routes on the lot, and a sensor contact sheet.

- ``trajectories.png``: the lot (bounds, slot lines, kerbs) in the world frame, the parked
  cars of the first route's scene (when it has one), every route's trajectory (start dot,
  final footprint) and its target slot; the first route's moving agents (a route file's
  ``agents``, if it has any) as their tracks and where they were at its last frame.
- ``contact_<route>_<frame>.png``: one frame of one complete route: the four cameras'
  RGB, depth (near bright) and classes in three rows, the BEV ground truth beside them.

    parking-data plot data/gen2b --out plots/
    parking-data plot data/gen2b/train/r.h5 --frame 40
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from collector.dataset.routefile import CAMERA_NAMES, RouteFile, list_routes
from scenarios.core import lot
from scenarios.render.lotmap import route_agents
from scenarios.render.lotfigure import (draw_agent_tracks, draw_agents, draw_box, draw_lot, draw_trajectory,
                            finish, pyplot)

BEV_COLOURS = np.array([[40, 40, 40], [0, 0, 142], [0, 220, 60]], np.uint8)


def plot_trajectories(paths: list[Path], out_png: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 11))
    draw_lot(ax, bays=True)  # the whole lot: the routes may be of either kind
    scene_drawn = False
    cmap = plt.get_cmap("tab10")
    for k, p in enumerate(paths):
        with RouteFile(p) as rf:
            fr = rf.load_frames()
            scene = rf.scene_spec
            rid = str(rf.attrs.get("route_id", p.stem))
            agents, agent_poses = route_agents(rf)
        if not len(fr["pose"]):
            continue
        if not scene_drawn and "parked" in scene:
            from scenarios.core.scene import SceneSpec

            try:
                replaced = {a.get("replaces") for a in agents}
                for car in SceneSpec.from_dict(scene).parked:
                    if car.slot in replaced:
                        continue  # it drives off: drawn as a moving agent
                    m, ps = car.car_model, car.pose
                    draw_box(ax, ps.x, ps.y, ps.yaw, m.length / 2, m.width / 2, fc="#8899aa",
                             ec="none", zorder=2)
                scene_drawn = True
            except (KeyError, TypeError, ValueError):
                pass
            if agents:
                draw_agent_tracks(ax, agents, agent_poses)
                draw_agents(ax, agents, agent_poses[-1])
        colour = cmap(k % 10)
        xy = fr["pose"][:, :2]
        tx, ty, tyaw = fr["target_world"][-1]
        draw_box(ax, tx, ty, tyaw, lot.SLOT_LENGTH / 2, lot.SLOT_WIDTH / 2, fc="none",
                 ec=colour, lw=1.2, ls="--", zorder=3)
        draw_trajectory(ax, xy[:, 0], xy[:, 1], colour,
                        label=rid if len(paths) <= 12 else None, start_dot=True)
        x, y, yaw = fr["pose"][-1, 0], fr["pose"][-1, 1], fr["pose"][-1, 5]
        draw_box(ax, x, y, yaw, 4.69 / 2, 1.85 / 2, fc=colour, alpha=0.5, ec=colour, zorder=5)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    finish(fig, ax, out_png,
           title=f"{len(paths)} route(s): start dot, final footprint, target slot dashed",
           xlim=(lot.LOT_X_MIN - 3, lot.LOT_X_MAX + 3), ylim=(lot.LOT_Y_MIN - 3, lot.LOT_Y_MAX + 3),
           legend={"fontsize": 6, "loc": "upper right"} if 0 < len(paths) <= 12 else None)
    return out_png


def plot_contact_sheet(path: Path, out_png: Path, frame: int | None = None) -> Path:
    from scenarios.render.sensors import colourise_classes, colourise_depth

    plt = pyplot()
    with RouteFile(path) as rf:
        if not rf.has_sensors:
            raise ValueError(f"{path.name}: no sensors (status {rf.status})")
        n = rf.n_frames
        i = n // 2 if frame is None else frame
        if not 0 <= i < n:
            raise ValueError(f"frame {i} outside 0..{n - 1}")
        cams = {c: rf.camera(c) for c in CAMERA_NAMES}
        rows = [[cams[c].rgb[i] for c in CAMERA_NAMES],
                [colourise_depth(cams[c].depth[i].astype(np.float32)) for c in CAMERA_NAMES],
                [colourise_classes(cams[c].classes[i]) if int(cams[c].classes[i].max()) < 255
                 else np.full((*cams[c].classes[i].shape, 3), 128, np.uint8)
                 for c in CAMERA_NAMES]]
        bev = BEV_COLOURS[np.clip(rf.bev[i], 0, 2)]
        rid = str(rf.attrs.get("route_id", path.stem))
    fig, axes = plt.subplots(3, 5, figsize=(15, 7.5),
                             gridspec_kw={"width_ratios": [1, 1, 1, 1, 1]})
    for r, (label, row) in enumerate(zip(("rgb", "depth", "classes"), rows)):
        for c, img in enumerate(row):
            ax = axes[r, c]
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(CAMERA_NAMES[c])
            if c == 0:
                ax.set_ylabel(label)
    for r in range(3):
        axes[r, 4].axis("off")
    axes[0, 4].imshow(bev)
    axes[0, 4].set_title("BEV (up = ahead)")
    fig.suptitle(f"{rid} frame {i}")
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out_png


def plot_dataset(src: str | os.PathLike, out_dir: str | os.PathLike,
                 frame: int | None = None) -> list[Path]:
    src = Path(src)
    paths = [src] if src.is_file() else list_routes(src, include_drive_only=True)
    if not paths:
        raise ValueError(f"{src}: no route files")
    out_dir = Path(out_dir)
    written = [plot_trajectories(paths, out_dir / "trajectories.png")]
    for p in paths:
        with RouteFile(p) as rf:
            complete = rf.has_sensors
        if complete:
            i_txt = "mid" if frame is None else f"{frame:04d}"
            written.append(plot_contact_sheet(p, out_dir / f"contact_{p.stem}_{i_txt}.png",
                                              frame))
            break
    return written
