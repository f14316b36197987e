"""scenarios.tools.cliutil's atomic write: the old file or the complete new one, never a part."""

from __future__ import annotations

import os

import pytest

from scenarios.tools.cliutil import atomic_write


def test_text_bytes_and_a_writer(tmp_path):
    p = tmp_path / "a.json"
    atomic_write(p, "old")
    atomic_write(p, b"new")
    assert p.read_bytes() == b"new"
    seen = []

    def write(tmp):
        seen.append(tmp.name)
        tmp.write_text("by the writer")

    atomic_write(p, write, suffix=".partial.mp4")
    assert p.read_text() == "by the writer" and seen[0].endswith(".partial.mp4")
    assert sorted(os.listdir(tmp_path)) == ["a.json"]  # no temporary file left


def test_a_failing_writer_keeps_the_old_file(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write(p, "old")

    def half(tmp):
        tmp.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        atomic_write(p, half)
    assert p.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["a.txt"]
