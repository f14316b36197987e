"""Moving agents seen by the sensors and the top views, in real pybullet worlds with the real
GL renderer (skipped where no GL context can be made) and pybullet's TinyRenderer: a
pedestrian in front of a camera is class 8 and changes the RGB, agents move with the world's
time, an invisible one is not drawn, the leaving car's parked twin is hidden, the scene
without agents draws exactly as before, and the lot map, the video's top view and the BEV
show them."""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
import pytest

from scenarios.core import lot
from scenarios.core.agents import CAR, PEDESTRIAN, Agent
from scenarios.render.cameras import CAMERAS
from scenarios.core.scene import generate_scene
from scenarios.render.sensors import CameraRig, bev_ground_truth
from scenarios.core.vehicle import VehicleState
from scenarios.sim.world import PEDESTRIAN as PED_CLASS
from scenarios.sim.world import VEHICLE, ParkingWorld

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

SEED, TARGET = 3, "3-9"
START = lot.start_pose("3-9", -4.8)
CAMS = tuple(replace(c, width=160, height=120) for c in CAMERAS)
FRONT = CAMS[:1]


def _ahead(pose, d: float) -> tuple[float, float]:
    return pose.x + d * math.cos(pose.yaw), pose.y + d * math.sin(pose.yaw)


def _pedestrian(x: float, y: float, yaw: float = 0.0, visible: float = 1.0, walk=(0.0, 0.0),
                name: str = "pedestrian 1") -> Agent:
    """A pedestrian standing at (x, y), or walking ``walk`` m/s, for 10 s of track."""
    t = np.arange(0.0, 10.05, 0.1)
    track = np.column_stack([x + walk[0] * t, y + walk[1] * t, np.full_like(t, yaw),
                             np.full_like(t, visible)])
    return Agent(name, PEDESTRIAN, "crossing", 0.25, 0.3, 1.75, (0.8, 0.2, 0.2), track=track)


@pytest.fixture(scope="module")
def world():
    w = ParkingWorld(generate_scene(SEED, TARGET))
    w.reset(START)
    yield w
    w.close()


@pytest.fixture(scope="module")
def gl():
    gl = pytest.importorskip("scenarios.render.gl")
    if not gl.gl_available():
        pytest.skip(f"no GL context here: {gl.gl_error()}")
    from scenarios.render import choice

    return choice


def _render(world, pose=START, cams=FRONT, renderer="gl"):
    world.set_state(VehicleState(x=pose.x, y=pose.y, yaw=pose.yaw))
    return CameraRig(world, cams, renderer=renderer).render()


def test_a_pedestrian_ahead_is_class_8_and_changes_the_rgb_and_depth(world, gl):
    world.set_agents(())
    before = _render(world)["front"]
    world.set_agents([_pedestrian(*_ahead(START, 6.0))])
    world.time = 0.0
    after = _render(world)["front"]
    world.set_agents(())
    ped = after.classes == PED_CLASS
    assert ped.sum() > 100  # a 1.75 m person 6 m ahead of a 160 x 120 camera
    assert (before.classes != PED_CLASS).all()
    assert np.abs(after.rgb.astype(int) - before.rgb.astype(int))[ped].sum(axis=-1).min() > 0
    assert np.median(after.depth[ped]) == pytest.approx(6.0 - 1.1, abs=0.8)  # camera ahead


def test_agents_move_with_the_world_time_and_the_invisible_are_not_drawn(world, gl):
    world.set_agents(())
    empty = _render(world, cams=CAMS)
    x, y = _ahead(START, 7.0)
    world.set_agents([_pedestrian(x - 3.0, y, walk=(1.0, 0.0)),
                      _pedestrian(x, y, visible=0.0, name="pedestrian 2")])
    frames = {}
    for t in (0.0, 6.0):
        world.time = t
        frames[t] = _render(world)["front"]
    assert not np.array_equal(frames[0.0].classes == PED_CLASS, frames[6.0].classes == PED_CLASS)
    assert (frames[0.0].classes == PED_CLASS).any() and (frames[6.0].classes == PED_CLASS).any()
    # only the invisible one: every camera's arrays are the agent-free ones, byte for byte
    world.set_agents([_pedestrian(x, y, visible=0.0)])
    hidden = _render(world, cams=CAMS)
    world.set_agents(())
    for c in hidden:
        for f in ("rgb", "depth", "classes"):
            assert np.array_equal(getattr(hidden[c], f), getattr(empty[c], f)), (c, f)


