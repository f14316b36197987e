"""Dataset safety, as a user meets it: two runs on one dataset, Ctrl-C, a damaged
manifest, a full disk. Every test runs ``parking-collect`` as a real process."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

COLLECT = [sys.executable, "-m", "collector.cli"]
AUTO = ["--scenario", "gen2b", "--driver", "auto", "--headless", "--no-tui"]
SMALL = ["--image-size", "32x24"]


def start(*args, **kw):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(COLLECT + list(args), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            stdin=subprocess.DEVNULL, **kw)


def run(*args, timeout=300):
    p = start(*args)
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


def verify(folder) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "collector.dataset.cli", "verify", str(folder)],
                          capture_output=True, text=True, timeout=300)


def wait_for_line(proc, text: str, timeout: float = 120.0) -> list[str]:
    """Read proc's stdout until a line containing ``text``; returns the lines read."""
    lines, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    proc.kill()
    raise AssertionError(f"no line with {text!r}; got:\n{''.join(lines)}")


def manifest(folder) -> dict:
    return json.loads((Path(folder) / "manifest.json").read_text())


def test_a_second_collector_on_the_same_dataset_refuses(tmp_path):
    first = start(*AUTO, *SMALL, "--limit", "2", "--out", str(tmp_path))
    wait_for_line(first, "[1/352]")
    rc, out, err = run(*AUTO, *SMALL, "--limit", "2", "--out", str(tmp_path))
    assert rc == 1 and "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("parking-collect:")]
    assert len(lines) == 1 and "is in use by parking-collect (pid " in lines[0], err
    assert str(first.pid) in lines[0]
    out1, err1 = first.communicate(timeout=300)
    assert first.returncode == 0, err1
    assert "Traceback" not in err1
    folder = tmp_path / "gen2b"
    assert len(list(folder.glob("*.h5"))) == 2
    v = verify(folder)
    assert v.returncode == 0, v.stdout


def test_two_shards_share_a_dataset(tmp_path):
    a = start(*AUTO, *SMALL, "--limit", "1", "--shard", "1/2", "--out", str(tmp_path))
    b = start(*AUTO, *SMALL, "--limit", "1", "--shard", "2/2", "--out", str(tmp_path))
    for p in (a, b):
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        assert "Traceback" not in err
    folder = tmp_path / "gen2b"
    m = manifest(folder)
    assert len(m["routes"]) == 2  # both shards' routes, merged under the manifest lock
    assert all(e["status"] == "complete" for e in m["routes"].values())
    assert verify(folder).returncode == 0
    # a second run of shard 1 while shard 1 runs is refused
    a = start(*AUTO, *SMALL, "--limit", "1", "--shard", "1/2", "--out", str(tmp_path))
    wait_for_line(a, "[")
    rc, out, err = run(*AUTO, *SMALL, "--limit", "1", "--shard", "1/2", "--out", str(tmp_path))
    a.communicate(timeout=300)
    assert rc == 1 and "shard 1/2 of" in err and "in use by" in err


def test_a_damaged_manifest_is_rebuilt_and_the_next_run_goes_on(tmp_path):
    rc, out, err = run(*AUTO, *SMALL, "--limit", "1", "--out", str(tmp_path))
    assert rc == 0, err
    folder = tmp_path / "gen2b"
    good = manifest(folder)["routes"]
    (folder / "manifest.json").write_text('{"preset": "gen2b", "routes": {')  # cut short
    v = verify(folder)
    assert v.returncode == 1 and "unreadable manifest" in v.stdout
    rc, out, err = run(*AUTO, *SMALL, "--limit", "1", "--out", str(tmp_path))
    assert rc == 0, err
    assert "was unreadable; moved to manifest.json.damaged-" in out
    assert list(folder.glob("manifest.json.damaged-*"))
    m = manifest(folder)["routes"]
    assert len(m) == 2 and set(good) <= set(m)
    assert verify(folder).returncode == 0


