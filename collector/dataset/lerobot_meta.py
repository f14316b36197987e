"""The LeRobot export's metadata, written once every episode is there: ``meta/info.json``
(the features), ``meta/stats.json`` (the episodes' stats pooled), ``meta/tasks.parquet``,
the episodes file and the dataset card (``README.md``)."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from collector.dataset.lerobot_format import (ACTION_NAMES, CHUNKS_SIZE, CODEBASE_VERSION,
                                              DATA_PATH, DRIVER_NAMES, EPISODES_PATH, FPS,
                                              ROBOT_TYPE, STATE_NAMES, TASKS_PATH, VIDEO_KEYS,
                                              VIDEO_PATH, ExportOptions, file_of)
from collector.dataset.routefile import CAMERA_NAMES
from scenarios.tools.cliutil import atomic_write

def aggregate(stats_list: list[dict]) -> dict:
    """Dataset stats from the episodes': min of mins, max of maxes, the count-weighted
    mean, and the pooled std (within-episode variance plus the spread of the means)."""
    out = {}
    for key in stats_list[0]:
        parts = [s[key] for s in stats_list if s[key]["count"][0] > 0]
        if not parts:
            out[key] = stats_list[0][key]
            continue
        cnt = np.array([p["count"][0] for p in parts], float)
        mean = np.array([p["mean"] for p in parts], float)
        std = np.array([p["std"] for p in parts], float)
        w = (cnt / cnt.sum()).reshape((-1,) + (1,) * (mean.ndim - 1))
        m = (w * mean).sum(0)
        var = (w * (std ** 2 + (mean - m) ** 2)).sum(0)
        out[key] = {"min": np.min([p["min"] for p in parts], 0).tolist(),
                    "max": np.max([p["max"] for p in parts], 0).tolist(),
                    "mean": m.tolist(), "std": np.sqrt(var).tolist(),
                    "count": [int(cnt.sum())]}
    return out


def features(video_hw: tuple[int, int], pix_fmt: str) -> dict:
    """info.json's features: what each column and video holds."""
    h, w = video_hw
    vid = {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
           "info": {"video.height": h, "video.width": w, "video.codec": "h264",
                    "video.pix_fmt": pix_fmt, "video.is_depth_map": False,
                    "video.fps": FPS, "video.channels": 3, "has_audio": False}}
    out: dict[str, Any] = {k: json.loads(json.dumps(vid)) for k in VIDEO_KEYS}
    out.update({
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)],
                              "names": list(STATE_NAMES)},
        "action": {"dtype": "float32", "shape": [len(ACTION_NAMES)],
                   "names": list(ACTION_NAMES)},
        "expert_label": {"dtype": "float32", "shape": [len(ACTION_NAMES)],
                         "names": list(ACTION_NAMES)},
        "expert_label_known": {"dtype": "bool", "shape": [1], "names": None},
        "driver": {"dtype": "int64", "shape": [1],
                   "names": [f"{i} {n}" for i, n in enumerate(DRIVER_NAMES)]},
        "takeover": {"dtype": "bool", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    })
    return out


def _splits(plan: list[dict]) -> dict[str, str]:
    out: dict[str, list[int]] = {}
    for e in plan:
        out.setdefault(e["split"], []).append(e["episode_index"])
    return {s: f"{min(v)}:{max(v) + 1}" for s, v in out.items()}


def _write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp), suffix=".parquet")


def _episodes_table(plan: list[dict], records: list[dict]):
    import pyarrow as pa

    rows: dict[str, list] = {}

    def put(k, v):
        rows.setdefault(k, []).append(v)

    for e, r in zip(plan, records):
        ep, n = e["episode_index"], r["length"]
        put("episode_index", ep)
        put("tasks", [e["task"]])
        put("length", n)
        f = file_of(ep)
        put("data/chunk_index", f["chunk_index"])
        put("data/file_index", f["file_index"])
        put("dataset_from_index", e["from_index"])
        put("dataset_to_index", e["from_index"] + n)
        for k in VIDEO_KEYS:
            put(f"videos/{k}/chunk_index", f["chunk_index"])
            put(f"videos/{k}/file_index", f["file_index"])
            put(f"videos/{k}/from_timestamp", 0.0)
            put(f"videos/{k}/to_timestamp", n / FPS)
        put("meta/episodes/chunk_index", 0)
        put("meta/episodes/file_index", 0)
        for key in ("route_id", "split", "preset", "seed", "slot", "manoeuvre", "kind",
                    "weather", "condition", "agents", "agents_json", "outcome", "driver",
                    "driver_name", "sensor_profile", "start", "noise"):
            put(key, e[key])
        put("source", e["path"])
        put("labelled_frames", r["labelled"])
        for feat, st in r["stats"].items():
            for name, v in st.items():
                put(f"stats/{feat}/{name}", np.asarray(v, float).tolist()
                    if name != "count" else [int(v[0])])  # an image's (3, 1, 1) as nested lists
    return pa.table(rows)


