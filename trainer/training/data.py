"""Training samples from route files: one per 10 Hz frame t in range(10, T - 4).

A sample holds the model inputs of frame t (4 images with their intrinsics and
extrinsics, the target slot in the ego frame, ego motion [speed km/h, acc_x, acc_y]) and
its labels: the depth-bin target, the BEV class target and the control sequence of
frames t .. t+3 (the command applied at frame t is the first step), tokenised as
[BOS, acc, steer, gear] x 4 + [EOS].

Targets (``targets``): "command", the command applied at each frame (the default), or
"label", the expert's label recorded beside it (route file schema 2; frames whose label
is unknown, NaN: version-1 files, imported data, --no-labels, fall back to the applied
command). Failed routes kept for their labels (outcome CR, TR, NTSR, ...) are read only for label
training (:func:`split_routes` with ``include_failed``).

Files are opened lazily in whichever process reads them (each DataLoader worker keeps
its own handles open for its lifetime; h5py handles must not cross a fork).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from collector.dataset.routefile import CAMERA_NAMES, RouteFile, list_routes
from scenarios.core.geometry import pose_in_frame
from trainer.training import tokens as tk
from trainer.training.augment import keep_frames, photometric
from trainer.training.config import ModelConfig
from trainer.training.observation import (bev_target, denormalise_images, depth_bins,
                                          model_inputs, normalise_images)

TARGETS = ("command", "label")
HISTORY_FRAMES = 10  # first sample frame (docs/original-pipeline.md, "Training recipe")
FUTURE_FRAMES = tk.N_STEPS


def sample_frames(n_frames: int) -> range:
    return range(HISTORY_FRAMES, max(HISTORY_FRAMES, n_frames - FUTURE_FRAMES))


def split_routes(data_dir: str | os.PathLike, include_failed: bool = False,
                 unreadable: list | None = None) -> tuple[list[Path], list[Path]]:
    """Complete routes under ``data_dir`` grouped by their ``split`` attribute; failed
    routes kept for their labels only with ``include_failed``. ``unreadable``: a list that
    gets (path, why) of every route file that cannot be read (never skipped in silence)."""
    train, val = [], []
    for p in list_routes(data_dir, include_failed=include_failed, unreadable=unreadable):
        with RouteFile(p) as rf:
            split = rf.split
        if split == "train":
            train.append(p)
        elif split in ("val", "validation"):
            val.append(p)
    return train, val


def route_target(path) -> tuple[int | None, str | None]:
    """(scene seed, target slot) of a route file, from its task spec or else its scene
    spec (an imported CARLA route has a slot and no seed); None where it records none."""
    with RouteFile(path) as rf:
        specs = [rf.route_spec, rf.scene_spec]
    seed = next((s["seed"] for s in specs if s.get("seed") is not None), None)
    slot = next((s["target_slot"] for s in specs if s.get("target_slot")), None)
    return (None if seed is None else int(seed)), (None if slot is None else str(slot))


def split_problems(paths, scenes: set[tuple[int, str]] = frozenset()) -> list[tuple[Path, str]]:
    """(route, why) for each route that breaks the honest test's rules: it targets a test
    slot (the paper trains on the even slots only), a held-out seed (scenarios/tasks/split.py) or
    one of the test ``scenes`` (seed, slot)."""
    from scenarios.tasks.split import split_problem

    bad = []
    for p in paths:
        seed, slot = route_target(p)
        why = split_problem(seed, slot, scenes)
        if why:
            bad.append((Path(p), why))
    return bad


def frame_targets(fr: dict[str, np.ndarray], targets: str = "command") -> np.ndarray:
    """(N, 4) throttle, brake, steer, reverse to learn: the applied command, or the expert's
    label where it is known (the command where it is NaN)."""
    if targets not in TARGETS:
        raise ValueError(f"targets must be one of {TARGETS}, got {targets!r}")
    cmd = fr["command"][:, :4].astype(np.float32)
    if targets == "command":
        return cmd
    label = fr["label"][:, :4].astype(np.float32)
    known = ~np.isnan(label).any(axis=1)
    return np.where(known[:, None], label, cmd)


def target_in_ego(pose: np.ndarray, target_world: np.ndarray) -> np.ndarray:
    """pose [x, y, z, roll, pitch, yaw], target [x, y, yaw] (world) -> [x, y, yaw] ego."""
    return np.array(pose_in_frame(float(target_world[0]), float(target_world[1]),
                                  float(target_world[2]), float(pose[0]), float(pose[1]),
                                  float(pose[5])), dtype=np.float32)


def jitter_target(target: np.ndarray, cfg: ModelConfig, seed: int, epoch: int,
                  i: int) -> np.ndarray:
    """Training-time target jitter: +/- target_jitter whole cells, a pure function of
    (seed, epoch, sample index) so that every loader gives the same sample."""
    target = np.array(target, dtype=np.float32, copy=True)
    if cfg.target_jitter:
        span = 2 * cfg.target_jitter + 1
        h = _mix64(_mix64(_mix64(seed) ^ epoch) ^ i)  # cheaper than a seeded Generator
        target[0] += ((h & 0xFFFFFFFF) % span - cfg.target_jitter) * cfg.bev_res
        target[1] += ((h >> 32) % span - cfg.target_jitter) * cfg.bev_res
    return target


def _mix64(x: int) -> int:
    """splitmix64 finaliser: a well-mixed 64-bit hash of an integer."""
    x = (x + 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
    return x ^ (x >> 31)


@dataclass(frozen=True)
class _Route:
    path: Path
    commands: np.ndarray  # (N, 4) throttle, brake, steer, reverse
    ego_motion: np.ndarray  # (N, 3)
    targets: np.ndarray  # (N, 3) ego frame
    intrinsics: np.ndarray
    extrinsics: np.ndarray
    bev_res: float = 0.1  # m per recorded BEV cell


def ego_motion_table(fr: dict[str, np.ndarray], cfg: ModelConfig) -> np.ndarray:
    """(N, n_motion) ego-motion inputs of every frame: speed km/h, acc_x, acc_y and, with
    ``gear_input``, the gear the car is in: the reverse flag of the command executed at the
    frame before (forward at the first frame), what a driver knows of its own car."""
    cols = [fr["speed_kmh"][:, None], fr["accel"][:, :2]]
    if cfg.gear_input:
        rev = (fr["command"][:, 3] > 0.5).astype(np.float32)
        cols.append(np.concatenate([[0.0], rev[:-1]]).astype(np.float32)[:, None])
    return np.concatenate(cols, axis=1)


def recorded_bev_res(h5) -> float:
    """m per cell of a route file's recorded BEV (0.1 m before sensor profiles)."""
    return float(h5["sensors"].attrs.get("bev_res_m", 0.1)) if "sensors" in h5 else 0.1


