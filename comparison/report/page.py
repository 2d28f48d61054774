"""The report page: the study, its provenance and setups, the two answers, then the rest.

Order, so that a researcher has the answer in two minutes: title and
provenance; the setups; (a) is each law the same in both codes, (b) which laws
are equivalent within each code; the caveats that apply; the figures; the
paper's findings with verdicts; then the details (job-by-job parity,
porosity, stability, failed jobs) and a glossary. Every table gives units;
long tables are CSV files beside the page.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from comparison.report.data import METRICS, SIMULATOR_NAMES, law_order
from comparison.report.html import escape, table

GLOSSARY = {
    "MP, UD, ND": "the paper's particle size distributions: monosized (2.1 mm), uniform by "
                  "mass over ten classes 1.2–3.0 mm, normal (mean 2.1 mm, sd 0.4 mm)",
    "SJKR": "simplified JKR cohesion of LIGGGHTS (cohesion model sjkr): F = k·A with the "
            "contact area of the two spheres' intersection circle (paper Eq. 13)",
    "SJKR2": "LIGGGHTS's sjkr2: F = k·A with A = 2πδR* (Eq. 14)",
    "linear": "EDEM's linear cohesion, F = k·A with A = 2πδR* (Eq. 14); here in both codes",
    "k": "cohesion energy density (J/m³) of F = k·A",
    "TOST": "two one-sided tests: the mean difference over matched seeds is equivalent "
            "when its 90 % confidence interval lies inside ± the margin, different when it "
            "lies wholly outside, else inconclusive",
    "matched jobs": "jobs of the same setup, PSD and seed: they start from the same initial "
                    "packing (and, with creation: shared, the same settled bed)",
    "creation": "per-simulator: each code settles its own bed, as the paper; shared: one code "
                "settles it and both compact the same bed",
    "factory": "the cylinder the particles are created in (20 mm × 25 mm inside the die)",
    "eliminated contacts": "100 × (contacts 0.01 s after matrix removal − contacts 0.05 s "
                           "after) / contacts at 0.01 s; positive when contacts are lost, "
                           "negative when the compact gains contacts",
    "max punch force": "the largest upper-punch force during compaction (N)",
    "porosity": "in percent everywhere in this report; definitions in the porosity section",
    "cost": "wall time of the job (s) on the machine in the provenance table",
    "unstable": "a job whose kinetic energy grew without a matching punch work",
}


def _unique(df: pd.DataFrame, col: str) -> str:
    if col not in df:
        return "–"
    vals = sorted({str(v) for v in df[col].dropna()})
    return ", ".join(vals) if vals else "–"


def code_commits(df: pd.DataFrame, column: str = "git_commit") -> dict[str, int]:
    """The git commits the finished and failed jobs ran on (their records' ``git_commit``;
    ``+dirty``: a checkout with uncommitted changes), with how many jobs each, most first;
    ``column="remeasured_by"``: the commits that re-measured them
    (``python -m comparison.measure.remeasure``)."""
    if column not in df or "status" not in df:
        return {}
    done = df.loc[df["status"].isin(["ok", "failed"]), column].dropna().astype(str)
    counts = done.value_counts()
    return {str(c): int(n) for c, n in sorted(counts.items(), key=lambda cn: (-cn[1], cn[0]))}


def short_commit(commit: str) -> str:
    """A commit as 12 hex digits, its ``+dirty`` kept."""
    head, plus, rest = commit.partition("+")
    return head[:12] + plus + rest


def provenance(df: pd.DataFrame, study: dict[str, Any] | None) -> pd.DataFrame:
    """Versions, commits, dates and machines of the finished jobs."""
    done = df[df["status"].isin(["ok", "failed"])]
    commits = code_commits(df)
    rows = [("study", (study or {}).get("name", "–")),
            ("cohesion-study version", _unique(done, "package_version")),
            ("git commit", ", ".join(short_commit(c) for c in sorted(commits)) or "–")]
    for sim in ("liggghts", "yade"):
        g = done[done["simulator"] == sim]
        if len(g):
            rows.append((f"{SIMULATOR_NAMES[sim]} version", _unique(g, "simulator_version")))
    started = pd.to_datetime(done["started"], errors="coerce", utc=True).dropna() \
        if "started" in done else pd.Series(dtype="datetime64[ns, UTC]")
    finished = pd.to_datetime(done["finished"], errors="coerce", utc=True).dropna() \
        if "finished" in done else started
    if len(started):
        rows.append(("run", f"{started.min():%Y-%m-%d %H:%M} – {finished.max():%Y-%m-%d %H:%M}"
                            " UTC"))
    rows.append(("machine (host)", _unique(done, "host")))
    rows.append(("threads per job", _unique(done, "threads")))
    rows.append(("creation", _unique(done, "creation")))
    return pd.DataFrame(rows, columns=["item", "value"])


def setups_table(df: pd.DataFrame, study: dict[str, Any] | None) -> pd.DataFrame:
    """One row per setup of the study (or of the jobs): the factors and what ran."""
    rows = []
    setups = (study or {}).get("setups") or [
        {"id": int(k), "punch_speed": g["punch_speed"].iloc[0], "tolerance": g["tolerance"].iloc[0],
         "rayleigh_percent": g["rayleigh_percent"].iloc[0],
         "timestep": dict(zip(g["psd"], g["timestep"], strict=False))}
        for k, g in df.groupby("setup")]
    for s in setups:
        jobs = df[df["setup"] == s["id"]]
        ran = {sim: int(((jobs["simulator"] == sim) & (jobs["status"] == "ok")).sum())
               for sim in ("liggghts", "yade")}
        rows.append({
            "setup": s["id"], "punch speed (m/s)": float(s["punch_speed"]),
            "timestep (s)": ", ".join(f"{p} {float(t):g}" for p, t in s["timestep"].items()),
            "% Rayleigh": s.get("rayleigh_percent"),
            "tolerance (mm)": 1000.0 * float(s["tolerance"]),
            "die sides": _unique(jobs, "n_facets_matrix") if "n_facets_matrix" in jobs else None,
            "PSDs run": _unique(jobs[jobs["status"] == "ok"], "psd"),
            "finished LIGGGHTS jobs": ran["liggghts"], "finished YADE jobs": ran["yade"],
        })
    out = pd.DataFrame(rows)
    return out.drop(columns=["die sides"]) if out["die sides"].isna().all() else out


def materials_sentence(df: pd.DataFrame, study: dict[str, Any] | None) -> str:
    """Particles per PSD, materials and contact parameters in one paragraph."""
    parts = []
    if "n_particles" in df:
        n = df.dropna(subset=["n_particles"]).groupby("psd")["n_particles"].first()
        parts.append("particles: " + ", ".join(f"{p} {int(v)}" for p, v in n.items()))
    if study:
        mats = study.get("materials", {})
        parts.append("materials: " + "; ".join(
            f"{k} ρ {v['density']:g} kg/m³, E {v['young']:.3g} Pa, ν {v['poisson']:g}"
            for k, v in mats.items()))
        mix = study.get("mixture", {})
        parts.append("mixture by mass: " + ", ".join(f"{k} {v:g}" for k, v in mix.items()))
        i = study.get("interactions", {})
        parts.append(f"cohesion energy density k {i.get('cohesion_energy_density', 0):.3g} J/m³, "
                     f"friction {i.get('friction')}, restitution {i.get('restitution')}, wall "
                     f"cohesion {'on' if i.get('wall_cohesion') else 'off'}")
    return "; ".join(parts) + "."


def caveats(ok: pd.DataFrame, study: dict[str, Any] | None, unstable: str,
            only: dict[str, dict[str, list[str]]]) -> list[str]:
    """The documentation's caveats where they apply to this campaign."""
    out = [unstable]
    inter = (study or {}).get("interactions", {})
    if inter:
        out.append("Normal force: " + (
            "Hertz + damping is clipped at ≥ 0 in both codes (clip_normal_force: true)."
            if inter.get("clip_normal_force") else
            "Hertz + damping is not clipped (clip_normal_force: false): the viscous part may "
            "attract at the end of a contact, as LIGGGHTS 3.8 and EDEM compute it; YADE's "
            "Mindlin would clip it, the harness does not let it (docs/explanation/parity.md, "
            "\"Normal force\")."))
    process = (study or {}).get("process", {})
    gap = process.get("compaction_gap")
    if gap and {"solid_volume", "cross_section_area"} <= set(ok.columns) and len(ok):
        for psd, g in ok.groupby("psd"):
            solid = float((g["solid_volume"] / (g["cross_section_area"] * gap)).mean())
            if solid > 0.64:
                out.append(f"Geometry ({psd}): the spheres' volume is {100 * solid:.1f} % of the "
                           f"cavity at the {1000 * gap:g} mm gap, above random close packing "
                           "(64 %): the compact is squeezed into large overlaps and its "
                           "porosity at max compaction cannot be the paper's (porosity "
                           "section).")
    for factor, per_psd in only.items():
        for psd, levels in per_psd.items():
            if levels:
                out.append(f"{factor.replace('_', ' ')} ({psd}): " + ", ".join(levels)
                           + " ran in one simulator only; figures and findings of the other "
                           "simulator leave them out.")
    for rule in (study or {}).get("include") or []:
        if rule.get("note"):
            out.append(f"Selection: {rule['note']}.")
    out.append("Cost is each job's wall time: jobs that ran side by side (run --jobs N) or "
               "beside other work shared the cores, so a cost difference below ~20 % between "
               "jobs of different runs is not a finding; the steps each job took "
               "(results.csv: n_steps) are exact.")
    if process.get("creation") == "shared":
        out.append("creation: shared — one settled bed per law and seed, compacted in both "
                   "codes: a YADE − LIGGGHTS difference is the contact models', not the beds'.")
    return out


