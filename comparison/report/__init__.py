"""The cross-simulator report of a campaign directory.

``write_report(DIR)`` collects the job table (:mod:`comparison.aggregate`) and
writes ``DIR/report/index.html`` with its PNG figures and CSV tables beside it:
one self-contained folder that opens from disk. The page's order is in
:mod:`comparison.report.page`; the statistics in :mod:`comparison.report.stats`
(TOST), the job-by-job parity in :mod:`comparison.report.parity`, the paper's
findings in :mod:`comparison.report.findings`, the figures' conventions in
:mod:`comparison.report.figures`.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from comparison.aggregate import collect
from comparison.campaign import campaign_study
from comparison.io import write_text_atomic
from comparison.report import figures, page
from comparison.report.data import FACTORS, REPORT_DIR, ok_jobs, single_simulator_levels
from comparison.report.findings import paper_findings
from comparison.report.html import escape, figure, paragraph, table
from comparison.report.html import page as html_page
from comparison.report.parity import cross_simulator, parity_by_law, parity_section
from comparison.report.porosity import porosity_section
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
from comparison.study import Margins

__all__ = ["REPORT_DIR", "write_report"]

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
                         "deviation over those jobs",
    "force_gap.png": "Punch force against punch gap during compaction",
    "after_removal.png": "Contacts, compact height and kinetic energy against time from "
                         "matrix removal; dotted: the two instants the eliminated contacts "
                         "are counted at",
}
_CONVENTION = (" Colour: law; solid line LIGGGHTS, dashed YADE; line: mean over seeds, band: "
               "range over seeds (none: one seed).")


def _margins(study: dict | None) -> Margins:
    try:
        return Margins(**(study or {}).get("margins", {}))
    except TypeError:
        return Margins()


def write_report(out: Path, margins: Margins | None = None) -> Path:
    """Write ``out/report/index.html`` with its figures and tables; returns the HTML path.

    ``margins`` default to the study's that ``out/campaign.json`` records."""
    out = Path(out)
    study = campaign_study(out)
    margins = margins or _margins(study)
    df = collect(out)
    report = out / REPORT_DIR
    report.mkdir(parents=True, exist_ok=True)
    ok = ok_jobs(df)
    flags = flagged_unstable(ok) if len(ok) else pd.Series(dtype=bool)
    title = (study or {}).get("name") or out.name
    body = [f"<h1>{escape(title)}: YADE against LIGGGHTS, law against law</h1>"]
    if study and study.get("description"):
        body.append(paragraph(study["description"]))
    body.append("<h2>Provenance</h2>" + table(page.provenance(df, study)))
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    body.append(paragraph("Jobs: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
                          + f" (of {len(df)})."))
    if len(df):
        body.append("<h2>Setups</h2>" + table(page.setups_table(df, study), {
            "punch speed (m/s)": "{:g}", "tolerance (mm)": "{:g}", "% Rayleigh": "{:g}"})
            + paragraph(page.materials_sentence(df, study)))
    if ok.empty:
        body.append("<p>No finished jobs.</p>")
    else:
        body.append(_analysis(ok, df, out, report, study, margins, flags))
    bad = df[df["status"] != "ok"] if len(df) else df
    if len(bad):
        body.append("<h2>Failed and missing jobs</h2><p>Listed, never dropped:</p>" + table(
            bad[["job_id", "setup", "psd", "law", "simulator", "seed", "status",
                 "failure_reason"]].fillna("")))
    body.append(page.glossary())
    write_text_atomic(report / "results.csv", df.to_csv(index=False))
    links = ["results.csv"] + [n for n in ("equivalence.csv", "parity.csv", "summary.csv")
                               if (report / n).exists()]
    body.append("<p>Data: " + ", ".join(f'<a href="{n}">{n}</a>' for n in links)
                + " (results.csv: one row per job).</p>")
    path = report / "index.html"
    write_text_atomic(path, html_page(title, "".join(body)))
    return path


def _analysis(ok: pd.DataFrame, df: pd.DataFrame, out: Path, report: Path,
              study: dict | None, margins: Margins, flags: pd.Series) -> str:
    eq = equivalence_table(ok, margins)
    write_text_atomic(report / "equivalence.csv", eq.to_csv(index=False))
    cross = cross_simulator(ok)
    if len(cross):
        write_text_atomic(report / "parity.csv", cross.to_csv(index=False))
    summary = page.summary(ok, flags)
    write_text_atomic(report / "summary.csv", summary.to_csv(index=False))
    parts = [page.answers(same_law_across_simulators(eq), laws_within_simulator(eq),
                          parity_by_law(cross), page.unstable_counts(ok, flags))]
    parts.append(paragraph(
        f"Margins: max force ±{margins.max_punch_force_percent:g} % of the pair's mean, "
        f"eliminated contacts ±{margins.eliminated_contacts_points:g} points, porosity "
        f"±{margins.porosity_points:g} points. Every pair of models and metric: "
        "equivalence.csv.", "note"))
    only = {f: single_simulator_levels(ok, f) for f in FACTORS}
    parts.append(page.caveat_list(page.caveats(ok, study, unstable_sentence(ok), only)))
    drawn = []
    for factor in FACTORS:
        name = f"effect_{factor}.png"
        if figures.figure_factor(ok, factor, report / name):
            drawn.append(name)
    if figures.figure_models(ok, report / "models_by_psd.png"):
        drawn.append("models_by_psd.png")
    if figures.figure_force_gap(ok, out, report / "force_gap.png"):
        drawn.append("force_gap.png")
    if figures.figure_after_removal(ok, out, report / "after_removal.png"):
        drawn.append("after_removal.png")
    parts.append("<h2>Figures</h2>" + "".join(
        figure(n, FIGURE_CAPTIONS[n] + ("." if n == "models_by_psd.png" else "." + _CONVENTION))
        for n in drawn))
    findings = paper_findings(ok)
    parts.append("<h2>The paper's findings, tested per simulator</h2>"
                 + paragraph("agree / disagree / not testable (and why), with the numbers: "
                             "means over seeds per factor level; 'no relationship': "
                             "least-squares slope p > 0.05; 'falls': Spearman ρ ≤ −0.8.",
                             "note")
                 + table(pd.DataFrame([{"finding": f.statement, "simulator": f.simulator,
                                        "verdict": f.verdict, "evidence": f.evidence}
                                       for f in findings])))
    parts.append(parity_section(cross))
    parts.append(porosity_section(ok))
    tc = timestep_convergence(df, out)
    parts.append(
        "<h2>Stability and timestep convergence (setups 1–6)</h2>"
        + (table(tc, {"rayleigh_percent": "{:.1f}", "max_punch_force": "{:.0f}",
                      "force change at dt/2": "{:+.2%}"}) if len(tc) else
           "<p>No finished job of the timestep setups 1–6: dt convergence not measured; "
           "run them, then <code>cohesion-study converge DIR/&lt;job_id&gt;</code>.</p>")
        + paragraph(figure5_paragraph(tc)))
    parts.append("<h2>Results per setup, PSD, law and simulator</h2>" + paragraph(
        "Mean and standard deviation over seeds (summary.csv).", "note")
        + table(summary, {c: "{:.4g}" for c in summary.columns if c.endswith((" mean", " sd"))}))
    return "".join(parts)