def test_verify_reports_a_disagreeing_manifest_and_repair_fixes_it(tmp_path):
    rc, out, err = run(*AUTO, *SMALL, "--limit", "1", "--out", str(tmp_path))
    assert rc == 0, err
    folder = tmp_path / "gen2b"
    doc = manifest(folder)
    rid = next(iter(doc["routes"]))
    doc["routes"][rid]["n_frames"] += 5
    (folder / "manifest.json").write_text(json.dumps(doc))
    v = verify(folder)
    assert v.returncode == 1 and rid in v.stdout
    p = subprocess.run([sys.executable, "-m", "collector.dataset.cli", "repair", str(folder)],
                       capture_output=True, text=True)
    assert p.returncode == 0 and "from 1 route file(s)" in p.stdout, p.stderr
    assert verify(folder).returncode == 0
    assert list(folder.glob("manifest.json.damaged-*"))


def test_ctrl_c_while_the_expert_drives_stops_at_once_with_130(tmp_path):
    p = start(*AUTO, *SMALL, "--limit", "3", "--realtime", "--out", str(tmp_path))
    wait_for_line(p, "[1/352]")
    time.sleep(2.0)  # the expert is driving its first route (paced to real time)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Ctrl-C: stopping now; the attempt in progress is dropped" in err
    assert "Traceback" not in err
    folder = tmp_path / "gen2b"
    assert not list(folder.glob("*.partial")) and not list(folder.glob("*.h5"))
    assert manifest(folder)["routes"] == {}


def test_ctrl_c_while_routes_render_stops_and_the_next_run_renders_them(tmp_path):
    p = start(*AUTO, "--limit", "1", "--image-size", "400x300", "--out", str(tmp_path))
    wait_for_line(p, "parked in")
    time.sleep(1.0)  # the worker is rendering 400 x 300 cameras (about 20 s)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert time.monotonic() - t0 < 20
    assert "routes waiting for their sensors are rendered on the next run" in err
    folder = tmp_path / "gen2b"
    (entry,) = manifest(folder)["routes"].values()
    assert entry["status"] == "drive_only"  # nothing complete lost, nothing half-written
    rc, out, err = run(*AUTO, "--limit", "0", "--image-size", "400x300",
                       "--out", str(tmp_path))
    assert rc == 0 and "drive recorded earlier, rendering its sensors" in out
    assert verify(folder).returncode == 0


def test_second_ctrl_c_stops_at_once(tmp_path):
    p = start(*AUTO, "--limit", "1", "--image-size", "400x300", "--out", str(tmp_path))
    wait_for_line(p, "[1/352]")
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err


@pytest.fixture
def tiny_fs(tmp_path):
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tiny tmpfs here ({r.stderr.strip()}); needs root")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)])


def test_a_full_disk_drops_the_route_and_keeps_the_earlier_ones(tiny_fs):
    rc, out, err = run(*AUTO, *SMALL, "--limit", "1", "--render-workers", "0",
                       "--out", str(tiny_fs))
    assert rc == 0, err
    folder = tiny_fs / "gen2b"
    before = {p.name: p.read_bytes() for p in folder.glob("*.h5")}
    assert len(before) == 1
    filler = tiny_fs / "filler"
    with open(filler, "wb", buffering=0) as f:  # fill the disk but for a few kB (unbuffered:
        # nothing left to flush at close)
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
    os.truncate(filler, max(filler.stat().st_size - 24 * 1024, 0))
    rc, out, err = run(*AUTO, *SMALL, "--limit", "1", "--render-workers", "0",
                       "--out", str(tiny_fs))
    assert rc == 1, out + err
    lines = [ln for ln in err.splitlines() if ln.startswith("parking-collect:")]
    assert len(lines) == 1 and "No space left on device" in lines[0], err
    assert "Traceback" not in err
    assert {p.name: p.read_bytes() for p in folder.glob("*.h5")} == before
    filler.unlink()
    assert verify(folder).returncode == 0
