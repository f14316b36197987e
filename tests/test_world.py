"""The parking world with a real pybullet world: scenes, car model, cameras, shadows, env."""

import math

import numpy as np
import pytest

from scenarios.core import goal, lot
from scenarios.render.cameras import CAMERAS, project_points
from scenarios.core.scene import SceneSpec, generate_scene
from scenarios.render.sensors import CameraRig, bev_ground_truth, render_topview, world_to_topview
from scenarios.core.vehicle import VehicleParams, VehicleState, step
from scenarios.sim.world import GROUND, MARKING, TARGET_SLOT, VEHICLE, ParkingWorld


@pytest.fixture(scope="module")
def world():
    w = ParkingWorld(generate_scene(7, "3-9", 0))
    yield w
    w.close()


# ------------------------------------------------------------------ scenes
def test_same_seed_same_scene_and_pixels():
    a, b = generate_scene(11, "2-4", 1), generate_scene(11, "2-4", 1)
    assert a == b and a.to_json() == b.to_json()
    assert SceneSpec.from_json(a.to_json()) == a
    assert generate_scene(12, "2-4", 1) != a
    imgs = []
    for spec in (a, b):
        with ParkingWorld(spec) as w:
            w.reset(lot.start_pose("2-4", -4.8))
            imgs.append(CameraRig(w).render_camera(CAMERAS[0]).rgb)
    assert np.array_equal(imgs[0], imgs[1])


def test_target_free_and_car_count_in_range():
    counts = set()
    models = set()
    for seed in range(60):
        target = lot.TRAIN_SLOTS[seed % 16]
        spec = generate_scene(seed, target)
        assert target not in spec.occupied
        in_lot = [p for p in spec.parked if p.slot in lot.ALL_SLOTS]  # not the kerb's bays
        assert 21 <= len(in_lot) <= 63
        assert all(p.yaw in (0.0, math.pi) for p in spec.parked)
        counts.add(len(in_lot))
        models |= {p.model for p in spec.parked}
    assert len(counts) > 10 and len(models) >= 5


# ------------------------------------------------------------------ car model
def test_constant_steer_gives_predicted_turning_circle():
    p = VehicleParams()
    s = VehicleState(x=0.0, y=0.0, yaw=0.0)
    xs, ys = [], []
    for i in range(900):
        s = step(p, s, 0.2, 0.0, 0.5, False)
        if i > 200:
            xs.append(s.x)
            ys.append(s.y)
    xs, ys = np.array(xs), np.array(ys)
    # fit a circle (algebraic least squares) to the footprint centre's path
    A = np.c_[2 * xs, 2 * ys, np.ones_like(xs)]
    cx, cy, c = np.linalg.lstsq(A, xs ** 2 + ys ** 2, rcond=None)[0]
    r = math.sqrt(c + cx ** 2 + cy ** 2)
    assert r == pytest.approx(p.centre_turning_radius(0.5), rel=0.01)
    # steer > 0 turns left: the centre of the circle lies on the car's left (+y at start)
    assert cy > 0
    # the paper's 0.7 clamp: 49 deg of wheel, a tight circle
    assert p.turning_radius(0.7) == pytest.approx(2.875 / math.tan(math.radians(49)), rel=1e-9)


def test_braking_from_governed_speed_stops_in_predicted_distance():
    p = VehicleParams(speed_limit_kmh=7.5)
    s = VehicleState(x=0.0, y=0.0, yaw=0.0)
    for _ in range(120):
        s = step(p, s, 1.0, 0.0, 0.0, False)
    assert s.speed_kmh == pytest.approx(7.5, abs=1e-6)  # the governor holds the limit
    x0 = s.x
    for _ in range(60):
        s = step(p, s, 0.0, 1.0, 0.0, False)
    assert s.v == 0.0
    expected = p.stopping_distance(7.5 / 3.6)
    assert s.x - x0 == pytest.approx(expected, abs=0.5 * (7.5 / 3.6) * p.dt)


def test_governor_holds_limit_in_reverse_and_reverse_moves_backwards():
    p = VehicleParams(speed_limit_kmh=7.5)
    s = VehicleState(yaw=0.0)
    speeds = []
    for _ in range(300):
        s = step(p, s, 0.5, 0.0, 0.0, True)
        speeds.append(s.speed_kmh)
    assert s.v < 0 and s.x < 0
    assert max(speeds) <= 7.5 + 1e-9 and speeds[-1] > 7.4


def test_rolling_resistance_slows_a_coasting_car():
    p = VehicleParams()
    s = VehicleState(v=2.0)
    for _ in range(30):
        s = step(p, s, 0.0, 0.0, 0.0, False)
    assert s.v == pytest.approx(2.0 - p.rolling_decel * 1.0, abs=1e-6)


