"""The scenario scheduler: the paper's five dataset presets, task specs and schedules."""

import json
import math
import os
import subprocess
import sys
from collections import Counter, defaultdict

import pytest

from scenarios.core import lot
from scenarios.tasks.presets import (PRESET_NAMES, SCHEDULE_NAMES, ScheduleError, UnknownScheduleError,
                               get_schedule)
from scenarios.tasks.taskspec import (FLEX_MAX, FLEX_MIN, POSITION_OFFSETS_CARLA, POSITIONS, TaskSpec,
                              TaskSpecError, Schedule, pose_in_lot_along_aisle)
from scenarios.core.vehicle import VehicleParams

# The paper's table "tab:trajectories", typed in: {preset: {row: (train, val)}}.
PAPER_TOTALS = {"gen1a": (96, 32), "gen1b": (192, 64), "gen1c": (216, 72),
                "gen2a": (192, 64), "gen2b": (248, 104)}
PAPER_ROWS = {
    "gen1a": {"seeds 0-15": (96, 32)},
    "gen1b": {"seeds 0-15": (96, 32), "seeds 16-31": (96, 32)},
    "gen1c": {"seeds 0-15": (96, 32), "seeds 16-31": (96, 32), "shadow 3-8": (12, 4),
              "shadow 3-10": (12, 4)},
    "gen2a": {"seeds 0-15": (96, 32), "seeds 16-143": (96, 32)},
    "gen2b": {"seeds 0-15": (96, 32), "seeds 16-31": (96, 32), "seeds 32-47": (32, 32),
              "shadow 3-8": (12, 4), "shadow 3-10": (12, 4)},
}
# What each row means, checked on the routes' own fields.
ROW_SEEDS = {"seeds 0-15": range(0, 16), "seeds 16-31": range(16, 32),
             "seeds 32-47": range(32, 48), "seeds 16-143": range(16, 144),
             "shadow 3-8": (11, 27), "shadow 3-10": (12, 28)}
SHADOW_ROWS = {"shadow 3-8": ("3-8", 2), "shadow 3-10": ("3-10", 1)}


@pytest.fixture(scope="module")
def schedules():
    return {name: get_schedule(name) for name in PRESET_NAMES}


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_totals_match_the_paper(schedules, name):
    s = schedules[name]
    assert (len(s.train), len(s.val)) == PAPER_TOTALS[name]
    assert len(s.test) == 0


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_rows_of_the_trajectory_table(schedules, name):
    s = schedules[name]
    got = {g: (c["train"], c["val"]) for g, c in s.counts_per_group().items()}
    assert got == PAPER_ROWS[name]
    for r in s:
        assert r.seed in ROW_SEEDS[r.group], r.route_id
        if r.group in SHADOW_ROWS:
            assert (r.target_slot, r.weather) == SHADOW_ROWS[r.group]


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_seeds_are_bound_to_slots(schedules, name):
    for r in schedules[name]:
        assert r.target_slot == lot.TRAIN_SLOTS[r.seed % 16], r.route_id


def test_gen2a_first_slot_gets_every_sixteenth_seed(schedules):
    # paper footnote: seeds 16, 32, ..., 128 go to the first parking slot
    seeds = sorted({r.seed for r in schedules["gen2a"] if r.target_slot == "2-2"})
    assert seeds == [0, 16, 32, 48, 64, 80, 96, 112, 128]


def test_gen2a_weather_settings_table(schedules):
    # paper table "tab:weather_settings": (weather, split, start) -> seed range
    cells = defaultdict(set)
    for r in schedules["gen2a"]:
        if r.seed >= 16:
            cells[(r.weather, r.split, r.start)].add(r.seed)
    base = [r for r in schedules["gen2a"] if r.seed < 16]
    assert {r.weather for r in base} == {0}
    expected = {
        (1, "train", "far-left"): range(16, 32), (1, "train", "middle-left"): range(32, 48),
        (1, "train", "near-left"): range(48, 64), (1, "val", "flexible"): range(64, 80),
        (2, "train", "near-right"): range(80, 96), (2, "train", "middle-right"): range(96, 112),
        (2, "train", "far-right"): range(112, 128), (2, "val", "flexible"): range(128, 144),
    }
    edge = {r.seed for r in schedules["gen2a"] if r.seed >= 16 and r.start == "edge"}
    cells[(1, "train", "far-left")] |= edge  # far-left routes of 2-2 / 3-2 moved to the edge
    cells[(1, "train", "edge")] -= edge
    assert {k: v for k, v in cells.items() if v} == {k: set(v) for k, v in expected.items()}


