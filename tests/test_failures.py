"""parking-eval's failures become the next collection's schedule: on the training slots beside
the failed test slots (the paper's split), on fresh scene seeds, never held-out ones."""

import subprocess
import sys

from scenarios.core import lot
from scenarios.tasks.custom import load_custom_schedule
from scenarios.tasks.presets import test_protocol as protocol_schedule
from scenarios.tasks.split import HELD_OUT_SEEDS
from scenarios.core.weather import WEATHERS
from trainer.evaluation.failures import failed_tasks, failure_schedule, write_failure_schedule


def result(epoch, seed, slot, weather, start, outcome):
    return {"route_id": f"test-e{epoch}-s{seed:03d}-{slot}-w{weather}-{start}", "slot": slot,
            "start": start, "seed": seed, "outcome": outcome}


RESULTS = [result(0, 0, "2-1", 0, "far-left", "TR"),
           result(1, 0, "2-1", 0, "far-left", "CR"),  # the same task, another epoch
           result(0, 1, "2-3", 2, "near-right", "TSR"),
           result(0, 1, "2-3", 2, "middle-right", "NTSR"),
           result(0, 7, "3-9", 1, "far-right", "OR")]


def test_distinct_failed_tasks_in_order():
    assert failed_tasks(RESULTS) == [("2-1", "far-left", 0, 0, "TR"),
                                     ("2-3", "middle-right", 2, 1, "NTSR"),
                                     ("3-9", "far-right", 1, 7, "OR")]


def test_nothing_failed_means_no_schedule(tmp_path):
    ok = [r | {"outcome": "TSR"} for r in RESULTS]
    assert failure_schedule(ok) is None
    (tmp_path / "failures.toml").write_text("stale")
    assert write_failure_schedule(tmp_path, ok) is None
    assert not (tmp_path / "failures.toml").exists()


def test_the_schedule_maps_onto_training_slots_and_never_holds_a_test_scene(tmp_path):
    """The paper's split: a failed test task is trained on the training slots beside it
    (same row, same start, fresh seeds), never on its own test slot."""
    path = write_failure_schedule(tmp_path, RESULTS)
    sched = load_custom_schedule(path)
    got = [(r.target_slot, r.start, r.weather) for r in sched.routes]
    assert got == [("2-2", "far-left", 0),  # 2-1 has one neighbour
                   ("2-2", "middle-right", 2), ("2-4", "middle-right", 2),
                   ("3-8", "far-right", 1), ("3-10", "far-right", 1)]  # no shadow on 3-9 (w1)
    assert all(r.target_slot in lot.TRAIN_SLOTS for r in sched.routes)
    test_scenes = {(r.seed, r.target_slot) for r in protocol_schedule(epochs=4).routes}
    assert not {(r.seed, r.target_slot) for r in sched.routes} & test_scenes
    assert len({r.seed for r in sched.routes}) == 5 and all(r.split == "train"
                                                            for r in sched.routes)


def test_a_shadow_failure_on_3_9_maps_onto_3_8_and_3_10_under_their_shadow_weathers(tmp_path):
    """Weather 0 puts the shadow on 3-9 (a test slot): its failure is trained where weathers
    2 and 1 put the same shadow, on 3-8 and 3-10, as the paper's Gen 1C did."""
    shadow = [result(0, 8, "3-9", 0, "near-left", "TR"), result(0, 8, "3-9", 0, "far-left", "TSR")]
    sched = load_custom_schedule(write_failure_schedule(tmp_path, shadow))
    got = {(r.target_slot, r.weather, r.start) for r in sched.routes}
    assert got == {("3-8", 2, "near-left"), ("3-10", 1, "near-left")}
    for r in sched.routes:  # the shadow really lies on the slot it is trained on
        assert WEATHERS[r.weather].shadow_slot == r.target_slot


def test_fresh_seeds_step_over_the_held_out_range(tmp_path):
    text = failure_schedule(RESULTS, seed_offset=HELD_OUT_SEEDS.start - 2)
    path = tmp_path / "f.toml"
    path.write_text(text)
    seeds = [r.seed for r in load_custom_schedule(path).routes]
    assert seeds == [8998, 8999, 10000, 10001, 10002]
    assert not any(s in HELD_OUT_SEEDS for s in seeds)


def test_parking_collect_drives_the_failures(tmp_path):
    path = write_failure_schedule(tmp_path, RESULTS[:1])
    cmd = [sys.executable, "-m", "collector.cli", "--schedule", str(path)]
    p = subprocess.run(cmd + ["--list"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "2-2" in p.stdout, p.stderr
    p = subprocess.run(cmd + ["--driver", "auto", "--headless", "--no-tui", "--limit", "1",
                              "--image-size", "32x24", "--out", str(tmp_path / "data")],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "failures-s1000-2-2-w0-far-left: parked" in p.stdout  # 2-1 failed: 2-2 beside it
    assert (tmp_path / "data" / "failures" / "failures-s1000-2-2-w0-far-left.h5").exists()


def test_each_dagger_round_draws_its_own_seeds(tmp_path):
    """Round k's schedule (trainer.loop.pipeline.round_schedule) takes seeds from 1000 k:
    two rounds never drive the same scene."""
    import json

    from trainer.loop.pipeline import round_schedule

    assert round_schedule(tmp_path, 1) is None  # no test ran: nothing to drive
    seeds = {}
    for k in (1, 2):
        (tmp_path / f"eval-{k - 1}").mkdir()
        (tmp_path / f"eval-{k - 1}" / "tasks.jsonl").write_text(
            "".join(json.dumps(r) + "\n" for r in RESULTS))
        sched = load_custom_schedule(round_schedule(tmp_path, k))
        seeds[k] = {r.seed for r in sched.routes}
        assert all(lot.slot(r.target_slot).id in lot.TRAIN_SLOTS for r in sched.routes)
    assert min(seeds[1]) >= 1000 and min(seeds[2]) >= 2000 and not seeds[1] & seeds[2]


def test_failed_nose_in_and_parallel_tasks_keep_their_manoeuvre_and_kind(tmp_path):
    nose = result(0, 0, "2-1", 0, "far-left", "CR")
    nose["route_id"] += "-nose-in"  # scenarios.tasks.taskspec.make_route_id's nose-in tail
    rev = result(0, 0, "2-1", 0, "far-left", "TR")  # the same slot and start, reverse-in
    par = result(0, 2, "P-3", 0, "ahead", "TR")
    text = failure_schedule([nose, rev, par])
    path = tmp_path / "f.toml"
    path.write_text(text)
    routes = load_custom_schedule(path).routes
    by = {(r.target_slot, r.manoeuvre) for r in routes}
    assert ("2-2", lot.NOSE_IN) in by and ("2-2", lot.REVERSE_IN) in by
    assert [r.route_id.endswith("-nose-in") for r in routes].count(True) >= 1
    parallel = [r for r in routes if lot.slot_kind(r.target_slot) == lot.PARALLEL]
    assert parallel and all(r.start == "ahead" and r.manoeuvre == lot.REVERSE_IN
                            and r.target_slot in lot.PARALLEL_TRAIN_SLOTS for r in parallel)
