"""The newest inputs under hostile use: camera TOMLs with impossible geometry or not in
UTF-8, damaged ``/agents``, torn test logs, ``parking-scene --time`` out of range. Each is
one line and its exit code, no traceback, and every file that was there stays as it was."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest

from collector.dataset.cli import main as data_main
from collector.dataset.rerender import RerenderError, replay_agents
from collector.dataset.verify import verify_file
from reliability_helpers import assert_one_line, run, snapshot
from synthroutes import make_route


@pytest.fixture(scope="module")
def route(tmp_path_factory):
    return make_route(tmp_path_factory.mktemp("route") / "ds" / "r.h5", n_frames=4, h=16,
                      w=24)


def _one_line(capsys, code, rc, text):
    err = capsys.readouterr().err
    assert rc == code, err
    assert "Traceback" not in err and err.count("\n") == 1 and text in err, err
    return err


@pytest.mark.parametrize("toml, text", [
    ("[defaults]\nnear = 0\n", "near must be > 0 and far > near"),
    ("[defaults]\nnear = 10\nfar = 1\n", "near must be > 0 and far > near"),
    ("[cameras.front]\nx = inf\n", "cameras.front.x must be a finite number"),
    (b"[defaults]\nnear = 0.1 # \xff\xfe\n", "not a text file in UTF-8"),
])
def test_render_refuses_impossible_camera_geometry(route, tmp_path, capsys, toml, text):
    cams = tmp_path / "cams.toml"
    cams.write_bytes(toml if isinstance(toml, bytes) else toml.encode())
    before = snapshot(route.parent)
    rc = data_main(["render", str(route.parent), "--cameras", str(cams), "--out",
                    str(tmp_path / "out")])
    _one_line(capsys, 2, rc, text)
    assert snapshot(route.parent) == before and not (tmp_path / "out").exists()
    rc = data_main(["render", str(route.parent), "--cameras", str(cams), "--in-place"])
    _one_line(capsys, 2, rc, text)
    assert snapshot(route.parent) == before


def test_a_schedule_not_in_utf8_is_one_line(tmp_path, capsys):
    from collector.cli import main

    bad = tmp_path / "s.toml"
    bad.write_bytes(b'name = "x\xff"\n')
    _one_line(capsys, 2, main(["--schedule", str(bad), "--list"]), "not a text file in UTF-8")


def _with_agents(src, dst, poses=None, dtype="f8", group=False, agents_json=None):
    shutil.copyfile(src, dst)
    with h5py.File(dst, "r+") as h5:
        n = int(h5.attrs["n_frames"])
        agents = [{"name": f"a{k}", "kind": "person", "role": "crosser", "half_length": 0.3,
                   "half_width": 0.3, "height": 1.7, "colour": [1, 0, 0]} for k in range(2)]
        h5.attrs["agents_json"] = agents_json or json.dumps(agents)
        if group:
            h5.create_group("agents")
        else:
            v = np.zeros((n, 2, 4))
            v[..., 2], v[..., 3] = -1.5708, 1.0  # a yaw an int16 would make -1
            if poses is not None:
                v = poses(n)
            h5.create_dataset("agents", data=v.astype(dtype))
    return dst


@pytest.mark.parametrize("kw, text", [
    ({"dtype": "i2"}, "/agents dtype int16 != f8"),
    ({"dtype": "f2"}, "/agents dtype float16 != f8"),
    ({"poses": lambda n: np.tile([1e7, 0.0, 0.0, 1.0], (n, 2, 1))}, "more than 1000 m"),
    ({"group": True}, "/agents is a group"),
    ({"agents_json": "{not json"}, "agents_json is not JSON"),
])
def test_verify_checks_the_agents_schema(route, tmp_path, kw, text):
    p = _with_agents(route, tmp_path / "a.h5", **kw)
    rep = verify_file(p)
    assert not rep.ok and any(text in q for q in rep.problems), rep.problems


@pytest.mark.parametrize("kw", [{"group": True}, {"agents_json": "{not json"}])
def test_inspect_names_a_damaged_agents_route(route, tmp_path, capsys, kw):
    (tmp_path / "ds").mkdir()
    p = _with_agents(route, tmp_path / "ds" / "a.h5", **kw)
    rc = data_main(["inspect", str(p.parent)])
    out = capsys.readouterr()
    assert rc == 1 and "Traceback" not in out.err and "unreadable" in out.out + out.err


def test_render_refuses_agents_of_another_count():
    agents = [{"name": f"a{k}", "kind": "person", "role": "crosser", "half_length": 0.3,
               "half_width": 0.3, "height": 1.7, "colour": [1, 0, 0]} for k in range(6)]
    with pytest.raises(RerenderError, match="holds 5 agents, agents_json 6"):
        replay_agents(agents, np.zeros((4, 5, 4)))


@pytest.mark.parametrize("line, record", [
    ('{"route_id": "test-e0-s000-3-9-w0-far-left", "outcome": "WIN"}', None),
    ('{"route_id": "test-e0-s000-3-9-w0-far-left", "outcome": "TSR", "ape_m": "abc"}', None),
    ("", "[]"),
])
def test_resume_of_a_damaged_test_log_is_one_line(tmp_path, line, record):
    out = tmp_path / "ev"
    out.mkdir()
    args = ("--driver", "expert", "--slots", "3-9", "--starts", "1", "--renderer", "tiny",
            "--out", out)
    (out / "tasks.jsonl").write_text(line + "\n" + '{"route_id": "torn' if line else "x\n")
    from trainer.evaluation.tasklog import identity
    from trainer.evaluation.evaluate import parse_config

    ident = identity(parse_config([str(a) for a in args]))
    (out / "run.json").write_text(record or json.dumps({**ident, "status": "interrupted"}))
    before = snapshot(out)
    p = run("parking-eval", *args, "--resume", timeout=120)
    assert_one_line(p, 2, "start again without --resume")
    assert snapshot(out) == before


@pytest.mark.parametrize("args, text", [
    (["--agents", "6", "--time", "inf"], "--time 0..3600 s"),
    (["--agents", "6", "--time", "nan"], "--time 0..3600 s"),
    (["--time", "5"], "give --agents N with it"),
])
def test_scene_time_out_of_range_is_one_line(tmp_path, capsys, args, text):
    from scenarios.cli import main

    rc = main(["--seed", "3", "--slot", "3-9", "--out", str(tmp_path / "s"), *args])
    _one_line(capsys, 2, rc, text)
    assert not (tmp_path / "s").exists()


def test_resume_records_and_compares_the_camera_view(tmp_path):
    import dataclasses

    from trainer.evaluation.evaluate import parse_config
    from trainer.evaluation.tasklog import ResumeError, TaskLog

    cfg = parse_config(["--driver", "expert", "--slots", "3-9", "--starts", "1",
                        "--camera-view", "agent", "--out", str(tmp_path)])
    log = TaskLog.open(tmp_path, cfg, ["a"], resume=False)
    log.append({"route_id": "a", "outcome": "TSR"})
    log.close()
    assert json.loads((tmp_path / "run.json").read_text())["view"] == "agent"
    with pytest.raises(ResumeError, match=r"other settings \(view\)"):
        TaskLog.open(tmp_path, dataclasses.replace(cfg, view="full"), ["a"], resume=True)


def test_a_parallel_block_with_an_aisle_start_names_its_block(tmp_path, capsys):
    from collector.cli import main

    toml = tmp_path / "p.toml"
    toml.write_text('name = "p"\n[[block]]\nslots = ["2-4"]\nseeds = [5]\ntrain = ["near-left"]\n'
                    '[[block]]\nslots = ["P-2"]\nseeds = [7]\ntrain = ["far-left"]\n')
    _one_line(capsys, 2, main(["--schedule", str(toml), "--list"]),
              "block[1]: start 'far-left' is not a parallel slot's")
