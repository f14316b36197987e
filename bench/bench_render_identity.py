"""Pixel identity of the renderer before and after a change: the four cameras' RGB, depth
and classes and the BEV of a sample of recorded routes, drawn by two source trees.

    python bench/bench_render_identity.py --base /path/to/old/tree [--data data/full/gen2b]
        [--routes 6] [--frames 3] [--out /tmp/identity]

Each tree renders in a process of its own (PYTHONPATH set to it), through the API both
have: a ParkingWorld of the route's scene, a CameraRig at the route's image size, the
recorded poses, ``bev_ground_truth``. Drawn per route: the GL path under the route's own
condition and under one other condition (night, rain, dusk, fog, overcast in turn), on
the first two routes pybullet's TinyRenderer, and on the first three the GL path with the
task's moving agents (``scenarios.core.agents.for_task`` with 4 agents: the leaving car
among them, so a parked car is hidden) at each frame's time. This tree also draws the GL frames from
the states alone (scenarios/render/replay.py, no world). Every array is compared to the
bit; the output lists each comparison and the count of differing values. Speed: each
tree also times ``--timed`` renders of the four cameras (GL, noon, the first route's first
pose, after one warm-up render); the ratio new / base is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

OTHER_CONDITIONS = ("night", "rain", "dusk", "fog", "overcast")
NAMES = ("front", "left", "right", "rear")


def _sample(data: Path, n_routes: int) -> list[Path]:
    paths = sorted(data.glob("gen2b-*.h5"))
    if not paths:
        sys.exit(f"no gen2b-*.h5 routes under {data}")
    step = max(1, len(paths) // n_routes)
    return paths[::step][:n_routes]


def _frames(n: int, k: int) -> list[int]:
    return sorted({int(round(i * (n - 1) / max(k - 1, 1))) for i in range(k)})


def timed_renders(rig, world, state, n: int) -> float:
    """Seconds per render of the rig's cameras at ``state`` (after one warm-up)."""
    world.set_state(state)
    rig.render(state)
    t = time.perf_counter()
    for _ in range(n):
        rig.render(state)
    return (time.perf_counter() - t) / max(n, 1)


def worker(out: Path, routes: list[str], n_frames: int, replay: bool, n_timed: int) -> None:
    """Render the sample with the tree on sys.path; one npz of every array."""
    import json

    import h5py

    from scenarios.core.agents import for_task
    from scenarios.core.scene import SceneSpec
    try:
        from scenarios.tasks.taskspec import TaskSpec
    except ImportError:  # a tree from before the words' renames (RouteSpec, routes.py)
        from scenarios.tasks.routes import RouteSpec as TaskSpec
    from scenarios.core.vehicle import VehicleState
    from scenarios.render.cameras import CAMERAS
    from scenarios.render.sensors import CameraRig, bev_ground_truth
    from scenarios.sim.world import ParkingWorld

    arrays: dict[str, np.ndarray] = {}
    for r, path in enumerate(routes):
        with h5py.File(path, "r") as h:
            spec = SceneSpec.from_json(h.attrs["scene_spec"])
            task = TaskSpec.from_dict({**json.loads(h.attrs["route_spec"]), "agents": 4})
            pose = h["frames/pose"][()]
            w, hgt = (int(v) for v in str(h.attrs["image_size"]).split("x"))
        cams = tuple(c.__class__(**{**c.__dict__, "width": w, "height": hgt}) for c in CAMERAS)
        picks = _frames(len(pose), n_frames)
        states = [VehicleState(x=float(pose[i, 0]), y=float(pose[i, 1]), yaw=float(pose[i, 5]))
                  for i in picks]
        conds = (spec.condition, OTHER_CONDITIONS[r % len(OTHER_CONDITIONS)])
        agents = for_task(task, spec) if r < 3 else ()
        renderers = ("gl", "tiny") if r < 2 else ("gl",)
        for renderer in renderers:
            with ParkingWorld(spec, renderer=renderer) as world:
                rig = CameraRig(world, cams, renderer=renderer)
                if r == 0 and renderer == "gl" and n_timed:
                    arrays["timing/gl_s"] = np.array(timed_renders(rig, world, states[0],
                                                                   n_timed))
                runs = [(c, ()) for c in (conds if renderer == "gl" else conds[:1])]
                runs += [(conds[0], agents)] if renderer == "gl" and agents else []
                for cond, moving in runs:
                    world.set_condition(cond)
                    world.set_agents(moving)
                    for i, s in zip(picks, states):
                        world.set_state(s)
                        world.time = i / 30.0
                        views = rig.render(s)
                        key = f"r{r}/{renderer}/{cond}{'+agents' if moving else ''}/f{i}"
                        for c in NAMES:
                            for f in ("rgb", "depth", "classes"):
                                arrays[f"{key}/{c}/{f}"] = getattr(views[c], f)
                        arrays[f"{key}/bev"] = bev_ground_truth(
                            spec, s, agents=moving, agent_poses=world.agent_poses())
        if replay:
            from scenarios.render.replay import StateRenderer

            from scenarios.core.agents import poses_at

            runs = [(c, ()) for c in conds] + ([(conds[0], agents)] if agents else [])
            for cond, moving in runs:
                with StateRenderer(spec, cams, moving, condition=cond) as sr:
                    for i, s in zip(picks, states):
                        at = poses_at(moving, i / 30.0)
                        views = sr.render(s, at)
                        key = f"r{r}/replay/{cond}{'+agents' if moving else ''}/f{i}"
                        for c in NAMES:
                            for f in ("rgb", "depth", "classes"):
                                arrays[f"{key}/{c}/{f}"] = getattr(views[c], f)
                        arrays[f"{key}/bev"] = sr.bev(s, at)
    np.savez_compressed(out, **arrays)