def _tasks_table(plan: list[dict]):
    """meta/tasks.parquet as pandas writes LeRobot's: the task text is the frame's index
    (named "task"), ``task_index`` its one column."""
    import pyarrow as pa

    tasks = sorted({e["task"] for e in plan})
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()),
                      "task": pa.array(tasks, pa.string())})
    pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
         "numpy_type": "int64", "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode",
         "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0"}
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def finish(out: Path, plan: list[dict], records: list[dict], opts: ExportOptions) -> None:
    """meta/info.json, stats.json, tasks.parquet, the episodes file and the card."""
    video_hw = tuple(records[0]["video_hw"])
    total = sum(r["length"] for r in records)
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE,
        "total_episodes": len(plan), "total_frames": total,
        "total_tasks": len({e["task"] for e in plan}), "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100, "video_files_size_in_mb": 500, "fps": FPS,
        "splits": _splits(plan), "data_path": DATA_PATH, "video_path": VIDEO_PATH,
        "features": features(video_hw, opts.pix_fmt),
    }
    _write_parquet(out / TASKS_PATH, _tasks_table(plan))
    _write_parquet(out / EPISODES_PATH, _episodes_table(plan, records))
    atomic_write(out / "meta" / "stats.json",
                 json.dumps(_finite(aggregate([r["stats"] for r in records])), indent=1))
    atomic_write(out / "meta" / "info.json", json.dumps(info, indent=4))
    atomic_write(out / "README.md", dataset_card(info, plan, records, opts))


def _finite(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def dataset_card(info: dict, plan: list[dict], records: list[dict],
                 opts: ExportOptions) -> str:
    """README.md: the Hub's YAML header (licence, task category, tags, the parquet files
    as the default config), then the presets, the counts and the features."""
    c = lambda key: dict(sorted(Counter(e[key] for e in plan).items()))  # noqa: E731
    drivers: Counter = Counter()
    for r in records:
        drivers.update(r["drivers"])
    labelled = sum(r["labelled"] for r in records)
    h, w = info["features"][VIDEO_KEYS[0]]["shape"][:2]
    lines = [
        "---",
        f"license: {opts.license}",
        "task_categories:",
        "- robotics",
        "tags:",
        "- LeRobot",
        "- autonomous-driving",
        "- parking",
        "- simulation",
        "configs:",
        "- config_name: default",
        "  data_files: data/*/*.parquet",
        "---",
        "",
        "# Parking routes (e2e-parking)",
        "",
        "Routes recorded in the e2e-parking toolkit's pybullet parking lot, exported with "
        "`parking-data export-lerobot` (LeRobot dataset format v3.0). One episode per route "
        f"at {FPS} frames/s.",
        "",
        f"- **Presets** (the schedules the routes come from): {c('preset')}",
        f"- **Episodes**: {info['total_episodes']}, **frames**: {info['total_frames']}, "
        f"**tasks**: {info['total_tasks']}",
        f"- **Splits** (episode ranges): {info['splits']}",
        f"- **Kinds**: {c('kind')}; **conditions**: {c('condition')}",
        f"- **Routes with moving agents**: {sum(1 for e in plan if e['agents'])}",
        f"- **Who drove** (frames): {dict(sorted(drivers.items()))}; expert labels on "
        f"{labelled} of {info['total_frames']} frames",
        f"- **Cameras**: {', '.join(CAMERA_NAMES)}, {w}x{h} px, H.264 {opts.pix_fmt}",
        f"- **Licence**: {opts.license}",
        "",
        "## Features",
        "",
        "| feature | shape | what |",
        "|---|---|---|",
    ]
    for k in VIDEO_KEYS:
        lines.append(f"| `{k}` | {h} x {w} x 3 | camera video |")
    lines += [
        f"| `observation.state` | {len(STATE_NAMES)} | {', '.join(STATE_NAMES)} "
        "(ego frame: x forward, y left) |",
        f"| `action` | 4 | {', '.join(ACTION_NAMES)}: the command the car received |",
        "| `expert_label` | 4 | the expert's command for this state (NaN where unknown) |",
        "| `expert_label_known` | 1 | the frame has an expert label |",
        f"| `driver` | 1 | who drove the frame: {', '.join(f'{i} {n}' for i, n in enumerate(DRIVER_NAMES))} |",
        "| `takeover` | 1 | a person took over from the driver |",
        "",
        "Per episode (meta/episodes): route_id, split, seed, slot, manoeuvre, kind, weather, "
        "condition, agents (count and `agents_json`), outcome, driver.",
        "",
        "## Load",
        "",
        "```python",
        "from lerobot.datasets.lerobot_dataset import LeRobotDataset",
        "ds = LeRobotDataset(\"local/parking\", root=\"PATH/TO/THIS/FOLDER\")",
        "frame = ds[0]  # observation.images.front, observation.state, action, ...",
        "```",
        "",
    ]
    return "\n".join(lines)
