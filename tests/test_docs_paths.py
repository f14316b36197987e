"""README.md and docs/ stay true to the tree: every relative link, every path of ours named in
backticks (``collector/dataset/verify.py``, ``docs/runs/gen2b-gear/model.pt``) and every dotted
module name (``collector.dataset.lerobot``, or one of its attributes) exists."""

from __future__ import annotations

import importlib
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOP = ("collector", "controls", "scenarios", "trainer", "tests", "bench", "docs", ".ci")
PACKAGES = ("collector", "controls", "scenarios", "trainer")
LINK = re.compile(r"\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`\n]+)`")
PLACEHOLDER = re.compile(r"[<>*{}$\[\]]|\.\.\.")
DOTTED = re.compile(r"(%s)(\.[A-Za-z_][A-Za-z0-9_]*)+" % "|".join(PACKAGES))
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))


def _is_module(parts: list[str]) -> bool:
    base = ROOT.joinpath(*parts)
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


def _has_names(module: str, names: list[str]) -> bool:
    """``module`` has the attribute chain ``names`` (a class, a function, a method)."""
    obj = importlib.import_module(module)
    for name in names:
        if not hasattr(obj, name):
            return False
        obj = getattr(obj, name)
    return True


def stale_names(page: pathlib.Path) -> list[str]:
    """What ``page`` names that does not exist, one line each."""
    text = page.read_text()
    bad = []
    for m in LINK.finditer(text):
        target = m.group(1)
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = target.split("#")[0]
        if path and not (page.parent / path).exists():
            bad.append(f"link {target}")
    for m in CODE.finditer(text):
        for tok in m.group(1).split():
            tok = tok.strip("'\",;:()")
            if "/" in tok and tok.split("/")[0] in TOP and not PLACEHOLDER.search(tok):
                if not (ROOT / tok.split(":")[0]).exists():
                    bad.append(f"path {tok}")
            elif DOTTED.fullmatch(tok):
                parts = tok.split(".")
                k = len(parts)
                while k and not _is_module(parts[:k]):
                    k -= 1
                if not k or not _has_names(".".join(parts[:k]), parts[k:]):
                    bad.append(f"module {tok}")
    return bad


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_named_path_and_link_exists(page):
    assert stale_names(page) == []


def test_the_check_finds_a_stale_name(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("See [here](nowhere.md), `collector/gone.py` and `scenarios.nothing_here`;"
                    " `collector/dataset/verify.py` and `collector.dataset.verify` exist.\n")
    assert stale_names(page) == ["link nowhere.md", "path collector/gone.py",
                                 "module scenarios.nothing_here"]
