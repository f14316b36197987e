"""The search's speed-ups (issue 36) make the same plans as the search before them
(``search.SPEEDUPS = False``): nose-in and parallel start plans, recovery re-plans; a search
remembered from another task (``search._SEARCHES``) gives the plan a fresh one gives."""
import numpy as np
import pytest

from controls.expert import Expert, reeds_shepp as rs
from controls.expert import search
from controls.expert.collision import DistanceField, Raster
from scenarios.core import lot
from scenarios.tasks.presets import protocol_schedule
from scenarios.core.scene import generate_scene, obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleState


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