# ------------------------------------------------------------------ collisions
def test_drive_into_parked_car_reports_that_car():
    spec = generate_scene(5, "2-2", 0)
    victim = next(p for p in spec.parked if p.slot.startswith("2-") and p.slot != "2-1")
    s = lot.slot(victim.slot)
    with ParkingWorld(spec) as w:
        w.reset(lot.Pose2D(lot.AISLE_X, s.y, 0.0))  # in the aisle, nose towards row 2
        hits = ()
        for _ in range(200):
            r = w.step(throttle=0.3)
            if r.collided:
                hits = r.collisions
                break
        assert [h.name for h in hits] == [f"car {victim.slot}"] and hits[0].kind == "vehicle"
        # the nose touched the car's near end
        ego_front = w.state.x + w.params.length / 2
        assert ego_front == pytest.approx(s.x - victim.car_model.length / 2, abs=0.15)


def test_kerb_and_pole_collisions_and_lot_bounds():
    with ParkingWorld(SceneSpec(0, 0, "2-1")) as w:
        w.reset(lot.Pose2D(lot.LOT_X_MIN + 2.5, 192.0, math.pi))
        assert w.collisions() == () and w.in_lot()
        w.reset(lot.Pose2D(lot.LOT_X_MIN + 2.2, 192.0, math.pi))
        assert [c.kind for c in w.collisions()] == ["kerb"]
        light = lot.STREETLIGHTS[0]
        w.reset(lot.Pose2D(light.x + 2.0, light.y, 0.0))
        assert [c.name for c in w.collisions()] == ["streetlight 0"]
        w.reset(lot.Pose2D(lot.AISLE_X, lot.LOT_Y_MAX + 3.0, -math.pi / 2))
        assert not w.in_lot() and w.collisions() == ()


# ------------------------------------------------------------------ cameras
def test_known_points_project_where_segmentation_shows_them():
    spec = generate_scene(5, "2-2", 0)
    car = next(p for p in spec.parked if p.slot.startswith("2-") and p.slot not in ("2-1", "2-2"))
    s = lot.slot(car.slot)
    with ParkingWorld(spec) as w:
        pose = w.reset(lot.Pose2D(lot.AISLE_X, s.y + 0.3, 0.0))  # facing the car across the aisle
        rig = CameraRig(w)
        front = CAMERAS[0]
        frame = rig.render_camera(front)
        near_face = s.x - car.car_model.length / 2
        pts = np.array([[near_face, s.y, 0.6], [near_face, s.y - 0.4, 0.7]])
        for (u, v, z) in project_points(pts, front, pose):
            col, row = int(u), int(v)
            assert 0 <= col < 400 and 0 <= row < 300
            assert frame.classes[row, col] == VEHICLE
            assert frame.depth[row, col] == pytest.approx(z, abs=0.05)
        # a point of the aisle's asphalt 7 m ahead, looking along the aisle
        pose = w.reset(lot.Pose2D(lot.AISLE_X, s.y, math.pi / 2))
        frame = rig.render_camera(front)
        (u, v, z), = project_points(np.array([[pose.x - 0.5, pose.y + 7.0, 0.0]]), front, pose)
        assert frame.classes[int(v), int(u)] in (GROUND, MARKING)
        assert frame.depth[int(v), int(u)] == pytest.approx(z, rel=0.02)
        # the target slot surface seen by the left camera when parked beside it
        t = lot.slot("2-2")
        w.reset(lot.Pose2D(lot.AISLE_X, t.y - 0.5, -math.pi / 2))  # row 2 is on the left
        left = CAMERAS[1]
        fr = rig.render_camera(left)
        (u, v, _), = project_points(np.array([[t.x - 1.5, t.y, 0.0]]), left, w.state)
        assert fr.classes[int(v), int(u)] == TARGET_SLOT


def test_matrices_follow_the_documented_convention():
    front, left, right, rear = CAMERAS
    K = front.intrinsics()
    assert K[0, 0] == pytest.approx(400 / (2 * math.tan(math.radians(50))), rel=1e-9)
    assert (K[0, 2], K[1, 2]) == (200, 150)
    T = front.extrinsics()
    assert np.allclose(T[:3, 2], [1, 0, 0]) and np.allclose(T[:3, 3], [1.5, 0, 1.5])
    assert np.allclose(left.extrinsics()[:3, 3], [0, 0.8, 1.5])  # left = +y in our frame
    assert left.extrinsics()[1, 2] > 0.7 and left.extrinsics()[2, 2] < -0.6  # looks left+down
    assert np.allclose(rear.extrinsics()[:3, 2], [-math.cos(math.radians(30)), 0,
                                                   -math.sin(math.radians(30))], atol=1e-9)


def test_bev_ground_truth_places_target_and_cars():
    spec = generate_scene(3, "2-6", 0)
    t = lot.slot("2-6")
    pose = lot.Pose2D(lot.AISLE_X, t.y, math.pi / 2)  # heading +y: row 2 (x > aisle) is right
    bev = bev_ground_truth(spec, pose)
    assert bev.shape == (200, 200) and bev.dtype == np.uint8
    dx = t.x - lot.AISLE_X  # target lies dx metres to the right (ego -y)
    col = int((10 + dx) / 0.1)  # column index grows to the right
    assert bev[100, col] == 2
    assert (bev == 2).sum() == pytest.approx(5.5 * 3.1 / 0.01, rel=0.25)
    assert (bev == 1).sum() > 0