def _run(tree: Path, out: Path, routes: list[Path], frames: int, replay: bool,
         timed: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), EGL_PLATFORM="surfaceless")
    cmd = [sys.executable, __file__, "--worker", str(out), "--frames", str(frames),
           "--timed", str(timed)] + \
        (["--replay"] if replay else []) + [str(p) for p in routes]
    t = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, cwd=tree)
    return time.perf_counter() - t


def compare(base: dict, new: dict) -> tuple[int, int, list[str]]:
    """(arrays compared, arrays equal, lines); the replay's arrays against the base's GL."""
    lines, total, same = [], 0, 0
    for key in sorted(k for k in new.files if not k.startswith("timing/")):
        ref_key = key.replace("/replay/", "/gl/")
        if ref_key not in base.files:
            lines.append(f"{key}: no counterpart in the base")
            continue
        a, b = base[ref_key], new[key]
        total += 1
        if a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b):
            same += 1
        else:
            n = int((a != b).sum()) if a.shape == b.shape else -1
            lines.append(f"{key}: DIFFERS ({n} values)")
    return total, same, lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", type=Path, help="the old source tree")
    ap.add_argument("--data", type=Path, default=Path("data/full/gen2b"))
    ap.add_argument("--routes", type=int, default=6)
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("/tmp/render_identity"))
    ap.add_argument("--timed", type=int, default=20, help="timed GL renders per tree")
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--replay", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("paths", nargs="*", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        worker(a.worker, a.paths, a.frames, a.replay, a.timed)
        return
    if a.base is None:
        ap.error("--base (the old source tree) is required")
    here = Path(__file__).resolve().parents[1]
    routes = _sample(a.data, a.routes)
    a.out.mkdir(parents=True, exist_ok=True)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}")
    print(f"routes: {', '.join(p.name for p in routes)}; {a.frames} frames each")
    t_base = _run(a.base.resolve(), a.out / "base.npz", routes, a.frames, False, a.timed)
    t_new = _run(here, a.out / "new.npz", routes, a.frames, True, a.timed)
    base, new = np.load(a.out / "base.npz"), np.load(a.out / "new.npz")
    total, same, lines = compare(base, new)
    for ln in lines:
        print(ln)
    kinds = sorted({k.split("/")[1] for k in new.files if not k.startswith("timing/")})
    print(f"compared {total} arrays ({', '.join(kinds)}): {same} identical, "
          f"{total - same} differ")
    print(f"time: base {t_base:.1f} s, new {t_new:.1f} s (new also draws the replay)")
    if "timing/gl_s" in base.files and "timing/gl_s" in new.files:
        tb, tn = float(base["timing/gl_s"]), float(new["timing/gl_s"])
        print(f"four cameras on GL, {a.timed} renders: base {tb * 1e3:.1f} ms, new "
              f"{tn * 1e3:.1f} ms a render; ratio new/base {tn / tb:.2f}")
    sys.exit(0 if same == total and not lines else 1)


if __name__ == "__main__":
    main()
