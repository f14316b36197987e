"""Tokeniser of docs/original-pipeline.md, "Tokenisation", checked on every value of the
paper's control grid."""

from fractions import Fraction

import numpy as np
import pytest

from controls.command import PAPER_GRID
from trainer.training import tokens as tk


def grid(top, step, lo=0.0):
    n = round((top - lo) / step)
    return [Fraction(lo).limit_denominator(100) + i * Fraction(step).limit_denominator(100)
            for i in range(n + 1)]


THROTTLES = grid(PAPER_GRID.throttle_max, PAPER_GRID.throttle_step)
BRAKES = grid(PAPER_GRID.brake_max, PAPER_GRID.brake_step)
STEERS = grid(PAPER_GRID.steer_max, PAPER_GRID.steer_step, -PAPER_GRID.steer_max)


def reference_tokens(throttle, brake, steer, reverse):
    """Section 6's formulas in exact arithmetic."""
    acc = int(100 * (1 - brake)) if brake > 0 else int(100 * (throttle + 1))
    return acc, int(100 * (steer + 1)), 200 * reverse


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_every_grid_value_encodes_as_the_formula_and_round_trips(dtype):
    rows, expected = [], []
    for th in THROTTLES:
        for br in BRAKES:
            if th > 0 and br > 0:
                continue  # the quantiser never records both pedals
            for st in STEERS:
                for rev in (0, 1):
                    rows.append([float(th), float(br), float(st), rev])
                    expected.append(reference_tokens(th, br, st, rev))
    c = np.array(rows, dtype=dtype)
    toks = tk.encode_controls(c)
    np.testing.assert_array_equal(toks, np.array(expected))
    back = tk.decode_tokens(toks)
    np.testing.assert_allclose(back, c.astype(np.float64), atol=1e-6)
    assert toks.min() >= 0 and toks.max() <= 200


def test_sequence_layout_and_special_tokens():
    c = np.array([[0.3, 0, 0.1, 0], [0, 0.4, -0.7, 0], [0, 0, 0, 1], [0.5, 0, 0.7, 1]])
    seq = tk.control_sequence(c)
    assert seq.shape == (tk.SEQ_LEN,) and seq[0] == tk.BOS and seq[-1] == tk.EOS
    np.testing.assert_array_equal(seq[1:-1], [130, 110, 0, 60, 30, 0, 100, 100, 200,
                                              150, 170, 200])
    np.testing.assert_allclose(tk.sequence_to_controls(seq[1:-1]), c, atol=1e-9)
    assert (tk.BOS, tk.EOS, tk.PAD, tk.VOCAB) == (201, 202, 203, 204)
    with pytest.raises(ValueError):
        tk.control_sequence(np.zeros((3, 4)))