def test_the_scene_without_agents_draws_as_a_fresh_world_under_noon_and_a_condition(gl):
    """A world whose agents came and went draws exactly as one that never had any (the
    shadow maps redrawn with the parked twin back, the agent meshes gone)."""
    spec = generate_scene(SEED, TARGET)
    out = []
    for cycle in (False, True):
        with ParkingWorld(spec) as w:
            w.reset(START)
            if cycle:
                car = next(c for c in spec.parked if lot.slot(c.slot).row == 3)
                w.set_agents([_leaving(car), _pedestrian(*_ahead(START, 6.0))])
                _render(w, cams=CAMS)
                w.set_agents(())
            views = []
            for cond in ("noon", "dusk"):
                w.set_condition(cond)
                views.append(_render(w, cams=CAMS))
                views.append({"view": gl.render_view(w, [START.x - 6, START.y, 4],
                                                     [START.x, START.y, 0], [0, 0, 1], 120, 90,
                                                     60)})
            out.append(views)
    for a, b in zip(*out):
        for c in a:
            for f in ("rgb", "depth", "classes") if c != "view" else (None,):
                va, vb = (getattr(v[c], f) if f else v[c] for v in (a, b))
                assert np.array_equal(va, vb), (c, f)


def _leaving(car, far: bool = True) -> Agent:
    """The parked ``car`` as a moving agent that has driven 40 m away (or stays put)."""
    s, m = lot.slot(car.slot), car.car_model
    t = np.arange(0.0, 10.05, 0.1)
    dx = 40.0 if far else 0.0
    track = np.column_stack([np.full_like(t, s.x), np.full_like(t, s.y - dx),
                             np.full_like(t, car.pose.yaw), np.ones_like(t)])
    return Agent(f"car {s.id}", CAR, "leaving", m.length / 2, m.width / 2, m.height,
                 tuple(car.colour), model=car.model, replaces=s.id, track=track)


def test_the_leaving_cars_parked_twin_is_hidden_and_an_agent_car_is_a_vehicle(world, gl):
    car = next(c for c in world.spec.parked if lot.slot(c.slot).row == 3)
    s = lot.slot(car.slot)
    facing = lot.Pose2D(s.x - 8.0 if s.x > lot.AISLE_X else s.x + 8.0, s.y,
                        0.0 if s.x > lot.AISLE_X else math.pi)
    world.set_agents(())
    parked = _render(world, facing)["front"]
    centre = parked.classes[62:80, 74:86]
    assert (centre == VEHICLE).mean() > 0.9  # the parked car fills the image's centre
    world.set_agents([_leaving(car)])
    world.time = 1.0
    gone = _render(world, facing)["front"]
    box = (slice(62, 80), slice(74, 86))
    twin = (parked.classes[box] == VEHICLE) & (parked.depth[box] < 9.0)
    assert twin.mean() > 0.8
    # its twin is not drawn: what is seen there now is farther (the row behind, the ground)
    assert (gone.depth[box][twin] > parked.depth[box][twin] + 1.0).mean() > 0.95
    world.set_agents([_leaving(car, far=False)])  # the agent car where it was parked
    here = _render(world, facing)["front"]
    world.set_agents(())
    assert (here.classes[box][twin] == VEHICLE).all()
    assert np.abs(here.depth[box][twin] - parked.depth[box][twin]).max() < 0.05


def test_pybullets_renderer_labels_a_pedestrian_too(world):
    world.set_agents([_pedestrian(*_ahead(START, 6.0))])
    world.time = 0.0
    frame = _render(world, cams=(replace(CAMS[0], width=80, height=60),),
                    renderer="tiny")["front"]
    world.set_agents(())
    assert (frame.classes == PED_CLASS).sum() > 20


def _cell(pose, wx: float, wy: float) -> tuple[int, int]:
    """The BEV cell (row, column) of a world point (row 0 10 m ahead, column 0 10 m left)."""
    from scenarios.core.geometry import world_to_ego

    ex, ey = world_to_ego(wx, wy, pose.x, pose.y, pose.yaw)
    return int((10.0 - ex) / 0.1), int((10.0 - ey) / 0.1)


