"""Real route files for the data-tool tests, driven in the real pybullet world.

Until the collector's loop lands, this drives :class:`scenarios.world.ParkingWorld` itself:
30 Hz physics, every 3rd tick recorded through :class:`collector.dataset.routefile.RouteWriter`,
the four cameras rendered with :class:`scenarios.sensors.CameraRig` (small images by
default: the schema allows any H x W) and the BEV from :func:`bev_ground_truth`.
The driver is the automatic expert when it can plan the route (so the route really
parks), else a scripted forward-then-reverse sequence.

    from tests.routes_fixture import drive_route
    drive_route(tmp_path / "r.h5", seed=1, slot_id="2-4", max_frames=15)
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from collector.dataset.routefile import CAMERA_NAMES, RouteWriter
from controls.command import Command, quantise
from scenarios import lot
from scenarios.cameras import CAMERAS, CameraSpec
from scenarios.geometry import pose_in_frame
from scenarios.scene import generate_scene
from scenarios.sensors import CameraRig, bev_ground_truth
from scenarios.world import ParkingWorld

TICKS_PER_FRAME = 3  # 30 Hz physics, 10 Hz recording
SMALL_W, SMALL_H = 64, 48


def small_cameras(width: int = SMALL_W, height: int = SMALL_H) -> tuple[CameraSpec, ...]:
    return tuple(dataclasses.replace(c, width=width, height=height) for c in CAMERAS)


def _scripted(frame: int) -> Command:
    """Forward 1.5 s, brake, then reverse with left lock: enough motion to plot."""
    if frame < 15:
        return Command(throttle=0.3)
    if frame < 20:
        return Command(brake=1.0)
    return Command(throttle=0.3, steer=0.5, reverse=True)


def drive_route(path: Path, seed: int = 1, slot_id: str = "2-4", offset: float = -8.0,
                max_frames: int | None = 15, sensors: bool = True, expert: bool = True,
                split: str = "train", preset: str = "fixture",
                cameras: tuple[CameraSpec, ...] | None = None) -> Path:
    """Drive and record one route; returns ``path``.

    ``max_frames`` None drives until the expert reports done (plus 2 s of standing still,
    like the episode's success hold) or 40 s.
    """
    spec = generate_scene(seed, slot_id, 0)
    start = lot.start_pose(slot_id, offset)
    goal = lot.slot(slot_id).goal
    driver = None
    if expert:
        try:
            from controls.expert import Expert, PlanningError

            driver = Expert(spec, slot_id, start, style="gen2", speed_limit_kmh=7.5)
            driver.plan()
        except (ImportError, PlanningError):
            driver = None
    cams = cameras or small_cameras()
    route_spec = {"route_id": f"fixture-{seed}-{slot_id}", "seed": seed, "target_slot": slot_id,
                  "start_offset": offset, "start_pose": start.to_list(),
                  "driver": "expert" if driver else "script"}
    meta = {"route_id": route_spec["route_id"], "preset": preset, "split": split,
            "driver": route_spec["driver"]}
    limit = max_frames if max_frames is not None else 400
    with ParkingWorld(spec) as world, RouteWriter(path, spec.to_json(), json.dumps(route_spec),
                                                  meta) as wr:
        world.reset(start)
        rig = CameraRig(world, cams) if sensors else None
        frame, done_for = 0, 0
        cmd = Command()
        collided = False
        while frame < limit:
            raw = driver.act(world.state, world.time) if driver else _scripted(frame)
            cmd = quantise(raw)
            s = world.state
            m = world.ego_measurements()
            te = pose_in_frame(goal.x, goal.y, goal.yaw, s.x, s.y, s.yaw)
            wr.add_frame(time=frame / 10.0, pose=m["pose"], velocity=m["velocity"],
                         speed_kmh=m["speed_kmh"], accel=m["accel"], yaw_rate=m["yaw_rate"],
                         raw_input=raw.as_tuple(), command=cmd.as_tuple(),
                         gear=-1 if cmd.reverse else 1, target_world=goal.to_list(),
                         target_ego=te, collision=collided)
            if rig is not None:
                views = rig.render(s)
                wr.write_sensors(frame, rgb=np.stack([views[c].rgb for c in CAMERA_NAMES]),
                                 depth=np.stack([views[c].depth for c in CAMERA_NAMES]),
                                 classes=np.stack([views[c].classes for c in CAMERA_NAMES]),
                                 bev=bev_ground_truth(spec, s))
            for _ in range(TICKS_PER_FRAME):
                collided = world.step(cmd).collided or collided
            frame += 1
            if driver is not None and driver.done:
                done_for += 1
                if max_frames is None and done_for > 20:
                    break
        if rig is not None:
            wr.write_camera_params(rig.intrinsics(), rig.extrinsics())
    return path


def make_dataset(root: Path, n_train: int = 2, n_val: int = 1, max_frames: int = 12,
                 **kw) -> Path:
    """A small dataset folder: ``train/`` and ``val/`` of short sensor routes."""
    slots = ("2-4", "3-6", "2-8", "3-10")
    for i in range(n_train):
        drive_route(root / "train" / f"route_{i:03d}.h5", seed=i + 1, slot_id=slots[i % 4],
                    max_frames=max_frames, split="train", **kw)
    for i in range(n_val):
        drive_route(root / "val" / f"route_{100 + i:03d}.h5", seed=100 + i,
                    slot_id=slots[(i + 2) % 4], offset=8.0, max_frames=max_frames,
                    split="val", **kw)
    return root
