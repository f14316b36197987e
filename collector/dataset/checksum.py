"""A route file's content checksum: a SHA-256 of everything in the file and a CRC-32 per
object (root attributes ``content_sha256`` and ``content_sha256_parts``), written by the
writers last (:func:`seal`) and checked by every reader that builds on a route's values."""

from __future__ import annotations

import json
import os
import zlib

import h5py
import numpy as np

DIGEST_ATTR = "content_sha256"  # root attribute: SHA-256 of everything else in the file
PARTS_ATTR = "content_sha256_parts"  # root attribute: JSON {object name: its CRC-32}
DIGEST_BLOCK_ROWS = 16  # chunks' worth of rows read at once while hashing
_OWN_ATTRS = (DIGEST_ATTR, PARTS_ATTR)  # the checksums' own attributes, not hashed


class _Hashes:
    """The file's SHA-256 and, fed the same bytes, a CRC-32 per object (``"/"``: the root's
    attributes): the whole says whether anything changed, a part says where (a CRC: the
    SHA-256 already guards the content, and a second SHA-256 would double the cost)."""

    def __init__(self) -> None:
        import hashlib

        self.whole = hashlib.sha256()
        self.parts: dict[str, int] = {"/": 0}
        self.name = "/"

    def begin(self, name: str) -> None:
        self.name = name
        self.parts.setdefault(name, 0)

    def update(self, b: bytes) -> None:
        self.whole.update(b)
        self.parts[self.name] = zlib.crc32(b, self.parts[self.name])


def _hash_attrs(h, obj) -> None:
    for k in sorted(obj.attrs.keys()):
        if obj.name == "/" and k in _OWN_ATTRS:
            continue
        v = obj.attrs[k]
        h.update(k.encode() + b"\0")
        if isinstance(v, (np.ndarray, np.generic)) and v.dtype.kind not in "OSU":
            h.update(v.dtype.str.encode() + str(np.shape(v)).encode() + v.tobytes())
        elif isinstance(v, bytes):
            h.update(b"b" + v)
        else:  # text, and arrays of text (the same in every numpy and h5py version)
            h.update(repr(v.tolist() if isinstance(v, np.ndarray) else str(v)).encode())
        h.update(b"\1")


def _hash_dataset(h: _Hashes, name: str, obj) -> None:
    h.update(obj.dtype.str.encode() + str(obj.shape).encode() + str(obj.chunks).encode()
             + str(obj.compression).encode())
    step = max(1, (obj.chunks or obj.shape or (1,))[0]) * max(1, DIGEST_BLOCK_ROWS)
    if obj.ndim == 0 or obj.size == 0:
        v = obj[()]
        h.update(repr(v).encode() if obj.dtype.kind == "O"
                 else np.ascontiguousarray(v).tobytes())
        return
    for start in range(0, obj.shape[0], step):  # a block of rows at a time
        try:
            block = obj[start:start + step]
        except (OSError, RuntimeError, ValueError) as exc:  # a damaged chunk: named
            raise OSError(f"dataset {name}: {str(exc).splitlines()[0]}") from exc
        h.update(repr(block.tolist()).encode() if block.dtype.kind == "O"
                 else np.ascontiguousarray(block).tobytes())


def content_digests(h5: h5py.File) -> tuple[str, dict[str, str]]:
    """SHA-256 of a route file's content: every group's and dataset's name and attributes
    (the checksums' own aside), every dataset's dtype, shape, chunking and compression, and
    its values (read in blocks of rows, as a reader gets them: a damaged chunk either fails
    to decompress or reads back otherwise); and the same per object, which names what
    changed. Raises OSError / RuntimeError / KeyError where the file's structure is damaged."""
    h = _Hashes()
    names: list[str] = []
    h5.visit(names.append)
    _hash_attrs(h, h5)
    for name in sorted(names):
        obj = h5[name]
        h.begin(name)
        h.update(b"G" if isinstance(obj, h5py.Group) else b"D")
        h.update(name.encode() + b"\0")
        _hash_attrs(h, obj)
        if isinstance(obj, h5py.Dataset):
            _hash_dataset(h, name, obj)
    return h.whole.hexdigest(), {k: f"{v:08x}" for k, v in h.parts.items()}


def content_digest(h5: h5py.File) -> str:
    """The file's content checksum (see :func:`content_digests`)."""
    return content_digests(h5)[0]


def seal(h5: h5py.File) -> None:
    """Write the content checksums (the last thing a writer does before closing)."""
    h5.flush()
    whole, parts = content_digests(h5)
    h5.attrs[DIGEST_ATTR] = whole
    h5.attrs[PARTS_ATTR] = json.dumps(parts, sort_keys=True)


def check_digest(h5: h5py.File) -> str | None:
    """``None`` when the content matches its checksum; ``"none"`` for a file written before
    checksums; else the one-line problem, naming the datasets (or groups, or ``/`` for the
    root's attributes) whose content changed where the file has per-object checksums."""
    want = h5.attrs.get(DIGEST_ATTR)
    if want is None:
        return "none"
    try:
        have, parts = content_digests(h5)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        return f"content unreadable while checking its checksum ({str(exc).splitlines()[0]})"
    recorded = h5.attrs.get(PARTS_ATTR)
    try:
        want_parts = json.loads(recorded) if recorded is not None else {}
    except (TypeError, ValueError):
        want_parts = None
    if have == str(want):
        if recorded is not None and want_parts != parts:
            return (f"the per-object checksums ({PARTS_ATTR}) are damaged; the content "
                    "matches its checksum: restore the file or render it again")
        return None
    want_parts = want_parts or {}
    changed = sorted(set(parts) ^ set(want_parts)
                     | {k for k in parts if k in want_parts and parts[k] != want_parts[k]})
    where = ""
    if want_parts and changed:
        shown = ", ".join("/" + k.lstrip("/") for k in changed[:4])
        where = f" in {shown}" + (f" and {len(changed) - 4} more" if len(changed) > 4 else "")
    return (f"content checksum mismatch{where}: the file's bytes changed after it was "
            "written (a damaged copy or disk); restore it or collect / render it again")


def digest_problem(path: str | os.PathLike) -> str | None:
    """What the route file at ``path`` says against its own checksum, as the one line that
    names it (``ROUTE: content checksum mismatch ...``); None when it matches or was
    written before checksums (verify says "no checksum" for those). For the readers that
    build on a route's values: the training cache and ``parking-data render``."""
    try:
        with h5py.File(path, "r") as h5:
            why = check_digest(h5)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        why = f"cannot be opened ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
    return None if why in (None, "none") else f"{path}: {why}"
