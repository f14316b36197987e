"""parking-collect --scenario NAME --list [--json] and --schedule FILE.toml."""

import json
import subprocess
import sys

import pytest

from collector.cli import main
from scenarios.tasks.presets import PRESET_NAMES, SCHEDULE_NAMES, get_schedule
from scenarios.tasks.taskspec import TaskSpec
from scenarios.tasks.schedule_report import compact_ints


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_table_rows_match_the_schedule(capsys, name):
    rc, out, err = run(capsys, "--scenario", name, "--list")
    assert rc == 0 and err == ""
    s = get_schedule(name)
    lines = out.splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("slot"))
    rows = {}
    for ln in lines[head + 2:]:
        if not ln.strip():
            break
        cells = [c.strip() for c in ln.split("  ") if c.strip()]
        rows[cells[0]] = cells
    counts = s.counts_per_slot()
    assert list(rows) == list(counts)
    for slot_id, cells in rows.items():
        rs = [r for r in s if r.target_slot == slot_id]
        assert cells[1] == compact_ints(r.seed for r in rs)
        assert (int(cells[-2]), int(cells[-1])) == (counts[slot_id]["train"],
                                                    counts[slot_id]["val"])
    assert lines[-1] == f"total: {len(s.train)} train / {len(s.val)} val ({len(s)} routes)"


def test_gen2b_table_totals_and_groups(capsys):
    rc, out, _ = run(capsys, "--scenario", "gen2b", "--list")
    assert rc == 0
    assert out.splitlines()[-1] == "total: 248 train / 104 val (352 routes)"
    assert any(ln.split() == ["seeds", "32-47", "32", "32"] for ln in out.splitlines())


def test_json_listing(capsys):
    rc, out, err = run(capsys, "--scenario", "gen1c", "--list", "--json")
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert (d["scenario"], d["train"], d["val"]) == ("gen1c", 216, 72)
    assert len(d["routes"]) == 288
    assert [TaskSpec.from_dict(r) for r in d["routes"]] == list(get_schedule("gen1c"))


def test_test_protocol_listing(capsys):
    rc, out, _ = run(capsys, "--scenario", "test", "--list", "--json")
    d = json.loads(out)
    assert rc == 0 and d["test"] == 96 and d["train"] == d["val"] == 0


def test_unknown_scenario_lists_the_known_ones(capsys):
    rc, out, err = run(capsys, "--scenario", "gen3", "--list")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "gen3" in err
    assert all(n in err for n in SCHEDULE_NAMES)


@pytest.mark.parametrize("argv", [["--list"], ["--scenario", "gen1a", "--schedule", "x.toml",
                                                "--list"], ["--scenario", "gen1a", "--json"],
                                  ["--scenario", "gen1a", "--driver", "keyboard", "--headless"]])
def test_usage_errors(capsys, argv):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == "" and err.count("\n") == 1


def test_custom_schedule(capsys, tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('[[block]]\nseeds = {first = 0, last = 3}\ntrain = ["far-left", "far-right"]\n'
                 'val = 1\n')
    rc, out, _ = run(capsys, "--schedule", str(p), "--list", "--json")
    d = json.loads(out)
    assert rc == 0 and (d["scenario"], d["train"], d["val"]) == ("mine", 8, 4)
    p.write_text('[[block]]\nseeds = [0]\nweathers = [5]\ntrain = ["far-left"]\n')
    rc, out, err = run(capsys, "--schedule", str(p), "--list")
    assert rc == 2 and out == "" and err.count("\n") == 1 and "weather 5 unknown" in err


def test_no_traceback_from_a_real_process(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[block]\n")
    for argv in (["--scenario", "nope", "--list"], ["--schedule", str(bad), "--list"]):
        p = subprocess.run([sys.executable, "-m", "collector.cli", *argv], capture_output=True,
                           text=True)
        assert p.returncode == 2 and "Traceback" not in p.stderr
        assert p.stderr.startswith("parking-collect: ") and p.stderr.count("\n") == 1
