"""The review screen after a parked route (keep / discard and drive again), through the
virtual pad and the real pygame queue, and the pad's rumble on collector events (the SDL
controller object behind the pad is the only fake: it records its rumble calls)."""

import dataclasses
import json

import pytest

from collector.cli import main
from collector.dataset.routefile import RouteFile, list_routes
from controls import drivers
from controls.expert import simulate_route
from controls.gamepad import Gamepad, PadHandle
from controls.rumble import PATTERNS, Rumbler
from scenarios.tasks.custom import load_custom_schedule
from scenarios.core.scene import generate_scene
from collector_helpers import FAST_ARGS, commands_to_script, write_schedule


@pytest.fixture(scope="module")
def expert_commands(tmp_path_factory):
    d = tmp_path_factory.mktemp("sched")
    spec = load_custom_schedule(write_schedule(d)).routes[0]
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather)
    res = simulate_route(scene, spec.target_slot, spec.start_pose, spec.style,
                         spec.speed_limit_kmh)
    assert res.parked
    return res.commands


def _steps(text: str, attempt: int) -> list[tuple[float, str]]:
    """A script's [[step]] tables, each tagged to play only in the given attempt."""
    out = []
    for block in text.split("[[step]]\n")[1:]:
        t = float(block.split("t = ", 1)[1].split("\n", 1)[0])
        out.append((t, f"[[step]]\nattempt = {attempt}\n{block}"))
    return out


def script(expert, plays: list[str], review_tap_after_s: float = 20.0) -> str:
    """One script for several attempts: "crash" (full throttle, full left: hits car 2-3),
    "discard" (the expert's drive, then B at the review), "keep" (the drive, then A) and
    "wait" (the drive; the review times out)."""
    drive = commands_to_script(expert)
    end = len(expert) * 0.1 + review_tap_after_s
    steps = []
    for n, play in enumerate(plays, start=1):
        if play == "crash":
            steps.append((0.0, f"[[step]]\nattempt = {n}\nt = 0\nrighttrigger = 1.0\n"
                               "leftx = -1.0\n"))
            continue
        steps += _steps(drive, n)
        if play in ("discard", "keep"):
            b = "b" if play == "discard" else "a"
            steps.append((end, f"[[step]]\nattempt = {n}\nt = {end:.3f}\ntap = [\"{b}\"]\n"))
    steps.sort(key=lambda s: s[0])
    return 'name = "review"\n' + "".join(s for _, s in steps)


def collect(tmp_path, text, *extra):
    tmp_path.mkdir(parents=True, exist_ok=True)
    write_schedule(tmp_path)
    (tmp_path / "s.toml").write_text(text)
    return main(["--schedule", str(tmp_path / "tiny.toml"), "--driver", "virtual", "--script",
                 str(tmp_path / "s.toml"), "--fast", "--limit", "1", "--render-workers", "0",
                 "--review", "60", "--out", str(tmp_path / "out"), *FAST_ARGS, *extra])


def manifest(tmp_path):
    return json.loads((tmp_path / "out" / "tiny" / "manifest.json").read_text())["routes"]


def test_a_route_discarded_at_review_is_driven_again(tmp_path, capsys, expert_commands):
    rc = collect(tmp_path, script(expert_commands, ["discard", "keep"]),
                 "--driver-name", "alice")
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "attempt 1 discarded at review; driving it again" in out
    assert "2 attempt(s)" in out and "1 attempts discarded" in out
    [path] = list_routes(tmp_path / "out" / "tiny")
    with RouteFile(path) as rf:
        a = rf.attrs
        assert (a["attempt"], a["discarded_attempts"], a["review_discards"]) == (2, 1, 1)
        assert a["driver_name"] == "alice" and a["driver"] == "virtual"
    [entry] = manifest(tmp_path).values()
    assert entry["discarded_attempts"] == 1 and entry["review_discards"] == 1
    assert entry["driver_name"] == "alice"
    # per-driver figures: alice beside the expert on the same route (simulated here)
    from collector.driverstats import driver_stats, stats_lines

    st = driver_stats(tmp_path / "out" / "tiny", "alice")
    assert st.own.routes == 1 and st.expert.routes == 1
    with RouteFile(path) as rf:
        assert st.own.position_error_m == pytest.approx(rf.attrs["position_error_m"])
    assert st.own.position_error_m < 0.5 and st.expert.position_error_m < 0.5
    assert st.own.time_s == pytest.approx(st.expert.time_s, abs=2.0)  # she replays the expert
    lines = stats_lines(st)
    assert lines[1].startswith("alice") and lines[2].startswith("expert")
    # the dashboard shows them (textual, run_test)
    import asyncio

    from textual.widgets import Static

    from collector.dashboard import CollectorDashboard
    from collector.status import Requests, Status, StatusBoard

    async def show():
        app = CollectorDashboard(StatusBoard(Status(driver="virtual", driver_stats=st)),
                                 Requests(), refresh_s=0.05)
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            return str(app.query_one("#driver-stats", Static).content)

    text = asyncio.run(show())
    assert "alice" in text and "expert" in text and "pos err" in text
    # parking-data inspect groups by driver
    from collector.dataset.inspect import format_summary, inspect_dataset

    summary = inspect_dataset(tmp_path / "out" / "tiny")
    assert list(summary["by_driver"]) == ["alice"]
    assert summary["by_driver"]["alice"]["routes"] == 1
    assert "by driver" in format_summary(summary)