# ------------------------------------------------------------------ weather and shadows
def _slot_luminance(img, mapping, sid):
    s = lot.slot(sid)
    cols, rows = world_to_topview([s.x - 2.3, s.x + 2.3], [s.y + 1.2, s.y - 1.2], mapping)
    patch = img[int(rows[0]):int(rows[1]), int(cols[0]):int(cols[1])].astype(float)
    return patch.mean()


@pytest.mark.parametrize("renderer", ["egl", "tiny"])
@pytest.mark.parametrize("weather_id,slot_id", [(0, "3-9"), (1, "3-10"), (2, "3-8")])
def test_shadow_darkens_only_the_named_slot(renderer, weather_id, slot_id):
    """Top view with and without the shadow geometry, slot by slot (lighting cancels out)."""
    with ParkingWorld(SceneSpec(0, weather_id, "2-1"), renderer=renderer) as w:
        if renderer == "egl" and not w.use_egl:
            pytest.skip("EGL renderer unavailable here")
        shaded, mapping = render_topview(w)
        w.set_shadows_visible(False)
        clear, _ = render_topview(w)
    for sid in ("3-8", "3-9", "3-10"):
        ratio = _slot_luminance(shaded, mapping, sid) / _slot_luminance(clear, mapping, sid)
        if sid == slot_id:
            assert ratio < 0.98, (sid, ratio)
        else:
            assert ratio > 0.999, (sid, ratio)


def test_shadow_shows_in_the_cameras():
    """The shadow on 3-9 (weather 0) darkens what the left camera sees of the slot."""
    spec = SceneSpec(0, 0, "3-9")
    t = lot.slot("3-9")
    with ParkingWorld(spec) as w:
        w.reset(lot.Pose2D(lot.AISLE_X, t.y, math.pi / 2))  # row 3 (x < aisle) on the left
        rig = CameraRig(w)
        shaded = rig.render_camera(CAMERAS[1])
        w.set_shadows_visible(False)
        clear = rig.render_camera(CAMERAS[1])
    target = shaded.classes == TARGET_SLOT
    assert target.sum() > 500
    darker = shaded.rgb.astype(int).sum(-1) < clear.rgb.astype(int).sum(-1) - 30
    assert (darker & target).sum() > 200
    assert np.array_equal(shaded.classes, clear.classes)  # a shadow is ground, not a class


# ------------------------------------------------------------------ env
def test_gymnasium_env_passes_check_env():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import scenarios  # noqa: F401 - registers E2EParking-v0

    env = gym.make("E2EParking-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3, options={"target_slot": "2-4", "start_offset": -8.0})
    assert obs["images"].shape == (4, 300, 400, 3)
    t = lot.slot("2-4")
    # heading -y (start at -8 m CARLA = +8 m ours): row 2 (x > aisle) lies on the left
    assert obs["target"][1] == pytest.approx(t.x - lot.AISLE_X, abs=1e-4)
    env.close()


def test_env_terminates_on_collision():
    import gymnasium as gym

    env = gym.make("E2EParking-v0").unwrapped
    spec_seed = 5
    env.reset(seed=0, options={"target_slot": "2-2", "scene_seed": spec_seed,
                               "start_offset": 8.0})
    spec = env.world.spec
    occupied = next(p for p in spec.parked if p.slot.startswith("2-"))
    env.world.reset(lot.Pose2D(lot.AISLE_X, lot.slot(occupied.slot).y, 0.0))
    for _ in range(60):
        _, reward, terminated, truncated, info = env.step(np.array([0.5, 0, 0, 0], np.float32))
        if terminated:
            break
    assert terminated and not truncated and reward == -1.0
    assert info["collisions"] == [f"car {occupied.slot}"]
    env.close()


def test_goal_windows():
    s = lot.slot("2-3")
    e = goal.parking_error(s.x + 0.9, s.y - 0.5, math.pi + math.radians(9), "2-3")
    assert goal.SUCCESS_WINDOW.contains(e)
    e = goal.parking_error(s.x + 1.5, s.y, math.pi, "2-3")
    assert not goal.SUCCESS_WINDOW.contains(e) and goal.FAILURE_WINDOW.contains(e)


def test_parking_scene_cli(tmp_path, capsys):
    from scenarios.cli import main

    out = tmp_path / "scene"
    assert main(["--seed", "3", "--weather", "1", "--slot", "3-10", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    for cam in ("front", "left", "right", "rear"):
        assert {f"{cam}_rgb.png", f"{cam}_depth.png", f"{cam}_seg.png"} <= names
    assert {"scene.json", "topview.png"} <= names
    import json

    doc = json.loads((out / "scene.json").read_text())
    assert SceneSpec.from_dict(doc["scene"]) == generate_scene(3, "3-10", 1)
    assert main(["--seed", "3", "--slot", "9-9", "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
