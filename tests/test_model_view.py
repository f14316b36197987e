"""The model-view render path made cheap, with the same outputs as before.

Each fast path is checked against the code it replaced, copied here verbatim as the
reference (``_old_*``): the BEV ground truth on real scenes with the real moving agents of
:mod:`scenarios.core.agents` (to the bit, at the 200 x 200 grid, other grids, and the model grid
through ``block``), :meth:`SensorProfile.reduce` (rounding included) on real GL-drawn images
and on edge-case arrays, and whole route files rendered by :func:`render_route` (the
frames buffered and written in blocks) against the old per-frame loop (every dataset,
attribute and storage property the same), real pybullet worlds, real HDF5 files.
"""

from __future__ import annotations

import math
import shutil

import h5py
import numpy as np
import pytest

from collector.dataset import rerender
from collector.dataset.rerender import (REPLAY_GRID_S, FrameBlock, WorldCache, render_route,
                                        replay_agents)
from collector.dataset.routefile import CAMERA_NAMES, RouteFile, RouteFileError, rendering_path
from collector.dataset.routewriter import open_for_sensors
from scenarios.core import lot
from scenarios.core.agents import for_task, poses_at
from scenarios.core.geometry import ego_to_world, points_in_box
from scenarios.render.profiles import FULL, get_profile, model_view, profile_of, reduce_bev
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.scene import SceneSpec, generate_scene
from scenarios.render.sensors import agent_boxes, bev_cell_centres, bev_ground_truth
from scenarios.core.vehicle import VehicleState


# --------------------------------------------------------------------------- references
def _old_bev_ground_truth(spec, pose, size=200, res=0.1, agents=(), agent_poses=None):
    """scenarios.render.sensors.bev_ground_truth before: every box tested on the whole grid."""
    boxes, replaced = agent_boxes(agents, agent_poses if agent_poses is not None
                                  else np.zeros((len(agents), 4)))
    ex, ey = bev_cell_centres(size, res)
    wx, wy = ego_to_world(ex, ey, pose.x, pose.y, pose.yaw)
    out = np.zeros((size, size), dtype=np.uint8)
    reach = size * res / 2 * math.sqrt(2) + 3.5
    t = lot.slot(spec.target_slot)
    if math.hypot(t.x - pose.x, t.y - pose.y) < reach:
        out[points_in_box(wx, wy, t.x, t.y, 0.0, t.length / 2, t.width / 2)] = 2
    for car in spec.parked:
        p = car.pose
        if math.hypot(p.x - pose.x, p.y - pose.y) > reach or car.slot in replaced:
            continue
        m = car.car_model
        out[points_in_box(wx, wy, p.x, p.y, p.yaw, m.length / 2, m.width / 2)] = 1
    for x, y, yaw, hl, hw in boxes:
        if math.hypot(x - pose.x, y - pose.y) <= reach:
            out[points_in_box(wx, wy, x, y, yaw, hl, hw)] = 1
    return out


