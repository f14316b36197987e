"""Slot kinds and manoeuvres: parallel bays and nose-in parking, through the judge, the
expert, the schedules, the collector and the closed-loop test (docs/scenarios.md,
"Slot kinds")."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from collector.cli import main as collect_main
from collector.dataset.inspect import inspect_dataset
from collector.dataset.routefile import RouteFile, list_routes
from controls.expert.driver import ExpertDriver
from scenarios.core import goal, lot
from scenarios.tasks.presets import PROTOCOLS, ScheduleError, protocol_schedule
from scenarios.tasks.custom import parse_custom_schedule
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.scene import generate_scene, obstacles
from trainer.evaluation.episode import make_world, run_episode
from trainer.evaluation.evaluate import main as eval_main
from collector_helpers import FAST_ARGS, write_schedule


def _hold(judge, x, y, yaw, reverse=True, seconds=2.5):
    """Feed the judge a car standing still at (x, y, yaw) for ``seconds``."""
    r = None
    for k in range(int(seconds * 30) + 1):
        r = judge.update(k / 30, x, y, yaw, 0.0, 0.0, reverse)
        if r is not None:
            return r
    return r


def test_a_parallel_slot_is_a_kind_with_its_own_size_and_goal():
    s = lot.slot("P-3")
    assert s.kind == lot.PARALLEL and (s.length, s.width) == (6.5, 2.5)
    assert s.goal.yaw == math.pi and lot.on_road(s.x, s.y) and not lot.in_lot(s.x, s.y)
    # the bay lies between the far kerb and the road lane, clear of the kerb
    kerb_face = lot.FAR_KERB_Y - lot.KERB_WIDTH / 2
    assert s.y + s.width / 2 == pytest.approx(kerb_face)
    # nose-in: the same slot, the heading flipped; a parallel slot has no nose-in
    p = lot.slot("3-9")
    assert lot.goal_pose("3-9", "nose-in").yaw == pytest.approx(lot.wrap_angle(p.goal_yaw
                                                                               + math.pi))
    with pytest.raises(lot.UnknownSlotError, match="reverse-in, not nose-in"):
        lot.goal_pose("P-3", "nose-in")
    with pytest.raises(lot.UnknownSlotError, match="P-1..P-8"):
        lot.slot("P-9")


def test_a_parking_kind_is_one_value_checked_once():
    K = lot.ParkingKind
    assert [(k.slot_kind, k.manoeuvre, k.final_gear, k.is_parallel) for k in K] == [
        ("perpendicular", "reverse-in", -1, False), ("perpendicular", "nose-in", 1, False),
        ("parallel", "reverse-in", -1, True)]
    # its value is the kind's name that counts, manifests and route kinds write
    assert K.of("parallel") == "parallel reverse-in" and f"{K.NOSE_IN}" == "perpendicular nose-in"
    assert K.for_slot("P-3") is K.PARALLEL and K.for_slot("3-9", "nose-in") is K.NOSE_IN
    for args, field, words in ((("parallel", "nose-in"), "manoeuvre", "not nose-in"),
                               (("diagonal",), "kind", "slot kind 'diagonal' unknown"),
                               (("perpendicular", "sideways"), "manoeuvre", "'sideways' unknown")):
        with pytest.raises(lot.ParkingKindError, match=words) as e:
            K.of(*args)
        assert e.value.field == field
    with pytest.raises(ValueError, match="slot P-3: a parallel slot is parked reverse-in"):
        K.for_slot("P-3", "nose-in")
    # the judge's windows are one pair per kind, found by the kind's name too
    assert goal.WINDOWS["parallel reverse-in"] == goal.windows("P-1")
    assert goal.windows("3-9", "nose-in") == goal.WINDOWS[K.REVERSE_IN]
    # a route reads its kind from what route files store: the slot and the manoeuvre
    spec = protocol_schedule("nose-in").routes[0]
    d = json.loads(spec.to_json())
    assert d["manoeuvre"] == "nose-in" and "parking" not in d
    assert TaskSpec.from_dict(d).parking is K.NOSE_IN and spec.kind == "perpendicular nose-in"


def test_only_a_parallel_targets_scene_has_the_bays():
    # the paper's scenes are the lot they always were: no bay cars, paint or kerb
    spec = generate_scene(5, "2-4")
    assert all(p.slot in lot.ALL_SLOTS for p in spec.parked) and 21 <= len(spec.parked) <= 63
    assert set(spec.free_slots()) <= set(lot.ALL_SLOTS)
    kerbs = [o for o in obstacles(spec) if o.kind == "kerb"]
    assert len(kerbs) == len(lot.kerb_segments()) == len(lot.kerb_segments(True)) - 1
    assert len(lot.slot_lines(True)) > len(lot.slot_lines())
    bay = generate_scene(5, "P-3")
    kerb = [p for p in bay.parked if p.slot in lot.PARALLEL_SLOTS]
    assert kerb and all(p.yaw == math.pi for p in kerb)
    assert len([o for o in obstacles(bay) if o.kind == "kerb"]) == len(kerbs) + 1
    # a parallel target: both neighbours are parked, the target is free
    spec = generate_scene(5, "P-3")
    assert {"P-2", "P-4"} <= spec.occupied and "P-3" in spec.free_slots()
    assert generate_scene(5, "P-3") == spec  # same seed, same scene


def test_a_car_in_a_parallel_slots_success_window_passes_and_1_m_short_does_not():
    s = lot.slot("P-3")
    free = generate_scene(1, "P-3").free_slots()
    r = _hold(goal.EpisodeJudge("P-3", free), s.x + 0.3, s.y - 0.2, math.pi + 0.05)
    assert r is not None and r.outcome is goal.Outcome.TSR and r.slot == "P-3"
    # 1 m short along the bay (the success window allows 0.75 m): not parked, a failure
    r = _hold(goal.EpisodeJudge("P-3", free), s.x + 1.0, s.y, math.pi)
    assert r is not None and r.outcome is goal.Outcome.TFR
    # forward gear does not park a reverse-in; the road counts as the lot for a bay
    assert _hold(goal.EpisodeJudge("P-3", free), s.x, s.y, math.pi, reverse=False) is None
    j = goal.EpisodeJudge("P-3", free)
    assert j.update(11.0, s.x, lot.PARALLEL_LANE_Y, math.pi, 5, 0.3, False,
                    in_lot=False) is None


def test_nose_in_is_judged_in_forward_gear():
    s = lot.slot("2-3")
    g = lot.goal_pose("2-3", "nose-in")
    free = generate_scene(0, "2-3").free_slots()
    assert _hold(goal.EpisodeJudge("2-3", free, manoeuvre="nose-in"), g.x, g.y, g.yaw,
                 reverse=True) is None
    r = _hold(goal.EpisodeJudge("2-3", free, manoeuvre="nose-in"), g.x, g.y, g.yaw,
              reverse=False)
    assert r.outcome is goal.Outcome.TSR and s.id == r.slot


def test_the_expert_parks_a_parallel_slot_in_the_pybullet_world_and_the_judge_passes_it():
    task = protocol_schedule("parallel", starts=("ahead",), slots=("P-1",)).routes[0]
    driver = ExpertDriver()
    world = make_world(task, "tiny")
    try:
        rec = run_episode(task, driver, world, 30.0)
    finally:
        world.close()
    res = rec.result
    assert res.outcome is goal.Outcome.TSR and res.slot == "P-1", res
    plan = driver.expert.plan()
    assert plan.directions[-1] == -1  # reversed in
    assert res.position_error_m < 0.1 and res.orientation_error_deg < 2.0
    # the car stood inside the bay's paint, clear of the kerb and its neighbours
    x, y, yaw = rec.trajectory[-1][1:4]
    s = lot.slot("P-1")
    assert abs(x - s.x) < 0.75 and abs(y - s.y) < 0.35


def test_nose_in_routes_are_recorded_in_forward_gear(capsys, tmp_path):
    sched = write_schedule(tmp_path, 'name = "nosey"\n[[block]]\nslots = ["2-4"]\n'
                           'seeds = [1]\nmanoeuvre = "nose-in"\ntrain = ["near-right"]\n')
    rc = collect_main(["--schedule", str(sched), "--driver", "expert", "--out",
                       str(tmp_path / "out"), *FAST_ARGS, "--render-workers", "0"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    folder = tmp_path / "out" / "nosey"
    (path,) = list_routes(folder)
    assert path.stem.endswith("-nose-in")
    with RouteFile(path) as rf:
        assert rf.route_spec["manoeuvre"] == "nose-in"
        f = rf.load_frames()
        assert f["gear"][-1] == 1 and f["command"][-1, 3] == 0  # forward gear at the end
        x, y, yaw = f["pose"][-1, [0, 1, 5]]
        g = lot.goal_pose("2-4", "nose-in")
        assert abs(lot.wrap_angle(yaw - g.yaw)) < math.radians(10)  # nose first, not reversed
        assert np.allclose(f["target_world"][-1], [g.x, g.y, g.yaw], atol=1e-5)
    m = json.loads((folder / "manifest.json").read_text())
    assert m["kinds"] == {"perpendicular nose-in": 1}
    ins = inspect_dataset(folder)
    assert ins["kinds"] == {"perpendicular nose-in": 1}
    # the labels are the nose-in expert's: on its own route they equal its commands
    assert ins["label_agrees"] == ins["labelled_frames"] > 50


def test_schedules_take_a_kind_and_a_manoeuvre_per_block():
    s = parse_custom_schedule({"name": "mixed", "block": [
        {"slots": ["2-4"], "seeds": [1], "train": ["near-left"]},
        {"slots": ["2-4"], "seeds": [1], "train": ["near-left"], "manoeuvre": "nose-in"},
        {"kind": "parallel", "seeds": [2, 3], "train": ["behind"], "val": ["ahead"]}]})
    assert s.counts_per_parking_kind() == {"perpendicular reverse-in": 1,
                                   "perpendicular nose-in": 1, "parallel reverse-in": 4}
    assert {r.target_slot for r in s if r.slot_kind == "parallel"} <= set(
        lot.PARALLEL_TRAIN_SLOTS)
    with pytest.raises(ScheduleError, match="not nose-in"):
        parse_custom_schedule({"block": [{"kind": "parallel", "seeds": [1],
                                          "train": ["behind"], "manoeuvre": "nose-in"}]})
    with pytest.raises(ScheduleError, match="parallel slot's"):
        parse_custom_schedule({"block": [{"kind": "parallel", "seeds": [1],
                                          "train": ["near-left"]}]})
    # an old task spec (no manoeuvre) reads as a reverse-in
    d = s.routes[0].to_dict()
    del d["manoeuvre"]
    assert TaskSpec.from_dict(d).manoeuvre == "reverse-in"


def test_the_protocols_slots_starts_and_seeds():
    assert PROTOCOLS == ("paper", "nose-in", "parallel", "dynamic")
    par = protocol_schedule("parallel")
    assert len(par) == 16 and {r.target_slot for r in par} == set(lot.PARALLEL_TEST_SLOTS)
    assert not set(lot.PARALLEL_TEST_SLOTS) & set(lot.PARALLEL_TRAIN_SLOTS)
    nose = protocol_schedule("nose-in")
    paper = protocol_schedule("paper")
    assert len(nose) == 96 and all(r.manoeuvre == "nose-in" for r in nose)
    assert [(r.seed, r.target_slot, r.start_pose) for r in nose] == \
        [(r.seed, r.target_slot, r.start_pose) for r in paper]
    # every start is on the road lane, clear of the kerb cars
    for r in par:
        spec = generate_scene(r.seed, r.target_slot)
        ob = [o for o in obstacles(spec) if o.kind == "vehicle"]
        p = r.start_pose
        assert lot.on_road(p.x, p.y) and all(abs(o.y - p.y) > 2.5 for o in ob
                                             if abs(o.x - p.x) < 5)


def test_a_bad_protocol_name_is_one_line_and_exit_2(capsys):
    rc = eval_main(["--driver", "expert", "--protocol", "diagonal"])
    out, err = capsys.readouterr()
    assert rc == 2 and err.count("\n") == 1 and "diagonal" in err and "parallel" in err
