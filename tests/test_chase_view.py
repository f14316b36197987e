"""The chase view shows the car: along the expert's gen2b routes no frame hides more than
20 % of it (collector/chase.py fades the poles in the way).

Each route is driven by the expert (no sensors), and the chase view is rendered with the
GL renderer at every recorded pose (10 Hz); the car's visible share comes from the
renderer's class image, against the car drawn alone at the same pose. The fast test holds
the 2-2 route the issue met (a pole over the car at the park end) and shows that without
the fade it fails; the slow one samples 40 routes of the schedule, every frame.
"""

import dataclasses
from collections import namedtuple

import pytest

from collector.chase import hidden_fraction, occluders
from collector.window import CHASE_CAMERA
from controls.drivers import DriverConfig, make_driver
from scenarios.render import gl
from scenarios.render.choice import gl_scene
from scenarios.sim.episode import EpisodeRules, EpisodeRunner, Trajectory
from scenarios.core.goal import Outcome
from scenarios.tasks.presets import get_schedule
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams
from scenarios.sim.world import ParkingWorld

MAX_HIDDEN = 0.20
Pose = namedtuple("Pose", "x y yaw")
# the window's chase camera at half its size: the same view, a quarter of the pixels
CAMERA = dataclasses.replace(CHASE_CAMERA, width=CHASE_CAMERA.width // 2,
                             height=CHASE_CAMERA.height // 2)


@pytest.fixture(scope="module", autouse=True)
def needs_gl():
    if not gl.gl_available():
        pytest.skip(f"no GL context here ({gl.gl_error()})")


def chase_hidden(spec, every: int = 1, last: int | None = None):
    """The expert's route ``spec``: [(frame, hidden share with the fade, without)]."""
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather, spec.condition)
    with ParkingWorld(scene, VehicleParams(speed_limit_kmh=spec.speed_limit_kmh),
                      renderer="gl") as world:
        traj = Trajectory()
        v = EpisodeRunner(world, spec, make_driver(DriverConfig("expert")),
                          EpisodeRules(time_limit_s=60.0), hooks=[traj]).run()
        assert v.outcome is Outcome.TSR, f"{spec.route_id}: {v}"
        poses = [Pose(*p[1:4]) for p in traj.points]
        frames = list(range(0, len(poses), every))
        if last:
            frames = sorted(set(frames) | set(range(len(poses) - last, len(poses))))
        scene_gl = gl_scene(world)
        out = []
        for k in frames:
            hide = frozenset(b for b, _ in occluders(world, CAMERA, poses[k]))
            faded, ref = hidden_fraction(scene_gl, world, CAMERA, poses[k], hide)
            assert ref > 0, f"{spec.route_id} frame {k}: the car is out of the chase view"
            plain = hidden_fraction(scene_gl, world, CAMERA, poses[k])[0] if hide else faded
            out.append((k, faded, plain))
        return out


def test_the_2_2_park_end_shows_the_car():
    spec = next(r for r in get_schedule("gen2b") if r.target_slot == "2-2")
    rows = chase_hidden(spec, every=10, last=10)
    worst = max(rows, key=lambda r: r[1])
    assert worst[1] <= MAX_HIDDEN, f"frame {worst[0]} hides {worst[1]:.0%} of the car"
    end_plain = max(plain for k, _, plain in rows[-10:])
    assert end_plain > MAX_HIDDEN  # the pole the issue met, without the fade


@pytest.mark.slow
def test_forty_expert_routes_show_the_car_in_every_frame():
    routes = list(get_schedule("gen2b"))[::9][:40]
    assert len(routes) == 40
    worst, plain_worst, frames = (None, 0.0), 0.0, 0
    for spec in routes:
        rows = chase_hidden(spec)
        for k, faded, plain in rows:
            frames += 1
            plain_worst = max(plain_worst, plain)
            if faded > worst[1]:
                worst = ((spec.route_id, k), faded)
        print(f"{spec.route_id}: {len(rows)} frames, worst hidden "
              f"{max(r[1] for r in rows):.1%} (without the fade {max(r[2] for r in rows):.1%})",
              flush=True)
    print(f"\n{len(routes)} routes, {frames} frames: worst hidden {worst[1]:.1%} at {worst[0]} "
          f"(without the fade {plain_worst:.1%})")
    assert worst[1] <= MAX_HIDDEN, worst
