"""Shared pieces of the reliability tests: the console scripts as real processes, hostile
and broken checkpoints, snapshots of folders, and a small tmpfs for a full disk."""

from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "docs" / "runs" / "gen2b-gear" / "model.pt"
CORRUPT = "is corrupt or not a parking checkpoint: retrain, or pick another file"
REFUSED = "is refused: loading it would run code"
BAD_KINDS = ("empty", "truncated", "random", "foreign")


def env() -> dict:
    """This checkout first on the path (the console scripts import it), one torch thread."""
    return {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1",
            "EGL_PLATFORM": "surfaceless", "SDL_VIDEODRIVER": "dummy",
            "SDL_AUDIODRIVER": "dummy",
            # a local test cluster: Ray's token authentication (on by default where the
            # node's address is not loopback) is for real clusters
            "RAY_AUTH_MODE": "disabled"}


def run(script: str, *args, timeout: float = 300, cwd: Path | None = None):
    """A console script (parking-train, parking-eval, ...) as a process of its own."""
    return subprocess.run([script, *map(str, args)], env=env(), cwd=cwd or ROOT,
                          capture_output=True, text=True, timeout=timeout)


def popen(script: str, *args, cwd: Path | None = None) -> subprocess.Popen:
    return subprocess.Popen([script, *map(str, args)], env=env(), cwd=cwd or ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def problem_lines(stderr: str) -> list[str]:
    """The lines a failure printed (progress lines with carriage returns left out)."""
    return [ln for ln in stderr.replace("\r", "\n").splitlines()
            if ln.strip() and not ln.strip().endswith(" tasks")]


def assert_one_line(p, code: int, text: str) -> str:
    """Exit ``code``, no traceback, and the failure said in one line, the last one, which
    holds ``text`` (progress and the cache's build line may come before it)."""
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    lines = problem_lines(p.stderr)
    assert p.returncode == code, (p.returncode, p.stderr[-3000:])
    assert lines and text in lines[-1], lines
    assert sum(text in ln for ln in lines) == 1, lines
    return lines[-1]


def write_evil(path: Path, marker: Path) -> Path:
    """A .pt whose pickle calls os.system to create ``marker`` when it is loaded unsafely."""
    import torch

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    torch.save({"model": Evil(), "model_config": Evil(), "optimizer": {}, "epoch": 1}, path)
    return path


def write_bad(path: Path, kind: str) -> Path:
    """A checkpoint that is empty, cut in half, random bytes, or another program's file."""
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        data = SHIPPED.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif kind == "random":
        path.write_bytes(os.urandom(20000))
    elif kind == "foreign":
        import torch

        torch.save({"weights": torch.zeros(3), "note": "not ours"}, path)
    else:
        raise ValueError(kind)
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path, with its bytes (the lock file aside)."""
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.name.endswith(".lock")}


def temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp") or ".tmp-" in p.name]


@contextmanager
def small_tmpfs(where: Path, size: str = "4m"):
    """A real tmpfs of ``size`` at ``where``; skips the test where mount is not allowed."""
    where.mkdir(parents=True, exist_ok=True)
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({p.stderr.strip() or 'not root'}): the "
                    "full-disk case needs one")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def fill(folder: Path, leave_bytes: int) -> None:
    """Fill the file system of ``folder`` until about ``leave_bytes`` are free."""
    st = os.statvfs(folder)
    free = st.f_bavail * st.f_frsize
    with open(folder / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - leave_bytes))


if sys.platform != "linux":  # pragma: no cover - the tests use /proc and tmpfs
    pytest.skip("linux only", allow_module_level=True)