def test_shadow_footnotes(schedules):
    def seeds(name, slot_id, w, split, origin=None):
        return sorted(r.seed for r in schedules[name] if r.target_slot == slot_id
                      and r.weather == w and r.split == split
                      and (origin is None or r.origin == origin))

    # gen2a: shadow routes are part of seeds 16-143, (3 / 1) each
    assert seeds("gen2a", "3-8", 2, "train") == [91, 107, 123]
    assert seeds("gen2a", "3-8", 2, "val") == [139]
    assert seeds("gen2a", "3-10", 1, "train") == [28, 44, 60]
    assert seeds("gen2a", "3-10", 1, "val") == [76]
    # gen2b keeps two of the gen2a 3-10 shadow routes: seed 28 train, seed 44 val (1 / 1)
    assert seeds("gen2b", "3-10", 1, "train", origin="gen2a") == [28]
    assert seeds("gen2b", "3-10", 1, "val", origin="gen2a") == [44]


@pytest.mark.parametrize("name", SCHEDULE_NAMES)
def test_every_start_inside_the_lot_heading_along_the_aisle_to_the_goal(name):
    s = get_schedule(name)
    for r in s:
        p = r.start_pose
        if r.slot_kind == lot.PARALLEL:  # on the road lane, heading -x (tests/test_kinds.py)
            assert lot.on_road(p.x, p.y) and p.y == lot.PARALLEL_LANE_Y, r.route_id
            continue
        assert pose_in_lot_along_aisle(p), r.route_id
        assert lot.in_lot(p.x, p.y), r.route_id
        assert p.x == pytest.approx(lot.AISLE_X)
        # heads towards the goal along the aisle: -y when it starts above the goal's y
        assert math.copysign(1.0, p.yaw) == (-1.0 if p.y > r.slot.y else 1.0), r.route_id


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_six_positions_are_exact_offsets_and_flexible_in_their_half(schedules, name):
    for r in schedules[name]:
        off = r.start_offset_carla
        if r.start in POSITION_OFFSETS_CARLA:
            assert off == pytest.approx(POSITION_OFFSETS_CARLA[r.start], abs=1e-9)
        elif r.start == "flexible":
            assert FLEX_MIN <= abs(off) <= FLEX_MAX
            if r.route_id.endswith("flexible-left"):
                assert off < 0
            if r.route_id.endswith("flexible-right"):
                assert off > 0


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_training_scenes_have_the_six_position_layout(schedules, name):
    # every scene with 8 routes: six training starts (edge ones stand in for a left one)
    # and two flexible validation starts, one on each half
    by_scene = defaultdict(list)
    for r in schedules[name]:
        by_scene[(r.origin, r.seed, r.target_slot, r.weather)].append(r)
    full = [rs for rs in by_scene.values() if len(rs) == 8]
    assert len(full) * 8 >= 128
    for rs in full:
        train = [r for r in rs if r.split == "train"]
        val = [r for r in rs if r.split == "val"]
        assert len(train) == 6 and len(val) == 2
        assert sorted(r.start_offset_carla < 0 for r in val) == [False, True]
        named = {r.start for r in train if r.start != "edge"}
        replaced = {r.route_id.rsplit("-edge-", 1)[1] for r in train if r.start == "edge"}
        assert named | replaced == set(POSITIONS) and not named & replaced


def test_flexible_offsets_vary_between_routes(schedules):
    offs = [r.start_offset_carla for r in schedules["gen1b"] if r.start == "flexible"]
    assert len(set(offs)) > 0.9 * len(offs)


