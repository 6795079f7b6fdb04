"""The README and docs/ link to files and sections that exist: after the README became a
front door, a section moved or renamed must not leave a dead link behind."""

import re

import pytest

from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_LINK = re.compile(r"\]\(([^)\s]+)\)")


def _anchor(heading):
    """A heading's anchor as GitHub makes it: lower case, punctuation dropped, spaces to
    hyphens (``What a `.lod` holds`` -> ``what-a-lod-holds``)."""
    words = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return words.replace(" ", "-")


def _anchors(page):
    return {_anchor(line.lstrip("#")) for line in page.read_text().splitlines()
            if re.match(r"#{1,6} ", line)}


def test_the_slug_is_githubs():
    assert _anchor("What a `.lod` holds") == "what-a-lod-holds"
    assert _anchor("Rendering: speed against accuracy") == "rendering-speed-against-accuracy"


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.name)
def test_every_link_leads_somewhere(page):
    dead = []
    for target in _LINK.findall(page.read_text()):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        linked = (page.parent / path).resolve() if path else page
        if not linked.exists() or anchor and anchor not in _anchors(linked):
            dead.append(target)
    assert dead == []