def test_the_bev_holds_agents_and_leaves_out_the_replaced_car(world):
    car = next(c for c in world.spec.parked if lot.slot(c.slot).row == 3)
    s = lot.slot(car.slot)
    pose = VehicleState(x=lot.AISLE_X, y=s.y, yaw=math.pi / 2)
    ped = _pedestrian(lot.AISLE_X + 2.0, s.y + 3.0)
    plain = bev_ground_truth(world.spec, pose)
    agents = [ped, _leaving(car)]
    poses = np.array([a.pose_at(0.0) for a in agents])
    bev = bev_ground_truth(world.spec, pose, agents=agents, agent_poses=poses)
    r, c = _cell(pose, lot.AISLE_X + 2.0, s.y + 3.0)
    assert plain[r, c] == 0 and bev[r, c] == 1  # the pedestrian: drawn as class 1
    r, c = _cell(pose, s.x, s.y)
    assert plain[r, c] == 1 and bev[r, c] == 0  # the parked twin: gone (driven 40 m off)
    # dicts (a route file's agents_json) draw the same
    same = bev_ground_truth(world.spec, pose, agents=[a.to_dict() for a in agents],
                            agent_poses=poses)
    assert np.array_equal(same, bev)


def test_the_lot_map_draws_agents_and_the_video_shows_them(tmp_path):
    from scenarios.render.lotmap import agent_shapes, lot_shapes, route_agents

    spec = generate_scene(SEED, TARGET)
    car = next(c for c in spec.parked if lot.slot(c.slot).row == 3)
    agents = [_pedestrian(285.0, 230.0), _leaving(car),
              _pedestrian(285.0, 220.0, visible=0.0, name="pedestrian 2")]
    poses = np.array([a.pose_at(0.0) for a in agents])
    shapes = agent_shapes(agents, poses)
    assert [(s.kind, s.layer) for s in shapes] == [("circle", "pedestrian"),
                                                   ("polygon", "agent_car")]
    assert shapes[0].points[0] == (285.0, 230.0) and shapes[0].radius_m == 0.3
    n_cars = sum(s.layer == "car" for s in lot_shapes(spec.parked, TARGET))
    drawn = lot_shapes(spec.parked, TARGET, agents=agents, agent_poses=poses)
    assert sum(s.layer == "car" for s in drawn) == n_cars - 1  # the replaced twin
    assert [s.layer for s in drawn[-2:]] == ["pedestrian", "agent_car"]
    # the video's top view: the pedestrian's pixels change, nothing else on the map does
    pytest.importorskip("cv2")
    from collector.dataset import video

    bg = video.top_view_background(spec.to_dict(), TARGET)
    ego = np.zeros((1, 6))
    ego[0, :2] = (lot.AISLE_X, 200.0)
    plain = video.draw_top_view(bg, ego, 0)
    shown = video.draw_top_view(bg, ego, 0, agents[:1], poses[None, :1])
    px, _ = video._map_geometry()
    c, r = video._to_map(285.0, 230.0, px)
    assert not np.array_equal(shown[r, c], plain[r, c])
    changed = np.argwhere((shown != plain).any(axis=-1))
    from scenarios.render.lotmap import PEDESTRIAN_TICK_M  # the dot and its heading tick, no more
    assert np.abs(changed - [r, c]).max() <= max(4, int(np.ceil(PEDESTRIAN_TICK_M * px)) + 2)
    # a route file without agents draws none
    h5py = pytest.importorskip("h5py")
    with h5py.File(tmp_path / "old.h5", "w") as f:
        f.attrs["n_frames"] = 3
        dicts, p = route_agents(f)
    assert dicts == [] and p.shape == (3, 0, 4)


def test_the_windows_map_draws_the_worlds_agents_where_they_are_now(world):
    pygame = pytest.importorskip("pygame")
    from collector.window import draw_agents
    from scenarios.render.lotmap import world_to_map

    px = 4.0
    world.set_agents([_pedestrian(285.0, 230.0, walk=(0.0, -1.0))])
    shots = {}
    for t in (0.0, 5.0):
        world.time = t
        surf = pygame.Surface((400, 300))
        surf.fill((0, 0, 0))
        draw_agents(surf, world, px, offset=(0, 0))
        shots[t] = pygame.surfarray.array3d(surf)  # (width, height, 3)
    world.set_agents(())
    for t, other, y in ((0.0, 5.0, 230.0), (5.0, 0.0, 225.0)):
        c, r = (int(round(v)) for v in world_to_map(285.0, y, px))
        assert 0 <= c < 400 and 0 <= r < 300
        assert tuple(shots[t][c, r]) == (204, 51, 51)  # its colour (0.8, 0.2, 0.2)
        assert not shots[other][c, r].any()