#: Column names (with units) of the answers' metric columns.
ANSWER_COLUMNS = {m: METRICS[m][0] for m in METRICS}


def answer_a(a: pd.DataFrame, parity: dict[str, str],
             unstable_by: dict[tuple[str, str], int]) -> pd.DataFrame:
    """Question (a), one row per law: YADE − LIGGGHTS verdicts, bulk parity, stability."""
    if a.empty:
        return a
    a = a.copy()
    a["bulk parity (job by job)"] = [parity.get(law, "–") for law in a["law"]]
    a["unstable jobs (LIGGGHTS, YADE)"] = [
        f"{unstable_by.get((law, 'liggghts'), 0)}, {unstable_by.get((law, 'yade'), 0)}"
        for law in a["law"]]
    return a.rename(columns=ANSWER_COLUMNS)


def answer_b(b: pd.DataFrame) -> pd.DataFrame:
    """Question (b), one row per simulator and pair of laws."""
    if b.empty:
        return b
    return b.assign(simulator=[SIMULATOR_NAMES.get(s, s) for s in b["simulator"]]).rename(
        columns=ANSWER_COLUMNS)


#: What the two answers' tables hold (HTML page and gallery).
ANSWER_A_NOTE = ("YADE − LIGGGHTS over matched jobs (same setup, PSD and seed), TOST at the "
                 "study's margins (force in N; eliminated contacts and porosity in points; "
                 "90 % CI in brackets).")
