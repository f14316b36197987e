"""Control tokenisation of docs/original-pipeline.md, "Tokenisation": 4 future steps x (acc,
steer, gear) tokens.

Values are tokens 0..200; BOS 201, EOS 202, PAD 203 (vocabulary 204). Per step:
    acc   = 100 (1 - brake)     if brake > 0 else 100 (throttle + 1)
    steer = 100 (steer + 1)
    gear  = 200 reverse
Decode: acc > 100 -> throttle acc/100 - 1 (brake 0), else brake 1 - acc/100 (throttle 0);
steer t/100 - 1; reverse t > 100.

The original truncates with ``int()``; on float32 grid values that turns brake 0.8 into
token 19 (100 x 0.19999998) and breaks the round trip. We round to the nearest integer,
which equals the formula evaluated exactly on every grid value (tested).
"""

from __future__ import annotations

import numpy as np

N_VALUES = 201
BOS, EOS, PAD = 201, 202, 203
VOCAB = 204
N_STEPS = 4
TOKENS_PER_STEP = 3
SEQ_LEN = N_STEPS * TOKENS_PER_STEP + 2  # BOS + 12 + EOS


def encode_controls(controls: np.ndarray) -> np.ndarray:
    """(..., 4) [throttle, brake, steer, reverse] -> (..., 3) tokens [acc, steer, gear]."""
    c = np.asarray(controls, dtype=np.float64)
    throttle, brake, steer, reverse = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    acc = np.where(brake > 1e-6, 100 * (1 - brake), 100 * (throttle + 1))
    st = 100 * (np.clip(steer, -1, 1) + 1)
    gear = 200 * (reverse > 0.5)
    tok = np.stack([acc, st, gear], axis=-1)
    return np.clip(np.rint(tok), 0, N_VALUES - 1).astype(np.int64)


def decode_tokens(tokens: np.ndarray) -> np.ndarray:
    """(..., 3) value tokens -> (..., 4) [throttle, brake, steer, reverse]."""
    t = np.asarray(tokens, dtype=np.float64)
    acc, st, gear = t[..., 0], t[..., 1], t[..., 2]
    throttle = np.where(acc > 100, acc / 100 - 1, 0.0)
    brake = np.where(acc > 100, 0.0, 1 - acc / 100)
    return np.stack([throttle, brake, st / 100 - 1, (gear > 100).astype(np.float64)], axis=-1)


def control_sequence(controls: np.ndarray) -> np.ndarray:
    """(4, 4) controls of the next 4 steps -> (14,) [BOS, acc1, steer1, gear1, ..., EOS]."""
    controls = np.asarray(controls)
    if controls.shape != (N_STEPS, 4):
        raise ValueError(f"need ({N_STEPS}, 4) controls, got {controls.shape}")
    return np.concatenate([[BOS], encode_controls(controls).reshape(-1), [EOS]]).astype(np.int64)


def sequence_to_controls(seq: np.ndarray) -> np.ndarray:
    """(..., 12) value tokens (BOS/EOS stripped) -> (..., 4, 4) controls."""
    seq = np.asarray(seq)
    return decode_tokens(seq.reshape(*seq.shape[:-1], N_STEPS, TOKENS_PER_STEP))
