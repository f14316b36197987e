"""The trainer's driver plugin: ``--driver model`` for ``parking-collect``.

The collector never imports ``trainer`` (docs/architecture.md, the import rule); a trained
policy is offered to it through the driver registry of :mod:`controls.drivers`, which runs
the entry points of the group ``parking.drivers``. pyproject.toml declares
``model = "trainer.evaluation.plugin:register"`` there, so the model driver exists wherever
the package is installed.
Registering costs nothing: torch and the checkpoint are loaded only when ``--driver model``
is chosen, by :class:`trainer.evaluation.episode.ModelDriver` (the closed-loop test's driver, used
as it is).
"""

from __future__ import annotations


from controls.drivers import DriverConfig, driver_kinds, register_driver


def _model_driver(cfg: DriverConfig):
    from pathlib import Path

    from controls.drivers import DriverError

    if not Path(cfg.checkpoint).is_file():
        raise DriverError(f"--checkpoint {cfg.checkpoint}: no such file")
    from trainer.evaluation.episode import ModelDriver, policy_threads
    from trainer.training.checkpoint import CheckpointError

    try:
        threads = policy_threads()  # one torch thread unless PARKING_TORCH_THREADS says
    except ValueError as e:
        raise DriverError(str(e)) from None
    try:
        return ModelDriver(cfg.checkpoint, threads=threads)
    except CheckpointError as e:  # refused (it would run code) or corrupt: its own line
        raise DriverError(str(e)) from None
    except (OSError, RuntimeError, KeyError, ValueError) as e:
        raise DriverError(f"--checkpoint {cfg.checkpoint}: cannot load it "
                          f"({type(e).__name__}: {str(e).splitlines()[0][:120]})") from None


def register() -> None:
    """Add the trainer's driver kinds to the registry (idempotent)."""
    if "model" not in driver_kinds():
        register_driver("model", _model_driver, role="model", needs_checkpoint=True,
                        help="a trained policy (trainer.evaluation.episode.ModelDriver)")
