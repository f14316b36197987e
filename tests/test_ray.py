"""Ray as a backend (scenarios/tools/rayutil.py): parking-eval, parking-collect and
parking-pipeline with ``--ray``, on a real local Ray instance that this module starts once
(``ray start --head --num-cpus 2`` as a child process; the commands join it as drivers).

The closed-loop test on Ray must give the process pool's report: docs/eval_expert is the
pool's committed expert report, and its epoch-0 records are compared field by field (all
but ait_s, the policy's wall time)."""

from __future__ import annotations

import gzip
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from reliability_helpers import (ROOT, SHIPPED, assert_one_line, env, popen,
                                 problem_lines, run)

INSTALL = "pip install -e '.[ray]'"
EXPERT_REPORT = ROOT / "docs" / "eval_expert" / "tasks.jsonl.gz"


def _no_ray(module: str, *args: str) -> subprocess.CompletedProcess:
    """``python -m module args`` in a process where ``import ray`` fails, as without the
    extra (sys.modules["ray"] = None makes every import of it an ImportError)."""
    code = ("import runpy, sys; sys.modules['ray'] = None; "
            f"sys.argv = [{module!r}] + sys.argv[1:]; "
            f"runpy.run_module({module!r}, run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code, *args], env=env(), cwd=ROOT,
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize("module, args", [
    ("trainer.evaluation.evaluate", ["--driver", "expert", "--slots", "2-1", "--starts", "1"]),
    ("collector.cli", ["--scenario", "gen2b", "--driver", "expert", "--headless", "--no-tui",
                       "--limit", "1"]),
    ("trainer.loop.pipeline", ["--scenario", "gen2b", "--limit", "1"]),
])
def test_without_ray_it_is_one_line_and_exit_2(tmp_path, module, args):
    p = _no_ray(module, *args, "--out", str(tmp_path / "out"), "--ray")
    assert_one_line(p, 2, INSTALL)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.h5"))
    assert not (tmp_path / "out" / "tasks.jsonl").exists()


# ------------------------------------------------------------------ the Ray instance
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("script, args", [
    ("parking-eval", ["--driver", "expert", "--slots", "2-5", "--starts", "1"]),
    ("parking-collect", ["--scenario", "gen2b", "--driver", "expert", "--headless", "--no-tui",
                         "--limit", "1"]),
    ("parking-pipeline", ["--scenario", "gen2b", "--limit", "1"]),
])
def test_an_address_that_does_not_answer_is_one_line_within_30_s(tmp_path, script, args):
    port = _free_port()  # nothing listens there
    t0 = time.monotonic()
    p = run(script, *args, "--ray", f"127.0.0.1:{port}", "--out", tmp_path / "out",
            timeout=60)
    assert time.monotonic() - t0 <= 30
    assert_one_line(p, 1, f"cannot reach Ray at 127.0.0.1:{port}")
    assert not (tmp_path / "out").exists()
    p = run(script, *args, "--ray", "127.0.0.1:99999", "--out", tmp_path / "out2", timeout=60)
    assert_one_line(p, 2, "--ray 127.0.0.1:99999: not an address")
    assert not (tmp_path / "out2").exists()


@pytest.fixture(scope="module")
def ray_address(tmp_path_factory):
    """One local Ray instance for the module: ``ray start --head --block`` as a child of
    this test (not ray.init here: Ray's threads and gRPC would stay in the test process
    for the tests after this module); its workers import this checkout."""
    pytest.importorskip("ray")
    ray_cli = Path(sys.executable).with_name("ray")
    port = _free_port()
    cmd = [str(ray_cli) if ray_cli.exists() else "ray", "start", "--head", "--block",
           "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus", "2",
           "--include-dashboard", "false", "--object-store-memory", str(256 * 1024 * 1024),
           "--temp-dir", str(tmp_path_factory.mktemp("ray")), "--disable-usage-stats"]
    head = subprocess.Popen(cmd, env={**env(), "RAY_USAGE_STATS_ENABLED": "0"},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen = []
    try:
        for line in head.stdout:  # "Ray runtime started." once it is up, then it blocks
            seen.append(line)
            if "Ray runtime started" in line:
                break
        assert head.poll() is None, "".join(seen)[-3000:]
        threading.Thread(target=head.stdout.read, daemon=True).start()  # never a full pipe
        address = f"127.0.0.1:{port}"
        yield address
    finally:
        head.terminate()  # --block: it stops its own processes
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()


def _records(path: Path) -> dict[str, dict]:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        return {r["route_id"]: r for r in map(json.loads, f) if r}


def _but_ait(r: dict) -> dict:
    """A record but its ait_s, its trajectory's poses alone (the committed report was
    written before the trajectory carried each decision's command)."""
    out = {k: v for k, v in r.items() if k != "ait_s"}
    if "trajectory" in out:
        out["trajectory"] = [p[:5] for p in out["trajectory"]]
    return out


def _same_as_committed(out: Path) -> int:
    """Every record of the test in ``out`` equals the committed pool report's record of the
    same task, all fields but ait_s (NaN == NaN through JSON text). Returns the count."""
    ref = _records(EXPERT_REPORT)
    got = _records(out / "tasks.jsonl")
    for rid, r in got.items():
        assert json.dumps(_but_ait(r)) == json.dumps(_but_ait(ref[rid])), rid
    return len(got)


def test_eval_on_ray_gives_the_pools_records(tmp_path, ray_address):
    out = tmp_path / "ev"
    p = run("parking-eval", "--driver", "expert", "--slots", "2-1,2-3", "--starts", "2",
            "--ray", ray_address, "--out", out, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert _same_as_committed(out) == 4
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["ray"] == ray_address and summary["TSR"] == 100.0
    # --resume on a finished log runs nothing again and writes the same report
    before = (out / "tasks.jsonl").read_text()
    p = run("parking-eval", "--driver", "expert", "--slots", "2-1,2-3", "--starts", "2",
            "--ray", ray_address, "--out", out, "--resume", timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "resuming: 4/4 tasks done" in p.stderr
    assert (out / "tasks.jsonl").read_text() == before


def test_sigterm_on_ray_is_143_with_one_line_and_the_record_says_interrupted(tmp_path,
                                                                             ray_address):
    """ray.init puts in a SIGTERM handler of its own (sys.exit(15), no line); the test's
    handlers are in from its first check to its last report and put back once Ray has
    connected, so a SIGTERM mid-run is one line, 143, and the record says interrupted."""
    out = tmp_path / "ev"
    proc = popen("parking-eval", "--driver", "expert", "--slots", "2-1,2-3,2-5,2-7",
                 "--starts", "6", "--ray", ray_address, "--out", out)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # connected: run.json says running
        rec = out / "run.json"
        if rec.is_file() and '"running"' in rec.read_text():
            break
        time.sleep(0.2)
    time.sleep(1)  # into ray_session (the scenes submitted; 24 tasks take far longer)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    p = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
    assert_one_line(p, 143, "interrupted by SIGTERM")
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "interrupted" and rec["signal"] == "SIGTERM"
    assert len((out / "tasks.jsonl").read_text().splitlines()) < 24


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_while_the_address_is_probed_is_one_line_and_nothing_is_written(
        tmp_path, sig, code):
    """The probe tries a refused address for 10 s: a signal then is the test's own line."""
    out = tmp_path / "ev"
    proc = popen("parking-eval", "--driver", "expert", "--slots", "2-5", "--starts", "1",
                 "--ray", f"127.0.0.1:{_free_port()}", "--out", out)
    time.sleep(3)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    p = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
    assert_one_line(p, code, f"interrupted by {signal.Signals(sig).name} before the test "
                             "started; nothing was written")
    assert not out.exists()


def test_sigterm_while_collecting_on_ray_is_143_with_one_line(tmp_path, ray_address):
    """parking-collect --ray: SIGTERM once the routes run on the workers stops the run
    cleanly (as Ctrl-C does): one line and 143, not Ray's silent exit 15; no route file is
    left half-written."""
    data = tmp_path / "data"
    proc = popen("parking-collect", "--scenario", "gen2b", "--driver", "expert", "--headless",
                 "--no-tui", "--limit", "4", "--image-size", "64x48", "--ray", ray_address,
                 "--out", data)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (data / "gen2b").is_dir():
        time.sleep(0.2)  # the dataset is prepared: Ray is joined next
    time.sleep(4)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    p = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
    assert_one_line(p, 143, "SIGTERM: stopping now")
    assert not list(data.rglob("*.h5.tmp*"))


def test_a_run_that_stalls_stops_with_one_line(tmp_path, ray_address):
    """No scene finishes within PARKING_RAY_STALL_S (1 s here, a scene takes several): the
    run cancels its tasks and says so in one line, exit 1; it never hangs."""
    out = tmp_path / "ev"
    e = {**env(), "PARKING_RAY_STALL_S": "1"}
    t = time.monotonic()
    p = subprocess.run(["parking-eval", "--driver", "expert", "--slots", "2-1", "--starts", "6",
                        "--ray", ray_address, "--out", str(out)], env=e, cwd=ROOT,
                       capture_output=True, text=True, timeout=120, check=False)
    assert_one_line(p, 1, "no Ray scene finished in 1 s")
    assert time.monotonic() - t < 60
    assert (out / "tasks.jsonl").read_text() == ""


@pytest.mark.slow
def test_the_whole_expert_test_on_ray_is_the_pools_report(tmp_path, ray_address):
    out = tmp_path / "ev"
    p = run("parking-eval", "--driver", "expert", "--epochs", "1", "--ray", ray_address,
            "--out", out, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    assert _same_as_committed(out) == 96
    ref = (ROOT / "docs" / "eval_expert" / "epoch_0.csv").read_text().splitlines()
    got = (out / "epoch_0.csv").read_text().splitlines()
    strip = [ln.rsplit(",", 1)[0] for ln in ref]  # AIT is the last column
    assert [ln.rsplit(",", 1)[0] for ln in got] == strip


@pytest.mark.slow
def test_a_model_on_ray_gets_the_pools_outcomes(tmp_path, ray_address):
    """The shipped policy on the first three tasks of scenes 1-2 (TinyRenderer: TR, TR and
    NTSR here, 10 min in all on the 2 shared cores): two scenes, so Ray runs both CPUs. A
    --max-tasks stop leaves the log in finishing order: compared by task."""
    common = ("--checkpoint", SHIPPED, "--initial-seed", "1", "--slots", "2-3,2-5",
              "--starts", "2", "--max-tasks", "3", "--renderer", "tiny")
    p = run("parking-eval", *common, "--workers", "1", "--out", tmp_path / "pool",
            timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    p = run("parking-eval", *common, "--ray", ray_address, "--out", tmp_path / "ray",
            timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    pool, on_ray = _records(tmp_path / "pool" / "tasks.jsonl"), \
        _records(tmp_path / "ray" / "tasks.jsonl")
    assert sorted(pool) == sorted(on_ray) and len(pool) == 3
    for rid in pool:
        assert json.dumps(_but_ait(pool[rid])) == json.dumps(_but_ait(on_ray[rid])), rid


@pytest.mark.slow
def test_four_expert_routes_on_ray_in_two_shards_verify(tmp_path, ray_address):
    data = tmp_path / "data"
    for k in (1, 2):  # two shards, each its own run, into one folder and one manifest
        p = run("parking-collect", "--scenario", "gen2b", "--driver", "expert", "--headless",
                "--no-tui", "--limit", "2", "--shard", f"{k}/2", "--image-size", "64x48",
                "--ray", ray_address, "--out", data, timeout=600)
        assert p.returncode == 0, p.stderr[-3000:] + p.stdout[-2000:]
    folder = data / "gen2b"
    files = sorted(folder.glob("*.h5"))
    assert len(files) == 4
    manifest = json.loads((folder / "manifest.json").read_text())
    assert sorted(manifest["routes"]) == sorted(f.stem for f in files)
    assert all(e["status"] == "complete" for e in manifest["routes"].values())
    p = run("parking-data", "verify", folder, timeout=300)
    assert p.returncode == 0 and "4 file(s)" in p.stdout and "all good" in p.stdout, p.stdout


def _ray_workers_running(name: str) -> list[int]:
    """Pids of this machine's Ray worker processes that run task ``name`` now (Ray names a
    busy worker's process ``ray::<function>``), among the descendants of this test."""
    parents = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                parents[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    mine, frontier = set(), {os.getpid()}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - mine
        mine |= frontier
    out = []
    for pid in mine:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode()
        except OSError:
            continue
        if cmd.startswith(f"ray::{name}"):
            out.append(pid)
    return out


def test_a_worker_killed_mid_task_is_retried_and_the_test_completes(tmp_path, ray_address):
    """SIGKILL to a worker while it runs a scene (six tasks): its scene runs again on
    another worker (max_retries=1), and the log has every task once, as the pool's."""
    out = tmp_path / "ev"
    proc = popen("parking-eval", "--driver", "expert", "--slots", "2-1,2-3", "--starts", "6",
                 "--ray", ray_address, "--out", out)
    try:
        deadline, killed = time.monotonic() + 120, None
        # a worker is mid-scene while Ray names its process ray::_ray_group: it is killed the
        # first time one is seen (a scene lasts well under a second on a fast machine, so a
        # pause to see it twice could miss every scene: CI's "no Ray worker ran a scene")
        while killed is None and time.monotonic() < deadline and proc.poll() is None:
            busy = _ray_workers_running("_ray_group")
            if busy:
                killed = busy[0]
                os.kill(killed, signal.SIGKILL)
            else:
                time.sleep(0.01)
        assert killed is not None, "no Ray worker ran a scene"
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-3000:]
    assert _same_as_committed(out) == 12


@pytest.mark.slow
def test_the_recipe_runs_its_rollouts_and_tests_on_ray(tmp_path, ray_address):
    """parking-pipeline --ray at test_pipeline's tiny size, one DAgger round: the expert's
    collection, the model's DAgger routes and both tests run as Ray tasks."""
    from collector_helpers import write_schedule
    from test_pipeline import TWO_ROUTES, pipeline, tiny_args

    out = tmp_path / "pipe"
    pipeline(tiny_args(tmp_path, write_schedule(tmp_path, TWO_ROUTES, "pipe.toml"), out,
                       "--rounds", "1", "--ray", ray_address))
    state = json.loads((out / "pipeline.json").read_text())["stages"]
    assert all(s["status"] == "done" for s in state.values()), state
    assert len(list((out / "data" / "pipe").glob("*.h5"))) == 2
    assert list((out / "data" / "dagger-1").rglob("*.h5"))
    for k in (0, 1):
        summary = json.loads((out / f"eval-{k}" / "summary.json").read_text())
        assert summary["run"]["ray"] == ray_address and summary["run"]["tasks"] == 1
