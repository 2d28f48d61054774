"""The report of a campaign directory: what the page says, built once, rendered as HTML.

:func:`build` collects the job table (:func:`comparison.campaigns.aggregate.job_table`),
writes the PNG figures and the CSV tables into ``DIR/report/`` and returns a
:class:`Report`; :func:`render_html` writes ``DIR/report/index.html`` from it (the
gallery renders the same :class:`Report` as markdown, :mod:`comparison.report.gallery`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from comparison.campaigns.aggregate import job_table
from comparison.campaigns.campaign import campaign_study
from comparison.config.sections import Margins
from comparison.io import write_text_atomic
from comparison.report import figures, page
from comparison.report.data import FACTORS, REPORT_DIR, ok_jobs, single_simulator_levels
from comparison.report.findings import paper_findings
from comparison.report.html import escape, figure, paragraph, table
from comparison.report.html import page as html_page
from comparison.report.parity import (
    cross_simulator,
    judge_spreads,
    parity_by_law,
    parity_section,
)
from comparison.report.porosity import porosity_section
from comparison.report.spread import spread_ensembles, spread_section, spread_table
from comparison.report.stability import (
    figure5_paragraph,
    flagged_unstable,
    timestep_convergence,
    unstable_sentence,
)
from comparison.report.stats import (
    equivalence_table,
    laws_within_simulator,
    same_law_across_simulators,
)
from comparison.report.strength import strength_section

#: The figures: file -> caption.
FIGURE_CAPTIONS = {
    "effect_timestep.png": "Figure 5 analogue: max punch force, eliminated contacts and cost "
                           "against the timestep (setups 1–6)",
    "effect_tolerance.png": "Figure 6 analogue: the same against the STL conversion tolerance "
                            "(setups 7, 2, 8, 9)",
    "effect_punch_speed.png": "Figure 7 analogue: the same against the punch speed (setups "
                              "10–17 and 2)",
    "models_by_psd.png": "Figure 8 analogue: mean per law, simulator (hatched: YADE) and PSD "
                         "over the setups and seeds every model ran; error bars: one standard "
                         "deviation over those jobs; dark markers: the jobs themselves",
    "force_gap.png": "Punch force against punch gap during compaction",
    "after_removal.png": "Contacts, compact height and kinetic energy against time from "
                         "matrix removal; dotted: the two instants the eliminated contacts "
                         "are counted at",
}
_CONVENTION = (" Colour: law; solid line LIGGGHTS, dashed YADE; line: mean over seeds, band: "
               "range over seeds (none: one seed); markers: the jobs (circle LIGGGHTS, square "
               "YADE).")
#: The marks, in every figure that draws jobs (comparison.report.figures).
_MARKS = (" Hollow marker: a job flagged unstable; ×: a job whose timestep is over its bed's "
          "limit at maximum compaction (the legend counts both).")
_SERIES = (" Colour: law; solid line LIGGGHTS, dashed YADE; one line per job. Hollow marker: "
           "a job flagged unstable{where}; ×: a job whose timestep is over its bed's limit at "
           "maximum compaction{cross} (the legend counts both).")
#: Where the time-series figures put a job's marks.
_SERIES_MARKS = {
    "force_gap.png": _SERIES.format(where=", at the gap where it turned unstable",
                                    cross=", at the end of compaction"),
    "after_removal.png": _SERIES.format(where=", at the start of its series",
                                        cross=", at the start of its series"),
}


def _margins(study: dict | None) -> Margins:
    try:
        return Margins(**(study or {}).get("margins", {}))
    except TypeError:
        return Margins()


@dataclass
class Report:
    """What the page says, built once (:func:`build`) and rendered as HTML here or as the
    gallery's markdown (:mod:`comparison.report.gallery`)."""

    out: Path
    title: str
    description: str
    provenance: pd.DataFrame
    jobs: str
    setups: pd.DataFrame
    materials: str
    answer_a: pd.DataFrame = field(default_factory=pd.DataFrame)
    answer_b: pd.DataFrame = field(default_factory=pd.DataFrame)
    margins: str = ""
    caveats: list[str] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)
    findings: pd.DataFrame = field(default_factory=pd.DataFrame)
    details: list[str] = field(default_factory=list)  # HTML sections after the findings
    files: list[str] = field(default_factory=list)  # tables beside the page
    commits: dict[str, int] = field(default_factory=dict)  # page.code_commits of the jobs
    remeasured: dict[str, int] = field(default_factory=dict)  # page.code_commits, re-measured

    @property
    def folder(self) -> Path:
        """``out/report``."""
        return self.out / REPORT_DIR


