"""One writer per folder: an ``fcntl`` lock on a file in the folder, held for a whole run.

The operating system releases an ``flock`` when its process dies in any way (kill -9
included), so a lock is never stale; the JSON in the lock file only names the holder for
the refusal line::

    with FolderLock(folder, "parking-collect"):   # or FolderLock(..., shard=(1, 2))
        ...                                        # LockedError when someone else holds it

Shards of one dataset (``--shard K/N``) share it: each takes the folder lock shared and
its own shard lock exclusive, so two shards run side by side, a second run of the same
shard is refused, and a run without ``--shard`` (exclusive) excludes them all. Manifest
writes are serialised by :func:`manifest_lock` (a short exclusive lock of their own).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import json
import os
import socket
import sys
from pathlib import Path

LOCK_NAME = ".lock"
MANIFEST_LOCK_NAME = ".manifest.lock"


class LockedError(RuntimeError):
    """The folder is in use by another run (one line naming the holder)."""


def _holder_text(path: Path) -> str:
    try:
        h = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        return "another process"
    if not h:
        return "another process"
    return (f"{h.get('program', 'a process')} (pid {h.get('pid', '?')} on "
            f"{h.get('host', '?')}, since {h.get('since', '?')})")


class FolderLock:
    def __init__(self, folder: str | os.PathLike, program: str,
                 shard: tuple[int, int] | None = None) -> None:
        self.folder = Path(folder)
        self.program = program
        self.shard = shard if shard and shard != (1, 1) else None
        self._fds: list[int] = []

    def _take(self, name: str, mode: int) -> None:
        path = self.folder / name
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, mode | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            what = f"shard {self.shard[0]}/{self.shard[1]} of " if name != LOCK_NAME else ""
            raise LockedError(f"{what}{self.folder} is in use by {_holder_text(path)}; wait "
                              "for it to end, or choose another --out") from None
        self._fds.append(fd)
        if mode == fcntl.LOCK_EX:  # the exclusive holder names itself
            info = {"program": self.program, "pid": os.getpid(),
                    "host": socket.gethostname(),
                    "since": _dt.datetime.now().isoformat(timespec="seconds"),
                    "argv": sys.argv[1:]}
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(info).encode(), 0)

    def acquire(self) -> "FolderLock":
        self.folder.mkdir(parents=True, exist_ok=True)
        try:
            if self.shard is None:
                self._take(LOCK_NAME, fcntl.LOCK_EX)
            else:
                self._take(LOCK_NAME, fcntl.LOCK_SH)
                k, n = self.shard
                self._take(f"{LOCK_NAME}.shard-{k}-of-{n}", fcntl.LOCK_EX)
        except BaseException:
            self.release()
            raise
        return self

    def release(self) -> None:
        while self._fds:
            fd = self._fds.pop()
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


@contextlib.contextmanager
def manifest_lock(folder: str | os.PathLike):
    """A short exclusive lock around a read-merge-write of the manifest (blocking)."""
    fd = os.open(Path(folder) / MANIFEST_LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
