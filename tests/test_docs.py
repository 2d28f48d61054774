"""The documentation is part of the repository: its links resolve, its tables match the code,
and nothing points at a file outside the repository."""

from __future__ import annotations

import re
import subprocess

import pytest
from conftest import ROOT

from comparison.measure import stability

#: markdown links and images to a relative target: [text](target) / ![alt](target)
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def _tracked(*patterns: str) -> list[str]:
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files", *patterns],
                         capture_output=True, text=True, check=True).stdout
    return out.split()


def _markdown() -> list[str]:
    return [p for p in _tracked("*.md") if not p.startswith("tests/")]


@pytest.mark.parametrize("page", _markdown())
def test_relative_links_resolve(page):
    path = ROOT / page
    targets = [t for t in LINK.findall(path.read_text())
               if "://" not in t and not t.startswith("mailto:")]
    if page == "README.md":
        assert "docs/engines.md" in targets and "docs/stability.md" in targets
    missing = [t for t in targets if not (path.parent / t).exists()]
    assert not missing, f"{page} links to missing files: {missing}"


def test_nothing_points_outside_the_repository():
    """No tracked text names the developers' notes or a path above the repository root."""
    # spelled in pieces, so that this file does not match itself
    pattern = re.compile("|".join(["ENGINE" + "-FACTS", r"\.\./" + "shared", "/" + "work/"]))
    hits = []
    for name in _tracked():
        path = ROOT / name
        if path.suffix in {".png", ".pdf", ".stl"} or not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        hits += [f"{name}:{n}" for n, line in enumerate(text.splitlines(), 1)
                 if pattern.search(line)]
    assert not hits, hits


def test_stability_page_states_the_module_constants():
    text = (ROOT / "docs" / "stability.md").read_text()
    rows = dict(re.findall(r"^\| `([A-Z_]+)` \| ([0-9.e+-]+) \|", text, re.M))
    assert rows, "no constants table in docs/stability.md"
    for name, value in rows.items():
        assert float(value) == getattr(stability, name), name
    documented = {"LOADED", "SUSTAIN_ROWS", "ETA_FLOOR", "GROWTH", "ETA_MIN", "RISE",
                  "ETA_MAX", "ETA_EXPLODE", "ONSET"}
    assert set(rows) == documented


#: repository paths a page names in backticks or links: comparison/…, yade_scripts/…, …
NAMED_PATH = re.compile(r"\b((?:comparison|yade_scripts|bench|tests|configs|docs)/[\w/.-]*\w)")


@pytest.mark.parametrize("page", ["README.md", *(p for p in _markdown() if p.startswith("docs/")
                                                if not p.startswith("docs/gallery/"))])
def test_paths_a_page_names_exist(page):
    """A page that names a module, script or config names one that exists (layouts move)."""
    text = (ROOT / page).read_text()
    missing = sorted({p for p in NAMED_PATH.findall(text)
                      if "*" not in p and not (ROOT / p).exists()})
    assert not missing, f"{page} names paths that do not exist: {missing}"