def build(out: Path, margins: Margins | None = None) -> Report:
    """Collect the campaign, write the figures and CSV tables into ``out/report`` and return
    what the page says. ``margins`` default to the study's (``out/campaign.json``)."""
    out = Path(out)
    study = campaign_study(out)
    margins = margins or _margins(study)
    df = job_table(out)
    folder = out / REPORT_DIR
    folder.mkdir(parents=True, exist_ok=True)
    ok = ok_jobs(df)
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    rep = Report(
        out=out, title=(study or {}).get("name") or out.name,
        description=(study or {}).get("description", ""),
        provenance=page.provenance(df, study),
        jobs="Jobs: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        + f" (of {len(df)}).",
        setups=page.setups_table(df, study) if len(df) else pd.DataFrame(),
        materials=page.materials_sentence(df, study) if len(df) else "",
        commits=page.code_commits(df),
        remeasured=page.code_commits(df, "remeasured_by"),
    )
    if len(ok):
        _analyse(rep, ok, df, study, margins)
    bad = df[df["status"] != "ok"] if len(df) else df
    if len(bad):
        rep.details.append("<h2>Failed and missing jobs</h2><p>Listed, never dropped:</p>"
                           + table(bad[["job_id", "setup", "psd", "law", "simulator", "seed",
                                        "status", "failure_reason"]].fillna("")))
    write_text_atomic(folder / "results.csv", df.to_csv(index=False))
    rep.files = ["results.csv"] + [n for n in ("equivalence.csv", "parity.csv", "summary.csv",
                                               "findings.csv", "spread.csv",
                                               "strength.csv", "strength_equivalence.csv",
                                               "strength_spread.csv")
                                   if (folder / n).exists()]
    return rep


def write_report(out: Path, margins: Margins | None = None) -> Path:
    """Write ``out/report/index.html`` with its figures and tables; returns the HTML path."""
    return render_html(build(out, margins))


def render_html(rep: Report) -> Path:
    """Write ``index.html`` of a built report; returns its path."""
    body = [f"<h1>{escape(rep.title)}: YADE against LIGGGHTS, law against law</h1>"]
    if rep.description:
        body.append(paragraph(rep.description))
    body.append("<h2>Provenance</h2>" + table(rep.provenance) + paragraph(rep.jobs))
    if len(rep.setups):
        body.append("<h2>Setups</h2>" + table(rep.setups, SETUP_FORMATS)
                    + paragraph(rep.materials))
    if rep.findings.empty:
        body.append("<p>No finished jobs.</p>")
    else:
        body.append(page.answers(rep.answer_a, rep.answer_b) + paragraph(rep.margins, "note"))
        body.append(page.caveat_list(rep.caveats))
        body.append("<h2>Figures</h2>" + "".join(figure(n, c) for n, c in rep.figures))
        body.append("<h2>The paper's findings, tested per simulator</h2>"
                    + paragraph(FINDINGS_NOTE, "note") + table(rep.findings))
    body += rep.details
    body.append(page.glossary())
    body.append("<p>Data: " + ", ".join(f'<a href="{n}">{n}</a>' for n in rep.files)
                + " (results.csv: one row per job).</p>")
    path = rep.folder / "index.html"
    write_text_atomic(path, html_page(rep.title, "".join(body)))
    return path


#: Display names with units of the stability table's columns.
STABILITY_COLUMNS = {"rayleigh_percent": "timestep (% Rayleigh)",
                     "max_punch_force": "max punch force (N)"}
