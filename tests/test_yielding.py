"""The expert yields to moving agents (controls/expert/yielding.py), and so does its label.

A pedestrian, built by hand, crosses the aisle 5 m ahead of the ego's start just as the
expert would drive through: the expert must stop, let him pass, then park (TSR, no
contact); the same expert with the observer's eyes shut (the world withheld from ``act``)
hits him, so the scene is a real test. The label brakes there too, and equals the driving
expert's command at every tick. Without agents the commands are those of the commit
before yielding (hashes of the command sequences, made with that commit's code).
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from controls.expert.driver import Expert, ExpertDriver
from scenarios.core import lot
from scenarios.core.agents import GRID_S, PEDESTRIAN, PEDESTRIAN_HALF, Agent
from scenarios.sim.episode import TEST_PROTOCOL, EpisodeRunner
from scenarios.core.geometry import boxes_overlap
from scenarios.core.goal import Outcome
from scenarios.sim.kinematic import KinematicWorld
from scenarios.tasks.presets import protocol_schedule
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams

TASK = protocol_schedule("paper", epochs=1).routes[0]  # 2-1 from far-left
SPEED = 1.2  # m/s, the pedestrian's


def crossing_pedestrian(task=TASK, ahead: float = 5.0) -> Agent:
    """Walks +x across the aisle on the line ``ahead`` m in front of the ego's start."""
    p = task.start_pose
    d = 1.0 if math.sin(p.yaw) >= 0 else -1.0
    t = np.arange(0.0, 60.0, GRID_S)
    x = lot.AISLE_X_MIN - 2.0 + SPEED * t
    track = np.column_stack([x, np.full_like(t, p.y + d * ahead), np.zeros_like(t),
                             (x < lot.AISLE_X_MAX + 6.0).astype(float)])
    return Agent("pedestrian 1", PEDESTRIAN, "crossing", PEDESTRIAN_HALF[0],
                 PEDESTRIAN_HALF[1], 1.75, (0.8, 0.2, 0.2), track=track)


class Blind(ExpertDriver):
    """The expert without its observer: ``act`` is not shown the world."""

    def act(self, obs):
        from scenarios.core.types import Decision

        cmd = self.expert.act(obs.state, obs.t)
        return Decision(cmd, cmd)


def drive(driver, agents, hooks=(), world_cls=KinematicWorld):
    spec = generate_scene(TASK.seed, TASK.target_slot, TASK.weather, TASK.condition)
    world = world_cls(spec, VehicleParams(speed_limit_kmh=TASK.speed_limit_kmh))
    rows = []

    class Log:
        def on_control(self, runner, d):
            s = runner.world.state
            rows.append((runner.world.time, s.x, s.y, s.yaw, s.v))

    try:
        runner = EpisodeRunner(world, TASK, driver, TEST_PROTOCOL, hooks=[Log(), *hooks])
        world.set_agents(agents)  # after the runner's own (none for a paper task)
        verdict = runner.run()
        return verdict, runner, np.array(rows), world
    finally:
        world.close()


def touches(rows: np.ndarray, agent: Agent) -> bool:
    p = VehicleParams()
    for t, x, y, yaw, _ in rows:
        ax, ay, ayaw, vis = agent.pose_at(t)
        if vis and boxes_overlap((x, y, yaw, p.length / 2, p.width / 2),
                                 (ax, ay, ayaw, agent.half_length, agent.half_width)):
            return True
    return False


