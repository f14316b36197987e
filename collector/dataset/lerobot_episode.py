"""One episode of the LeRobot export: a route's data file (parquet), its four camera
videos (H.264) and its record (stats and metadata), each written under a temporary name
and renamed when whole. Runs in a worker process with ``--workers``."""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from collector.dataset.lerobot_format import (ACTION_NAMES, DRIVER_NAMES, FPS, GOP,
                                              READ_BLOCK, STATE_NAMES, STATS_SAMPLES,
                                              VIDEO_KEYS, ExportError, data_file,
                                              record_path, video_file)
from collector.dataset.routefile import CAMERA_NAMES, RouteFile
from scenarios.tools.cliutil import atomic_write

def state_vector(fr: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 8) float32 observation.state in STATE_NAMES order."""
    return np.column_stack([fr["speed_kmh"], fr["accel"][:, :3], fr["gear"],
                            fr["target_ego"][:, :3]]).astype(np.float32)


def _num_stats(a: np.ndarray) -> dict[str, Any]:
    """min, max, mean, std, count of a (N, D) or (N,) array, per component; NaN rows
    (unknown labels) left out. Counts are the frames each figure is taken over."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    ok = ~np.isnan(a).any(axis=1)
    v = a[ok]
    if not len(v):
        nan = [math.nan] * a.shape[1]
        return {"min": nan, "max": nan, "mean": nan, "std": nan, "count": [0]}
    return {"min": v.min(0).tolist(), "max": v.max(0).tolist(), "mean": v.mean(0).tolist(),
            "std": v.std(0).tolist(), "count": [int(len(v))]}


def _image_stats(samples: np.ndarray) -> dict[str, Any]:
    """Per-channel stats of (K, H, W, 3) u1 frames in [0, 1], shaped (3, 1, 1) as
    LeRobot's image stats are. Taken from each channel's 256-bin histogram: exact, and a
    few times faster than the same figures over a float copy of the pixels."""
    levels = np.arange(256, dtype=np.float64) / 255.0
    mins, maxs, means, stds = [], [], [], []
    for c in range(3):
        hist = np.bincount(samples[..., c].ravel(), minlength=256).astype(np.float64)
        seen = np.flatnonzero(hist)
        total = hist.sum()
        mean = float(hist @ levels / total)
        var = float(hist @ (levels - mean) ** 2 / total)
        mins.append(levels[seen[0]])
        maxs.append(levels[seen[-1]])
        means.append(mean)
        stds.append(math.sqrt(max(var, 0.0)))
    shape = lambda x: [[[float(c)]] for c in x]  # noqa: E731
    return {"min": shape(mins), "max": shape(maxs), "mean": shape(means),
            "std": shape(stds), "count": [int(len(samples))]}


class _VideoWriter:
    """One camera's MP4 (H.264, no B-frames, a key frame every GOP frames, pts = frame
    index at 1/fps): decodable by PyAV, torchcodec and Rerun without re-encoding."""

    def __init__(self, path: Path, h: int, w: int, pix_fmt: str, crf: int):
        import av

        self.path = path
        self.pad = (h % 2, w % 2) if pix_fmt == "yuv420p" else (0, 0)
        self.h, self.w = h + self.pad[0], w + self.pad[1]
        self.tmp = path.with_name(path.name + ".partial")
        self.tmp.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(self.tmp), "w", format="mp4")
        s = self.container.add_stream("libx264", rate=FPS)
        s.width, s.height, s.pix_fmt = self.w, self.h, pix_fmt
        s.options = {"crf": str(crf), "bf": "0", "g": str(GOP), "preset": "veryfast"}
        self.stream = s
        self.n = 0
        self._av = av

    def write(self, frames: np.ndarray) -> None:
        if any(self.pad):
            frames = np.pad(frames, ((0, 0), (0, self.pad[0]), (0, self.pad[1]), (0, 0)),
                            mode="edge")
        for f in frames:
            vf = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")
            vf.pts = self.n
            self.n += 1
            for pkt in self.stream.encode(vf):
                self.container.mux(pkt)

    def close(self) -> None:
        for pkt in self.stream.encode():
            self.container.mux(pkt)
        self.container.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self.container.close()
        except Exception:  # noqa: BLE001 - the file goes anyway
            pass
        self.tmp.unlink(missing_ok=True)


