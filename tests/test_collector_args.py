"""parking-collect's count options: 0 means something, negatives are a one-line usage error."""

import pytest

from collector.cli import build_parser, main
from scenarios.tools.cliutil import UsageError


@pytest.mark.parametrize("opt", ["--limit", "--render-workers", "--max-attempts"])
def test_counts_accept_zero_and_reject_negatives(opt, capsys):
    ap = build_parser()
    assert getattr(ap.parse_args(["--scenario", "gen1a", opt, "0"]),
                   opt[2:].replace("-", "_")) == 0
    with pytest.raises(UsageError) as e:
        ap.parse_args(["--scenario", "gen1a", opt, "-2"])
    assert opt in str(e.value) and "negative" in str(e.value)
    assert main(["--scenario", "gen1a", opt, "-2"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("parking-collect: ") and err.count("\n") == 1
    assert opt in err and "negative" in err


def test_run_settings_follow_the_driver():
    """The run's rules, without a world or a device: who drives decides attempts, review,
    pacing and what is kept."""
    from collector.cli import CollectConfig, run_settings
    from collector.review import DEFAULT_REVIEW_S

    dcfg, run = run_settings(CollectConfig(scenario="gen1a", driver="expert", headless=True,
                                           shard="2/3", image_size="64x48"), "expert", None)
    # the expert's kind is "expert"; route files keep recording it as "auto" (RECORDED_DRIVER_KINDS)
    assert (dcfg.kind, dcfg.takeover, run.driver_name) == ("expert", None, "auto")
    assert (run.rules.max_attempts, run.rules.review_s, run.paced) == (3, 0.0, False)
    assert (run.shard, run.image_size, run.rules.keep_failed) == ((2, 3), (64, 48), False)
    _, run = run_settings(CollectConfig(scenario="gen1a", driver="auto", realtime=True,
                                        max_attempts=0), "auto", None)  # the silent alias
    assert run.paced and run.rules.max_attempts == 0
    _, run = run_settings(CollectConfig(scenario="gen1a", driver="keyboard",
                                        person=" ann "), "keyboard", None)
    assert (run.rules.max_attempts, run.rules.review_s, run.paced) == (0, DEFAULT_REVIEW_S, True)
    assert run.person == "ann"
    _, run = run_settings(CollectConfig(scenario="gen1a", driver="virtual", script="s.toml"),
                          "virtual", None)  # a script that never parks still ends
    assert run.rules.max_attempts == 3
    _, run = run_settings(CollectConfig(scenario="gen1a", driver="keyboard", fast=True,
                                        review=0.0), "keyboard", None)
    assert not run.paced and run.rules.review_s == 0.0
    # the expert with a takeover pad: paced like a person, named so
    dcfg, run = run_settings(CollectConfig(scenario="gen1a", driver="expert", takeover=True),
                             "expert", "gamepad")
    assert dcfg.takeover == "gamepad" and run.driver_name == "auto+takeover" and run.paced
    assert run.rules.max_attempts == 3 and run.rules.review_s == 0.0


def test_run_settings_of_a_model():
    """A model keeps its labelled failures; it drives the test protocol's rules unless
    someone may take over."""
    from collector.cli import CollectConfig, run_settings
    from controls.drivers import driver_kinds

    if "model" not in driver_kinds():
        pytest.skip("the trainer's model driver plugin is not installed")
    cfg = CollectConfig(scenario="gen1a", driver="model", checkpoint="x.pt", headless=True)
    dcfg, run = run_settings(cfg, "model", None)
    assert dcfg.role == "model" and run.rules.keep_failed and run.rules.test_protocol
    _, run = run_settings(CollectConfig(scenario="gen1a", driver="model", checkpoint="x.pt",
                                        no_labels=True), "model", None)
    assert not run.rules.keep_failed and not run.rules.labels
    _, run = run_settings(CollectConfig(scenario="gen1a", driver="model", checkpoint="x.pt",
                                        takeover=True), "model", "keyboard")
    assert not run.rules.test_protocol and run.rules.keep_failed


def test_run_settings_refuse_what_cannot_go_together():
    from collector.cli import CollectConfig, run_settings

    with pytest.raises(UsageError, match="--takeover"):
        run_settings(CollectConfig(scenario="gen1a", driver="keyboard"), "keyboard", "gamepad")
