"""Every citation of docs/original-pipeline.md names one of its section headings."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "original-pipeline.md"
CITE = re.compile(r'original-pipeline\.md(?:\]\([^)]*\))?,\s+"([^"]+)"(?:\s+and\s+"([^"]+)"|,\s+"([^"]+)")?')


def test_citations_name_existing_headings():
    headings = {m.group(1) for m in re.finditer(r"^## (.+)$", DOC.read_text(), re.M)}
    cited = set()
    for path in list(ROOT.glob("[!.]*/**/*.py")) + list((ROOT / "docs").glob("*.md")):
        text = re.sub(r"\n\s*(#\s*)?", " ", path.read_text())
        assert "REFERENCE " + "section" not in text, path
        for m in CITE.finditer(text):
            cited.update(h for h in m.groups() if h)
    assert cited, "no citations found"
    assert cited <= headings, sorted(cited - headings)