def test_expert_waits_for_a_crossing_pedestrian_then_parks():
    ped = crossing_pedestrian()
    driver = ExpertDriver()
    verdict, runner, rows, _ = drive(driver, [ped])
    assert verdict.outcome is Outcome.TSR, verdict
    assert driver.yields >= 1 and driver.yielded_to[0] == "pedestrian 1"
    assert not touches(rows, ped) and runner.judge.excused == []
    # it stood, after the start hold, while the pedestrian was in the aisle
    in_aisle = np.array([lot.AISLE_X_MIN <= ped.pose_at(t)[0] <= lot.AISLE_X_MAX
                         for t in rows[:, 0]])
    stood = (np.abs(rows[:, 4]) < 0.05) & (rows[:, 0] > TEST_PROTOCOL.start_hold_s + 0.5)
    assert (stood & in_aisle).sum() >= 5
    # and it passed the pedestrian's line only once he had left the ego's lane
    d = -1.0 if math.sin(TASK.start_pose.yaw) < 0 else 1.0
    line = TASK.start_pose.y + d * 5.0
    front = (rows[:, 2] - line) * d + VehicleParams().length / 2
    first = int(np.argmax(front > -PEDESTRIAN_HALF[1]))
    assert ped.pose_at(rows[first, 0])[0] > lot.AISLE_X_MIN + 3.0


def test_without_its_observer_the_expert_hits_him():
    """The scene is a real test: the same expert, not shown the world, does not yield."""
    ped = crossing_pedestrian()
    verdict, _, _, _ = drive(Blind(), [ped])
    assert verdict.outcome is Outcome.CR and verdict.collided_with == "pedestrian 1"


def test_the_label_brakes_for_him_and_equals_the_driving_expert():
    ped = crossing_pedestrian()
    spec = generate_scene(TASK.seed, TASK.target_slot, TASK.weather, TASK.condition)
    make = {"style": TASK.style, "speed_limit_kmh": TASK.speed_limit_kmh}
    labeller = Expert(spec, TASK.target_slot, TASK.start_pose, **make)
    blind = Expert(spec, TASK.target_slot, TASK.start_pose, **make)
    seen = []

    class Labels:
        def on_control(self, runner, d):
            s, w = runner.world.state, runner.world
            if w.time >= TEST_PROTOCOL.start_hold_s - 1e-9:  # the driver acts from here
                seen.append((d.command, labeller.label(s, w), blind.label(s)))

    driver = ExpertDriver()
    verdict, _, _, _ = drive(driver, [ped], hooks=[Labels()])
    assert verdict.outcome is Outcome.TSR
    assert all(c == lab for c, lab, _ in seen)  # the label is the expert's command
    braked = [(lab, b) for _, lab, b in seen if lab.brake > 0 and b.throttle > 0]
    assert braked, "the label never braked where the blind label drove on"
    assert labeller._labeller.yielder.yields == driver.yields


def test_driving_by_the_label_also_waits_and_parks():
    ped = crossing_pedestrian()
    driver = ExpertDriver(label=True)
    verdict, _, rows, _ = drive(driver, [ped])
    assert verdict.outcome is Outcome.TSR
    assert driver.yields >= 1 and not touches(rows, ped)


# sha256[:16] of the command sequences (4 decimals), with the code of commit 1706674 (before
# yielding): the expert's commands without agents must not change
BEFORE = {"test-e0-s000-2-1-w0-far-left": (163, "b0162fafc1038ae4"),
          "test-e0-s015-3-15-w0-far-right": (177, "495b6ad818518794")}


@pytest.mark.parametrize("label", [False, True])
def test_without_agents_the_commands_are_unchanged(label):
    routes = {r.route_id: r for r in protocol_schedule("paper", epochs=1).routes}
    for rid, (n, digest) in BEFORE.items():
        task = routes[rid]
        spec = generate_scene(task.seed, task.target_slot, task.weather, task.condition)
        world = KinematicWorld(spec, VehicleParams(speed_limit_kmh=task.speed_limit_kmh))
        cmds = []

        class Log:
            def on_control(self, runner, d, cmds=cmds):
                c = d.command
                cmds.append(tuple(round(float(getattr(c, k, 0.0)), 6)
                                  for k in ("throttle", "brake", "steer", "reverse")))

        driver = ExpertDriver(label=label)
        EpisodeRunner(world, task, driver, TEST_PROTOCOL, hooks=[Log()]).run()
        got = hashlib.sha256(json.dumps(cmds).encode()).hexdigest()[:16]
        assert (len(cmds), got) == (n, digest), rid
        assert driver.yields == 0 and driver.yielded_to == []


