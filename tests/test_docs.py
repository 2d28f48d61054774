"""The documentation is part of the repository: its links resolve, its tables match the code,
and nothing points at a file outside the repository."""

from __future__ import annotations

import os
import re
import subprocess
import sys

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


# --- the documentation site ------------------------------------------------------------

def test_the_site_builds_strictly(tmp_path):
    """`make docs`'s build: any warning fails it (a broken link or anchor, a page outside
    the navigation, a navigation entry without its page)."""
    res = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-q",
                          "-b", "html", str(ROOT / "docs"), str(tmp_path / "html")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and not res.stderr.strip(), res.stdout + res.stderr
    assert (tmp_path / "html" / "reference" / "cli.html").is_file()


def test_make_docs_is_that_build():
    make = (ROOT / "Makefile").read_text()
    assert "sphinx-build -W --keep-going -n -q -b html docs build/docs" in make
    assert "'.[test,docs]'" in make  # the venv installs the generator


def test_the_cli_reference_is_the_parsers_help():
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    try:
        import cli_reference
    finally:
        sys.path.remove(str(ROOT / "docs" / "_ext"))
    from comparison.cli import build_parser

    text = cli_reference.cli_markdown()
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name in sub.choices:
        assert f"\n## {name}\n" in text and f"usage: cohesion-study {name}" in text, name
    assert cli_reference.MARKER in (ROOT / "docs" / "reference" / "cli.md").read_text()


def test_the_results_reference_names_every_key_and_column():
    from comparison.measure import results

    text = (ROOT / "docs" / "reference" / "results.md").read_text()
    keys, columns = text.split("## `timeseries.csv`")
    missing = [k for k in results.RESULT_KEYS if f"`{k}`" not in keys]
    assert not missing, missing
    from comparison.measure.results.raw import STRENGTH_OUTPUT_COLUMNS

    written = ["time", "stage", "punch_z", "punch_gap", *results.TIMESERIES_COLUMNS[2:],
               *STRENGTH_OUTPUT_COLUMNS]
    missing = [c for c in written if f"`{c}`" not in columns]
    assert not missing, missing


def test_the_exit_codes_page_has_the_cli_codes():
    from comparison import cli

    text = (ROOT / "docs" / "reference" / "exit-codes.md").read_text()
    rows = set(re.findall(r"^\| (\d+) \|", text, re.M))
    codes = {str(getattr(cli, n)) for n in dir(cli) if n.startswith("EXIT_")}
    assert rows == codes


#: pages whose ```console examples run in the tests (cheap: no simulator starts)
CONSOLE_PAGES = ["README.md", "docs/getting-started.md", "docs/explanation/security.md"]
#: how the examples name the place they run in, and the command
HOME = "/home/me/cohesion-study"
COMMAND = ".venv/bin/cohesion-study"


def _console_examples(page: str) -> list[tuple[str, str]]:
    """(command, expected output) of every ``$ `` line of the page's console blocks."""
    text = (ROOT / page).read_text()
    out: list[tuple[str, str]] = []
    for block in re.findall(r"^```console\n(.*?)^```", text, re.M | re.S):
        for line in block.splitlines():
            if line.startswith("$ "):
                out.append((line[2:], ""))
            elif line.strip() and out:
                out[-1] = (out[-1][0], out[-1][1] + line + "\n")
    return out


@pytest.mark.parametrize("page", CONSOLE_PAGES)
def test_console_examples_print_what_they_show(page, tmp_path):
    """Each page's examples, run in order in a fresh directory beside the repository's
    configs: the output (whitespace aside) is the page's."""
    examples = _console_examples(page)
    assert examples, f"{page} has no console example"
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    python = f"{sys.executable} -m comparison"
    for command, expected in examples:
        res = subprocess.run(["bash", "-c", command.replace(COMMAND, python)], cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             timeout=300, env={**os.environ, "COLUMNS": "200"})
        got = res.stdout.replace(str(tmp_path), HOME)
        assert got.split() == expected.split(), f"{page}: $ {command}\n{got}"
