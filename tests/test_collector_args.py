"""parking-collect's count options: 0 means something, negatives are a one-line usage error."""

import pytest

from collector.cli import build_parser


@pytest.mark.parametrize("opt", ["--limit", "--render-workers", "--max-attempts"])
def test_counts_accept_zero_and_reject_negatives(opt, capsys):
    ap = build_parser()
    assert getattr(ap.parse_args(["--scenario", "gen1a", opt, "0"]),
                   opt[2:].replace("-", "_")) == 0
    with pytest.raises(SystemExit) as e:
        ap.parse_args(["--scenario", "gen1a", opt, "-2"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert opt in err and "negative" in err
