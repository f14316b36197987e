"""Gamepad through the real pygame event queue. The pad itself is the only fake: a
PadHandle with no SDL device behind it (we have no hardware), so every event is posted
with pygame.event.post exactly as SDL would deliver it."""
import pygame
import pytest

from controls import (FULL_BRAKE, ControlEvent, Gamepad, GamepadConfig, JoystickProfile,
                      MappingError, NoControllerError, load_gamepad_config, load_profiles)
from controls import curves
from controls.gamepad import CONTROLLER, JOYSTICK, PadHandle
from controls.mapping import AxisCalibration, ButtonMap, dumps_profiles

PAD_ID = 7
AX_RT = pygame.CONTROLLER_AXIS_TRIGGERRIGHT
AX_LT = pygame.CONTROLLER_AXIS_TRIGGERLEFT
AX_LX = pygame.CONTROLLER_AXIS_LEFTX
FULL = curves.AXIS_MAX


class FakeOpener:
    """Stands in for SDL opening a (re)plugged pad: hands out fresh instance ids."""

    def __init__(self, first_id=100, kind=CONTROLLER, name="fake pad"):
        self.next_id, self.kind, self.name, self.opened = first_id, kind, name, []

    def __call__(self, device_index):
        self.opened.append(device_index)
        self.next_id += 1
        return PadHandle(self.next_id - 1, self.name, "guid-1", self.kind)


pytestmark = pytest.mark.usefixtures("pygame_queue")  # tests/conftest.py


def post(type_, **attrs):
    pygame.event.post(pygame.event.Event(type_, **attrs))


def axis(value, ax, iid=PAD_ID):
    post(pygame.CONTROLLERAXISMOTION, instance_id=iid, axis=ax, value=value)


def button(b, down=True, iid=PAD_ID):
    post(pygame.CONTROLLERBUTTONDOWN if down else pygame.CONTROLLERBUTTONUP,
         instance_id=iid, button=b)


def tick(dev):
    return dev.read(pygame.event.get())


@pytest.fixture
def pad():
    with Gamepad(handle=PadHandle(PAD_ID, "fake pad")) as g:
        yield g


def test_never_touched_reads_zero(pad):
    r = tick(pad)
    assert r.raw == r.command
    assert r.raw.as_tuple() == (0.0, 0.0, 0.0, 0.0, 0.0)


def test_triggers_and_stick_map_to_command(pad):
    axis(FULL, AX_RT)
    axis(curves.STICK_MIN, AX_LX)  # full left
    r = tick(pad)
    assert r.raw.throttle == 0.5 and r.command.throttle == 0.5
    assert r.raw.steer == pytest.approx(0.7) and r.command.steer == pytest.approx(0.7)
    axis(FULL, AX_LX)  # full right
    axis(FULL, AX_LT)
    r = tick(pad)
    assert r.raw.steer == pytest.approx(-0.7)
    assert r.raw.brake == 1.0 and r.raw.throttle == 0.5  # raw keeps both pedals
    assert r.command.brake == 1.0 and r.command.throttle == 0.0  # brake wins


def test_partial_trigger_is_rescaled_past_dead_zone(pad):
    axis(int(0.64 * FULL), AX_RT)
    r = tick(pad)
    expected = 0.5 * (int(0.64 * FULL) / FULL - 0.1) / 0.9
    assert r.raw.throttle == pytest.approx(expected, abs=1e-4)
    assert r.command.throttle == pytest.approx(0.3)


def test_stick_inside_dead_zone_is_zero_and_self_centres(pad):
    axis(int(-0.09 * FULL), AX_LX)
    assert tick(pad).raw.steer == 0.0
    axis(curves.STICK_MIN, AX_LX)
    assert tick(pad).raw.steer > 0
    axis(0, AX_LX)  # released stick
    assert tick(pad).raw.steer == 0.0


def test_other_instances_and_raw_joystick_events_are_ignored(pad):
    axis(FULL, AX_RT, iid=PAD_ID + 1)
    button(pygame.CONTROLLER_BUTTON_A, iid=PAD_ID + 1)
    # SDL also reports a game controller through the joystick API: must not double-map
    post(pygame.JOYAXISMOTION, instance_id=PAD_ID, axis=5, value=1.0)
    post(pygame.JOYBUTTONDOWN, instance_id=PAD_ID, button=0)
    r = tick(pad)
    assert r.raw.as_tuple() == (0.0, 0.0, 0.0, 0.0, 0.0) and r.events == ()


def test_default_buttons(pad):
    for b in (pygame.CONTROLLER_BUTTON_A, pygame.CONTROLLER_BUTTON_Y,
              pygame.CONTROLLER_BUTTON_START, pygame.CONTROLLER_BUTTON_BACK,
              pygame.CONTROLLER_BUTTON_B):  # B is unmapped
        button(b)
        button(b, down=False)
    r = tick(pad)
    assert r.events == (ControlEvent.TOGGLE_REVERSE, ControlEvent.RESTART_ROUTE,
                        ControlEvent.PAUSE, ControlEvent.QUIT_AFTER_ROUTE)
    assert r.raw.reverse and r.command.reverse
    assert tick(pad).events == ()


