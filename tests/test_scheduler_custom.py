"""Custom TOML schedules: building and one-line validation errors."""

import pytest

from scenarios.core import lot
from scenarios.tasks.presets import ScheduleError
from scenarios.tasks.custom import load_custom_schedule
from scenarios.tasks.taskspec import FLEX_MAX, FLEX_MIN, pose_in_lot_along_aisle

GOOD = """
name = "edge-practice"
style = "gen2"
speed_limit_kmh = 6.0

[[block]]
group = "edge"
slots = ["2-2", "3-2"]
seeds = [200, 201]
weathers = [0, 2]
train = ["edge", "far-left", "near-right"]
val = 2

[[block]]
seeds = {first = 300, last = 315}
train = ["far-right"]
style = "gen1"
"""


def write(tmp_path, text, name="sched.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_good_schedule(tmp_path):
    s = load_custom_schedule(write(tmp_path, GOOD))
    assert s.name == "edge-practice"
    # block 0: 2 slots x 2 seeds x 2 weathers x (3 train + 2 val); block 1: 16 seeds x 1
    assert (len(s.train), len(s.val)) == (2 * 2 * 2 * 3 + 16, 2 * 2 * 2 * 2)
    assert {r.speed_limit_kmh for r in s} == {6.0}
    assert [r.index for r in s] == list(range(len(s)))
    b0 = [r for r in s if r.group == "edge"]
    assert {r.style for r in b0} == {"gen2"} and {r.weather for r in b0} == {0, 2}
    assert {(r.seed, r.target_slot) for r in b0} == {(a, b) for a in (200, 201)
                                                     for b in ("2-2", "3-2")}
    vals = [r for r in b0 if r.split == "val"]
    assert all(r.start == "flexible" and FLEX_MIN <= abs(r.start_offset_carla) <= FLEX_MAX
               for r in vals)
    assert sorted(r.start_offset_carla > 0 for r in vals) == [False] * 8 + [True] * 8
    b1 = [r for r in s if r.group == "block 1"]
    assert [r.seed for r in b1] == list(range(300, 316))
    assert all(r.target_slot == lot.TRAIN_SLOTS[r.seed % 16] and r.style == "gen1" for r in b1)
    assert all(pose_in_lot_along_aisle(r.start_pose) for r in s)
    assert s == load_custom_schedule(write(tmp_path, GOOD))  # deterministic


def test_defaults_and_no_speed_limit(tmp_path):
    s = load_custom_schedule(write(tmp_path, 'speed_limit_kmh = false\n[[block]]\nseeds = [3]\n'
                                   'train = ["near-left", "near-left"]\n', name="mine.toml"))
    assert s.name == "mine"
    assert [r.route_id for r in s] == ["mine-s003-2-8-w0-near-left", "mine-s003-2-8-w0-near-left-2"]
    assert {r.speed_limit_kmh for r in s} == {None} and {r.style for r in s} == {"gen2"}


BLOCK = '[[block]]\nseeds = [1]\ntrain = ["far-left"]\n'


@pytest.mark.parametrize("text,msg", [
    ('[[block]]\nslots = ["2-2", "5-3"]\nseeds = [1]\ntrain = ["far-left"]\n',
     "block[0].slots: slot '5-3' does not exist"),
    ('[[block]]\nseeds = [1]\nweathers = [3]\ntrain = ["far-left"]\n',
     "block[0].weathers: weather 3 unknown"),
    ('[[block]]\nseeds = [1]\ntrain = ["far-middle"]\n',
     "block[0].train: start 'far-middle' unknown"),
    (BLOCK + '[[block]]\nseeds = [1]\nval = ["sideways"]\n', "block[1].val: start 'sideways'"),
    ('colour = "red"\n' + BLOCK, "colour: unknown field"),
    (BLOCK.replace("seeds", "seed"), "block[0].seed: unknown field"),
    ('[[block]]\ntrain = ["far-left"]\n', "block[0].seeds: must be a non-empty list"),
    ('[[block]]\nseeds = [-4]\ntrain = ["far-left"]\n', "seed -4 must be a non-negative"),
    ('[[block]]\nseeds = [1, 1]\ntrain = ["far-left"]\n', "seed 1 is listed twice"),
    ('[[block]]\nseeds = {first = 5, last = 2}\ntrain = ["far-left"]\n', "first <= last"),
    ('[[block]]\nseeds = [1]\n', "block[0]: asks for no routes"),
    ('style = "gen3"\n' + BLOCK, "style: 'gen3' unknown"),
    ('speed_limit_kmh = -3\n' + BLOCK, "speed_limit_kmh: -3"),
    ('name = "gen2b"\n' + BLOCK, "name: 'gen2b' is a built-in"),
    ('name = "Has Spaces"\n' + BLOCK, "name: 'Has Spaces' must be"),
    ('name = "x"\n', "block: add at least one"),
    (BLOCK + BLOCK, "appears twice"),
    ('[[block]\nseeds = 1', "not valid TOML"),
])
def test_errors_name_the_field_in_one_line(tmp_path, text, msg):
    p = write(tmp_path, text)
    with pytest.raises(ScheduleError) as e:
        load_custom_schedule(p)
    text = str(e.value)
    assert msg in text and "\n" not in text
    assert text.startswith(str(p))


def test_missing_file(tmp_path):
    with pytest.raises(ScheduleError, match="no such file"):
        load_custom_schedule(tmp_path / "absent.toml")


HELD_OUT = """
name = "peek"
[[block]]
slots = ["2-4"]
seeds = [41, 9003]
train = ["near-left"]
"""


def test_a_held_out_seed_is_refused_by_parking_collect_in_one_line(tmp_path):
    """Seeds 9000-9999 are the held-out scenes of the test: a schedule that draws one is
    refused before anything is collected (exit 2, one line naming the file and the seed)."""
    import subprocess
    import sys

    path = write(tmp_path, HELD_OUT)
    p = subprocess.run([sys.executable, "-m", "collector.cli", "--schedule", str(path),
                        "--driver", "auto", "--headless", "--no-tui", "--out",
                        str(tmp_path / "data")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("parking-collect: "), p.stderr
    assert str(path) in err[0] and "9003" in err[0] and "held-out" in err[0]
    assert not (tmp_path / "data").exists()


def test_no_preset_draws_a_held_out_seed_and_the_test_may():
    from scenarios.tasks.presets import PRESET_NAMES, build_schedule, get_schedule, Block
    from scenarios.tasks.presets import test_protocol
    from scenarios.tasks.split import HELD_OUT_SEEDS

    for name in PRESET_NAMES:
        assert not [r for r in get_schedule(name) if r.seed in HELD_OUT_SEEDS], name
        assert all(r.target_slot in lot.TRAIN_SLOTS for r in get_schedule(name)), name
    held = test_protocol(initial_seed=HELD_OUT_SEEDS.start)  # parking-eval --initial-seed 9000
    assert {r.seed for r in held} == set(range(9000, 9016))
    with pytest.raises(ScheduleError, match="held-out range 9000-9999"):
        build_schedule("x", (Block("x", "gen2", "g", (9500,), 0, ("far-left",)),))
