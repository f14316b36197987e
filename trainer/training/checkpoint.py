"""Reading checkpoints as data, never as code.

A ``.pt`` file is a pickle in a zip; unpickled with ``weights_only=False`` it may call any
Python function (``os.system`` included) while it loads. Checkpoints are what users
download and share, so every reader of this project (``parking-eval``, ``parking-collect
--driver model``, ``parking-train --resume`` and ``--weights``, ``parking-pipeline``) goes
through :func:`load_data`: ``torch.load(..., weights_only=True)``, which rebuilds tensors,
dicts, lists, tuples, strings and numbers only and refuses everything else before it runs.
A parking checkpoint holds nothing else (the configs are stored as plain dicts), the shipped
``docs/runs/gen2b-gear/model.pt`` included, so no conversion is needed.

Every failure is a :class:`CheckpointError` (a ``ValueError``) whose text is one line for
the user: refused (the file needs code to load), or corrupt / not a parking checkpoint.
"""

from __future__ import annotations

import pickle
import re
from collections.abc import Mapping
from pathlib import Path

import torch

# what a checkpoint made by parking-train holds (trainer.training.runlog.checkpoint)
POLICY_KEYS = ("model", "model_config")
RESUME_KEYS = ("model", "model_config", "optimizer", "train_config", "step", "epoch", "best")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: one line, exit code 1."""


def corrupt(path: str | Path) -> CheckpointError:
    return CheckpointError(f"{path} is corrupt or not a parking checkpoint: retrain, or pick "
                           "another file")


def load_data(path: str | Path, what: str = "checkpoint"):
    """The object stored in ``path``, unpickled as data only (``weights_only=True``).

    Raises :class:`CheckpointError`: refused when the pickle needs anything but data (a
    function to call, a class to build: the code never runs), corrupt for anything else
    that is not a readable torch file (empty, truncated, random bytes, another format)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{what} {path} does not exist")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"GLOBAL ([\w.]+)", str(exc))
        if found:  # the pickle names a function or class to call: refused before it runs
            raise CheckpointError(
                f"{path} is refused: loading it would run code ({found.group(1)}), not only "
                "read data; a parking checkpoint is tensors and plain values: use a file "
                "you made or trust, or retrain") from None
        raise corrupt(path) from None
    except (OSError, EOFError, RuntimeError, ValueError, KeyError, TypeError,
            AttributeError, IndexError, MemoryError):
        raise corrupt(path) from None


def load_checkpoint(path: str | Path, keys: tuple[str, ...] = POLICY_KEYS) -> dict:
    """A parking checkpoint (a dict with ``keys``, a valid model config and a state dict of
    tensors), read as data; anything else is a :class:`CheckpointError`."""
    state = load_data(path)
    if not isinstance(state, Mapping) or any(k not in state for k in keys):
        raise corrupt(path)
    model = state["model"]
    if not isinstance(model, Mapping) or not model or not all(
            isinstance(v, torch.Tensor) for v in model.values()):
        raise corrupt(path)
    from trainer.training.config import ModelConfig

    try:
        ModelConfig.from_dict(dict(state["model_config"]))
    except (TypeError, ValueError):
        raise corrupt(path) from None
    return dict(state)


def load_weights(path: str | Path) -> dict:
    """A state dict file for the trunk (``--weights``): tensors by name, read as data."""
    state = load_data(path, "--weights")
    if not isinstance(state, Mapping) or not state or not all(
            isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{path} is corrupt or not a state dict of tensors: pick "
                              "another --weights file")
    return dict(state)


__all__ = ["CheckpointError", "POLICY_KEYS", "RESUME_KEYS", "load_checkpoint", "load_data",
           "load_weights"]
