"""Check that this environment has exactly the versions of .ci/constraints.txt installed.

Usage: ``python .ci/check_constraints.py [CONSTRAINTS] [--extras test,ray,lerobot]``

Walks the installed requirement tree of the project (``e2e-parking`` with the extras, the
markers evaluated for this interpreter) and answers, for every distribution it reaches:
pinned in the file, installed, and at the pinned version (compared as pip compares
``==``: ``2.13.0+cpu`` satisfies ``torch==2.13.0``). One line per problem and exit 1, or
one line saying how many matched and exit 0. ``.ci/run`` runs it after the README's
install; tests/test_constraints.py tests it on this environment's own metadata.
"""

from __future__ import annotations

import argparse
import re
import sys
from importlib import metadata
from pathlib import Path

try:
    from packaging.markers import default_environment
    from packaging.requirements import Requirement
    from packaging.specifiers import SpecifierSet
except ImportError:  # pragma: no cover - pip's vendored copy
    from pip._vendor.packaging.markers import default_environment
    from pip._vendor.packaging.requirements import Requirement
    from pip._vendor.packaging.specifiers import SpecifierSet

ROOT = "e2e-parking"
PIN = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*==\s*([^\s;#]+)")


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read_pins(text: str) -> dict[str, str]:
    """``name==version`` lines of a constraints file, by canonical name."""
    return {canonical(m.group(1)): m.group(2) for line in text.splitlines()
            if (m := PIN.match(line))}


def closure(root: str, extras: set[str], version_of, requires_of) -> dict[str, set[str]]:
    """Every distribution the installed ``root`` (with ``extras``) needs: canonical name ->
    the extras asked of it. ``version_of(name)`` is None when not installed;
    ``requires_of(name)`` its requirement strings."""
    env = default_environment()
    seen: dict[str, set[str]] = {}
    todo = [(canonical(root), set(extras))]
    while todo:
        name, want = todo.pop()
        if name in seen and want <= seen[name]:
            continue
        seen[name] = seen.get(name, set()) | want
        if version_of(name) is None:
            continue
        for text in requires_of(name) or []:
            req = Requirement(text)
            if req.marker is not None and not any(
                    req.marker.evaluate({**env, "extra": e}) for e in ({""} | seen[name])):
                continue
            todo.append((canonical(req.name), set(req.extras)))
    return seen


def problems(pins: dict[str, str], needed, version_of, root: str = ROOT) -> list[str]:
    out = []
    for name in sorted(needed):
        if name == canonical(root):
            continue
        have = version_of(name)
        if name not in pins:
            out.append(f"{name}: needed but not pinned in the constraints file (run .ci/lock)")
        elif have is None:
            out.append(f"{name}: pinned =={pins[name]} but not installed")
        elif have not in SpecifierSet(f"=={pins[name]}"):
            out.append(f"{name}: {have} installed, the constraints file pins =={pins[name]}")
    return out


def _version_of(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _requires_of(name: str) -> list[str]:
    try:
        return metadata.requires(name) or []
    except metadata.PackageNotFoundError:
        return []


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="check_constraints", description=__doc__.split("\n")[0])
    ap.add_argument("constraints", nargs="?",
                    default=str(Path(__file__).with_name("constraints.txt")))
    ap.add_argument("--extras", default="test,ray,lerobot", help="the project's extras installed")
    a = ap.parse_args(argv)
    try:
        pins = read_pins(Path(a.constraints).read_text())
    except OSError as e:
        print(f"check_constraints: cannot read {a.constraints}: {e.strerror}", file=sys.stderr)
        return 2
    if _version_of(ROOT) is None:
        print(f"check_constraints: {ROOT} is not installed here: pip install -c "
              f"{a.constraints} -e '.[{a.extras}]'", file=sys.stderr)
        return 1
    extras = {e.strip() for e in a.extras.split(",") if e.strip()}
    offered = {canonical(e) for e in metadata.metadata(ROOT).get_all("Provides-Extra") or []}
    if extras - offered:
        print(f"check_constraints: the installed {ROOT} has no extra "
              f"{', '.join(sorted(extras - offered))} (installed from an older checkout?): "
              f"pip install -c {a.constraints} -e '.[{a.extras}]'", file=sys.stderr)
        return 1
    needed = closure(ROOT, extras, _version_of, _requires_of)
    bad = problems(pins, needed, _version_of)
    for line in bad:
        print(f"check_constraints: {line}", file=sys.stderr)
    if bad:
        return 1
    print(f"check_constraints: {len(needed) - 1} packages installed at the versions of "
          f"{a.constraints}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
