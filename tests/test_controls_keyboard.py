"""Keyboard through the real pygame event queue (SDL dummy video driver): the original
pipeline's ramps, clamps and rounding (docs/original-pipeline.md, "Controls"), plus the event
keys."""
import pygame
import pytest

from controls import ControlEvent, DeviceError, Keyboard, quantise


@pytest.fixture
def kb():
    pygame.display.init()
    pygame.event.clear()
    with Keyboard() as k:
        yield k
    pygame.event.clear()


def down(key):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0))


def up(key):
    pygame.event.post(pygame.event.Event(pygame.KEYUP, key=key, mod=0))


def frame(kb, ms=1000 / 30):
    return kb.read(pygame.event.get(), frame_ms=ms)


def test_w_held_three_frames_then_release(kb):
    down(pygame.K_w)
    got = [frame(kb).raw.throttle for _ in range(3)]
    assert got == pytest.approx([0.05, 0.10, 0.15])
    for _ in range(20):
        r = frame(kb)
    assert r.raw.throttle == 0.5  # clamped at the original's 0.5
    up(pygame.K_w)
    assert frame(kb).raw.throttle == 0.0  # 0 on release, no ramp down


def test_up_arrow_is_throttle_too_and_quantised_value_kept(kb):
    down(pygame.K_UP)
    r = [frame(kb) for _ in range(3)][-1]
    assert r.raw.throttle == pytest.approx(0.15)
    assert r.command == quantise(r.raw)
    assert r.command.throttle in (0.1, 0.2)  # on the 0.1 grid


@pytest.mark.parametrize("key", [pygame.K_s, pygame.K_DOWN, pygame.K_SPACE])
def test_brake_keys_ramp_to_one(key, kb):
    down(key)
    got = [frame(kb).raw.brake for _ in range(6)]
    assert got == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0, 1.0])
    up(key)
    assert frame(kb).raw.brake == 0.0


def test_brake_wins_over_throttle_in_quantised_only(kb):
    down(pygame.K_w)
    down(pygame.K_s)
    r = frame(kb)
    assert r.raw.throttle == pytest.approx(0.05) and r.raw.brake == pytest.approx(0.2)
    assert r.command.throttle == 0.0 and r.command.brake == pytest.approx(0.2)


@pytest.mark.parametrize("ms", [16.7, 33.3, 50.0, 100.0])
def test_steer_ramp_follows_frame_time(ms, kb):
    down(pygame.K_a)
    cache = 0.0
    for _ in range(100):  # 0.7 / (5e-4 * 16.7) = 84 frames at the slowest rate
        r = frame(kb, ms)
        cache = min(cache + 5e-4 * ms, 0.7)
        assert kb.steer_cache == pytest.approx(cache)
        assert r.raw.steer == round(cache, 1)  # reported value rounded to 0.1
    assert r.raw.steer == 0.7  # clamp
    up(pygame.K_a)
    assert frame(kb, ms).raw.steer == 0.0 and kb.steer_cache == 0.0


def test_a_steers_left_positive_d_right_negative(kb):
    down(pygame.K_a)
    for _ in range(10):
        r = frame(kb, 50)
    assert r.raw.steer > 0  # left = CCW = positive in our world
    up(pygame.K_a)
    down(pygame.K_RIGHT)
    frame(kb, 50)
    for _ in range(10):
        r = frame(kb, 50)
    assert r.raw.steer < 0


def test_opposite_key_resets_cache_for_one_frame(kb):
    down(pygame.K_a)
    for _ in range(5):
        frame(kb, 100)
    assert kb.steer_cache == pytest.approx(0.25)
    up(pygame.K_a)
    down(pygame.K_d)
    r = frame(kb, 100)
    assert kb.steer_cache == 0.0 and r.raw.steer == 0.0  # reset, not -0.05
    frame(kb, 100)
    assert kb.steer_cache == pytest.approx(-0.05)


def test_left_wins_when_both_held(kb):
    down(pygame.K_a)
    down(pygame.K_d)
    frame(kb, 100)
    assert kb.steer_cache == pytest.approx(0.05)


def test_event_keys(kb):
    for key in (pygame.K_q, pygame.K_BACKSPACE, pygame.K_p, pygame.K_ESCAPE):
        down(key)
        up(key)
    r = frame(kb)
    assert r.events == (ControlEvent.TOGGLE_REVERSE, ControlEvent.RESTART_ROUTE,
                        ControlEvent.PAUSE, ControlEvent.QUIT_AFTER_ROUTE)
    assert r.raw.reverse and r.command.reverse
    assert frame(kb).events == ()  # events are reported once
    down(pygame.K_q)
    assert not frame(kb).raw.reverse  # Q toggles back to forward


def test_tap_between_frames_counts_once(kb):
    down(pygame.K_w)
    up(pygame.K_w)
    assert frame(kb).raw.throttle == pytest.approx(0.05)
    assert frame(kb).raw.throttle == 0.0


def test_read_without_list_pumps_only_key_events(kb):
    other = pygame.event.Event(pygame.USEREVENT, tag="keep me")
    pygame.event.post(other)
    down(pygame.K_w)
    assert kb.read(frame_ms=33).raw.throttle == pytest.approx(0.05)
    left = pygame.event.get()
    assert [e.type for e in left] == [pygame.USEREVENT]


def test_reset_restarts_ramps_and_gear(kb):
    down(pygame.K_w)
    down(pygame.K_q)
    for _ in range(4):
        frame(kb)
    kb.reset()
    r = frame(kb)
    assert r.raw.throttle == pytest.approx(0.05) and not r.raw.reverse  # W still held


def test_read_before_connect_is_an_error():
    pygame.display.init()
    with pytest.raises(DeviceError, match="not connected"):
        Keyboard().read([])
