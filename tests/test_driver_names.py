"""The expert has one name, ``expert``, for parking-collect and parking-eval alike; ``auto``
(its first name) is a silent alias of ``parking-collect --driver``, and route files keep
recording the expert's kind as ``auto`` (the data on disk does not change)."""

from __future__ import annotations

from collector.cli import RECORDED_DRIVER_KINDS, build_parser, parse_config
from controls.drivers import DRIVERS, DriverConfig, driver_kinds, driver_role, driver_kind_role, \
    make_driver
from controls.expert.driver import ExpertDriver


def test_expert_is_the_name_everywhere():
    assert "expert" in DRIVERS and "auto" not in driver_kinds()
    assert ExpertDriver.name == "expert" and driver_role(ExpertDriver()) == "expert"
    assert driver_kind_role("expert") == "expert"
    assert "expert" in build_parser().format_help()
    assert RECORDED_DRIVER_KINDS["expert"] == "auto"  # what the route files' driver attr says


def test_auto_is_a_silent_alias(capsys):
    cfg = parse_config(["--scenario", "gen2b", "--driver", "auto", "--headless"])
    assert cfg.driver == "expert"
    dcfg = DriverConfig("auto")
    assert dcfg.kind == "expert" and driver_kind_role("auto") == "expert"
    d = make_driver(dcfg)
    assert isinstance(d, ExpertDriver) and d.name == "expert"
    out, err = capsys.readouterr()
    assert out == "" and err == ""