def frame_table(fr: dict[str, np.ndarray], e: dict):
    """The episode's frames as a pyarrow table (the data file's columns)."""
    import pyarrow as pa

    n = len(fr["time"])

    def vec(a: np.ndarray, d: int):
        a = np.ascontiguousarray(a, dtype=np.float32).reshape(n, d)
        return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1), pa.float32()), d)

    label = fr["label"][:, :4]
    known = ~np.isnan(label).any(axis=1)
    ep, start = e["episode_index"], e["from_index"]
    return pa.table({
        "observation.state": vec(state_vector(fr), len(STATE_NAMES)),
        "action": vec(fr["command"][:, :4], len(ACTION_NAMES)),
        "expert_label": vec(label, len(ACTION_NAMES)),
        "expert_label_known": pa.array(known, pa.bool_()),
        "driver": pa.array(fr["driver"].astype(np.int64), pa.int64()),
        "takeover": pa.array(fr["takeover"].astype(bool), pa.bool_()),
        "timestamp": pa.array(np.arange(n, dtype=np.float32) / FPS, pa.float32()),
        "frame_index": pa.array(np.arange(n, dtype=np.int64), pa.int64()),
        "episode_index": pa.array(np.full(n, ep, np.int64), pa.int64()),
        "index": pa.array(np.arange(start, start + n, dtype=np.int64), pa.int64()),
        "task_index": pa.array(np.full(n, e["task_index"], np.int64), pa.int64()),
    })


def export_episode(src_base: str, out: str, e: dict, pix_fmt: str, crf: int) -> dict:
    """Write one route's episode (data file, four videos) and its record; returns the
    record. Runs in a worker process with ``--workers``."""
    import pyarrow.parquet as pq

    out_p = Path(out)
    ep = e["episode_index"]
    path = Path(src_base) / e["path"]
    with RouteFile(path) as rf:
        fr = rf.load_frames()
        n = rf.n_frames
        if n != e["n_frames"]:
            raise ExportError(f"{path}: {n} frames, the plan says {e['n_frames']}")
        h, w = e["image_hw"]
        writers = [_VideoWriter(video_file(out_p, ep, k), h, w, pix_fmt, crf)
                   for k in VIDEO_KEYS]
        pick = set(np.linspace(0, n - 1, min(STATS_SAMPLES, n)).round().astype(int).tolist())
        samples: dict[str, list] = {k: [] for k in VIDEO_KEYS}
        try:
            for lo in range(0, n, READ_BLOCK):
                hi = min(n, lo + READ_BLOCK)
                for cam, key, wr in zip(CAMERA_NAMES, VIDEO_KEYS, writers):
                    block = rf.camera(cam).rgb[lo:hi]
                    wr.write(block)
                    samples[key] += [block[i - lo] for i in range(lo, hi) if i in pick]
            for wr in writers:
                wr.close()
        except BaseException:
            for wr in writers:
                wr.abort()
            raise
    table = frame_table(fr, e)
    target = data_file(out_p, ep)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".partial")
    pq.write_table(table, tmp, compression="snappy")
    os.replace(tmp, target)
    cols = {"observation.state": state_vector(fr), "action": fr["command"][:, :4],
            "expert_label": fr["label"][:, :4], "expert_label_known":
            (~np.isnan(fr["label"][:, :4]).any(axis=1)).astype(float),
            "driver": fr["driver"], "takeover": fr["takeover"].astype(float),
            "timestamp": np.arange(n) / FPS, "frame_index": np.arange(n),
            "episode_index": np.full(n, ep), "index": np.arange(e["from_index"],
                                                                  e["from_index"] + n),
            "task_index": np.full(n, e["task_index"])}
    stats = {k: _num_stats(v) for k, v in cols.items()}
    stats.update({k: _image_stats(np.stack(v)) for k, v in samples.items()})
    record = {"episode_index": ep, "route_id": e["route_id"], "length": n, "stats": stats,
              "video_hw": [writers[0].h, writers[0].w],
              "drivers": dict(Counter(DRIVER_NAMES[int(c)] if 0 <= int(c) < len(DRIVER_NAMES)
                                      else "?" for c in fr["driver"])),
              "labelled": int((~np.isnan(fr["label"][:, :4]).any(axis=1)).sum())}
    atomic_write(record_path(out_p, ep), json.dumps(record))
    return record