def test_gen1_edge_starts(schedules):
    for name, n in (("gen1a", 6), ("gen1b", 10), ("gen1c", 10)):
        edge = [r for r in schedules[name] if r.start == "edge"]
        assert len(edge) == n
        for r in edge:
            assert r.target_slot in ("2-2", "3-2") and r.style == "gen1"
            # the car's centre on the lot edge: half the car on the road
            assert r.start_pose.y == pytest.approx(lot.LOT_Y_MAX, abs=1e-9)
            assert r.start_pose.y <= lot.LOT_Y_MAX
            assert r.start_pose.yaw == pytest.approx(-math.pi / 2)


def test_gen2_edge_starts_keep_the_whole_car_inside(schedules):
    half = VehicleParams().length / 2
    for name, n in (("gen2a", 4), ("gen2b", 6)):
        edge = [r for r in schedules[name] if r.start == "edge"]
        assert len(edge) == n
        for r in edge:
            assert r.target_slot in ("2-2", "3-2") and r.style == "gen2"
            rear = r.start_pose.y + half  # heading -y: the rear faces the edge
            assert lot.LOT_Y_MAX - 0.5 < rear < lot.LOT_Y_MAX


def test_styles_follow_the_generation(schedules):
    for name, s in schedules.items():
        assert {r.style for r in s} == {name[:4]}


def test_route_ids_unique_and_identical_across_runs(schedules):
    for name in PRESET_NAMES:
        a, b = schedules[name], get_schedule(name)
        assert len({r.route_id for r in a}) == len(a)
        assert a == b


def test_route_ids_and_poses_identical_in_a_fresh_interpreter(schedules):
    # a different hash seed must not change ids or flexible poses
    code = ("import json; from scenarios.tasks.presets import get_schedule; "
            "print(json.dumps([(r.route_id, r.start_pose.to_list()) "
            "for r in get_schedule('gen2b')]))")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True).stdout
    here = [[r.route_id, r.start_pose.to_list()] for r in schedules["gen2b"]]
    assert json.loads(out) == here


def test_index_is_the_position_in_the_schedule(schedules):
    for s in schedules.values():
        assert [r.index for r in s] == list(range(len(s)))
        assert {r.preset for r in s} == {s.name}


@pytest.mark.parametrize("child,parent", [("gen1b", "gen1a"), ("gen1c", "gen1b")])
def test_gen1_presets_inherit_their_parent(schedules, child, parent):
    kids = {r.route_id: r for r in schedules[child]}
    for r in schedules[parent]:
        k = kids[r.route_id]
        assert (k.start_pose, k.split, k.seed, k.target_slot, k.weather, k.start) == \
            (r.start_pose, r.split, r.seed, r.target_slot, r.weather, r.start)


def test_gen2b_keeps_160_gen2a_routes_unchanged(schedules):
    gen2a = {r.route_id: r for r in schedules["gen2a"]}
    kept = [r for r in schedules["gen2b"] if r.origin == "gen2a"]
    assert len(kept) == 160
    assert Counter(r.group for r in kept) == {"seeds 0-15": 128, "seeds 16-31": 16,
                                              "seeds 32-47": 16}
    for r in kept:
        a = gen2a[r.route_id]
        assert (r.start_pose, r.seed, r.target_slot, r.weather, r.start, r.style) == \
            (a.start_pose, a.seed, a.target_slot, a.weather, a.start, a.style)
    # far-left of 16-31 stays train; middle-left of 32-47 becomes validation in gen2b
    assert {(r.seed >= 32, r.split) for r in kept if r.seed >= 16} == {(False, "train"),
                                                                      (True, "val")}
    assert {r.weather for r in kept if r.seed >= 16} == {1}
    # nothing else of gen2a's 16-143 survives
    assert all(r.seed < 48 for r in kept)


def test_gen2b_seeds_32_to_47_layout(schedules):
    rs = [r for r in schedules["gen2b"] if 32 <= r.seed <= 47]
    per_seed = defaultdict(set)
    for r in rs:
        name = "far-left" if r.start == "edge" else r.start
        per_seed[r.seed].add((r.split, name))
    assert len(per_seed) == 16
    for v in per_seed.values():
        assert v == {("train", "far-left"), ("train", "far-right"), ("val", "middle-left"),
                     ("val", "middle-right")}


