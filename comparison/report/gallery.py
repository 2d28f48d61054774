"""A campaign's report as a gallery to commit: its folder plus a README.md with provenance.

``cohesion-study report DIR --gallery DEST`` writes the report as usual, copies
its page, figures and tables into DEST and writes ``DEST/README.md``: the git
commit of the code that ran the jobs (from their records), the commands that
produced it, the date, the package and simulator versions and the machine,
then the two answers, the caveats, the figures and the findings in markdown,
so that the gallery reads on a repository host without opening the HTML.
"""

from __future__ import annotations

import datetime
import os
import platform
import re
import shutil
from pathlib import Path

import pandas as pd

from comparison.campaigns.campaign import campaign_record
from comparison.io import write_text_atomic
from comparison.report.document import Report, build, render_html
from comparison.report.page import ANSWER_A_NOTE, ANSWER_B_NOTE, QUESTION_A, QUESTION_B

#: Files of the report folder a gallery takes.
GALLERY_SUFFIXES = (".png", ".csv", ".html")


def markdown_table(df: pd.DataFrame, formats: dict[str, str] | None = None) -> str:
    """``df`` as a GitHub markdown table (NaN as "–", "|" escaped)."""
    formats = formats or {}

    def cell(c: str, v: object) -> str:
        if isinstance(v, float) and v != v:
            return "–"
        text = formats[c].format(v) if isinstance(v, float) and c in formats else str(v)
        return text.replace("|", "\\|").replace("\n", " ")

    head = "| " + " | ".join(str(c) for c in df.columns) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    rows = ["| " + " | ".join(cell(str(c), r[c]) for c in df.columns) + " |"
            for _, r in df.iterrows()]
    return "\n".join([head, rule, *rows])


def machine() -> str:
    """This machine, in one line: OS, Python, cores, memory."""
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
        memory = f", {mem:.0f} GiB"
    except (ValueError, OSError, AttributeError):
        memory = ""
    return (f"{platform.node()}: {platform.platform()}, Python {platform.python_version()}, "
            f"{os.cpu_count()} cores{memory}")


def write_gallery(out: Path, dest: Path, command: str) -> Path:
    """Build the report of ``out``, copy it into ``dest`` and write ``dest/README.md``."""
    rep = build(out)
    render_html(rep)
    dest.mkdir(parents=True, exist_ok=True)
    for f in sorted(rep.folder.iterdir()):
        if f.suffix in GALLERY_SUFFIXES:
            shutil.copy2(f, dest / f.name)
    path = dest / "README.md"
    write_text_atomic(path, gallery_markdown(rep, command))
    return path


def code_line(commits: dict[str, int]) -> str:
    """The commit(s) of the code that ran the campaign's jobs, as the gallery names them
    (``commits``: :func:`comparison.report.page.code_commits`)."""
    if not commits:
        return "not recorded (no finished job's record carries a git commit)"

    def one(commit: str) -> str:
        head, _, dirty = commit.partition("+")
        return f"commit `{head}`" + (" with uncommitted changes" if dirty else "")

    total = sum(commits.values())
    if len(commits) == 1:
        (commit,) = commits
        text = f"{one(commit)} (all {total} finished and failed jobs)"
    else:
        text = ("more than one checkout (the campaign was resumed on other code): "
                + ", ".join(f"{one(c)} ({n} of {total} jobs)" for c, n in commits.items()))
    if any("+" in c for c in commits):
        text += "; the commit alone does not reproduce a job run with uncommitted changes"
    return text


def relocated(run: str, out: Path) -> tuple[str, bool]:
    """The recorded campaign command with ``--out`` the directory the report read, and
    whether that differs from where it ran (the campaign was moved since: the gallery names
    no directory of the machine it ran on)."""
    match = re.search(r"--out\s+(\S+)", run)
    if match is None or Path(match.group(1)) == out:
        return run, False
    recorded = Path(match.group(1))
    moved = recorded.resolve() != out.resolve()
    return f"{run[: match.start(1)]}{out}{run[match.end(1):]}", moved


