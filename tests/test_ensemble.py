"""Temporal ensembling of the predicted 4-step chunks (parking-eval --ensemble M)."""

import numpy as np

from trainer.evaluation.episode import ensemble_step


def test_one_chunk_is_its_first_step():
    c = np.array([[0.5, 0.0, 0.2, 1.0], [0.1, 0.0, 0.0, 1.0], [0, 0, 0, 1], [0, 0, 0, 1]])
    assert np.allclose(ensemble_step([c], 0.5), c[0])


def test_older_chunks_give_their_later_steps_with_less_weight():
    new = np.tile([0.5, 0.0, 0.2, 1.0], (4, 1))
    old = np.tile([0.0, 1.0, -0.2, 0.0], (4, 1))
    out = ensemble_step([new, old], 0.5)
    w = np.exp(-0.5 * np.arange(2))
    w /= w.sum()
    assert np.allclose(out[:3], w[0] * new[0, :3] + w[1] * old[1, :3])
    assert out[3] == 1.0  # the gear by the weighted vote: the newest outweighs one older
    flat = ensemble_step([new, old, old], 0.0)  # m = 0: equal weights, two votes for D
    assert flat[3] == 0.0
