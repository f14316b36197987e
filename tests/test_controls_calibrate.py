"""Raw-joystick calibration: the pure recorder, saving profiles, and the CLI's errors."""
import pytest

from controls.calibrate import CalibrationError, Calibrator, main, save_profile
from controls.mapping import load_profiles


def sweep(axis, start, end, others=None, n=20):
    """Readings while one axis travels start -> end and others jitter around their rest."""
    out = []
    for i in range(n + 1):
        out.append((axis, start + (end - start) * i / n))
        for a, v in (others or {}).items():
            out.append((a, v + (0.01 if i % 2 else -0.01)))
    return out


def wheel_calibrator():
    c = Calibrator("Wheel Y")
    rest = {0: 0.0, 1: 1.0, 2: 1.0, 3: -0.02}
    c.record_rest(rest)
    assert c.record_full("steer", sweep(0, 0.0, -0.98, {1: 1.0, 2: 1.0})) == 0
    assert c.record_full("throttle", sweep(2, 1.0, -1.0, {0: 0.0})) == 2
    assert c.record_full("brake", sweep(1, 1.0, -0.9, {0: 0.0})) == 1
    return c


def test_calibrator_finds_axes_and_travel():
    p = wheel_calibrator().profile()
    assert (p.steer_axis, p.throttle_axis, p.brake_axis) == (0, 2, 1)
    assert (p.steer.rest, p.steer.full) == (0.0, pytest.approx(-0.98))
    assert (p.throttle.rest, p.throttle.full) == (1.0, -1.0)
    assert (p.brake.rest, p.brake.full) == (1.0, pytest.approx(-0.9))
    assert p.name == "Wheel Y"


def test_calibrator_does_not_reuse_an_axis_and_needs_movement():
    c = Calibrator("w")
    c.record_rest({0: 0.0, 1: 0.0})
    c.record_full("steer", sweep(0, 0.0, -1.0))
    with pytest.raises(CalibrationError, match="no axis moved"):
        c.record_full("throttle", sweep(0, 0.0, 1.0) + sweep(1, 0.0, 0.05))
    with pytest.raises(CalibrationError, match="not calibrated yet: throttle, brake"):
        c.profile()
    with pytest.raises(CalibrationError, match="rest position first"):
        Calibrator("x").record_full("steer", [(0, 1.0)])


def test_save_profile_replaces_same_device(tmp_path):
    f = tmp_path / "profiles.toml"
    p = wheel_calibrator().profile()
    save_profile(f, p)
    save_profile(f, p)
    assert load_profiles(f) == [p]


def test_cli_without_joystick_is_one_line_exit_1(capsys, tmp_path):
    import pygame

    pygame.joystick.init()
    if pygame.joystick.get_count():
        pytest.skip("a real joystick is plugged in")
    assert main(["--index", "0", "--out", str(tmp_path / "p.toml")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: no joystick") and "\n" not in err
    assert not (tmp_path / "p.toml").exists()


def test_cli_usage_error_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--seconds", "0"])
    assert e.value.code == 2