def test_keep_with_a_or_by_waiting(tmp_path, capsys, expert_commands):
    rc = collect(tmp_path / "a", script(expert_commands, ["keep"]))
    assert rc == 0 and "1 attempt(s)" in capsys.readouterr().out
    rc = collect(tmp_path / "w", script(expert_commands, ["wait"]), "--review", "2")
    assert rc == 0 and "1 attempt(s)" in capsys.readouterr().out
    [entry] = manifest(tmp_path / "w").values()
    assert entry["review_discards"] == 0 and entry["driver_name"] == "virtual"


class FakeController:
    """pygame._sdl2.controller.Controller at the device boundary: records rumble calls."""

    def __init__(self, supported=True):
        self.calls, self.supported = [], supported

    def rumble(self, low, high, duration):
        self.calls.append((low, high, duration))
        return self.supported


def test_rumble_on_collision_parked_and_discard(tmp_path, capsys, expert_commands, monkeypatch):
    fake = FakeController()
    real = drivers.make_driver

    def make_with_fake_device(cfg):  # the virtual pad, with an SDL controller behind it
        d = real(cfg)
        d.device._given_handle = dataclasses.replace(d.device._given_handle, device=fake)
        return d

    monkeypatch.setattr(drivers, "make_driver", make_with_fake_device)
    rc = collect(tmp_path, script(expert_commands, ["crash", "discard", "wait"]),
                 "--max-attempts", "4")
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "collision with" in out and "discarded at review" in out
    first = {name: p[0][1:] for name, p in PATTERNS.items()}  # (low, high, ms) of pulse 1
    got = [c for c in fake.calls if c in first.values()]
    assert got[:4] == [first["collision"], first["parked"], first["discarded"], first["parked"]]

    # the switch (--no-rumble / gamepad config rumble = false) turns the pad's rumbler off
    (tmp_path / "x.toml").write_text("[[step]]\nt = 0\n")
    off = real(drivers.DriverConfig("virtual", str(tmp_path / "x.toml"), rumble=False))
    assert off.device.rumbler.enabled is False


def test_double_pulse_timing_and_pads_without_rumble():
    now = [0.0]
    fake = FakeController()
    r = Rumbler(lambda: fake, clock=lambda: now[0])
    r.play("parked")
    assert fake.calls == [(0.5, 0.6, 120)] and r.busy
    now[0] = 0.1
    r.poll()
    assert len(fake.calls) == 1
    now[0] = 0.25
    r.poll()
    assert fake.calls == [(0.5, 0.6, 120)] * 2 and not r.busy
    # a pad without motors (rumble returns False) or without the method: silent, no retries
    none = FakeController(supported=False)
    r = Rumbler(lambda: none, clock=lambda: now[0])
    r.play("parked")
    r.play("collision")
    assert none.calls == [(0.5, 0.6, 120)] and r.supported is False
    Rumbler(lambda: object()).play("discarded")  # no rumble method: nothing happens
    with pytest.raises(ValueError, match="unknown rumble pattern"):
        r.play("nope")


@pytest.mark.usefixtures("pygame_queue")
def test_gamepad_rumble_goes_to_the_sdl_device():
    fake = FakeController()
    with Gamepad(handle=PadHandle(7, "fake pad", device=fake)) as g:
        g.rumble("collision")
        assert fake.calls == [(0.7, 1.0, 150)]
    from controls.mapping import GamepadConfig

    with Gamepad(GamepadConfig(rumble=False), handle=PadHandle(7, "fake", device=fake)) as g:
        g.rumble("discarded")
    assert len(fake.calls) == 1
    with Gamepad(handle=PadHandle(7, "no device")) as g:  # virtual pad: no SDL device
        g.rumble("parked")
