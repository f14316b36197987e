"""parking-eval: metrics on synthetic outcomes, the episode judge, and end-to-end runs."""

import csv
import json
import math

import pytest

from scenarios.core import goal, lot
from scenarios.sim.episode import StallBoost
from trainer.evaluation.metrics import TaskResult, epoch_tables, format_csv, mean_std, non_target_rate, \
    slot_table
from controls.command import Command

nan = math.nan


def _results():
    # slot 2-1: 4 tasks: 2 TSR (ape 0.1/0.3, aoe 1/3, apt 10/20), 1 CR, 1 TR
    # slot 2-3: 4 tasks, no success: 1 TFR, 1 NTSR, 1 NTFR, 1 OR
    r = [TaskResult(0, "2-1", "a", "TSR", 0.1, 1.0, 10.0, 0.02),
         TaskResult(0, "2-1", "b", "TSR", 0.3, 3.0, 20.0, 0.04),
         TaskResult(0, "2-1", "c", "CR", ait_s=0.03),
         TaskResult(0, "2-1", "d", "TR", ait_s=0.03),
         TaskResult(0, "2-3", "a", "TFR", ait_s=0.01),
         TaskResult(0, "2-3", "b", "NTSR", ait_s=0.01),
         TaskResult(0, "2-3", "c", "NTFR", ait_s=0.01),
         TaskResult(0, "2-3", "d", "OR", ait_s=0.01)]
    return r


def test_slot_table_hand_computed():
    t = slot_table(_results(), ["2-1", "2-3"])
    assert t["2-1"] == pytest.approx({"TSR": 50, "TFR": 0, "NTSR": 0, "NTFR": 0, "CR": 25,
                                      "OR": 0, "TR": 25, "APE": 0.2, "AOE": 2.0, "APT": 15.0,
                                      "AIT": 0.03})
    row = t["2-3"]
    assert [row[k] for k in ("TSR", "TFR", "NTSR", "NTFR", "CR", "OR", "TR")] == \
        [0, 25, 25, 25, 0, 25, 0]
    assert math.isnan(row["APE"]) and math.isnan(row["AOE"]) and math.isnan(row["APT"])
    for sid in ("2-1", "2-3"):
        assert sum(t[sid][k] for k in ("TSR", "TFR", "NTSR", "NTFR", "CR", "OR", "TR")) == 100
    avg = t["Avg"]
    # rates average the slots; APE/AOE/APT skip the slot with no success instead of NaN
    assert avg["TSR"] == 25 and avg["CR"] == 12.5 and avg["TR"] == 12.5 and avg["OR"] == 12.5
    assert avg["APE"] == pytest.approx(0.2) and avg["APT"] == pytest.approx(15.0)
    assert avg["AIT"] == pytest.approx(0.02)
    assert non_target_rate(t["2-3"]) == 50 and non_target_rate(avg) == 25


def test_mean_and_std_over_epochs_divide_by_true_count():
    e0 = _results()
    e1 = [TaskResult(1, r.slot, r.start, "TSR", 0.5, 5.0, 30.0, 0.02) for r in e0]
    tables = epoch_tables(e0 + e1, ["2-1", "2-3"])
    assert len(tables) == 2
    mean, std = mean_std(tables)
    assert mean["2-1"]["TSR"] == 75 and std["2-1"]["TSR"] == 25  # (50, 100): pop. std 25
    # 2-3 has an APE only in epoch 1: mean and std over that single value
    assert mean["2-3"]["APE"] == pytest.approx(0.5) and std["2-3"]["APE"] == 0
    assert mean["2-1"]["APE"] == pytest.approx((0.2 + 0.5) / 2)


def test_csv_has_the_original_columns():
    text = format_csv(slot_table(_results(), ["2-1", "2-3"]))
    rows = list(csv.reader(text.splitlines()))
    assert rows[0] == ["", "TSR", "TFR", "NTSR", "NTFR", "CR", "OR", "TR", "APE", "AOE", "APT",
                       "AIT"]
    assert [r[0] for r in rows[1:]] == ["2-1", "2-3", "Avg"]
    assert rows[2][8] == "nan" and float(rows[3][8]) == pytest.approx(0.2)


def test_unknown_outcome_rejected():
    with pytest.raises(ValueError):
        TaskResult(0, "2-1", "a", "WIN")


def test_judge_order_and_windows():
    s = lot.slot("2-3")
    free = ["2-3", "2-5"]
    j = goal.EpisodeJudge("2-3", free)
    # moving: no verdict; a collision wins over everything
    assert j.update(1.0, s.x, s.y, math.pi, 3.0, 0.0, True) is None
    v = j.update(1.1, s.x, s.y, math.pi, 0.0, 0.0, True, collisions=("car 2-4",))
    assert v.outcome == "CR"
    # stopped in reverse inside the success window for more than 2 s
    j = goal.EpisodeJudge("2-3", free)
    for k in range(70):
        v = j.update(5 + k / 30, s.x + 0.5, s.y, math.pi, 0.0, 0.0, True)
        if v:
            break
    assert v.outcome is goal.Outcome.TSR and v.park_time_s == pytest.approx(5.0)
    # forward gear never counts as stopped
    j = goal.EpisodeJudge("2-3", free)
    assert all(j.update(5 + k / 30, s.x, s.y, math.pi, 0.0, 0.0, False) is None
               for k in range(90))
    # inside the failure window only, on another free slot -> NTFR
    o = lot.slot("2-5")
    j = goal.EpisodeJudge("2-3", free)
    for k in range(70):
        v = j.update(5 + k / 30, o.x + 1.5, o.y, math.pi, 0.0, 0.0, True)
        if v:
            break
    assert v.outcome == "NTFR" and v.slot == "2-5"
    # out of the lot for more than 10 s, and the time limit
    j = goal.EpisodeJudge("2-3", free)
    assert j.update(1.0, 0, 0, 0, 5.0, 0.3, False, in_lot=False) is None
    assert j.update(11.1, 0, 0, 0, 5.0, 0.3, False, in_lot=False).outcome == "OR"
    assert goal.EpisodeJudge("2-3", free).update(30.01, 0, 0, 0, 5, 0.3, False).outcome == "TR"


