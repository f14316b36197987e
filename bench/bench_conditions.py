"""Conditions benchmark: the four cameras at 400 x 300 (RGB + depth + classes) under every
condition of scenarios/core/conditions.py, against noon in the same run.

    python bench/bench_conditions.py [--frames 60] [--rounds 3]

The same drive down the aisle as bench/bench_world.py, GL renderer with sun shadow maps
(noon's setting; conditions without hard shadows skip the maps). The conditions are measured
interleaved, ``--rounds`` times, and each one's best round is kept, so a neighbour's burst on
a shared machine hits every condition alike. Targets: >= 50 frames/s under every condition;
rain and fog cost no more than 1.5 x noon (ratio = noon fps / condition fps <= 1.5).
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
from scenarios.core.conditions import NAMES  # noqa: E402
from scenarios.core.scene import generate_scene  # noqa: E402
from scenarios.render.sensors import CameraRig  # noqa: E402
from scenarios.core.vehicle import VehicleState  # noqa: E402
from scenarios.sim.world import ParkingWorld  # noqa: E402

SPEC = generate_scene(3, "3-9", 0)  # 58 parked cars: a crowded lot


def condition_fps(world: ParkingWorld, rig: CameraRig, name: str, frames: int) -> float:
    world.set_condition(name)
    world.reset(lot.Pose2D(lot.AISLE_X, 236.0, -1.5708))
    rig.render()  # warm-up (compiles the condition's program once)
    t = time.perf_counter()
    for i in range(frames):
        world.set_state(VehicleState(x=lot.AISLE_X, y=236.0 - 0.5 * (i % 90), yaw=-1.5708))
        rig.render()
    return frames / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per measurement")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (best kept)")
    a = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}")
    best = dict.fromkeys(NAMES, 0.0)
    with ParkingWorld(SPEC, renderer="gl") as w:
        cams = tuple(replace(c, width=400, height=300) for c in CAMERAS)
        rig = CameraRig(w, cams, renderer="gl", sun_shadows=True)
        for _ in range(a.rounds):
            for name in NAMES:
                best[name] = max(best[name], condition_fps(w, rig, name, a.frames))
    noon = best["noon"]
    print(f"{'condition':<10} {'frames/s':>9} {'cost x noon':>12}  target")
    for name in NAMES:
        ratio = noon / best[name]
        limit = 1.5 if name in ("rain", "fog") else None
        ok = best[name] >= 50 and (limit is None or ratio <= limit)
        target = ">= 50 fps" + (", <= 1.5 x noon" if limit else "")
        print(f"{name:<10} {best[name]:9.1f} {ratio:12.2f}  {target} "
              f"{'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
