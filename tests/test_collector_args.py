"""parking-collect's count options: 0 means something, negatives are a one-line usage error."""

import pytest

from collector.cli import build_parser, main
from scenarios.cliutil import UsageError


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