def test_stall_boost():
    b = StallBoost()
    idle = Command()
    out = [b.apply(idle, 0.0).throttle for _ in range(25)]
    assert out[:10] == [0.0] * 10 and out[10:20] == [0.3] * 10 and out[20] == 0.0
    b = StallBoost()
    for _ in range(11):
        b.apply(idle, 0.0)
    assert b.apply(Command(brake=0.4), 0.0).throttle == 0.0  # braking cancels the boost
    assert b.apply(idle, 0.0).throttle == 0.0


def test_expert_end_to_end_two_slots(tmp_path):
    from trainer.evaluation.evaluate import main

    out = tmp_path / "ev"
    assert main(["--driver", "expert", "--slots", "2-1,3-9", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["TSR"] == 100.0 and summary["CR"] == 0
    assert summary["APE"] <= 0.10 and summary["AOE"] <= 0.05
    for name in ("epoch_0.csv", "mean.csv", "std.csv", "report.md", "tasks.jsonl",
                 "trajectories.png"):
        assert (out / name).stat().st_size > 0
    tasks = [json.loads(line) for line in (out / "tasks.jsonl").read_text().splitlines()]
    assert len(tasks) == 12 and all(t["outcome"] == "TSR" for t in tasks)


def test_other_weather_is_the_same_scenes_under_another_sun(tmp_path, capsys):
    from trainer.evaluation.evaluate import main

    out = tmp_path / "ev"
    assert main(["--driver", "expert", "--slots", "3-9", "--starts", "2", "--weather", "1",
                 "--workers", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["weather"] == 1 and summary["TSR"] == 100.0
    tasks = [json.loads(line) for line in (out / "tasks.jsonl").read_text().splitlines()]
    assert len(tasks) == 2 and all(t["route_id"].startswith("test-e0-s000-3-9-w1-")
                                   for t in tasks)
    # a resume without --weather is the recorded test's (weather 1), not the default's
    capsys.readouterr()
    assert main(["--driver", "expert", "--slots", "3-9", "--starts", "2", "--resume",
                 "--workers", "1", "--out", str(out)]) == 0
    assert "resuming: 2/2 tasks done" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["run"]["weather"] == 1
    # ... and one under another weather, given, is refused: one line, exit 2
    assert main(["--driver", "expert", "--slots", "3-9", "--starts", "2", "--resume",
                 "--weather", "0", "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "weather" in err[0]
    assert main(["--driver", "expert", "--weather", "7"]) == 2
    assert "known weathers are 0, 1, 2" in capsys.readouterr().err


def test_results_do_not_depend_on_workers(tmp_path):
    from trainer.evaluation.evaluate import EvalConfig, run_protocol

    cfg = dict(driver="expert", slots=("2-3", "3-5"), starts=2)
    one = run_protocol(EvalConfig(**cfg, workers=1))
    two = run_protocol(EvalConfig(**cfg, workers=2))

    def strip(rs):  # AIT is wall time: the one field that may differ
        return [{k: v for k, v in r.items() if k != "ait_s"} for r in rs]

    assert strip(one) == strip(two) and len(one) == 4


def test_bad_input(tmp_path, capsys):
    from trainer.evaluation.evaluate import main

    assert main(["--driver", "expert", "--slots", "9-9"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["--checkpoint", str(tmp_path / "nope.pt")]) == 2
    assert "does not exist" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["--driver", "expert", "--out", str(f)]) == 2


def test_cpu_checkpoint_runs_the_protocol_and_writes_every_report(tmp_path):
    """A checkpoint made by parking-train drives one slot closed-loop (no success needed)."""
    import torch

    from synthroutes import make_dataset
    from trainer.evaluation.evaluate import main as eval_main
    from trainer.training.train import main as train_main

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        data = make_dataset(tmp_path / "data", n_train=1, n_val=1, n_frames=20, h=60, w=80)
        run = tmp_path / "run"
        assert train_main(["--data", str(data), "--config", "cpu", "--epochs", "1",
                           "--out", str(run)]) == 0
        out = tmp_path / "ev"
        assert eval_main(["--checkpoint", str(run / "last.pt"), "--slots", "3-9",
                          "--starts", "1", "--time-limit", "2.5", "--out", str(out)]) == 0
    finally:
        torch.set_num_threads(threads)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["tasks"] == 1 and summary["run"]["driver"] == "model"
    assert summary["AIT"] > 0
    rates = sum(summary[k] for k in ("TSR", "TFR", "NTSR", "NTFR", "CR", "OR", "TR"))
    assert rates == pytest.approx(100.0)
    for name in ("epoch_0.csv", "mean.csv", "std.csv", "report.md", "tasks.jsonl",
                 "trajectories.png"):
        assert (out / name).stat().st_size > 0
    task = json.loads((out / "tasks.jsonl").read_text())
    assert len(task["trajectory"]) >= 20  # 10 Hz samples over 2.5 s
    # a failed task is written as the next collection's schedule (on a fresh seed)
    assert (out / "failures.toml").exists() == (task["outcome"] != "TSR")
    assert summary["failure_schedule"] == ("failures.toml" if task["outcome"] != "TSR"
                                           else None)