def test_lb_is_a_held_hand_brake(pad):
    button(pygame.CONTROLLER_BUTTON_LEFTSHOULDER)
    assert tick(pad).command.hand_brake
    assert tick(pad).command.hand_brake  # still held
    button(pygame.CONTROLLER_BUTTON_LEFTSHOULDER, down=False)
    assert not tick(pad).command.hand_brake


def test_remap_from_toml(tmp_path):
    f = tmp_path / "pad.toml"
    f.write_text('[gamepad]\nstick_dead_zone = 0.2\nthrottle_axis = "lefttrigger"\n'
                 'brake_axis = "righttrigger"\nsteer_axis = "rightx"\n'
                 '[gamepad.buttons]\ntoggle_reverse = "b"\nhand_brake = "none"\n')
    cfg = load_gamepad_config(f)
    assert cfg.buttons.toggle_reverse == "b" and cfg.buttons.restart_route == "y"
    with Gamepad(cfg, handle=PadHandle(PAD_ID)) as g:
        axis(FULL, AX_LT)
        axis(int(-0.15 * FULL), pygame.CONTROLLER_AXIS_RIGHTX)  # inside the 0.2 zone
        axis(curves.STICK_MIN, AX_LX)  # left stick no longer steers
        button(pygame.CONTROLLER_BUTTON_B)
        button(pygame.CONTROLLER_BUTTON_A)
        button(pygame.CONTROLLER_BUTTON_LEFTSHOULDER)
        r = tick(g)
    assert r.raw.throttle == 0.5 and r.raw.brake == 0.0 and r.raw.steer == 0.0
    assert r.events == (ControlEvent.TOGGLE_REVERSE,) and not r.raw.hand_brake


def test_shipped_default_mapping_file_matches_defaults():
    from pathlib import Path

    import controls
    f = Path(controls.__file__).with_name("mappings") / "xbox_default.toml"
    assert load_gamepad_config(f) == GamepadConfig()


@pytest.mark.parametrize("text, word", [
    ('[gamepad]\ndeadzone = 0.1\n', "deadzone"),
    ('[gamepad.buttons]\npause = "select"\n', "select"),
    ('[gamepad.buttons]\npause = "a"\n', "both"),
    ('[gamepad]\nstick_dead_zone = 1.5\n', "stick_dead_zone"),
    ('[gamepad]\nsteer_axis = "lefttrigger"\n', "steer_axis"),
    ('[gamepad\n', "TOML"),
])
def test_bad_mapping_file_is_one_clear_line(tmp_path, text, word):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(MappingError) as e:
        load_gamepad_config(f)
    assert word in str(e.value) and "\n" not in str(e.value) and str(f) in str(e.value)


# -- hot-plug ---------------------------------------------------------------------------
def test_removed_gives_full_brake_and_lost_once_then_back():
    opener = FakeOpener()
    with Gamepad(handle=PadHandle(PAD_ID, "fake pad"), opener=opener) as g:
        axis(FULL, AX_RT)
        button(pygame.CONTROLLER_BUTTON_LEFTSHOULDER)
        assert tick(g).raw.throttle == 0.5
        # a real unplug reports both APIs; "lost" is raised once
        post(pygame.JOYDEVICEREMOVED, instance_id=PAD_ID)
        post(pygame.CONTROLLERDEVICEREMOVED, instance_id=PAD_ID)
        r = tick(g)
        assert r.raw == FULL_BRAKE and r.command == FULL_BRAKE
        assert r.events == (ControlEvent.CONTROLLER_LOST,)
        axis(FULL, AX_RT)  # stale id: ignored while lost
        r = tick(g)
        assert r.command == FULL_BRAKE and r.events == ()
        assert g.lost
        # plugged back: SDL gives a device index and the pad gets a new instance id
        post(pygame.CONTROLLERDEVICEADDED, device_index=0)
        post(pygame.JOYDEVICEADDED, device_index=0, guid="guid-1")
        r = tick(g)
        assert r.events == (ControlEvent.CONTROLLER_BACK,) and opener.opened == [0]
        assert r.raw.as_tuple() == (0.0, 0.0, 0.0, 0.0, 0.0)  # at rest, not the stale trigger
        axis(FULL, AX_LT, iid=g.handle.instance_id)
        assert tick(g).command.brake == 1.0


def test_removal_of_another_device_is_ignored(pad):
    post(pygame.CONTROLLERDEVICEREMOVED, instance_id=PAD_ID + 3)
    post(pygame.CONTROLLERDEVICEADDED, device_index=1)  # another pad: we already drive one
    r = tick(pad)
    assert r.events == () and r.command != FULL_BRAKE and pad.handle.instance_id == PAD_ID


