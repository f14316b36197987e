"""Every route carries a checksum of its content (collector/dataset/routefile.py
``content_sha256``), and ``parking-data verify`` checks it: damaged copies of a real route
(bit flips, zeroed runs, truncation) never pass, never end in a traceback or a hang, and
every route of the dataset is reported."""

from __future__ import annotations

import hashlib
import re
import shutil

import h5py
import numpy as np
import pytest

from collector.dataset.checksum import DIGEST_ATTR, content_digest
from collector.dataset.routefile import RouteFile
from collector.dataset.verify import format_report, verify_dataset, verify_file
from reliability_helpers import run
from synthroutes import make_route

N_COPIES = 50


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny complete route as RouteWriter writes it (4 frames, 24x16 cameras)."""
    return make_route(tmp_path_factory.mktemp("tiny") / "route.h5", n_frames=4, h=16, w=24)


def content(path) -> str | None:
    """A digest of what a reader gets from the file (decompressed values and attributes);
    None when it cannot be read whole."""
    h = hashlib.sha256()
    try:
        with h5py.File(path, "r") as f:
            def walk(name, obj):
                h.update(name.encode())
                for k in sorted(obj.attrs):
                    if k != DIGEST_ATTR:
                        h.update(k.encode() + repr(obj.attrs[k]).encode())
                if isinstance(obj, h5py.Dataset):
                    h.update(str(obj.dtype).encode() + str(obj.shape).encode())
                    h.update(np.ascontiguousarray(obj[()]).tobytes())
            for k in sorted(f.attrs):
                if k != DIGEST_ATTR:
                    h.update(k.encode() + repr(f.attrs[k]).encode())
            f.visititems(walk)
    except Exception:  # noqa: BLE001 - any failure to read is "not the original"
        return None
    return h.hexdigest()


def test_a_route_is_written_with_its_checksum(tiny):
    with h5py.File(tiny, "r") as h5:
        assert h5.attrs[DIGEST_ATTR] == content_digest(h5)
    rep = verify_file(tiny)
    assert rep.ok and rep.checksum, rep.problems
    with RouteFile(tiny) as rf:  # readers are unchanged
        assert rf.n_frames == 4


def test_a_changed_byte_of_the_sensors_fails_and_an_old_route_says_no_checksum(tiny, tmp_path):
    bad = tmp_path / "ds" / "bad.h5"
    bad.parent.mkdir()
    shutil.copyfile(tiny, bad)
    with h5py.File(bad, "r+") as h5:  # a pixel changed in place: shapes and ranges still hold
        px = h5["sensors/front/rgb"][1]
        px[0, 0, 0] ^= 1
        h5["sensors/front/rgb"][1] = px
    old = tmp_path / "ds" / "old.h5"
    shutil.copyfile(tiny, old)
    with h5py.File(old, "r+") as h5:
        del h5.attrs[DIGEST_ATTR]  # as every route written before the checksum
    rep = verify_dataset(tmp_path / "ds")
    by = {f.path.name: f for f in rep.files}
    assert not by["bad.h5"].ok and "checksum mismatch" in by["bad.h5"].problems[0]
    assert by["old.h5"].ok and not by["old.h5"].checksum
    assert "no checksum" in format_report(rep)


def _damage(data: bytes, rng: np.random.Generator, k: int) -> bytes:
    b = bytearray(data)
    how = k % 3
    if how == 0:  # 1-5 bit flips
        for _ in range(int(rng.integers(1, 6))):
            i = int(rng.integers(0, len(b)))
            b[i] ^= 1 << int(rng.integers(0, 8))
    elif how == 1:  # a zeroed run of bytes
        i = int(rng.integers(0, len(b)))
        n = int(rng.integers(1, 512))
        b[i:i + n] = bytes(len(b[i:i + n]))
    else:  # cut short
        b = b[:int(rng.integers(1, len(b)))]
    return bytes(b)


def test_fuzz_damaged_copies_never_pass_never_traceback(tiny, tmp_path):
    rng = np.random.default_rng(39)
    data = tiny.read_bytes()
    original = content(tiny)
    assert original is not None
    ds = tmp_path / "fuzz"
    ds.mkdir()
    for k in range(N_COPIES):
        (ds / f"copy_{k:02d}.h5").write_bytes(_damage(data, rng, k))
    p = run("parking-data", "verify", ds, timeout=240)  # a hang fails the test here
    assert "Traceback" not in p.stderr + p.stdout, (p.stderr + p.stdout)[-3000:]
    status = dict((m.group(2), m.group(1)) for m in
                  re.finditer(r"^(OK|FAIL)\s+(\S+)", p.stdout, re.M))
    assert len(status) == N_COPIES, p.stdout[-3000:]  # every route is reported
    passed = [path for path, s in status.items() if s == "OK"]
    for path in passed:  # a pass is a copy that reads back as the original
        assert content(path) == original, path
    assert p.returncode == (0 if len(passed) == N_COPIES else 1)
    assert f"{N_COPIES} file(s)" in p.stdout


def _flipped(tiny, folder):
    """A copy of the tiny route with one pixel changed in place (shapes and ranges hold)."""
    bad = folder / "bad.h5"
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(tiny, bad)
    with h5py.File(bad, "r+") as h5:
        px = h5["sensors/front/rgb"][1]
        px[0, 0, 0] ^= 1
        h5["sensors/front/rgb"][1] = px
    return bad


def test_the_training_cache_refuses_a_route_whose_bytes_changed(tiny, tmp_path):
    from collector.dataset.routefile import RouteFileError
    from trainer.training.cache import ensure_cache
    from trainer.training.config import load_config

    bad = _flipped(tiny, tmp_path / "ds")
    with pytest.raises(RouteFileError) as e:
        ensure_cache([bad], load_config("cpu")[0], tmp_path / "cache", log=None, workers=1)
    line = str(e.value)
    assert "\n" not in line and str(bad) in line and "checksum mismatch" in line
    assert not [p for p in (tmp_path / "cache").iterdir() if p.is_dir()]


def test_render_refuses_a_route_whose_bytes_changed_and_leaves_it_as_it_was(tiny, tmp_path):
    bad = _flipped(tiny, tmp_path / "ds")
    before = bad.read_bytes()
    p = run("parking-data", "render", tmp_path / "ds", "--out", tmp_path / "out",
            "--profile", "cpu", timeout=120)
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr[-3000:]
    fails = [ln for ln in p.stderr.splitlines() if ln.startswith("FAIL")]
    assert len(fails) == 1 and str(bad) in fails[0] and "checksum mismatch" in fails[0]
    assert bad.read_bytes() == before and not list((tmp_path / "out").rglob("*.h5"))


def test_a_mismatch_names_the_dataset_that_changed(tiny, tmp_path):
    """The route's per-object checksums name what changed: here one pixel of the front
    camera, and a damaged per-object record is found too."""
    from collector.dataset.checksum import PARTS_ATTR

    bad = tmp_path / "bad.h5"
    shutil.copyfile(tiny, bad)
    with h5py.File(bad, "r+") as h5:
        assert PARTS_ATTR in h5.attrs
        px = h5["sensors/front/rgb"][1]
        px[0, 0, 0] ^= 1
        h5["sensors/front/rgb"][1] = px
    rep = verify_file(bad)
    assert not rep.ok
    assert "checksum mismatch in /sensors/front/rgb:" in rep.problems[0], rep.problems
    parts = tmp_path / "parts.h5"
    shutil.copyfile(tiny, parts)
    with h5py.File(parts, "r+") as h5:
        h5.attrs[PARTS_ATTR] = h5.attrs[PARTS_ATTR].replace("a", "b", 1)
    rep = verify_file(parts)
    assert not rep.ok and PARTS_ATTR in rep.problems[0], rep.problems
