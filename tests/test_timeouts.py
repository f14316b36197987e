"""Time-outs sorted by what the car did in its last 10 s (trainer/evaluation/timeouts.py),
and the test's trajectory carrying each decision's command (scenarios/sim/episode.py)."""

from __future__ import annotations

import math

from scenarios.core import lot
from trainer.evaluation import timeouts as to


def _record(points, slot="2-1", outcome="TR"):
    return {"route_id": f"test-{slot}", "slot": slot, "outcome": outcome,
            "trajectory": points}


def _goal(slot="2-1"):
    return lot.slot(slot).goal_for(lot.REVERSE_IN)


def _line(x0, y0, yaw, n=120, dx=0.0, dy=0.0, speed=0.0, cmd=(0.0, 1.0, 0.0, 1.0)):
    return [[round(0.1 * i, 3), x0 + dx * i, y0 + dy * i, yaw, speed, *cmd] for i in range(n)]


def test_a_car_that_stands_still_is_holding_still():
    g = _goal()
    pts = _line(g.x + 3.0, g.y, g.yaw)
    row = to.analyse(_record(pts))
    assert row["class"] == "holding still"
    assert math.isclose(row["dist_m"], 3.0, abs_tol=0.01)
    assert row["gear_changes"] == 0 and row["brake_share"] == 1.0


def test_a_car_that_flips_gears_in_place_is_rocking():
    g = _goal()
    pts = []
    for i in range(120):
        rev = float(i % 2)
        pts.append([0.1 * i, g.x + 5.0 + 0.05 * (i % 2), g.y + 4.0, g.yaw + 1.0, 1.0,
                    0.5, 0.0, 0.6 if rev else -0.6, rev])
    row = to.analyse(_record(pts))
    assert row["class"] == "rocking"
    assert row["gear_changes"] >= 90


def test_a_car_driving_off_is_creeping_away_and_a_short_log_is_read():
    g = _goal()
    pts = _line(g.x + 2.0, g.y, g.yaw, dx=0.02, speed=0.7, cmd=(0.2, 0.0, 0.0, 0.0))
    row = to.analyse(_record(pts))
    assert row["class"] == "creeping away"
    old = [p[:5] for p in pts]  # a log written before the commands were recorded
    row = to.analyse(_record(old))
    assert row["class"] == "creeping away" and row["gear_changes"] is None


def test_only_time_outs_are_listed_and_the_markdown_counts_each_class():
    g = _goal()
    recs = [_record(_line(g.x + 3.0, g.y, g.yaw)),
            _record(_line(g.x, g.y, g.yaw), outcome="TSR")]
    rows = to.timeouts(recs)
    assert len(rows) == 1
    assert to.summary(rows) == {"holding still": 1, "rocking": 0, "creeping away": 0,
                                "moving, no progress": 0}
    md = to.markdown(rows)
    assert "1 time-outs: holding still 1" in md and "| test-2-1 | holding still |" in md


def test_the_trajectory_records_each_decisions_command():
    from controls.command import Command
    from scenarios.sim.episode import Trajectory
    from scenarios.core.types import Decision

    class _Runner:
        time = 0.5

        class world:
            class state:
                x, y, yaw, speed_kmh = 1.0, 2.0, 0.3, 4.0

    t = Trajectory()
    t.on_control(_Runner, Decision(Command(0.4, 0.0, -0.25, True)))
    assert t.points[0] == [0.5, 1.0, 2.0, 0.3, 4.0, 0.4, 0.0, -0.25, 1.0]
