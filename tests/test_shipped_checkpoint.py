"""The shipped cpu checkpoint (docs/runs/gen2b-gear/model.pt): within the size limit, the cpu
architecture with the gear input, and loadable by its path by parking-eval, which drives a
task with it."""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "docs" / "runs" / "gen2b-gear" / "model.pt"


def test_the_shipped_checkpoint_is_small_and_the_cpu_model():
    import torch

    from dataclasses import replace

    from trainer.training.config import CPU, ModelConfig

    assert SHIPPED.stat().st_size <= 10 * 1024 * 1024
    state = torch.load(SHIPPED, map_location="cpu", weights_only=False)
    assert ModelConfig.from_dict(state["model_config"]) == replace(CPU, gear_input=True)
    assert state["epoch"] == 5 and state["train_config"]["hold_keep"] == 5


def test_parking_eval_loads_it_by_its_path(tmp_path):
    from trainer.evaluation.evaluate import main

    out = tmp_path / "ev"
    assert main(["--checkpoint", str(SHIPPED), "--slots", "2-3", "--starts", "1",
                 "--time-limit", "4", "--workers", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["checkpoint"] == str(SHIPPED) and summary["run"]["tasks"] == 1