def test_in_the_pybullet_world_too():
    """The real world: its agent body and contacts; the expert waits, parks, no contact."""
    from scenarios.sim.world import ParkingWorld

    ped = crossing_pedestrian()
    driver = ExpertDriver()
    verdict, runner, rows, _ = drive(driver, [ped], world_cls=ParkingWorld)
    assert verdict.outcome is Outcome.TSR, verdict
    assert driver.yields >= 1 and runner.judge.excused == [] and not touches(rows, ped)
    blind, _, _, _ = drive(Blind(), [ped], world_cls=ParkingWorld)
    assert blind.outcome is Outcome.CR and blind.collided_with == "pedestrian 1"


def standing_pedestrian(task=TASK, ahead: float = 6.0, x_stop: float = 284.6) -> Agent:
    """Walks into the aisle from the row-2 side and stops there for good, left of the
    ego's lane: the way stays blocked, the expert must go round him."""
    p = task.start_pose
    d = 1.0 if math.sin(p.yaw) >= 0 else -1.0
    t = np.arange(0.0, 60.0, GRID_S)
    x = np.minimum(lot.AISLE_X_MIN - 1.0 + SPEED * t, x_stop)
    track = np.column_stack([x, np.full_like(t, p.y + d * ahead), np.zeros_like(t),
                             np.ones_like(t)])
    return Agent("pedestrian 1", PEDESTRIAN, "waiting", PEDESTRIAN_HALF[0],
                 PEDESTRIAN_HALF[1], 1.75, (0.2, 0.35, 0.75), track=track)


def test_a_pedestrian_who_stays_in_the_way_is_driven_round_after_the_wait():
    from controls.expert.yielding import BLOCKED_S

    ped = standing_pedestrian()
    driver = ExpertDriver()
    verdict, runner, rows, _ = drive(driver, [ped])
    assert verdict.outcome is Outcome.TSR, verdict
    assert driver.yields >= 1 and driver.expert._yielder.replans == 1
    assert not touches(rows, ped) and runner.judge.excused == []
    stood = rows[np.abs(rows[:, 4]) < 0.05]
    waited = stood[stood[:, 0] > TEST_PROTOCOL.start_hold_s + 0.5]
    assert len(waited) >= 10 * BLOCKED_S  # it waited the whole wait first


PAPER_KEYS = ["route_id", "epoch", "slot", "start", "seed", "outcome", "time_s", "apt_s",
              "ape_m", "aoe_deg", "ait_s", "judged_slot", "collided_with", "trajectory"]


def test_the_task_log_counts_yields_on_a_dynamic_task_only():
    """A paper task's line keeps its keys; a dynamic task's adds the agents' (pybullet)."""
    from trainer.evaluation.episode import run_episode
    from trainer.evaluation.reports import agent_lines, agent_summary

    paper = protocol_schedule("paper", epochs=1).routes[0]
    dyn = protocol_schedule("dynamic", epochs=1).routes[0]
    assert dyn.agents == 6
    a = run_episode(paper, ExpertDriver()).to_dict()
    b = run_episode(dyn, ExpertDriver()).to_dict()
    assert list(a) == PAPER_KEYS
    assert list(b) == [*PAPER_KEYS, "agents", "yields", "yielded_to", "collided_agent",
                       "excused"]
    assert b["outcome"] == "TSR" and b["agents"] >= 1
    assert b["yields"] == len(b["yielded_to"]) >= 1 and b["collided_agent"] == ""
    m = agent_summary([a, b])
    assert m == {"episodes": 1, "counted": 1, "with_yield": 1, "yields": b["yields"],
                 "cr_agent": 0, "excused": len(b["excused"])}
    assert "1 of 1 episodes had a yield (100.0 %)" in agent_lines(m)
    assert agent_summary([a]) is None  # a paper test's report has no such line
    hit = dict(b, outcome="CR", collided_agent="pedestrian", yields=None)
    m = agent_summary([hit])
    assert m["cr_agent"] == 1 and m["counted"] == 0
    assert "not counted" in agent_lines(m)
