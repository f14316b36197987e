"""Inference: a trained checkpoint as a driving policy (used by the closed-loop evaluator).

    policy = Policy("runs/cpu1/last.pt")
    commands, bev = policy.predict(observation)
    # commands (4, 4): [throttle, brake, steer, reverse] for the next 4 steps (0.1 s apart)
    # bev (n, n) uint8: predicted classes 0 background, 1 vehicle, 2 target slot
    policy.last_ait_s, policy.mean_ait_s   # wall time of predict() calls (AIT)

The observation dict: images (4,H,W,3) uint8 in camera order front, left, right, rear;
intrinsics (4,3,3); extrinsics (4,4,4) T_ego_from_camera (OpenCV optical axes);
target_ego (3,) [x, y, yaw]; ego_motion (3,) [speed km/h, acc_x, acc_y]. It goes through
the same :func:`trainer.training.observation.model_inputs` as the training samples.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import torch

from trainer.training import tokens as tk
from trainer.training.checkpoint import corrupt, load_checkpoint
from trainer.training.config import ModelConfig
from trainer.training.model import build_model
from trainer.training.observation import model_inputs

OBSERVATION_KEYS = ("images", "intrinsics", "extrinsics", "target_ego", "ego_motion")


class _Encoder(torch.nn.Module):
    """``ParkingModel.encode`` with positional tensor arguments, for tracing."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, images, intrinsics, extrinsics, target, ego_motion):
        out = self.model.encode({"images": images, "intrinsics": intrinsics,
                                 "extrinsics": extrinsics, "target": target,
                                 "ego_motion": ego_motion})
        return out["memory"], out["seg_logits"]


INPUT_KEYS = ("images", "intrinsics", "extrinsics", "target", "ego_motion")


def freeze_encoder(model, cfg: ModelConfig, device: torch.device):
    """A traced, frozen copy of the encoder (BatchNorm folded into the convolutions, no
    Python between ops): about half the eager encoder's time for one observation on the
    CPU, outputs equal to about 1e-6."""
    s = cfg.image_size
    k = torch.tensor([[s / 2, 0, s / 2], [0, s / 2, s / 2], [0, 0, 1]], dtype=torch.float32)
    ex = (torch.zeros(1, 4, 3, s, s), k.expand(1, 4, 3, 3).contiguous(),
          torch.eye(4).expand(1, 4, 4, 4).contiguous(), torch.zeros(1, 3),
          torch.zeros(1, cfg.n_motion))
    ex = tuple(t.to(device) for t in ex)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traced = torch.jit.trace(_Encoder(model).eval(), ex, check_trace=False)
        return torch.jit.freeze(traced)


class Policy:
    def __init__(self, checkpoint: str | Path, device: str = "cpu", threads: int | None = None,
                 jit: bool = True):
        """``threads``: torch intra-op threads for this process (None = leave as is). One
        thread per evaluation worker is fastest on a small machine running several.
        ``jit``: run a traced, frozen encoder (:func:`freeze_encoder`); falls back to the
        eager model where tracing fails."""
        if threads is not None:
            if threads < 1:
                raise ValueError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(threads)
        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(f"checkpoint {path} does not exist")
        state = load_checkpoint(path)  # data only: a pickle that would run code is refused
        self.cfg = ModelConfig.from_dict(state["model_config"])
        self.device = torch.device(device)
        self.model = build_model(self.cfg)
        try:
            self.model.load_state_dict(state["model"])
        except RuntimeError:  # tensors of another model: not this project's checkpoint
            raise corrupt(path) from None
        self.model.to(self.device).eval()
        self.step = int(state.get("step", 0))
        self.ait_s: list[float] = []
        self.encoder = None
        if jit:
            try:
                self.encoder = freeze_encoder(self.model, self.cfg, self.device)
            except Exception as exc:  # noqa: BLE001 - any tracing failure: stay eager
                warnings.warn(f"Policy: eager encoder, tracing failed ({exc})", stacklevel=2)

    @property
    def last_ait_s(self) -> float:
        return self.ait_s[-1] if self.ait_s else float("nan")

    @property
    def mean_ait_s(self) -> float:
        return float(np.mean(self.ait_s)) if self.ait_s else float("nan")

    @torch.inference_mode()
    def predict(self, observation: dict) -> tuple[np.ndarray, np.ndarray]:
        missing = [k for k in OBSERVATION_KEYS if k not in observation]
        if missing:
            raise KeyError(f"observation lacks {', '.join(missing)}")
        t0 = time.perf_counter()
        x = model_inputs(observation["images"], observation["intrinsics"],
                         observation["extrinsics"], observation["target_ego"],
                         observation["ego_motion"], self.cfg)
        batch = {k: v[None].to(self.device) for k, v in x.items()}
        if self.encoder is not None:
            memory, seg_logits = self.encoder(*(batch[k] for k in INPUT_KEYS))
        else:
            enc = self.model.encode(batch)
            memory, seg_logits = enc["memory"], enc["seg_logits"]
        seq = self.model.generate(memory)[0].cpu().numpy()  # KV-cache decoding
        commands = tk.sequence_to_controls(seq).astype(np.float32)
        bev = seg_logits[0].argmax(0).to(torch.uint8).cpu().numpy()
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        self.ait_s.append(time.perf_counter() - t0)
        return commands, bev
