"""parking-scene: render one scene with the car at its start pose, to look at it.

Examples::

    parking-scene --seed 3 --weather 0 --slot 3-9
    parking-scene --seed 12 --weather 1 --slot 3-10 --start-offset 4.8 --out scene_3-10
    parking-scene --seed 3 --slot 3-9 --condition night --out scene_night
    parking-scene --seed 3 --slot 3-9 --agents 6 --time 5 --out scene_busy

Writes ``scene.json``, ``<camera>_rgb.png``, ``<camera>_depth.png`` (colourised, near =
bright), ``<camera>_seg.png`` (colourised classes) for front/left/right/rear, ``bev.png``
(the BEV ground truth) and ``topview.png`` (the whole lot from above, target marked).
With ``--agents N`` the task's moving people and cars (scenarios.core.agents) stand where their
script has them ``--time`` seconds into it; ``scene.json`` lists them with their poses.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenarios.tools.cliutil import Parser, UsageError, add_renderer_option


@dataclass(frozen=True)
class SceneConfig:
    seed: int
    weather: int
    slot: str
    start_offset: float = -8.0  # m, CARLA-frame offset from the goal along the aisle
    out: Path = Path("scene")
    renderer: str = "auto"
    condition: str = "noon"  # light and sky of the cameras (scenarios.core.conditions)
    agents: int = 0  # moving people and cars (scenarios.core.agents)
    time_s: float = 0.0  # s into the task: where the agents are


def draw_target(topview: np.ndarray, mapping: dict, slot_id: str, colour=(0, 230, 60)) -> None:
    from scenarios.core import lot
    from scenarios.render.sensors import world_to_topview

    s = lot.slot(slot_id)
    cols, rows = world_to_topview([s.x - s.length / 2, s.x + s.length / 2],
                                  [s.y + s.width / 2, s.y - s.width / 2], mapping)
    c0, c1 = (int(round(v)) for v in cols)
    r0, r1 = (int(round(v)) for v in rows)
    for t in range(3):  # a 3-pixel frame
        topview[r0 + t, c0:c1] = colour
        topview[r1 - 1 - t, c0:c1] = colour
        topview[r0:r1, c0 + t] = colour
        topview[r0:r1, c1 - 1 - t] = colour


def render_scene(cfg: SceneConfig) -> list[Path]:
    from PIL import Image

    from scenarios.core import lot
    from scenarios.core.scene import generate_scene
    from scenarios.render.sensors import (CameraRig, bev_ground_truth, colourise_classes,
                                   colourise_depth, render_topview)
    from scenarios.sim.world import ParkingWorld

    spec = generate_scene(cfg.seed, cfg.slot, cfg.weather, cfg.condition)
    cfg.out.mkdir(parents=True, exist_ok=True)
    written = []
    with ParkingWorld(spec, renderer=cfg.renderer) as world:
        start = lot.start_pose(spec.target_slot, cfg.start_offset)
        pose = world.reset(start)
        agents = _place_agents(world, cfg, start)
        rig = CameraRig(world)
        doc = {"scene": spec.to_dict(), "start_pose": [pose.x, pose.y, pose.yaw],
               **({"time_s": cfg.time_s, "agents": [
                   {**a.to_dict(), "pose": p.tolist()}
                   for a, p in zip(agents, world.agent_poses())]} if agents else {}),
               "renderer": rig.renderer,
               "cameras": {c.name: {"intrinsics": c.intrinsics().tolist(),
                                    "extrinsics_T_ego_from_camera": c.extrinsics().tolist()}
                           for c in rig.cameras}}
        path = cfg.out / "scene.json"
        path.write_text(json.dumps(doc, indent=2))
        written.append(path)
        for name, frame in rig.render().items():
            for kind, img in (("rgb", frame.rgb), ("depth", colourise_depth(frame.depth)),
                              ("seg", colourise_classes(frame.classes))):
                path = cfg.out / f"{name}_{kind}.png"
                Image.fromarray(img).save(path)
                written.append(path)
        bev = bev_ground_truth(spec, pose, agents=agents, agent_poses=world.agent_poses())
        palette = np.array([[30, 30, 30], [0, 0, 142], [0, 220, 60]], np.uint8)
        path = cfg.out / "bev.png"
        Image.fromarray(palette[bev]).save(path)
        written.append(path)
        top, mapping = render_topview(world)
        draw_target(top, mapping, spec.target_slot)
        path = cfg.out / "topview.png"
        Image.fromarray(top).save(path)
        written.append(path)
    return written


MAX_TIME_S = 3600.0  # --time: an hour into a task (a task lasts a minute at most)


def _place_agents(world, cfg: SceneConfig, pose) -> tuple:
    """The moving agents of the task (this scene, this start, ``cfg.agents`` of them), at
    ``cfg.time_s`` into it (the ego stays at its start)."""
    if not cfg.agents:
        return ()
    from scenarios.core.agents import for_task
    from scenarios.tasks.taskspec import TaskSpec

    task = TaskSpec("scene", "scene", "test", cfg.seed, world.spec.target_slot, cfg.weather,
                     "far-left", pose, condition=cfg.condition, agents=cfg.agents)
    world.set_agents(for_task(task, world.spec))
    world.time = cfg.time_s
    return world.agents


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="parking-scene", description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, required=True, help="scene seed (integer)")
    ap.add_argument("--weather", type=int, default=0, help="weather setting 0, 1 or 2")
    ap.add_argument("--slot", required=True, help="target slot id R-C, e.g. 3-9")
    ap.add_argument("--condition", default="noon", metavar="NAME",
                    help="light and sky: noon (default), dusk, night, overcast, rain, fog")
    ap.add_argument("--start-offset", type=float, default=-8.0,
                    help="start offset from the goal along the aisle (m, CARLA frame)")
    ap.add_argument("--agents", type=int, default=0, metavar="N",
                    help="moving people and cars of the task, 0..8 (default 0)")
    ap.add_argument("--time", type=float, default=0.0, metavar="S",
                    help="with --agents: seconds into the task, where the agents are")
    ap.add_argument("--out", type=Path, default=Path("scene"), help="output folder")
    add_renderer_option(ap, help="camera renderer: auto = moderngl (gl) where a GL context can "
                                 "be made, else pybullet's EGL or TinyRenderer")
    try:
        args = ap.parse_args(argv)
    except UsageError as e:
        print(f"parking-scene: {e}", file=sys.stderr)
        return 2

    from scenarios.core.conditions import UnknownConditionError, check
    from scenarios.core.lot import UnknownSlotError, parse_slot_id
    from scenarios.core.weather import UnknownWeatherError, weather

    try:
        parse_slot_id(args.slot)
        weather(args.weather)
        check(args.condition)
    except (UnknownSlotError, UnknownWeatherError, UnknownConditionError) as e:
        print(f"parking-scene: {e}", file=sys.stderr)
        return 2
    from scenarios.core.agents import MAX_AGENTS

    if not 0 <= args.agents <= MAX_AGENTS or not 0 <= args.time < MAX_TIME_S:
        print(f"parking-scene: --agents must be 0..{MAX_AGENTS} and --time 0..{MAX_TIME_S:g} s "
              f"(got {args.agents}, {args.time:g})", file=sys.stderr)
        return 2
    if args.time and not args.agents:  # the time only places the agents
        print("parking-scene: --time places the moving agents: give --agents N with it (or leave --time out)",
              file=sys.stderr)
        return 2
    if args.out.exists() and not args.out.is_dir():
        print(f"parking-scene: --out {args.out} exists and is not a folder; choose another path",
              file=sys.stderr)
        return 2
    try:
        written = render_scene(SceneConfig(args.seed, args.weather, args.slot, args.start_offset,
                                           args.out, args.renderer, args.condition,
                                           args.agents, args.time))
    except OSError as e:
        print(f"parking-scene: cannot write to {args.out}: {e.strerror}; choose a writable --out",
              file=sys.stderr)
        return 1
    print(f"wrote {len(written)} files to {args.out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