def check_view(path, attrs, cfg: ModelConfig) -> None:
    """A route recorded at a model view (scenarios.render.profiles) trains only a model that crops
    the same field of view: its pixels are that crop's, and the test renders the model's
    own crop. Raises ValueError in one line otherwise. Full-rig routes train as before."""
    from scenarios.render.profiles import profile_of

    prof = profile_of(attrs)
    if prof.is_full:
        return
    if prof.crop != cfg.image_crop or prof.bev_size * prof.bev_res < cfg.bev_size * cfg.bev_res:
        raise ValueError(f"{path}: recorded at the model view {prof.name!r} (the centre "
                         f"{prof.crop} px); this config crops {cfg.image_crop} px: record "
                         "it at full size or at this config's view (--sensors)")
    if prof.width < cfg.image_size:
        raise ValueError(f"{path}: recorded at {prof.width} px ({prof.name!r}), fewer than "
                         f"this config's image_size {cfg.image_size}: render it again "
                         "(parking-data render --profile)")


class RouteDataset(Dataset):
    """Samples over a list of complete route files. Index with an int, or with
    ``(index, epoch)`` so that training-time jitter is a pure function of both."""

    def __init__(self, paths: list[Path], cfg: ModelConfig, train: bool = True, seed: int = 0,
                 targets: str = "command", augment: float = 0.0, hold_keep: int = -1):
        self.cfg, self.train, self.seed, self.targets = cfg, train, seed, targets
        self.augment = augment if train else 0.0
        self.routes: list[_Route] = []
        self.index: list[tuple[int, int]] = []
        for p in paths:
            with RouteFile(p) as rf:
                if not rf.is_complete:
                    raise ValueError(f"{p}: route has no sensors yet (status {rf.status})")
                check_view(p, rf.attrs, cfg)
                fr = rf.load_frames()
                n = rf.n_frames
                targets = np.stack([target_in_ego(fr["pose"][i], fr["target_world"][i])
                                    for i in range(n)]) if n else np.zeros((0, 3), np.float32)
                motion = ego_motion_table(fr, cfg)
                self.routes.append(_Route(Path(p), frame_targets(fr, self.targets),
                                          motion.astype(np.float32), targets, rf.intrinsics,
                                          rf.extrinsics, recorded_bev_res(rf.h5)))
            r = len(self.routes) - 1
            frames = sample_frames(n)
            if train:
                frames = keep_frames(frames, motion[:, 0], hold_keep)
            self.index += [(r, t) for t in frames]
        self._files: dict[int, h5py.File] = {}
        self._pid = None

    def __len__(self) -> int:
        return len(self.index)

    def _file(self, r: int) -> h5py.File:
        if self._pid != os.getpid():  # fresh process (worker): never reuse inherited handles
            self._files, self._pid = {}, os.getpid()
        f = self._files.get(r)
        if f is None:
            f = self._files[r] = h5py.File(self.routes[r].path, "r")
        return f

    def __getitem__(self, item) -> dict[str, torch.Tensor]:
        i, epoch = item if isinstance(item, tuple) else (item, 0)
        r, t = self.index[i]
        route, cfg = self.routes[r], self.cfg
        h5 = self._file(r)
        s = h5["sensors"]
        rgb = np.stack([s[c]["rgb"][t] for c in CAMERA_NAMES])
        depth = np.stack([s[c]["depth"][t] for c in CAMERA_NAMES])
        target = jitter_target(route.targets[t], cfg, self.seed, epoch, i) if self.train \
            else route.targets[t].copy()
        sample = model_inputs(rgb, route.intrinsics, route.extrinsics, target,
                              route.ego_motion[t], cfg)
        if self.augment:  # the same gains as the cache's path, on the normalised input
            sample["images"] = normalise_images(photometric(
                denormalise_images(sample["images"]), self.augment, self.seed, epoch, i))
        sample["depth"] = torch.from_numpy(depth_bins(depth, cfg))
        sample["seg"] = torch.from_numpy(bev_target(s["bev"][t], cfg, route.bev_res))
        sample["control_seq"] = torch.from_numpy(tk.control_sequence(route.commands[t:t + 4]))
        return sample

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files = {}


class EpochSampler(Sampler):
    """Deterministic shuffled shard per (seed, epoch, rank); yields (index, epoch).

    Every rank gets the same number of samples (the permutation is padded by wrapping),
    so DDP ranks run the same number of steps."""

    def __init__(self, n: int, shuffle: bool, seed: int = 0, rank: int = 0, world: int = 1):
        self.n, self.shuffle, self.seed, self.rank, self.world = n, shuffle, seed, rank, world
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return -(-self.n // self.world)

    def __iter__(self):
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed * 100003 + self.epoch)
            order = torch.randperm(self.n, generator=g).tolist()
        else:
            order = list(range(self.n))
        total = len(self) * self.world
        order = (order * (total // max(1, len(order)) + 1))[:total] if order else []
        for i in order[self.rank::self.world]:
            yield (i, self.epoch)