def _old_reduce(profile, rgb, depth=None, classes=None):
    """SensorProfile.reduce before: a uint16 sum over the two block axes."""
    s = profile.supersample
    if s == 1:
        return rgb, depth, classes
    rgb = np.asarray(rgb)
    *lead, hs, ws, c = rgb.shape
    h, w = hs // s, ws // s
    blocks = rgb.reshape(*lead, h, s, w, s, c).astype(np.uint16)
    out = (blocks.sum(axis=(-4, -2)) + s * s // 2) // (s * s)
    pick = np.s_[..., s // 2::s, s // 2::s]
    return (out.astype(np.uint8), None if depth is None else np.ascontiguousarray(depth[pick]),
            None if classes is None else np.ascontiguousarray(classes[pick]))


def _old_render_route(path, profile, cache):
    """render_route's loop before: stack, the 0.1 m BEV, reduce, one write per frame."""
    with RouteFile(path) as rf:
        spec = SceneSpec.from_dict(rf.scene_spec)
        pose = rf.frames["pose"][()]
        times = rf.frames["time"][()]
        agents = replay_agents(rf.agents, rf.agent_poses())
    world = cache.world(spec)
    with open_for_sensors(path) as sw:
        rig = cache.rig(world, profile.render_cameras())
        sw.set_profile(profile.name, profile.bev_res, f"{profile.width}x{profile.height}")
        sw.write_camera_params(np.stack([c.intrinsics() for c in profile.cameras()]
                                        ).astype(np.float32), rig.extrinsics())
        world.set_agents(agents)
        for i in range(len(pose)):
            state = VehicleState(x=float(pose[i, 0]), y=float(pose[i, 1]), yaw=float(pose[i, 5]))
            world.set_state(state)
            world.time = float(times[i]) if not agents else i * REPLAY_GRID_S
            views = rig.render(state)
            rgb = np.stack([views[c].rgb for c in CAMERA_NAMES])
            depth = np.stack([views[c].depth for c in CAMERA_NAMES])
            classes = np.stack([views[c].classes for c in CAMERA_NAMES])
            bev = _old_bev_ground_truth(spec, state, agents=agents,
                                        agent_poses=world.agent_poses())
            rgb, depth, classes = _old_reduce(profile, rgb, depth, classes)
            bev = reduce_bev(bev, profile.bev_size)
            sw.write_sensors(i, rgb=rgb, depth=depth, classes=classes, bev=bev)


def _assert_same_file(a_path, b_path) -> None:
    """Every group, dataset (values, dtype, shape, chunks, filter) and attribute the same
    (``created`` aside: the time the drive was recorded is copied, never rewritten)."""
    with h5py.File(a_path) as a, h5py.File(b_path) as b:
        def walk(g, h, where):
            assert sorted(g.keys()) == sorted(h.keys()), where
            ga, ha = dict(g.attrs), dict(h.attrs)
            assert sorted(ga) == sorted(ha), where
            for k in ga:
                assert np.array_equal(np.asarray(ga[k]), np.asarray(ha[k])), (where, k)
            for k in g:
                x, y = g[k], h[k]
                if isinstance(x, h5py.Group):
                    walk(x, y, f"{where}/{k}")
                    continue
                assert (x.shape, x.dtype, x.chunks, x.compression, x.maxshape) == \
                    (y.shape, y.dtype, y.chunks, y.compression, y.maxshape), (where, k)
                assert np.array_equal(x[()], y[()], equal_nan=x.dtype.kind == "f"), (where, k)
        walk(a, b, "")


# --------------------------------------------------------------------------- BEV
def _scenes():
    """Real scenes with their task's real moving agents (0..8 of them)."""
    out = []
    for k, seed in enumerate((1, 3, 5, 8, 11)):
        target = lot.ALL_SLOTS[(seed * 7) % len(lot.ALL_SLOTS)]
        spec = generate_scene(seed, target)
        task = TaskSpec(f"t{seed}", "x", "train", seed, target, 0, "flexible",
                         lot.start_pose(target, -8.0), agents=(0, 2, 4, 8, 6)[k])
        out.append((spec, task, for_task(task, spec)))
    return out


def _poses(task, rng, n):
    """The task's start, poses on slots and in the aisles, any yaw, and off the lot."""
    p = task.start_pose
    poses = [VehicleState(x=p.x, y=p.y, yaw=p.yaw)]
    t = lot.slot(task.target_slot)
    poses.append(VehicleState(x=t.x, y=t.y, yaw=math.pi / 2))  # parked in it
    for k in range(n):
        x = rng.uniform(lot.LOT_X_MIN - 6, lot.LOT_X_MAX + 6)
        y = rng.uniform(lot.LOT_Y_MIN - 6, lot.ROAD_Y_MAX + 3)
        yaw = rng.uniform(-math.pi, math.pi) if k % 3 else float(rng.choice(
            [0.0, math.pi / 2, -math.pi / 2, math.pi]))
        poses.append(VehicleState(x=float(x), y=float(y), yaw=float(yaw)))
    return poses


def test_bev_ground_truth_is_the_same_to_the_bit_with_and_without_agents():
    rng = np.random.default_rng(7)
    n = painted = with_agents = 0
    for spec, task, agents in _scenes():
        dicts = [a.to_dict() for a in agents]
        for j, pose in enumerate(_poses(task, rng, 6)):
            ap = poses_at(agents, float(rng.uniform(0.0, 12.0))) if agents else None
            kws = [{}, {"agents": agents, "agent_poses": ap}]
            if j == 0:  # the agents as a route file's agents_json holds them
                kws.append({"agents": dicts, "agent_poses": ap})
            for kw in kws:
                old = _old_bev_ground_truth(spec, pose, **kw)
                new = bev_ground_truth(spec, pose, **kw)
                assert new.dtype == np.uint8 and new.shape == (200, 200)
                assert np.array_equal(old, new), (spec.seed, pose)
                # the model grid straight from the geometry: the block max of the 0.1 m one
                for block in (2, 4, 5):
                    assert np.array_equal(bev_ground_truth(spec, pose, block=block, **kw),
                                          reduce_bev(old, 200 // block)), block
                n += 1
                painted += bool(old.any())
            if agents:
                with_agents += not np.array_equal(
                    _old_bev_ground_truth(spec, pose),
                    _old_bev_ground_truth(spec, pose, agents=agents, agent_poses=ap))
    assert n >= 80 and painted > n // 3 and with_agents >= 3  # the cases hold cars and agents


@pytest.mark.parametrize("size, res", [(50, 0.4), (64, 0.3125), (120, 0.1), (256, 0.05)])
def test_bev_ground_truth_other_grids(size, res):
    rng = np.random.default_rng(size)
    for spec, task, agents in _scenes()[2:4]:
        for pose in _poses(task, rng, 2):
            ap = poses_at(agents, 3.0) if agents else None
            assert np.array_equal(
                _old_bev_ground_truth(spec, pose, size, res, agents, ap),
                bev_ground_truth(spec, pose, size, res, agents, ap))


def test_the_profiles_bev_block():
    assert FULL.bev_block == 1 and get_profile("paper").bev_block == 1
    assert get_profile("cpu").bev_block == 4
    assert get_profile("view256-64px-bev100x0.2m").bev_block == 2


# --------------------------------------------------------------------------- reduce
def test_reduce_is_the_same_as_before_on_arrays():
    rng = np.random.default_rng(3)
    for s in (1, 2, 3, 4, 8):
        p = model_view(256, 12, 50, 0.4, supersample=s)
        for lead in ((), (3, 4)):
            shape = (*lead, 12 * s, 12 * s)
            depth = rng.random(shape).astype(np.float32)
            classes = rng.integers(0, 9, shape, dtype=np.uint8)
            half = np.zeros((*shape, 3), np.uint8)  # each block's mean 0.5 (s even)
            half[..., ::s, ::s, :] = s * s // 2
            for rgb in (rng.integers(0, 256, (*shape, 3), dtype=np.uint8),
                        np.full((*shape, 3), 255, np.uint8), np.zeros((*shape, 3), np.uint8),
                        half, (np.indices((*shape, 3)).sum(axis=0) % 2 * 255).astype(np.uint8)):
                old = _old_reduce(p, rgb, depth, classes)
                new = p.reduce(rgb, depth, classes)
                for a, b in zip(old, new):
                    assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
                    assert b.flags.c_contiguous
                assert np.array_equal(p.reduce(rgb)[0], old[0]) and p.reduce(rgb)[1] is None


@pytest.fixture(scope="module")
def world_cache():
    cache = WorldCache()
    yield cache
    cache.close()


def test_reduce_is_the_same_as_before_on_rendered_images(world_cache):
    """The cpu profile's four cameras, drawn at 96 px on the real renderer (the scene of
    the routes below: one world for the module)."""
    world = world_cache.world(generate_scene(1, "2-4"))
    for name in ("cpu",):
        p = get_profile(name)
        rig = world_cache.rig(world, p.render_cameras())
        p0 = lot.start_pose("2-4", -8.0)
        for k in range(2):
            state = VehicleState(x=p0.x + k, y=p0.y, yaw=p0.yaw + 0.2 * k)
            world.set_state(state)
            views = rig.render(state)
            arrays = [np.stack([getattr(views[c], f) for c in CAMERA_NAMES])
                      for f in ("rgb", "depth", "classes")]
            for a, b in zip(_old_reduce(p, *arrays), p.reduce(*arrays)):
                assert np.array_equal(a, b)


# --------------------------------------------------------------------------- route files
@pytest.fixture(scope="module")
def agents_route(tmp_path_factory):
    """17 frames of a real expert drive with 4 moving agents (the leaving car among
    them), drive_only."""
    from tests.routes_fixture import record_route

    return record_route(tmp_path_factory.mktemp("mv") / "agents.h5", seed=1, slot_id="2-4",
                        max_frames=17, sensors=False, agents=4)


@pytest.mark.parametrize("which", ["short", "agents"])
@pytest.mark.parametrize("profile", ["cpu", "full"])
def test_render_route_writes_the_same_file_as_the_per_frame_loop(
        which, profile, recorded_routes, agents_route, world_cache, tmp_path, monkeypatch):
    src = recorded_routes.short if which == "short" else agents_route
    if which == "agents":
        with RouteFile(src) as rf:
            assert len(rf.agents) >= 2 and any(a.get("replaces") for a in rf.agents)
    old, new = tmp_path / "old.h5", tmp_path / "new.h5"
    shutil.copyfile(src, old)
    shutil.copyfile(src, new)
    with RouteFile(src) as rf:
        p = get_profile("cpu") if profile == "cpu" else profile_of(rf.attrs)
        frame_bytes = 4 * p.width * p.height * 8 + p.bev_size ** 2
    if profile == "full":  # blocks of 5 frames and a last one of 2: more than one write
        monkeypatch.setattr(rerender, "FRAME_BLOCK_BYTES", 5 * frame_bytes + 1)
    _old_render_route(old, p, world_cache)
    calls = []
    real = rerender.FrameBlock.flush

    def counting(self):
        calls.append(self.count)
        real(self)
    monkeypatch.setattr(rerender.FrameBlock, "flush", counting)
    res = render_route(new, profile=p, world_cache=world_cache)
    assert res.frames == 17
    assert [c for c in calls if c] == ([17] if profile == "cpu" else [5, 5, 5, 2])
    _assert_same_file(old, new)
    with RouteFile(new) as rf:
        assert rf.is_complete and rf.bev.shape == (17, p.bev_size, p.bev_size)


def test_a_failed_render_leaves_the_route_as_it_was(recorded_routes, world_cache, tmp_path):
    path = tmp_path / "r.h5"
    shutil.copyfile(recorded_routes.short, path)
    before = path.read_bytes()

    def stop(i, n):
        if i == 9:
            raise RuntimeError("renderer died")
    with pytest.raises(RuntimeError, match="renderer died"):
        render_route(path, profile=get_profile("cpu"), world_cache=world_cache,
                     progress=stop)
    assert path.read_bytes() == before and not rendering_path(path).exists()


def test_write_frames_checks_its_range(recorded_routes, tmp_path):
    path = tmp_path / "r.h5"
    shutil.copyfile(recorded_routes.short, path)
    z = {"rgb": np.zeros((4, 4, 8, 8, 3), np.uint8), "depth": np.zeros((4, 4, 8, 8)),
         "classes": np.zeros((4, 4, 8, 8), np.uint8), "bev": np.zeros((4, 50, 50), np.uint8)}
    sw = open_for_sensors(path)
    try:
        with pytest.raises(RouteFileError, match="outside"):
            sw.write_frames(15, **z)
        with pytest.raises(RouteFileError, match="outside"):
            sw.write_frames(-1, **z)
        with pytest.raises(RouteFileError, match=r"\(N,4,H,W,3\)"):
            sw.write_frames(0, **{**z, "rgb": z["rgb"][0]})
        sw.write_frames(13, **z)
        assert sw._sensors.written == {13, 14, 15, 16}
    finally:
        sw.discard()


def test_frame_block_takes_frames_in_order(tmp_path):
    class Sink:
        def __init__(self):
            self.blocks = []

        def write_frames(self, start, **arrays):
            self.blocks.append((start, {k: v.copy() for k, v in arrays.items()}))
    sink = Sink()
    fb = FrameBlock(sink, 7, max_bytes=3 * (12 + 4 * 4 + 2 + 1))
    frames = [(np.full((3, 4), i, np.uint8), np.full(4, i, np.float32),
               np.full(2, i, np.uint8), np.full(1, i, np.uint8)) for i in range(7)]
    for i, f in enumerate(frames):
        fb.add(i, *f)
    fb.flush()
    assert [(s, len(a["rgb"])) for s, a in sink.blocks] == [(0, 3), (3, 3), (6, 1)]
    got = np.concatenate([a["depth"] for _, a in sink.blocks])
    assert np.array_equal(got[:, 0], np.arange(7))
    with pytest.raises(ValueError, match="out of order"):
        fb.add(3, *frames[3])
