"""The model driver's torch threads (issue 24): one per process unless PARKING_TORCH_THREADS
says otherwise; a bad value is one clear line (no torch is loaded to say so)."""

from __future__ import annotations

from pathlib import Path

import pytest

from controls.drivers import DriverConfig, DriverError
from trainer.evaluation.episode import THREADS_ENV, policy_threads
from trainer.evaluation.plugin import _model_driver, register

CHECKPOINT = Path(__file__).resolve().parents[1] / "docs" / "runs" / "gen2b-gear" / "model.pt"


def test_policy_threads_default_and_override():
    assert policy_threads({}) == 1
    assert policy_threads({THREADS_ENV: " 3 "}) == 3
    assert policy_threads({THREADS_ENV: "0"}) is None  # torch's default
    for bad in ("x", "-2", "1.5"):
        with pytest.raises(ValueError, match="whole number"):
            policy_threads({THREADS_ENV: bad})


def test_bad_threads_setting_is_a_driver_error(monkeypatch):
    register()
    monkeypatch.setenv(THREADS_ENV, "many")
    with pytest.raises(DriverError, match=f"{THREADS_ENV}='many'"):
        _model_driver(DriverConfig("model", checkpoint=str(CHECKPOINT)))