def test_json_round_trip_of_every_route(schedules):
    for s in schedules.values():
        for r in s:
            assert TaskSpec.from_json(r.to_json()) == r
        assert Schedule.from_dict(json.loads(json.dumps(s.to_dict()))) == s


def test_from_dict_rejects_bad_specs(schedules):
    d = schedules["gen1a"].routes[0].to_dict()
    with pytest.raises(TaskSpecError, match="unknown field 'colour'"):
        TaskSpec.from_dict({**d, "colour": "red"})
    with pytest.raises(TaskSpecError, match="lacks field 'seed'"):
        TaskSpec.from_dict({k: v for k, v in d.items() if k != "seed"})
    with pytest.raises(TaskSpecError, match="not valid JSON"):
        TaskSpec.from_json("{")
    with pytest.raises(TaskSpecError, match="start_pose"):
        TaskSpec.from_dict({**d, "start_pose": [1, 2, 3]})


@pytest.mark.parametrize("field,value,msg", [
    ("split", "dev", "split 'dev' unknown"), ("style", "gen3", "style 'gen3' unknown"),
    ("start", "middle", "start 'middle' unknown"), ("target_slot", "5-1", "does not exist"),
    ("weather", 7, "unknown weather 7"), ("seed", -1, "seed"),
    ("speed_limit_kmh", 0.0, "speed_limit_kmh"), ("route_id", "", "route_id"),
    ("index", "3", "index must be"), ("epoch", -1, "epoch must be"), ("weather", True, "weather"),
])
def test_route_spec_validation(schedules, field, value, msg):
    d = schedules["gen1a"].routes[0].to_dict()
    with pytest.raises(TaskSpecError, match=msg):
        TaskSpec.from_dict({**d, field: value})


def test_shards_partition_the_schedule(schedules):
    s = schedules["gen2b"]
    shards = [s.shard(k, 3) for k in (1, 2, 3)]
    ids = [r.route_id for sh in shards for r in sh]
    assert sorted(ids) == sorted(r.route_id for r in s)
    assert sorted(len(sh) for sh in shards) == [117, 117, 118]
    assert [r.index for r in shards[1]] == list(range(1, len(s), 3))
    assert s.shard(2, 3) == shards[1]
    assert s.shard(1, 1) == s
    for k, n in ((0, 3), (4, 3), (1, 0)):
        with pytest.raises(TaskSpecError, match="shard"):
            s.shard(k, n)


def test_counts_per_slot(schedules):
    c = schedules["gen1a"].counts_per_slot()
    assert list(c) == sorted(lot.TRAIN_SLOTS, key=lot.ALL_SLOTS.index)
    assert all((v["train"], v["val"]) == (6, 2) for v in c.values())
    c = schedules["gen1c"].counts_per_slot()
    # seeds 11 and 27 under weather 0, and again under weather 2 (shadow)
    assert (c["3-8"]["train"], c["3-8"]["val"]) == (24, 8)
    for s in schedules.values():
        per = s.counts_per_slot().values()
        assert sum(v["train"] for v in per) == len(s.train)


def test_schedule_rejects_duplicate_ids(schedules):
    r = schedules["gen1a"].routes[0]
    with pytest.raises(TaskSpecError, match="appears twice"):
        Schedule("x", (r, r))


def test_get_schedule_options_and_errors():
    s = get_schedule("GEN1A", speed_limit_kmh=None)
    assert s.name == "gen1a" and {r.speed_limit_kmh for r in s} == {None}
    assert {r.speed_limit_kmh for r in get_schedule("gen2a")} == {7.5}
    assert {r.speed_limit_kmh for r in get_schedule("gen2a", speed_limit_kmh=12)} == {12}
    with pytest.raises(UnknownScheduleError) as e:
        get_schedule("gen3")
    assert str(e.value) == ("unknown scenario 'gen3': known scenarios are "
                            "gen1a, gen1b, gen1c, gen2a, gen2b, gen2b-conditions, nose-in, "
                            "parallel, dynamic, test")
    with pytest.raises(ScheduleError, match="unknown option 'epochs'"):
        get_schedule("gen1a", epochs=2)
    with pytest.raises(ScheduleError, match="speed_limit_kmh"):
        get_schedule("gen1a", speed_limit_kmh=-1)
