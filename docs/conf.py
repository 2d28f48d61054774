"""Sphinx configuration of the documentation site (``make docs``; built strictly by
tests/test_docs.py: any warning, a broken link or a page outside the navigation fails)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))  # the package, for the generated CLI reference

project = "cohesion-study"
author = "the cohesion-study authors"
copyright = "the cohesion-study authors, GPL-2.0-or-later"

extensions = ["myst_parser", "cli_reference"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "gallery/index.html"]

# headings get anchors, so that a page links to a section as [text](page.md#section)
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

html_theme = "alabaster"
html_title = "cohesion-study"
html_theme_options = {"description": "YADE against LIGGGHTS, law against law",
                     "show_relbars": True}
html_static_path: list[str] = []
