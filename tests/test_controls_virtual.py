"""The virtual controller plays a script into the real pygame queue; the Gamepad maps it."""
import pygame
import pytest

from controls import (FULL_BRAKE, ControlEvent, Gamepad, GamepadConfig, ScriptError,
                      VirtualController, VirtualGamepad, load_script)
from controls import curves
from controls.virtual import SCRIPTS_DIR, axis_value, parse_script

DT_MS = 1000 / 30


pytestmark = pytest.mark.usefixtures("pygame_queue")  # tests/conftest.py


def throttle_for(travel, cfg=GamepadConfig()):
    """The spec of the mapping, written out: trigger travel past the dead zone, rescaled."""
    return cfg.throttle_scale * (travel - cfg.trigger_dead_zone) / (1 - cfg.trigger_dead_zone)


def test_example_script_loads_by_name_and_path():
    s = load_script("forward_then_reverse")
    assert s == load_script(SCRIPTS_DIR / "forward_then_reverse.toml")
    assert s.name == "forward_then_reverse" and s.duration == 3.5
    assert s.steps[2].tap == ("a",)


def test_tick_posts_due_events_once_into_the_real_queue():
    vc = VirtualController(parse_script({"step": [
        {"t": 0.0, "righttrigger": 1.0, "leftx": -1.0},
        {"t": 0.5, "tap": ["y"]}]}), instance_id=42)
    assert len(vc.tick(0.0)) == 2
    evs = pygame.event.get()
    by_axis = {e.axis: e.value for e in evs if e.type == pygame.CONTROLLERAXISMOTION}
    assert by_axis == {pygame.CONTROLLER_AXIS_TRIGGERRIGHT: curves.AXIS_MAX,
                       pygame.CONTROLLER_AXIS_LEFTX: curves.STICK_MIN}
    assert all(e.instance_id == 42 for e in evs)
    assert vc.tick(0.4) == [] and not vc.finished
    vc.tick(0.5)
    evs = pygame.event.get()
    assert [(e.type, e.button) for e in evs] == [
        (pygame.CONTROLLERBUTTONDOWN, pygame.CONTROLLER_BUTTON_Y),
        (pygame.CONTROLLERBUTTONUP, pygame.CONTROLLER_BUTTON_Y)]
    assert vc.finished and vc.tick(10.0) == []


def test_axis_value_matches_sdl_ranges():
    assert axis_value("leftx", -1.0) == curves.STICK_MIN
    assert axis_value("leftx", 1.0) == curves.AXIS_MAX
    assert axis_value("lefttrigger", 0.0) == 0
    assert curves.normalise_stick(axis_value("rightx", -0.25)) == pytest.approx(-0.25, abs=1e-4)


def run_loop(gamepad, vc, seconds):
    """A drive loop that owns the queue, as the collector's does."""
    out = []
    for k in range(int(round(seconds * 30))):
        vc.tick(k * DT_MS / 1000)
        out.append((k * DT_MS / 1000, gamepad.read(pygame.event.get(), frame_ms=DT_MS)))
    return out


def at(readings, t):
    return next(r for tt, r in readings if tt >= t - 1e-9)


def test_example_script_through_gamepad_mapping():
    vc = VirtualController("forward_then_reverse")
    with Gamepad(handle=vc.handle) as g:
        readings = run_loop(g, vc, 4.0)
    r = at(readings, 0.5)
    assert r.raw.throttle == pytest.approx(throttle_for(0.6), abs=1e-4)
    assert r.raw.steer > 0 and not r.raw.reverse  # stick left = turn left
    r = at(readings, 1.2)
    assert r.command.brake == 1.0 and r.command.throttle == 0.0 and r.command.steer == 0.0
    r = at(readings, 2.5)
    assert r.command.reverse and r.raw.throttle == pytest.approx(throttle_for(0.5), abs=1e-4)
    assert r.raw.steer < 0
    assert at(readings, 3.2).command.hand_brake
    assert not at(readings, 3.6).command.hand_brake
    events = [(t, e) for t, r in readings for e in r.events]
    assert events == [(pytest.approx(1.5), ControlEvent.TOGGLE_REVERSE)]