def strength_markdown(folder: Path) -> list[str]:
    """The report's "Compact strength" section as the gallery's lines, from the tables and
    figures it wrote into ``folder`` (nothing when the campaign ran no diametral test)."""
    from comparison.report import strength as S

    def read(name: str) -> pd.DataFrame:
        path = Path(folder) / name
        return pd.read_csv(path) if path.is_file() else pd.DataFrame()

    tab = read("strength.csv")
    if tab.empty:
        return []
    lines = ["## Compact strength (the diametral test)", "",
             "σ_t = 2F/(πDt) per PSD, law and code, mean and standard deviation over seeds "
             "(docs/explanation/strength.md):", "",
             markdown_table(tab, S.table_formats(tab)), ""]
    eq = read("strength_equivalence.csv")
    if len(eq):
        lines += [f"TOST, paired by setup, PSD and seed (the PSDs pooled), margin "
                  f"±{S.STRENGTH_MARGIN_PERCENT:g} % of the pairs' mean:", "",
                  markdown_table(eq, S.EQUIVALENCE_FORMATS), ""]
    nudged = read("strength_spread.csv")
    if len(nudged):
        lines += ["Each code's own chaos: the other code's σ_t against a nudged ensemble of "
                  "one job (`cohesion-study spread`):", "",
                  markdown_table(nudged, S.table_formats(nudged)), ""]
    for name, caption in ((S.FIGURE, S.CAPTION), (S.PICTURE, S.PICTURE_CAPTION)):
        if (Path(folder) / name).is_file():
            lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    return lines


def gallery_markdown(rep: Report, command: str) -> str:
    """The gallery's README.md."""
    record = campaign_record(rep.out) or {}
    run = record.get("command") or (f"cohesion-study run {record.get('study_file', '?')} "
                                    "--out DIR (its campaign.json predates the recorded "
                                    "command line)")
    run, moved = relocated(run, rep.out)
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"# {rep.title}: YADE against LIGGGHTS, law against law", ""]
    if rep.description:
        lines += [rep.description, ""]
    lines += ["Produced by", "",
              f"- the code: {code_line(rep.commits)}",
              *([f"- re-measured from the jobs' raw output (`python -m "
                 f"comparison.measure.remeasure`) by {code_line(rep.remeasured)}"]
                if rep.remeasured else []),
              f"- the campaign: `{run}` (resumable; `plan --cost` models its cost"
              + ("; the directory was moved here after it ran)" if moved else ")"),
              f"- this gallery: `{command}` on {now}",
              f"- machine: {machine()}", "",
              "The full report is [index.html](index.html) (open it from disk); every table "
              "is a CSV file here.", "", "## Provenance", "", markdown_table(rep.provenance),
              "", rep.jobs, ""]
    if len(rep.setups):
        lines += ["## Setups", "", markdown_table(rep.setups), "", rep.materials, ""]
    lines += ["## The answers", "", f"### {QUESTION_A}", "", ANSWER_A_NOTE, "",
              markdown_table(rep.answer_a) if len(rep.answer_a) else "Not testable.", "",
              f"### {QUESTION_B}", "", ANSWER_B_NOTE, "",
              markdown_table(rep.answer_b) if len(rep.answer_b) else "Not testable.", "",
              rep.margins, "", "## Read with", ""]
    lines += [f"- {c}" for c in rep.caveats] + ["", "## Figures", ""]
    for name, caption in rep.figures:
        lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    lines += ["## The paper's findings, tested per simulator", ""]
    lines += [markdown_table(rep.findings) if len(rep.findings) else "No finished jobs.", ""]
    lines += strength_markdown(rep.folder)
    lines += ["Tables: " + ", ".join(f"[{n}]({n})" for n in rep.files), ""]
    return "\n".join(lines)
