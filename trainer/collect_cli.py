"""``parking-collect`` with the trainer's drivers: registers ``--driver model`` and runs
:func:`collector.cli.main`.

The collector never imports ``trainer`` (docs/architecture.md, the import rule); a trained
policy is offered to it through the driver registry of :mod:`controls.drivers`. The console
script ``parking-collect`` points here, so the model driver exists wherever the package is
installed; ``python -m collector.cli`` is the collector alone (no ``--driver model``).
Registering costs nothing: torch and the checkpoint are loaded only when ``--driver model``
is chosen, by :class:`trainer.episode.ModelDriver` (the closed-loop test's driver, used
as it is).
"""

from __future__ import annotations

import sys

from controls.drivers import DriverConfig, driver_kinds, register_driver


def _model_driver(cfg: DriverConfig):
    from pathlib import Path

    from controls.drivers import DriverError

    if not Path(cfg.checkpoint).is_file():
        raise DriverError(f"--checkpoint {cfg.checkpoint}: no such file")
    from trainer.episode import ModelDriver

    try:
        return ModelDriver(cfg.checkpoint)
    except (OSError, RuntimeError, KeyError, ValueError) as e:
        raise DriverError(f"--checkpoint {cfg.checkpoint}: cannot load it "
                          f"({type(e).__name__}: {str(e).splitlines()[0][:120]})") from None


def register() -> None:
    """Add the trainer's driver kinds to the registry (idempotent)."""
    if "model" not in driver_kinds():
        register_driver("model", _model_driver, role="model", needs_checkpoint=True,
                        help="a trained policy (trainer.episode.ModelDriver)")


def main(argv: list[str] | None = None) -> int:
    register()
    from collector.cli import main as collect_main

    return collect_main(argv)


if __name__ == "__main__":
    sys.exit(main())
