"""Model and run configurations: frozen dataclasses, named presets as data, TOML files.

A TOML file for ``--config`` may name a preset to start from and override fields::

    base = "cpu"            # or "paper"
    [model]
    bev_size = 120
    [train]
    epochs = 20
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class ModelConfig:
    # trunk (efficientnet-pytorch): model name and width/depth multipliers
    trunk: str = "efficientnet-b4"
    trunk_width: float | None = None  # None = the named model's own coefficient
    trunk_depth: float | None = None
    # images: centre square crop of side min(image_crop, H, W) px, resized to image_size
    image_crop: int = 256  # px of the recorded image
    image_size: int = 256  # px fed to the trunk
    feature_stride: int = 8  # px of image_size per camera-feature cell
    aspp_channels: int = 256
    aspp_rates: tuple[int, int, int] = (6, 12, 18)  # dilations, in stride-16 cells
    feat_channels: int = 64  # C, per-camera and BEV feature channels
    depth_min: float = 0.5  # m, first depth bin's lower edge
    depth_max: float = 12.5  # m
    depth_step: float = 0.25  # m -> D = 48
    # BEV grid, ego-centred: row 0 = +x edge (ahead), column 0 = +y edge (left)
    bev_size: int = 200  # cells per side
    bev_res: float = 0.1  # m per cell
    bev_z_min: float = -10.0  # m, the single z cell
    bev_z_max: float = 10.0
    target_square: int = 8  # cells, side of the target square channel
    target_jitter: int = 4  # cells, +/- uniform jitter of the target square while training
    # BEV encoder: ResNet-18 stem + layer1..3 on the BEV resized to bev_input_size
    bev_input_size: int = 256
    resnet_widths: tuple[int, int, int] = (64, 128, 256)
    motion_hidden: tuple[int, int] = (64, 128)
    # the gear the car is in (the last executed command's reverse flag) as a fourth motion
    # input beside speed and accelerations: which way the manoeuvre goes (issue 35)
    gear_input: bool = False
    # transformers
    heads: int = 6
    encoder_layers: int = 4
    decoder_layers: int = 4
    ffn_dim: int = 1024
    dropout: float = 0.05
    seg_classes: int = 3
    seg_weights: tuple[float, ...] = (1.0, 2.0, 2.0)

    def __post_init__(self) -> None:
        if self.image_size % self.feature_stride or self.feature_stride not in (8,):
            raise ValueError("feature_stride must be 8 and divide image_size")
        if self.bev_input_size % 16:
            raise ValueError("bev_input_size must be a multiple of 16 (ResNet stride)")
        if not 0 < self.depth_min < self.depth_max or self.depth_step <= 0:
            raise ValueError("need 0 < depth_min < depth_max and depth_step > 0")
        if abs(self.n_depth - (self.depth_max - self.depth_min) / self.depth_step) > 1e-6:
            raise ValueError("depth range must be a whole number of depth_step")
        if self.d_model % self.heads:
            raise ValueError(f"token width {self.d_model} (resnet_widths[-1] + 2) must divide "
                             f"by heads {self.heads}")
        if self.bev_size <= 0 or self.bev_res <= 0:
            raise ValueError("bev_size and bev_res must be positive")
        if len(self.seg_weights) != self.seg_classes:
            raise ValueError("seg_weights needs one weight per class")
        if not 0 <= self.dropout < 1:
            raise ValueError("dropout must be in [0, 1)")

    @property
    def n_depth(self) -> int:
        return int(round((self.depth_max - self.depth_min) / self.depth_step))

    @property
    def n_motion(self) -> int:
        """Ego-motion inputs: speed km/h, acc_x, acc_y (+ the gear the car is in)."""
        return 3 + int(self.gear_input)

    @property
    def feature_size(self) -> int:
        return self.image_size // self.feature_stride

    @property
    def token_side(self) -> int:
        return self.bev_input_size // 16

    @property
    def n_tokens(self) -> int:
        return self.token_side ** 2

    @property
    def d_model(self) -> int:
        return self.resnet_widths[-1] + 2

    @property
    def bev_extent(self) -> float:
        return self.bev_size * self.bev_res / 2  # m from the ego to each edge

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown model config keys: {', '.join(sorted(unknown))}")
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**d)


PAPER = ModelConfig()
# Sized for the 2-core machine (issue 14): a train step <= 15 ms per sample on one thread.
# Every part of the paper's architecture stays; sizes shrink where the profile says the
# time goes (the trunk at the image size above all: b0 at width 0.25 and one block per
# stage; then the BEV stem and segmentation head at the BEV size). BEV 50 x 50 cells of
# 0.4 m covers the recorded 20 m x 20 m; the target square (0.8 m) and its jitter (0.4 m)
# keep the paper's sizes in metres.
CPU = ModelConfig(
    trunk="efficientnet-b0", trunk_width=0.25, trunk_depth=0.33,
    image_crop=256, image_size=48, aspp_channels=32, aspp_rates=(2, 4, 6), feat_channels=16,
    depth_step=0.5, bev_size=50, bev_res=0.4, target_square=2, target_jitter=1,
    bev_input_size=48, resnet_widths=(16, 32, 62), motion_hidden=(16, 32),
    heads=4, encoder_layers=2, decoder_layers=2, ffn_dim=256)
MODEL_PRESETS = {"paper": PAPER, "cpu": CPU}


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 150
    batch_size: int = 16  # per process; the effective batch is batch_size x world size
    lr: float = 7.5e-5  # initial LR, cosine-annealed to lr_min over all steps
    lr_min: float = 0.0
    weight_decay: float = 1e-4
    warmup_steps: int = 0
    keep_best: int = 3  # best-k checkpoints by validation loss
    workers: int = 2
    seed: int = 0
    grad_clip: float = 0.0  # 0 = off
    log_every: int = 10  # steps between CSV/TensorBoard rows
    augment: float = 0.0  # photometric augmentation strength 0..1 (trainer.training.augment)
    hold_keep: int = -1  # samples kept of each route's final standstill; -1 = all

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch_size must be >= 1")
        if self.lr <= 0 or self.lr_min < 0 or self.lr_min > self.lr:
            raise ValueError("need lr > 0 and 0 <= lr_min <= lr")
        if self.weight_decay < 0 or self.keep_best < 0 or self.workers < 0:
            raise ValueError("weight_decay, keep_best and workers must be >= 0")
        if not 0 <= self.augment <= 1 or self.hold_keep < -1:
            raise ValueError("augment must be in [0, 1] and hold_keep >= -1")

    def to_dict(self) -> dict:
        return asdict(self)


# cpu: no loader workers: from the training cache one process reads several thousand
# samples/s, and worker processes only take a core from the step (bench_trainer.py)
TRAIN_PRESETS = {"paper": TrainConfig(), "cpu": TrainConfig(epochs=10, lr=3e-4, workers=0)}


def get_lr(step: int, total_steps: int, cfg: TrainConfig) -> float:
    """Learning rate at ``step`` (0-based): linear warm-up, then cosine to lr_min."""
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    span = max(1, total_steps - cfg.warmup_steps)
    p = min(1.0, (step - cfg.warmup_steps) / span)
    return cfg.lr_min + 0.5 * (cfg.lr - cfg.lr_min) * (1 + math.cos(math.pi * p))


def load_config(spec: str) -> tuple[ModelConfig, TrainConfig]:
    """A preset name (cpu, paper) or a TOML file path -> (model, train) configs."""
    if spec in MODEL_PRESETS:
        return MODEL_PRESETS[spec], TRAIN_PRESETS[spec]
    path = Path(spec)
    if path.suffix != ".toml":
        raise ValueError(f"unknown config {spec!r}: use cpu, paper or a .toml file")
    if not path.is_file():
        raise ValueError(f"config file {spec} does not exist")
    try:
        data: dict[str, Any] = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{spec}: bad TOML ({exc})") from None
    base = data.pop("base", "cpu")
    if base not in MODEL_PRESETS:
        raise ValueError(f"{spec}: base must be one of {', '.join(MODEL_PRESETS)}")
    model = ModelConfig.from_dict({**MODEL_PRESETS[base].to_dict(), **data.pop("model", {})})
    tr = data.pop("train", {})
    known = {f.name for f in fields(TrainConfig)}
    if set(tr) - known:
        raise ValueError(f"{spec}: unknown [train] keys {sorted(set(tr) - known)}")
    train = replace(TRAIN_PRESETS[base], **tr)
    if data:
        raise ValueError(f"{spec}: unknown tables/keys {sorted(data)}")
    return model, train