def test_no_controller_is_a_clear_error_or_waits_when_allowed():
    pygame.joystick.init()
    if pygame.joystick.get_count():
        pytest.skip("a real joystick is plugged in")
    with pytest.raises(NoControllerError, match="plug one in"):
        Gamepad().connect()
    opener = FakeOpener(first_id=3)
    with Gamepad(allow_absent=True, opener=opener) as g:
        assert tick(g).command == FULL_BRAKE
        post(pygame.CONTROLLERDEVICEADDED, device_index=0)
        r = tick(g)
        assert r.events == (ControlEvent.CONTROLLER_BACK,) and g.handle.instance_id == 3
        axis(FULL, AX_RT, iid=3)
        assert tick(g).command.throttle == 0.5


# -- raw joystick fallback --------------------------------------------------------------
WHEEL = JoystickProfile(
    name="Test Wheel", steer_axis=0, throttle_axis=1, brake_axis=2,
    steer=AxisCalibration(rest=0.0, full=-1.0),
    throttle=AxisCalibration(rest=1.0, full=-1.0),  # pedals rest at +1, floored at -1
    brake=AxisCalibration(rest=1.0, full=-1.0), dead_zone=0.0,
    buttons=ButtonMap(toggle_reverse=4, restart_route=5, pause=None, quit_after_route=None,
                      hand_brake=6))


def joy_axis(a, v, iid=PAD_ID):
    post(pygame.JOYAXISMOTION, instance_id=iid, axis=a, value=v)


@pytest.fixture
def wheel():
    with Gamepad(profiles=[WHEEL], handle=PadHandle(PAD_ID, "Test Wheel", kind=JOYSTICK)) as g:
        yield g


def test_wheel_never_touched_reads_zero_not_half(wheel):
    assert wheel.mode == JOYSTICK and wheel.profile == WHEEL
    r = tick(wheel)
    assert r.raw.throttle == 0.0 and r.raw.brake == 0.0 and r.raw.steer == 0.0


def test_wheel_calibrated_axes(wheel):
    joy_axis(1, 0.0)  # throttle half way
    joy_axis(0, -1.0)  # wheel full left
    r = tick(wheel)
    assert r.raw.throttle == pytest.approx(0.25) and r.raw.steer == pytest.approx(0.7)
    joy_axis(2, -1.0)  # brake floored
    joy_axis(0, 0.5)  # half right
    r = tick(wheel)
    assert r.raw.brake == 1.0 and r.command.throttle == 0.0
    assert r.raw.steer == pytest.approx(-0.35)


def test_wheel_buttons_and_controller_events_ignored(wheel):
    post(pygame.JOYBUTTONDOWN, instance_id=PAD_ID, button=4)
    post(pygame.JOYBUTTONDOWN, instance_id=PAD_ID, button=6)
    axis(FULL, AX_RT)  # controller events do not drive a raw joystick
    r = tick(wheel)
    assert r.events == (ControlEvent.TOGGLE_REVERSE,) and r.raw.hand_brake
    assert r.raw.throttle == 0.0


def test_wheel_unplugged(wheel):
    joy_axis(1, -1.0)
    tick(wheel)
    post(pygame.JOYDEVICEREMOVED, instance_id=PAD_ID)
    r = tick(wheel)
    assert r.command == FULL_BRAKE and r.events == (ControlEvent.CONTROLLER_LOST,)


def test_unknown_device_uses_default_profile():
    with Gamepad(profiles=[WHEEL], handle=PadHandle(PAD_ID, "Other", kind=JOYSTICK)) as g:
        assert g.profile.name == "Other" and g.profile.throttle_axis == 5
        joy_axis(5, 1.0)  # xpad-style trigger: rests at -1, full at +1
        assert tick(g).raw.throttle == 0.5


def test_profiles_round_trip_through_toml(tmp_path):
    f = tmp_path / "profiles.toml"
    other = JoystickProfile(name='Pedals "X"', steer_axis=3, throttle_axis=0, brake_axis=1,
                            steer=AxisCalibration(0.01, 0.987654321))
    f.write_text(dumps_profiles([WHEEL, other]))
    assert load_profiles(f) == [WHEEL, other]


def test_read_without_list_pumps_own_events(pad):
    post(pygame.USEREVENT, tag="keep")
    axis(FULL, AX_RT)
    assert pad.read().raw.throttle == 0.5
    assert [e.type for e in pygame.event.get()] == [pygame.USEREVENT]


def test_reading_unpacks_as_a_triple(pad):
    axis(FULL, AX_LT)
    raw, cmd, events = tick(pad)
    assert raw.brake == 1.0 and cmd.brake == 1.0 and events == ()