def test_remapping_applies_to_virtual_pad_too():
    script = parse_script({"step": [{"t": 0, "lefttrigger": 1.0, "tap": ["b"]}]})
    cfg = GamepadConfig(throttle_axis="lefttrigger", brake_axis="righttrigger")
    with VirtualGamepad(script, cfg) as vg:
        r = vg.read()
    assert r.raw.throttle == 0.5 and r.events == ()  # B is not mapped


def test_virtual_gamepad_same_readings_with_or_without_caller_events():
    def play(pass_events):
        with VirtualGamepad("forward_then_reverse") as vg:
            out = []
            while vg.clock < 4.0:
                evs = pygame.event.get() if pass_events else None
                out.append(vg.read(evs, frame_ms=DT_MS))
            return out, vg.finished

    a, done_a = play(True)
    b, done_b = play(False)
    assert a == b and done_a and done_b
    # no latency: the first reading already has the t = 0 throttle
    assert a[0].raw.throttle == pytest.approx(throttle_for(0.6), abs=1e-4)


def test_virtual_gamepad_follows_sim_time_and_rewinds():
    with VirtualGamepad("forward_then_reverse") as vg:
        assert vg.read(sim_time=1.6).command.reverse  # everything due by 1.6 s was played
        vg.rewind()
        r = vg.read()
        assert not r.command.reverse and r.command.throttle > 0 and vg.clock > 0


def test_unplug_and_plug_in_a_script():
    script = parse_script({"step": [
        {"t": 0.0, "righttrigger": 1.0},
        {"t": 0.1, "unplug": True},
        {"t": 0.2, "plug": True},
        {"t": 0.3, "lefttrigger": 1.0}]})
    with VirtualGamepad(script) as vg:
        rs = [vg.read(frame_ms=100) for _ in range(4)]
    assert rs[0].command.throttle == 0.5
    assert rs[1].command == FULL_BRAKE and rs[1].events == (ControlEvent.CONTROLLER_LOST,)
    assert rs[2].events == (ControlEvent.CONTROLLER_BACK,)
    assert rs[2].command.throttle == 0.0  # back at rest: the old trigger value is gone
    assert rs[3].command.brake == 1.0


def test_plug_and_axes_in_one_step_keep_posting_order():
    """pygame.event.get(types) groups events by type; the pad must still see the plug-in
    before the trigger that follows it in the same step (not the trigger reset by it)."""
    script = parse_script({"step": [
        {"t": 0.0, "unplug": True},
        {"t": 0.1, "plug": True, "righttrigger": 1.0}]})
    with VirtualGamepad(script) as vg:
        lost = vg.read(frame_ms=100)
        back = vg.read(frame_ms=100)
    assert lost.events == (ControlEvent.CONTROLLER_LOST,)
    assert back.events == (ControlEvent.CONTROLLER_BACK,)
    assert back.command.throttle == 0.5


@pytest.mark.parametrize("text, words", [
    ('[[step]]\nt = 1.0\n[[step]]\nt = 0.5\n', ["step 2", "back in time"]),
    ('[[step]]\nt = 0\nleft_x = 0.3\n', ["step 1", "left_x"]),
    ('[[step]]\nt = 0\nlefttrigger = -0.5\n', ["step 1", "lefttrigger"]),
    ('[[step]]\nt = 0\ntap = ["select"]\n', ["step 1", "select"]),
    ('[[step]]\nleftx = 0.3\n', ["step 1", "t must be"]),
    ('name = "x"\n', ["no [[step]]"]),
    ('[[step]\n', ["TOML"]),
])
def test_bad_script_is_one_clear_line(tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScriptError) as e:
        load_script(f)
    msg = str(e.value)
    assert str(f) in msg and "\n" not in msg and all(w in msg for w in words)


def test_missing_script():
    with pytest.raises(ScriptError, match="no such script"):
        load_script("does_not_exist")
