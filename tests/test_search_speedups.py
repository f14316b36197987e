"""The search's speed-ups (issue 36) make the same plans as the search before them
(``search.SPEEDUPS = False``): nose-in and parallel start plans, recovery re-plans; a search
remembered from another task (``search._SEARCHES``) gives the plan a fresh one gives."""
import numpy as np
import pytest

from controls.expert import Expert, reeds_shepp as rs
from controls.expert import search
from controls.expert.collision import DistanceField, Footprint, Raster
from scenarios.core import lot
from scenarios.tasks.presets import protocol_schedule
from scenarios.core.scene import generate_scene, obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleParams, VehicleState


def _plan(route, fast: bool, keep: bool = False):
    search.SPEEDUPS = fast
    if not keep:
        search._SEARCHES.clear()
    try:
        spec = generate_scene(route.seed, route.target_slot, route.weather)
        return Expert(spec, route.target_slot, route.start_pose, route.style,
                      route.speed_limit_kmh, manoeuvre=route.manoeuvre).plan()
    finally:
        search.SPEEDUPS = True


def _same(a, b):
    assert len(a.legs) == len(b.legs) and a.trajectory.shape == b.trajectory.shape
    for la, lb in zip(a.legs, b.legs):
        assert la.direction == lb.direction
        np.testing.assert_allclose(la.xy, lb.xy, atol=1e-9, rtol=0)
    np.testing.assert_allclose(a.trajectory, b.trajectory, atol=1e-9, rtol=0)


@pytest.mark.parametrize("k", [0, 7, 30, 55])
def test_nose_in_plans_are_the_old_searchs(k):
    route = protocol_schedule(lot.NOSE_IN).routes[k]
    _same(_plan(route, False), _plan(route, True))


def test_parallel_plan_is_the_old_searchs_and_a_remembered_search_the_same():
    routes = [r for r in protocol_schedule(lot.PARALLEL).routes if r.target_slot == "P-1"]
    ahead, behind = routes[3], routes[1]
    _same(_plan(ahead, False), _plan(ahead, True))
    cold = _plan(behind, True)
    search._SEARCHES.clear()
    _plan(routes[0], True, keep=True)  # far-behind first: its stagings are behind's too
    n = len(search._SEARCHES)
    warm = _plan(behind, True, keep=True)
    assert len(search._SEARCHES) == n  # every search of behind's plan was remembered
    _same(cold, warm)


def test_recovery_replans_are_the_old_searchs():
    spec = generate_scene(3, "2-7", 0)
    start = lot.start_pose("2-7", 6.0)
    for st in (VehicleState(start.x, start.y, start.yaw + 0.5),  # askew in the aisle
               VehicleState(start.x + 0.3, start.y - 2.0, start.yaw - 0.4, v=0.8)):
        plans = []
        for fast in (False, True):
            search.SPEEDUPS = fast
            search._SEARCHES.clear()
            try:
                plans.append(Expert(spec, "2-7", start).replanner().plan(st, fast_path=False))
            finally:
                search.SPEEDUPS = True
        _same(*plans)


def test_fast_heuristic_and_raster_answer_as_the_old_ones():
    rng = np.random.default_rng(0)
    for x, y, phi in rng.uniform(-6, 6, (500, 3)):
        assert rs.shortest_length(x, y, phi) == rs.shortest_length_of_words(x, y, phi)
    spec = generate_scene(2, "P-5", 0)
    obs = obstacle_boxes(obstacles(spec))
    s = lot.slot("P-5")
    field = DistanceField(obs, (s.x - 12, s.x + 12, s.y - 4, s.y + 8), 1.3)
    raster = Raster(field, 0.8)
    px, py = rng.uniform(s.x - 14, s.x + 14, 20000), rng.uniform(s.y - 6, s.y + 10, 20000)
    i = np.floor((px - field.x0) / field.res).astype(np.int64)
    j = np.floor((py - field.y0) / field.res).astype(np.int64)
    nx, ny = field.dist.shape
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    old = ~inside  # the look-up before the border: outside the region is blocked
    old[inside] = field.dist[i[inside], j[inside]] <= 0.8
    assert np.array_equal(raster.hits(px, py), old) and 0 < old.sum() < len(px)
    assert (~inside).any()


@pytest.mark.parametrize("seed, slot", [(2, "P-5"), (3, "2-7")])
def test_compiled_footprint_and_shots_answer_as_numpy_does(seed, slot):
    """controls/expert/kernels.py against the NumPy footprint test (the search before issue
    36), pose by pose: at the footprint's own margin (both rasters), a smaller one (the outer
    raster only) and a larger one (no raster); and a shot's chunked test from its end."""
    rng = np.random.default_rng(seed)
    obs = obstacle_boxes(obstacles(generate_scene(seed, slot, 0)))
    s = lot.slot(slot)
    field = DistanceField(obs, (s.x - 12, s.x + 12, s.y - 8, s.y + 8), 1.3)
    params = VehicleParams()
    hits = 0
    for margin in (0.2, 0.3):
        old = Footprint(obs, field, params, margin, compiled=False)
        new = Footprint(obs, field, params, margin)
        for grow in (None, 0.1, 0.45):
            for _ in range(60):
                poses = np.column_stack([rng.uniform(s.x - 8, s.x + 8, 40),
                                         rng.uniform(s.y - 5, s.y + 5, 40),
                                         rng.uniform(-4, 4, 40)])
                want = old.collides(poses, grow)
                assert np.array_equal(new.collides(poses, grow), want)
                hits += int(want.sum())
                chunked = any(old.collides(poses[max(hi - 16, 0):hi]).any()
                              for hi in range(40, 0, -16))
                assert new.shot_hits(poses, 16) == chunked
    assert 0 < hits < 2 * 3 * 60 * 40  # both answers met


def test_compiled_words_are_the_verified_words():
    """reeds_shepp.words (compiled) verify: every word ends on its target (to 1e-6)."""
    rng = np.random.default_rng(1)
    for x, y, phi in rng.uniform(-6, 6, (300, 3)):
        paths = rs.candidates(x, y, phi)
        assert paths and all(abs(s.length) > rs.ZERO for p in paths for s in p)
        for p in paths:
            ex, ey, ephi = rs.end_pose(p)
            assert abs(ex - x) < 1e-6 and abs(ey - y) < 1e-6
            assert abs(rs.mod2pi(ephi - phi)) < 1e-6
        assert min(rs.length(p) for p in paths) >= rs.shortest_length(x, y, phi) - 1e-9