SETUP_FORMATS = {"punch speed (m/s)": "{:g}", "tolerance (mm)": "{:g}", "% Rayleigh": "{:g}"}
FINDINGS_NOTE = ("agree / disagree / not testable (and why), with the numbers: means over "
                 "seeds per factor level; 'no relationship': least-squares slope p > 0.05; "
                 "'falls': Spearman ρ ≤ −0.8.")


def _analyse(rep: Report, ok: pd.DataFrame, df: pd.DataFrame, study: dict | None,
             margins: Margins) -> None:
    folder = rep.folder
    flags = flagged_unstable(ok)
    eq = equivalence_table(ok, margins)
    write_text_atomic(folder / "equivalence.csv", eq.to_csv(index=False))
    cross = judge_spreads(cross_simulator(ok), spread_ensembles(rep.out))
    if len(cross):
        write_text_atomic(folder / "parity.csv", cross.to_csv(index=False))
    summary = page.summary(ok, flags)
    write_text_atomic(folder / "summary.csv", summary.to_csv(index=False))
    rep.answer_a = page.answer_a(same_law_across_simulators(eq), parity_by_law(cross, str(rep.out)),
                                 page.unstable_counts(ok, flags))
    rep.answer_b = page.answer_b(laws_within_simulator(eq))
    rep.margins = (f"Margins: max force ±{margins.max_punch_force_percent:g} % of the pair's "
                   f"mean, eliminated contacts ±{margins.eliminated_contacts_points:g} points, "
                   f"porosity ±{margins.porosity_points:g} points. Every pair of models and "
                   "metric: equivalence.csv.")
    only = {f: single_simulator_levels(ok, f) for f in FACTORS}
    rep.caveats = page.caveats(ok, study, unstable_sentence(ok), only)
    for factor in FACTORS:
        name = f"effect_{factor}.png"
        if figures.figure_factor(ok, factor, folder / name):
            rep.figures.append((name, FIGURE_CAPTIONS[name] + "." + _CONVENTION + _MARKS))
    if figures.figure_models(ok, folder / "models_by_psd.png"):
        rep.figures.append(("models_by_psd.png", FIGURE_CAPTIONS["models_by_psd.png"] + "."
                            + _MARKS))
    for name, draw in (("force_gap.png", figures.figure_force_gap),
                       ("after_removal.png", figures.figure_after_removal)):
        if draw(ok, rep.out, folder / name):
            rep.figures.append((name, FIGURE_CAPTIONS[name] + "." + _SERIES_MARKS[name]))
    rep.findings = pd.DataFrame([{"finding": f.statement, "simulator": f.simulator,
                                  "verdict": f.verdict, "evidence": f.evidence}
                                 for f in paper_findings(ok)])
    write_text_atomic(folder / "findings.csv", rep.findings.to_csv(index=False))
    rep.details.append(parity_section(cross))
    spreads = spread_table(rep.out)
    if len(spreads):
        write_text_atomic(folder / "spread.csv", spreads.to_csv(index=False))
    rep.details.append(spread_section(spreads))
    rep.details.append(porosity_section(ok))
    rep.details.append(strength_section(ok, rep.out, folder))  # empty without the test
    tc = timestep_convergence(df, rep.out)
    rep.details.append(
        "<h2>Stability and timestep convergence (setups 1–6)</h2>"
        + (table(tc.rename(columns=STABILITY_COLUMNS), {
            "timestep (% Rayleigh)": "{:.1f}", "max punch force (N)": "{:.0f}",
            "force change at dt/2": "{:+.2%}"}) if len(tc) else
           "<p>No finished job of the timestep setups 1–6: dt convergence not measured; "
           "run them, then <code>cohesion-study converge DIR/&lt;job_id&gt;</code>.</p>")
        + paragraph(figure5_paragraph(tc)))
    rep.details.append(
        "<h2>Results per setup, PSD, law and simulator</h2>"
        + paragraph("Mean and standard deviation over seeds (summary.csv).", "note")
        + table(summary, {c: "{:.4g}" for c in summary.columns if c.endswith((" mean", " sd"))}))
