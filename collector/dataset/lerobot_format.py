"""The LeRobot v3.0 layout the export writes: its paths, its feature names, the export's
options and errors, and the one check for the optional packages (pyarrow, av). The export
itself is :mod:`collector.dataset.lerobot`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from collector.dataset.routefile import CAMERA_NAMES, DRIVER_CODES
from scenarios.tools import runfolder

CODEBASE_VERSION = "v3.0"
FPS = 10
CHUNKS_SIZE = 1000  # files per chunk folder (LeRobot's default)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
TASKS_PATH = "meta/tasks.parquet"
STATE_DIR = runfolder.EXPORT_PLAN  # the export's state and its folder's marker
PLAN_VERSION = 1
INSTALL_HINT = "pip install -e '.[lerobot]'"
ROBOT_TYPE = "parking_car"
LICENSE = "mit"

# observation.state, component by component (ego frame: x forward, y left, z up)
STATE_NAMES = ("speed_kmh", "accel_x_mps2", "accel_y_mps2", "accel_z_mps2", "gear",
               "target_x_m", "target_y_m", "target_yaw_rad")
ACTION_NAMES = ("throttle", "brake", "steer", "reverse")  # the applied command
DRIVER_NAMES = tuple(sorted(DRIVER_CODES, key=DRIVER_CODES.get))  # code -> name
VIDEO_KEYS = tuple(f"observation.images.{cam}" for cam in CAMERA_NAMES)
PIX_FMTS = ("yuv444p", "yuv420p")
DEFAULT_CRF = 10  # libx264 quality: decoded frames >= 40 dB PSNR on 48 x 36 renders
GOP = 2  # a key frame every 2 frames, as LeRobot encodes (fast random access)
READ_BLOCK = 64  # frames read from the route file at a time
STATS_SAMPLES = 16  # frames per episode the image stats are taken from


class ExportError(RuntimeError):
    """The export cannot go on (one line, user-facing)."""


class MissingDependency(ExportError):
    """An optional package of the ``lerobot`` extra is not installed."""


def require(*modules: str) -> None:
    """Import ``modules`` or raise MissingDependency naming what to install."""
    import importlib

    missing = []
    for m in modules:
        try:
            importlib.import_module(m)
        except ImportError:
            missing.append(m)
    if missing:
        raise MissingDependency(f"needs {', '.join(missing)}, not installed here: "
                                f"{INSTALL_HINT}")


@dataclass(frozen=True)
class ExportOptions:
    split: str | None = None  # only this split (the route files' own, as the manifest)
    limit: int | None = None  # at most this many routes (in the plan's order)
    workers: int = 1  # processes exporting routes side by side
    pix_fmt: str = "yuv444p"  # yuv420p: what browsers play (odd sizes padded)
    crf: int = DEFAULT_CRF
    include_failed: bool = False  # also routes a model failed (kept for their labels)
    license: str = LICENSE

    def plan_key(self) -> dict:
        """The options that change what is written (a resume must use the same)."""
        return {"split": self.split, "limit": self.limit, "pix_fmt": self.pix_fmt,
                "crf": self.crf, "include_failed": self.include_failed}


def file_of(ep: int) -> dict[str, int]:
    return {"chunk_index": ep // CHUNKS_SIZE, "file_index": ep % CHUNKS_SIZE}


def data_file(out: Path, ep: int) -> Path:
    return out / DATA_PATH.format(**file_of(ep))


def video_file(out: Path, ep: int, key: str) -> Path:
    return out / VIDEO_PATH.format(video_key=key, **file_of(ep))


def record_path(out: Path, ep: int) -> Path:
    return out / STATE_DIR / "episodes" / f"{ep:06d}.json"
