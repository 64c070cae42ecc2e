"""Every relative link and image in the committed Markdown points at a file that exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = sorted([REPO / "README.md", *(REPO / "docs").rglob("*.md")])
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def relative_links(text: str) -> list[str]:
    """Targets of ``[..](target)`` and ``![..](target)`` that are paths in the repository
    (not URLs or in-page anchors), without their ``#anchor``."""
    out = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        out.append(target.split("#")[0])
    return out


def test_link_parser_keeps_paths_and_drops_urls_and_anchors():
    text = "[a](docs/x.md) ![b](results/f.png) [c](https://example.org) [d](#top) [e](y.md#part)"
    assert relative_links(text) == ["docs/x.md", "results/f.png", "y.md"]


@pytest.mark.parametrize("doc", DOCS, ids=[str(d.relative_to(REPO)) for d in DOCS])
def test_relative_links_resolve(doc):
    broken = [t for t in relative_links(doc.read_text()) if not (doc.parent / t).exists()]
    assert not broken, f"{doc.relative_to(REPO)} links to missing files: {broken}"
