"""The expert on whole schedules, scored with the paper's success rule
(docs/original-pipeline.md, "Closed-loop test").

The test protocol (16 test slots x 6 starts, seed = slot index) must give TSR 100 %, no
collision, APE <= 0.10 m, AOE <= 0.05 deg and APT <= 15 s on every task. The full gen2b /
gen1c collection presets are in the slow set.
"""

from __future__ import annotations

import statistics

import pytest

from controls.expert import simulate_route
from scenarios.tasks import presets
from scenarios.core.scene import generate_scene


def run_schedule(schedule):
    out = []
    for r in schedule:
        spec = generate_scene(r.seed, r.target_slot, r.weather)
        out.append((r, simulate_route(spec, r.target_slot, r.start_pose, r.style,
                                      r.speed_limit_kmh)))
    return out


def _failures(results, ape=0.10, aoe=0.05, apt=None):
    bad = []
    for r, res in results:
        if (not res.parked or res.position_error_m > ape or res.orientation_error_deg > aoe
                or (apt is not None and res.park_time_s > apt)):
            bad.append((r.route_id, res.outcome_name, res.collided_with, res.park_time_s,
                        res.position_error_m, res.orientation_error_deg))
    return bad


@pytest.mark.parametrize("whole_car_inside", [False, True])
def test_test_protocol_meets_the_targets(whole_car_inside):
    sched = presets.get_schedule("test", whole_car_inside=whole_car_inside)
    assert len(sched) == 96
    results = run_schedule(sched)
    assert _failures(results, apt=15.0) == []
    assert statistics.mean(res.park_time_s for _, res in results) <= 15.0
    assert max(res.max_speed_kmh for _, res in results) <= 7.5


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["gen2b", "gen1c"])
def test_collection_preset_routes_all_park(preset):
    results = run_schedule(presets.get_schedule(preset))
    assert len(results) == len(presets.get_schedule(preset))
    assert _failures(results) == []