ANSWER_B_NOTE = ("The paper's question (SJKR2 ≈ linear?), asked in each code: first law − "
                 "second law over matched jobs.")
QUESTION_A = "(a) Is each law the same in both codes?"
QUESTION_B = "(b) Which laws are equivalent within each code?"


def answers(a: pd.DataFrame, b: pd.DataFrame) -> str:
    """The two questions and their tables (HTML)."""
    text = ["<h2>The answers</h2>", f"<h3>{QUESTION_A}</h3>"]
    text.append(f"<p>{ANSWER_A_NOTE}</p>" + table(a) if len(a) else
                "<p>Not testable: no law finished in both simulators.</p>")
    text.append(f"<h3>{QUESTION_B}</h3>")
    text.append(f"<p>{ANSWER_B_NOTE}</p>" + table(b) if len(b) else
                "<p>Not testable: fewer than two laws in a simulator.</p>")
    return "".join(text)


def glossary() -> str:
    """The glossary as a definition list."""
    return "<h2>Glossary</h2><dl>" + "".join(
        f"<dt>{escape(k)}</dt><dd>{escape(v)}</dd>" for k, v in GLOSSARY.items()) + "</dl>"


def caveat_list(items: list[str]) -> str:
    """The caveats as a list."""
    return "<h2>Read with</h2><ul>" + "".join(f"<li>{escape(c)}</li>" for c in items) + "</ul>"


def unstable_counts(ok: pd.DataFrame, flags: pd.Series) -> dict[tuple[str, str], int]:
    """(law, simulator) -> finished jobs flagged unstable."""
    return {(str(k[0]), str(k[1])): int(v) for k, v in
            ok.assign(_u=flags).groupby(["law", "simulator"])["_u"].sum().items()}


def summary(ok: pd.DataFrame, flags: pd.Series) -> pd.DataFrame:
    """Per setup, PSD, law and simulator: mean, sd and count over seeds, with units."""
    cols = {"max_punch_force": "max punch force (N)",
            "eliminated_contacts_percent": "eliminated contacts (%)",
            "porosity_initial": "porosity of the poured bed (%)",
            "porosity_final": "porosity at max compaction (%)", "wall_time": "cost (s)"}
    g = ok.groupby(["setup", "psd", "law", "simulator"])[list(cols)]
    out = g.mean().rename(columns={k: f"{v} mean" for k, v in cols.items()})
    sd = g.std().rename(columns={k: f"{v} sd" for k, v in cols.items()})
    out = out.join(sd)
    out["seeds"] = g.size()
    out["unstable jobs"] = ok.assign(_u=flags).groupby(
        ["setup", "psd", "law", "simulator"])["_u"].sum()
    order = [c for k in cols.values() for c in (f"{k} mean", f"{k} sd")]
    order += ["seeds", "unstable jobs"]
    out = out[order].reset_index()
    key = {law: i for i, law in enumerate(law_order(out["law"]))}
    return out.sort_values(["setup", "psd", "law", "simulator"],
                           key=lambda s: s.map(key) if s.name == "law" else s).reset_index(
        drop=True)

