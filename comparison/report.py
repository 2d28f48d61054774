"""The comparison report: figures, equivalence table, the paper's findings checked.

Every porosity is printed in percent (the records hold fractions); the porosity
section sets each definition of :mod:`comparison.results` next to the paper's
numbers and works out which the paper's numbers can be.

``write_report(DIR)`` collects the job table (:mod:`comparison.aggregate`) and
writes ``DIR/report/index.html`` with its PNG figures beside it: one
self-contained folder that opens from disk.

Equivalence (two one-sided tests, TOST): for each pair of models — law A in
simulator X against law B in simulator Y — and each metric, the jobs are
matched by (setup, PSD, seed) (matched jobs start from the same initial
packing), d = A − B per match, and the mean of d gets a 90 % t confidence
interval. Against the study's margin ±m the verdict is *equivalent* when the
interval lies inside (−m, m) (TOST at α = 0.05, p from statsmodels),
*different* when it lies entirely outside [−m, m], else *inconclusive*.
Margins: max punch force ±``max_punch_force_percent`` % of the pair's mean,
eliminated contacts ±``eliminated_contacts_points`` points, porosity
±``porosity_points`` points.
"""

from __future__ import annotations

import html
import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison import results
from comparison.aggregate import collect
from comparison.io import write_text_atomic

REPORT_DIR = "report"
METRICS = {
    "max_punch_force": ("max punch force", "N"),
    "eliminated_contacts_percent": ("eliminated contacts", "%"),
    "porosity_final": ("porosity at max compaction", "%"),
    "wall_time": ("computational cost", "s"),
}
#: The paper's porosities for setup 16 (§3.4), percent: initial, final.
PAPER_POROSITY = {"MP": (54.5, 44.7), "UD": (52.5, 42.0), "ND": (53.8, 43.5)}
FACTORS = {
    # name: (setups, x column, x label, log x)
    "timestep": ((1, 2, 3, 4, 5, 6), "rayleigh_percent", "timestep (% Rayleigh)", False),
    "tolerance": ((7, 2, 8, 9), "tolerance_mm", "conversion tolerance (mm)", True),
    "punch_speed": ((10, 11, 12, 13, 14, 15, 16, 2, 17), "punch_speed",
                    "punch speed (m/s)", True),
}


@dataclass(frozen=True)
class Margins:
    """Equivalence margins (the study file's ``margins``)."""

    max_punch_force_percent: float = 5.0
    eliminated_contacts_points: float = 1.0
    porosity_points: float = 1.0


def model_name(law: str, simulator: str) -> str:
    """``sjkr2/liggghts``."""
    return f"{law}/{simulator}"


def ok_jobs(df: pd.DataFrame) -> pd.DataFrame:
    """Finished jobs with every porosity as a percentage and the tolerance in mm."""
    ok = df[df["status"] == "ok"].copy()
    porosities = [c for c in ok.columns if c.startswith("porosity_")]
    for col in ["max_punch_force", "eliminated_contacts_percent", *porosities, "wall_time",
                "rayleigh_percent", "tolerance", "punch_speed", "compact_height",
                "compact_radius", "solid_volume", "cross_section_area"]:
        if col in ok:
            ok[col] = pd.to_numeric(ok[col], errors="coerce")
    for col in porosities:
        ok[col] = 100.0 * ok[col]
    if {"compact_height", "solid_volume", "cross_section_area"} <= set(ok.columns):
        ok["porosity_compact_in_die"] = 100.0 * (1.0 - ok["solid_volume"] / (
            ok["cross_section_area"] * ok["compact_height"]))
    ok["tolerance_mm"] = 1000.0 * ok["tolerance"]
    ok["model"] = [model_name(a, b) for a, b in zip(ok["law"], ok["simulator"], strict=True)]
    return ok


# ---------------------------------------------------------------- equivalence


def tost(d: np.ndarray, margin: float) -> dict[str, Any]:
    """Mean, 90 % CI, TOST p-value and verdict for paired differences ``d``."""
    from scipy import stats
    from statsmodels.stats.weightstats import ttost_paired

    d = np.asarray(d, dtype=float)
    n = d.size
    out: dict[str, Any] = {"n": n, "mean_diff": float(d.mean()) if n else math.nan,
                           "ci_low": math.nan, "ci_high": math.nan, "p_tost": math.nan,
                           "margin": margin}
    if n < 2:
        out["verdict"] = "inconclusive"
        out["note"] = "fewer than 2 matched seeds"
        return out
    sd = float(d.std(ddof=1))
    half = float(stats.t.ppf(0.95, n - 1)) * sd / math.sqrt(n)
    lo, hi = out["mean_diff"] - half, out["mean_diff"] + half
    out.update(ci_low=lo, ci_high=hi)
    if sd == 0.0:  # the limit of the p-value as sd -> 0: t = (mean -+ margin) / 0
        dist = abs(out["mean_diff"])
        out["p_tost"] = 0.0 if dist < margin else 0.5 if dist == margin else 1.0
    else:
        out["p_tost"] = float(ttost_paired(d, np.zeros_like(d), -margin, margin)[0])
    if -margin < lo and hi < margin:
        out["verdict"] = "equivalent"
    elif hi < -margin or lo > margin:
        out["verdict"] = "different"
    else:
        out["verdict"] = "inconclusive"
    out["note"] = ""
    return out


def equivalence_table(ok: pd.DataFrame, margins: Margins) -> pd.DataFrame:
    """One row per model pair and metric (pooled over setups and PSDs, paired by seed)."""
    rows = []
    models = sorted(ok["model"].unique())
    key = ["setup", "psd", "seed"]
    for a, b in itertools.combinations(models, 2):
        for metric in ("max_punch_force", "eliminated_contacts_percent", "porosity_final"):
            left = ok[ok["model"] == a].set_index(key)[metric].dropna()
            right = ok[ok["model"] == b].set_index(key)[metric].dropna()
            both = left.to_frame("a").join(right.to_frame("b"), how="inner")
            if metric == "max_punch_force":
                scale = float(np.mean(np.abs(both.to_numpy()))) if len(both) else 0.0
                margin = margins.max_punch_force_percent / 100.0 * scale
            elif metric == "eliminated_contacts_percent":
                margin = margins.eliminated_contacts_points
            else:
                margin = margins.porosity_points
            res = tost((both["a"] - both["b"]).to_numpy(), margin)
            rows.append({"model_a": a, "model_b": b, "metric": metric, **res})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- bulk parity

#: Bulk-parity targets, YADE against LIGGGHTS on the same job (same law, setup, PSD,
#: seed and creation): metric -> (unit of the difference, tolerance).
PARITY = {
    "max_punch_force": ("% of LIGGGHTS", 2.0),
    "eliminated_contacts_percent": ("points", 0.5),
    "porosity_final": ("points", 0.5),
}
PAIR_KEY = ["creation", "setup", "psd", "law", "seed"]


def cross_simulator(ok: pd.DataFrame) -> pd.DataFrame:
    """YADE − LIGGGHTS per matched job (same creation, setup, PSD, law and seed).

    Columns ``<metric>_yade``, ``<metric>_liggghts``, ``d_<metric>`` (the force in
    percent of LIGGGHTS's, the others in points) and ``parity`` (every difference
    within :data:`PARITY`).
    """
    if ok.empty or not {"yade", "liggghts"} <= set(ok["simulator"]):
        return pd.DataFrame()
    frame = ok.copy()
    frame["creation"] = frame["creation"].fillna("per-simulator")
    sides = {
        sim: frame[frame["simulator"] == sim].set_index(PAIR_KEY)[list(PARITY)]
        for sim in ("yade", "liggghts")
    }
    both = sides["yade"].merge(sides["liggghts"], how="inner", left_index=True,
                               right_index=True, suffixes=("_yade", "_liggghts"))  # fmt: skip
    if both.empty:
        return pd.DataFrame()
    within = np.ones(len(both), dtype=bool)
    for metric, (_, tol) in PARITY.items():
        y, g = both[f"{metric}_yade"], both[f"{metric}_liggghts"]
        d = 100.0 * (y - g) / g if metric == "max_punch_force" else y - g
        both[f"d_{metric}"] = d
        within &= (d.abs() <= tol).to_numpy()
    both["parity"] = np.where(within, "ok", "outside")
    return both.reset_index().sort_values(PAIR_KEY, kind="stable").reset_index(drop=True)


def settling_effect(cross: pd.DataFrame) -> pd.DataFrame:
    """What settling adds: the YADE − LIGGGHTS difference per-simulator minus shared.

    One row per (setup, PSD, law, seed) run under both creation protocols: the
    shared difference is the contact models' alone (one settled bed), the
    per-simulator one adds each code's own settling.
    """
    if cross.empty or not {"shared", "per-simulator"} <= set(cross["creation"]):
        return pd.DataFrame()
    key = ["setup", "psd", "law", "seed"]
    cols = [f"d_{m}" for m in PARITY]
    shared = cross[cross["creation"] == "shared"].set_index(key)[cols]
    own = cross[cross["creation"] == "per-simulator"].set_index(key)[cols]
    both = own.merge(shared, how="inner", left_index=True, right_index=True,
                     suffixes=("_per_simulator", "_shared"))
    for c in cols:
        both[f"{c}_settling"] = both[f"{c}_per_simulator"] - both[f"{c}_shared"]
    return both.reset_index()


def _parity_section(ok: pd.DataFrame) -> str:
    cross = cross_simulator(ok)
    if cross.empty:
        return ("<h2>YADE against LIGGGHTS, job by job</h2><p>No job finished in both "
                "simulators.</p>")
    tol = "; ".join(f"{m.replace('_', ' ')} within {t:g} {u}" for m, (u, t) in PARITY.items())
    n_ok = int((cross["parity"] == "ok").sum())
    fmt = {c: "{:.4g}" for c in cross.columns if c not in [*PAIR_KEY, "parity"]}
    text = (
        "<h2>YADE against LIGGGHTS, job by job</h2>"
        f"<p>Matched jobs: the same law, setup, PSD, seed and creation protocol. Parity "
        f"targets: {html.escape(tol)}. {n_ok} of {len(cross)} matched pairs are within "
        "every target. With <code>creation: shared</code> both codes compact the same "
        "settled bed, so a difference there is the contact models' (or the harness's); "
        "per-simulator creation adds each code's own settling.</p>" + _table(cross, fmt)
    )
    d_cols = [f"d_{m}" for m in PARITY]
    means = cross.groupby(["creation", "setup", "psd", "law"])[d_cols].agg(["mean", "count"])
    means.columns = [f"{a} {b}" for a, b in means.columns]
    text += ("<h3>Mean over seeds</h3><p>A single pair carries both codes' chaos: the "
             "compacted bed amplifies any difference (a 1e-12 m displacement of one particle "
             "moves LIGGGHTS's own max force by about 1 % and its eliminated contacts by about "
             "a point), so the seed mean is the better estimate of what the models differ "
             "by; the TOST table below tests it.</p>"
             + _table(means.reset_index(), dict.fromkeys(means.columns, "{:.3g}")))
    effect = settling_effect(cross)
    if not effect.empty:
        fmt = {c: "{:.3g}" for c in effect.columns if c.startswith("d_")}
        text += ("<h3>What settling adds</h3><p>The YADE − LIGGGHTS difference with "
                 "per-simulator creation minus the same difference from the shared bed: "
                 "the part of the cross-simulator difference that the settling stage "
                 "makes.</p>" + _table(effect, fmt))
    return text


# ---------------------------------------------------------------- paper findings


@dataclass(frozen=True)
class Finding:
    """One of the paper's statements and what our data say."""

    statement: str
    verdict: str  # agree | disagree | not testable
    evidence: str


def _means(ok: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Mean of ``metric`` per (law, simulator, psd) over setups and seeds."""
    return ok.groupby(["law", "simulator", "psd"])[metric].mean().reset_index()


def paper_findings(ok: pd.DataFrame) -> list[Finding]:
    """Check the paper's findings (§3, Figure 8) against our results."""
    out: list[Finding] = []
    force = _means(ok, "max_punch_force")
    sims = sorted(ok["simulator"].unique())
    laws_present = set(ok["law"])

    def by(law: str, sim: str) -> pd.Series:
        sel = force[(force["law"] == law) & (force["simulator"] == sim)]
        return sel.set_index("psd")["max_punch_force"]

    if {"sjkr2", "linear"} <= laws_present:
        diffs = []
        for s1, s2 in itertools.product(sims, sims):
            d = (by("sjkr2", s1) - by("linear", s2)).abs().dropna()
            if len(d):
                diffs.append((float(d.max()), f"sjkr2/{s1} vs linear/{s2}"))
        worst = max(diffs) if diffs else None
        out.append(Finding(
            "SJKR2 and linear cohesion max forces differ by < 150 N",
            "not testable" if worst is None else ("agree" if worst[0] < 150 else "disagree"),
            "no matched data" if worst is None else
            "largest mean difference over PSDs: " + "; ".join(
                f"{name}: {v:.0f} N" for v, name in sorted(diffs, reverse=True)),
        ))
        others = [law for law in ("sjkr2", "linear") if law in laws_present]
        if "sjkr" in laws_present:
            gaps = []
            for s1, s2, other in itertools.product(sims, sims, others):
                d = (by("sjkr", s1) - by(other, s2)).abs().dropna()
                if len(d):
                    gaps.append((float(d.min()), f"sjkr/{s1} vs {other}/{s2}"))
            least = min(gaps) if gaps else None
            out.append(Finding(
                "SJKR max forces differ from the other laws by > 250 N",
                "not testable" if least is None else ("agree" if least[0] > 250 else "disagree"),
                "no matched data" if least is None else
                "smallest mean difference over PSDs: " + "; ".join(
                    f"{name}: {v:.0f} N" for v, name in sorted(gaps)),
            ))
    elim = ok.groupby(["law", "simulator"])["eliminated_contacts_percent"].mean()
    if "sjkr" in laws_present and len(laws_present - {"sjkr"}):
        sj = elim[elim.index.get_level_values(0) == "sjkr"]
        rest = elim[elim.index.get_level_values(0) != "sjkr"]
        agree = bool((sj > 3.0).all() and (rest < 1.5).all())
        out.append(Finding(
            "mean eliminated contacts > 3 % for SJKR and < 1.5 % for the others",
            "agree" if agree else "disagree",
            ", ".join(f"{law}/{sim}: {v:.2f} %" for (law, sim), v in elim.items()),
        ))
    psds = set(ok["psd"])
    if {"MP", "UD", "ND"} <= psds:
        f = ok.groupby(["law", "simulator", "psd"])["max_punch_force"].mean().unstack()
        order = bool(((f["MP"] > f["UD"]) & (f["UD"] > f["ND"])).all())
        out.append(Finding("max force order MP > UD > ND", "agree" if order else "disagree",
                           "; ".join(f"{i[0]}/{i[1]}: MP {r.MP:.0f}, UD {r.UD:.0f}, "
                                     f"ND {r.ND:.0f} N" for i, r in f.iterrows())))
        c = ok.groupby(["law", "simulator", "psd"])["wall_time"].mean().unstack()
        order = bool(((c["MP"] < c["ND"]) & (c["ND"] < c["UD"])).all())
        out.append(Finding("computational cost order MP < ND < UD",
                           "agree" if order else "disagree",
                           "; ".join(f"{i[0]}/{i[1]}: MP {r.MP:.0f}, ND {r.ND:.0f}, "
                                     f"UD {r.UD:.0f} s" for i, r in c.iterrows())))
    else:
        out.append(Finding("max force order MP > UD > ND; cost order MP < ND < UD",
                           "not testable", "needs the MP, UD and ND PSDs"))
    ts = ok[ok["setup"].isin(FACTORS["timestep"][0])]
    if ts["setup"].nunique() >= 4:
        verdicts = []
        for (law, sim, psd), g in ts.groupby(["law", "simulator", "psd"]):
            m = g.groupby("rayleigh_percent")["max_punch_force"].mean().sort_index()
            low = m[m.index <= 16.0]
            high = m[m.index > 16.0]
            flat = len(low) >= 2 and (low.max() - low.min()) <= 0.05 * low.mean()
            falling = len(high) >= 1 and high.iloc[-1] < low.iloc[-1]
            verdicts.append((flat and falling, f"{law}/{sim}/{psd}: "
                             + ", ".join(f"{x:.0f}%→{v:.0f} N" for x, v in m.items())))
        out.append(Finding("max force flat up to ~15 % Rayleigh, falling beyond",
                           "agree" if all(v for v, _ in verdicts) else "disagree",
                           "; ".join(e for _, e in verdicts)))
    else:
        out.append(Finding("max force flat up to ~15 % Rayleigh, falling beyond",
                           "not testable", "needs the timestep setups 1–6"))
    s16 = ok[ok["setup"] == 16]
    if len(s16):
        parts, agree = [], True
        for psd, g in s16.groupby("psd"):
            pi, pf = g["porosity_initial"].mean(), g["porosity_final"].mean()
            paper = PAPER_POROSITY.get(psd)
            if paper:
                agree &= abs(pi - paper[0]) <= 2.0 and abs(pf - paper[1]) <= 2.0
                parts.append(f"{psd}: ours {pi:.1f} → {pf:.1f} %, paper {paper[0]} → "
                             f"{paper[1]} %")
        out.append(Finding("porosities of §3.4 (setup 16; within 2 points)",
                           "agree" if agree and parts else "disagree" if parts else
                           "not testable", "; ".join(parts) or "no PSD of the paper"))
    else:
        out.append(Finding("porosities of §3.4", "not testable", "needs setup 16"))
    return out


# ---------------------------------------------------------------- porosity, every definition

#: Every porosity a reader could mean: column -> (state, volume, solid, paper's number
#: it is compared with: "initial" before compaction, "final" after).
POROSITIES = {
    "porosity_factory": ("initial packing", "the factory region", "sphere volumes",
                         "initial"),
    "porosity_initial": ("poured bed", "die area × bed top", "union", "initial"),
    "porosity_nominal_initial": ("poured bed", "die area × bed top", "sphere volumes",
                                 "initial"),
    "porosity_final": ("at the 8 mm gap", "die area × punch gap", "union", "final"),
    "porosity_nominal_final": ("at the 8 mm gap", "die area × punch gap", "sphere volumes",
                               "final"),
    "porosity_nominal_retraction": ("after retraction (punch at 16 mm)",
                                    "die area × retraction gap", "sphere volumes", "final"),
    "porosity_compact": ("ejected compact at rest", "its envelope", "union", "final"),
    "porosity_nominal_compact": ("ejected compact at rest", "its envelope", "sphere volumes",
                                 "final"),
    "porosity_compact_in_die": ("ejected compact at rest", "die area × its height",
                                "sphere volumes", "final"),
}
#: How close (points) a definition must come to the paper's number to fit it.
POROSITY_FIT_POINTS = 2.0


def porosity_table(ok: pd.DataFrame) -> pd.DataFrame:
    """Per PSD and porosity definition: the mean over the finished jobs (percent) per model
    and over all models, the paper's number for that state and the difference."""
    rows = []
    for psd, g in ok.groupby("psd"):
        paper = PAPER_POROSITY.get(psd)
        for col, (state, volume, solid, which) in POROSITIES.items():
            if col not in g or g[col].isna().all():
                continue
            ref = None if paper is None else paper[0 if which == "initial" else 1]
            row: dict[str, Any] = {"psd": psd, "definition": col, "state": state,
                                   "volume": volume, "solid": solid}
            for model, m in g.groupby("model"):
                row[model] = float(m[col].mean())
            row["all models"] = float(g[col].mean())
            row["paper"] = math.nan if ref is None else ref
            row["ours − paper"] = row["all models"] - row["paper"]
            rows.append(row)
    return pd.DataFrame(rows)


def porosity_arithmetic(ok: pd.DataFrame, table: pd.DataFrame) -> list[str]:
    """Per PSD: what the paper's porosities can be, worked out from the particles."""
    out = []
    for psd, g in ok.groupby("psd"):
        paper = PAPER_POROSITY.get(psd)
        need = ["solid_volume", "cross_section_area", "porosity_final", "porosity_nominal_final",
                "porosity_nominal_initial", "compact_height", "compact_radius"]
        if paper is None or any(c not in g or g[c].isna().all() for c in need):
            continue  # jobs measured before these columns existed
        v = float(g["solid_volume"].mean())
        area = float(g["cross_section_area"].mean())
        n = int(g["n_particles"].iloc[0])
        # the height of a cylinder of the die's cross-section holding v at porosity p
        height = {k: 1e3 * v / (area * (1.0 - p / 100.0)) for k, p in zip(
            ("initial", "final"), paper, strict=True)}
        solid8 = 100.0 - float(g["porosity_nominal_final"].mean())
        union8 = 100.0 - float(g["porosity_final"].mean())
        parts = [f"{psd}: {n} spheres of {1e9 * v:.0f} mm³ in all; the die's cross-section is "
                 f"{1e6 * area:.1f} mm². At the 8 mm gap their summed volume is {solid8:.1f} % "
                 f"of the cavity: the paper's {paper[1]} % there would need the overlaps to "
                 f"take {100.0 * (1.0 - (100.0 - paper[1]) / solid8):.0f} % of the spheres' "
                 f"volume; we measure {100.0 * (1.0 - union8 / solid8):.1f} % (porosity with "
                 f"overlaps counted once {100.0 - union8:.1f} %). The paper's {paper[0]} % and "
                 f"{paper[1]} % are, in the die's cross-section, beds {height['initial']:.1f} mm "
                 f"and {height['final']:.1f} mm high (ratio "
                 f"{height['initial'] / height['final']:.3f})."]
        bed = 1e3 * v / (area * (1.0 - g["porosity_nominal_initial"] / 100.0))
        parts.append(f"Ours: the poured bed is {bed.min():.1f}–{bed.max():.1f} mm high, the "
                     f"ejected compact {1e3 * g['compact_height'].min():.1f}–"
                     f"{1e3 * g['compact_height'].max():.1f} mm high with a radius of "
                     f"{1e3 * g['compact_radius'].min():.2f}–"
                     f"{1e3 * g['compact_radius'].max():.2f} mm (a circle of the die's area: "
                     f"{1e3 * math.sqrt(area / math.pi):.2f} mm).")
        t = table[table["psd"] == psd]
        for which, ref in zip(("initial", "final"), paper, strict=True):
            cand = t[[POROSITIES[c][3] == which for c in t["definition"]]]
            if cand.empty:
                continue
            best = cand.loc[cand["ours − paper"].abs().idxmin()]
            fits = abs(best["ours − paper"]) <= POROSITY_FIT_POINTS
            parts.append(
                f"Closest to the paper's {'initial' if which == 'initial' else 'final'} "
                f"{ref} %: {best['definition']} ({best['state']}, {best['solid']} in "
                f"{best['volume']}), {best['all models']:.1f} % "
                f"({best['ours − paper']:+.1f} points): "
                + ("it fits (within " if fits else "no definition fits (none within ")
                + f"{POROSITY_FIT_POINTS:g} points).")
        out.append(" ".join(parts))
    return out


def _porosity_section(ok: pd.DataFrame) -> str:
    head = "<h2>Porosity, every definition, next to the paper's</h2>"
    table = porosity_table(ok) if len(ok) else pd.DataFrame()
    if table.empty:
        return head + "<p>No finished jobs.</p>"
    fmt = {c: "{:.1f}" for c in table.columns
           if c not in ("psd", "definition", "state", "volume", "solid")}
    return (head + "<p>Percent, mean over the finished jobs (every setup present; the "
            "paper's numbers are for setup 16, §3.4: "
            + ", ".join(f"{k} {a} → {b} %" for k, (a, b) in PAPER_POROSITY.items())
            + "). <i>union</i>: the spheres' union volume inside the volume (overlaps "
            "counted once, what pokes through a punch face or the die wall cut off); "
            "<i>sphere volumes</i>: their summed volume, as a porosity from mass and "
            "density is. The ejected compact's envelope is the cylinder measured from its "
            "particles (height and radius); the retraction row is the compact's spheres in "
            "the die up to the 16 mm retraction gap. Each definition is compared with the "
            "paper's initial number when it describes the bed before compaction, with its "
            "final one otherwise.</p>" + _table(table, fmt)
            + "".join(f"<p>{html.escape(t)}</p>" for t in porosity_arithmetic(ok, table)))


# ---------------------------------------------------------------- stability, dt convergence


def flagged_unstable(df: pd.DataFrame) -> pd.Series:
    """Per job: True when its results say ``stable`` is false (None/missing: False)."""
    if "stable" not in df:
        return pd.Series(False, index=df.index)
    return df["stable"].map(lambda x: x is not None and not pd.isna(x) and not bool(x))


def unstable_sentence(ok: pd.DataFrame) -> str:
    """One sentence listing the finished jobs flagged unstable (or saying there are none)."""
    bad = ok[flagged_unstable(ok)]
    if bad.empty:
        return ("No finished job is flagged unstable (kinetic energy against the punch's "
                "work, comparison.stability).")
    items = []
    for _, r in bad.sort_values(["setup", "psd", "model", "seed"]).iterrows():
        gap = r.get("instability_gap")
        where = f", below {1000.0 * float(gap):.1f} mm" if gap is not None and not pd.isna(
            gap) else ""
        items.append(f"{r['job_id']} (setup {r['setup']}, {r['psd']}, {r['model']}, seed "
                     f"{r['seed']}{where})")
    return (f"{len(bad)} of {len(ok)} finished jobs are flagged unstable — their kinetic "
            "energy grew without a matching punch work (comparison.stability), so what they "
            "measure from that gap on is numerical, not physical: " + "; ".join(items) + ".")


def timestep_convergence(df: pd.DataFrame, out: Path) -> pd.DataFrame:
    """The timestep setups' finished and failed jobs with stability and dt convergence
    (from converge.json where ``cohesion-study converge`` ran)."""
    from comparison import converge

    sel = df[df["setup"].isin(FACTORS["timestep"][0]) & df["status"].isin(["ok", "failed"])]
    sel = sel.assign(_unstable=flagged_unstable(sel), model=[
        model_name(a, b) for a, b in zip(sel["law"], sel["simulator"], strict=True)]
    ).sort_values(["setup", "psd", "model", "seed"])
    rows = []
    for _, r in sel.iterrows():
        rec = converge.load(out, r["job_id"])
        verdicts = {m["metric"]: m["verdict"] for m in rec["metrics"]} if rec else {}
        force = next((m for m in rec["metrics"] if m["metric"] == "max_punch_force"),
                     None) if rec else None
        rows.append({
            "job_id": r["job_id"], "setup": r["setup"], "psd": r["psd"], "model": r["model"],
            "seed": r["seed"], "rayleigh_percent": float(r["rayleigh_percent"]),
            "status": r["status"], "max_punch_force": pd.to_numeric(
                r["max_punch_force"], errors="coerce"),
            "stable": "unstable" if r["_unstable"] else "stable",
            "force change at dt/2": force["changes"][0] if force and force["changes"][0]
            is not None else math.nan,
            "max force dt-converged": verdicts.get("max_punch_force", "not measured"),
            "all metrics dt-converged": ("converged" if rec["converged"] else
                                         "not converged") if rec else "not measured",
        })
    return pd.DataFrame(rows)


def figure5_paragraph(tc: pd.DataFrame) -> str:
    """What stability and dt convergence say about the paper's Figure 5 finding."""
    from comparison import converge
    lead = ("The paper's Figure 5 finds that the max punch force falls as the timestep grows "
            "beyond ~15 % of the Rayleigh time. ")
    if tc.empty:
        return lead + ("Not testable here: no finished job of the timestep setups 1–6. On the "
                       "MP bed we measured that LIGGGHTS runs at 10–15 % Rayleigh already turn "
                       "unstable late in compaction (kinetic energy, mostly spin, growing "
                       "x50–x600) and then lose 4–50 % of their peak force against dt/2: "
                       "run these setups and `cohesion-study converge` on them before reading "
                       "Figure 5 as physics.")
    failed = tc[tc["status"] == "failed"]
    unstable = tc[tc["stable"] == "unstable"]
    not_conv = tc[tc["max force dt-converged"] == "not converged"]
    measured = tc[tc["max force dt-converged"] != "not measured"]
    parts = [lead]
    if len(unstable):
        pct = sorted({round(float(x), 1) for x in unstable["rayleigh_percent"]})
        parts.append(f"{len(unstable)} of {len(tc)} of our timestep-setup jobs are flagged "
                     f"unstable (at {', '.join(f'{x:g}' for x in pct)} % Rayleigh). ")
    else:
        parts.append(f"None of our {len(tc)} timestep-setup jobs is flagged unstable. ")
    if len(failed):
        pct = sorted({round(float(x), 1) for x in failed["rayleigh_percent"]})
        parts.append(f"{len(failed)} failed outright (at {', '.join(f'{x:g}' for x in pct)} % "
                     "Rayleigh; their reasons are listed above). ")
    if len(measured):
        tol = 100.0 * converge.TOLERANCES["max_punch_force"][1]
        verb = "has" if len(not_conv) == 1 else "have"
        parts.append(f"Of {len(measured)} jobs rerun at dt/2, {len(not_conv)} {verb} a max "
                     f"force that is not dt-converged ({tol:g} % tolerance). ")
    done = tc[tc["status"] == "ok"]
    steady, shaky = done[done["stable"] == "stable"], done[done["stable"] == "unstable"]
    if len(steady) and len(shaky):
        parts.append("Max force of the stable jobs: "
                     f"{steady['max_punch_force'].min():.0f}–{steady['max_punch_force'].max():.0f}"
                     f" N; of the unstable ones: {shaky['max_punch_force'].min():.0f}–"
                     f"{shaky['max_punch_force'].max():.0f} N. ")
    else:
        parts.append("Their dt convergence is not measured; run `cohesion-study converge "
                     "DIR/<job_id>` on them. ")
    if len(unstable) or len(not_conv):
        parts.append("Where the force falls with the timestep in runs that are unstable or not "
                     "dt-converged, the fall is a numerical artifact of the instability, not a "
                     "physical effect of the timestep, and such runs must not be used to pick "
                     "a 'good enough' timestep.")
    elif len(measured) == len(tc):
        parts.append("Every job is stable and dt-converged: a fall of the force with the "
                     "timestep in these runs would not be explained by instability.")
    else:
        parts.append("Stability alone does not prove convergence: the finding stays open until "
                     "the larger-timestep jobs are rerun at dt/2.")
    return "".join(parts)


# ---------------------------------------------------------------- figures


def _figure_factor(ok: pd.DataFrame, factor: str, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    setups, xcol, xlabel, logx = FACTORS[factor]
    data = ok[ok["setup"].isin(setups)]
    if data["setup"].nunique() < 2:
        return False
    psds = sorted(data["psd"].unique())
    metrics = ["max_punch_force", "eliminated_contacts_percent", "wall_time"]
    fig, axes = plt.subplots(len(metrics), len(psds), figsize=(4.2 * len(psds), 8.5),
                             squeeze=False)
    for j, psd in enumerate(psds):
        for i, metric in enumerate(metrics):
            ax = axes[i][j]
            for model, g in data[data["psd"] == psd].groupby("model"):
                s = g.groupby(xcol)[metric].agg(["mean", "std"]).sort_index()
                ax.errorbar(s.index, s["mean"], yerr=s["std"].fillna(0.0), marker="o",
                            capsize=3, label=model)
            if logx:
                from matplotlib.ticker import NullFormatter

                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
            name, unit = METRICS[metric]
            ax.set_ylabel(f"{name} ({unit})")
            if i == 0:
                ax.set_title(psd)
            if i == len(metrics) - 1:
                ax.set_xlabel(xlabel)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _figure_models(ok: pd.DataFrame, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if ok.empty:
        return False
    metrics = ["max_punch_force", "eliminated_contacts_percent", "wall_time"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(13, 4))
    models = sorted(ok["model"].unique())
    psds = sorted(ok["psd"].unique())
    width = 0.8 / max(1, len(models))
    for ax, metric in zip(axes, metrics, strict=True):
        for k, model in enumerate(models):
            g = ok[ok["model"] == model].groupby("psd")[metric].agg(["mean", "std"])
            g = g.reindex(psds)
            ax.bar(np.arange(len(psds)) + k * width, g["mean"], width,
                   yerr=g["std"].fillna(0.0), label=model, capsize=2)
        ax.set_xticks(np.arange(len(psds)) + 0.4 - width / 2, psds)
        name, unit = METRICS[metric]
        ax.set_ylabel(f"{name} ({unit})")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _figure_force_gap(ok: pd.DataFrame, out: Path, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if ok.empty:
        return False
    first = ok.sort_values(["setup", "psd", "seed"]).iloc[0]
    sel = ok[(ok["setup"] == first["setup"]) & (ok["psd"] == first["psd"])
             & (ok["seed"] == first["seed"])]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    drawn = False
    for _, row in sel.iterrows():
        ts_path = out / row["job_id"] / "timeseries.csv"
        if not ts_path.exists():
            continue
        ts = pd.read_csv(ts_path)
        ts = ts[ts["stage"] == "compaction"]
        ax.plot(1000.0 * ts["punch_gap"], ts["punch_force"], label=row["model"])
        drawn = True
    if not drawn:
        plt.close(fig)
        return False
    ax.invert_xaxis()
    ax.set_xlabel("punch gap (mm)")
    ax.set_ylabel("punch force (N)")
    ax.set_title(f"setup {first['setup']}, {first['psd']}, seed {first['seed']}: compaction")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


#: Timeseries columns the after-removal figure draws: column -> (label, scale, log y).
AFTER_REMOVAL = {
    "n_contacts": ("particle–particle contacts", 1.0, False),
    "bed_top": ("compact height, highest sphere top (mm)", 1000.0, False),
    "kinetic_energy": ("kinetic energy (J)", 1.0, True),
}


def after_removal(ts: pd.DataFrame, setup: dict[str, Any]) -> tuple[pd.DataFrame, list[float]]:
    """The rows of a job's ``timeseries.csv`` from matrix removal on, with ``t_after``
    (time since removal, s), and the instants after removal at which contacts are counted."""
    removal = float(setup["derived"]["matrix_removal_time"])
    times = [float(t) for t in setup["spec"]["process"]["contact_times"]]
    sel = ts[ts["time"] >= removal - 1e-12].copy()
    sel["t_after"] = sel["time"] - removal
    return sel.reset_index(drop=True), times


def _figure_after_removal(ok: pd.DataFrame, out: Path, path: Path) -> bool:
    """Contacts, compact height and kinetic energy against time from matrix removal, one
    line per model, for the first (setup, PSD, seed, creation) whose series have them."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if ok.empty:
        return False
    frame = ok.assign(creation=ok["creation"].fillna("per-simulator") if "creation" in ok
                      else "per-simulator")
    key = ["setup", "psd", "seed", "creation"]
    for group, sel in frame.sort_values(key).groupby(key, sort=False):
        series = []
        for _, row in sel.sort_values("model").iterrows():
            ts_path = out / row["job_id"] / "timeseries.csv"
            try:
                ts = pd.read_csv(ts_path)
                setup = json.loads((out / row["job_id"] / "setup.json").read_text())
                # the schedule as run: settling until rest moves the matrix removal
                setup = results.settled_setup(out / row["job_id"], setup)
            except (OSError, ValueError):
                continue
            if not set(AFTER_REMOVAL) <= set(ts.columns):
                continue  # measured before these columns were recorded
            sel_ts, times = after_removal(ts, setup)
            if not sel_ts.empty:
                series.append((row["model"], sel_ts, times))
        if not series:
            continue
        fig, axes = plt.subplots(len(AFTER_REMOVAL), 1, figsize=(6.5, 8.5), sharex=True)
        for model, ts, _ in series:
            for ax, (col, (_, scale, _)) in zip(axes, AFTER_REMOVAL.items(), strict=True):
                ax.plot(1000.0 * ts["t_after"], scale * ts[col], label=model)
        for ax, (label, _, logy) in zip(axes, AFTER_REMOVAL.values(), strict=True):
            for t in series[0][2]:
                ax.axvline(1000.0 * t, color="0.4", linestyle="--", linewidth=1)
            if logy:
                ax.set_yscale("log")
            ax.set_ylabel(label, fontsize=8)
        axes[0].set_title("setup {}, {}, seed {}, {}: after matrix removal (dashed: the "
                          "contact counting instants)".format(*group), fontsize=8)
        axes[-1].set_xlabel("time since matrix removal (ms)")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return True
    return False


# ---------------------------------------------------------------- HTML


def _table(df: pd.DataFrame, formats: dict[str, str] | None = None) -> str:
    formats = formats or {}
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = []
    for _, row in df.iterrows():
        cells = []
        for c in df.columns:
            v = row[c]
            if isinstance(v, float) and c in formats and not math.isnan(v):
                text = formats[c].format(v)
            elif isinstance(v, float) and math.isnan(v):
                text = "–"
            else:
                text = str(v)
            cls = f' class="{html.escape(text)}"' if c in ("verdict", "status") else ""
            cells.append(f"<td{cls}>{html.escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


STYLE = """body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}
table{border-collapse:collapse;font-size:13px;margin:1em 0}td,th{border:1px solid #ccc;
padding:3px 6px;text-align:left}th{background:#eee}.equivalent,.agree,.ok{background:#d8f5d0}
.different,.disagree,.failed{background:#f8d4d4}.inconclusive,.missing{background:#fbf0c8}
img{max-width:100%;border:1px solid #ddd;margin:.5em 0}"""


def write_report(out: Path, margins: Margins | None = None) -> Path:
    """Write ``out/report/index.html`` and its figures; returns the HTML path."""
    out = Path(out)
    margins = margins or Margins()
    df = collect(out)
    report = out / REPORT_DIR
    report.mkdir(parents=True, exist_ok=True)
    ok = ok_jobs(df)
    sections = [f"<h1>Cross-simulator comparison: {html.escape(out.name)}</h1>"]
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    sections.append("<h2>Jobs</h2><p>" + ", ".join(
        f"{k}: {v}" for k, v in sorted(counts.items())) + f" (of {len(df)})</p>")
    bad = df[df["status"] != "ok"]
    if len(bad):
        sections.append("<p>Failed and missing jobs are listed, never dropped:</p>" + _table(
            bad[["job_id", "setup", "psd", "law", "simulator", "seed", "status",
                 "failure_reason"]].fillna("")))
    if len(ok):
        sections.append(f"<p>{html.escape(unstable_sentence(ok))}</p>")
    figures = []
    for factor in FACTORS:
        name = f"effect_{factor}.png"
        if _figure_factor(ok, factor, report / name):
            figures.append((name, f"Effect of {factor.replace('_', ' ')} on max force, "
                            "eliminated contacts and cost (paper Figures 5–7)"))
    if _figure_models(ok, report / "models_by_psd.png"):
        figures.append(("models_by_psd.png", "Mean results per model and PSD (paper Figure 8)"))
    if _figure_force_gap(ok, out, report / "force_gap.png"):
        figures.append(("force_gap.png", "Punch force against punch gap"))
    if _figure_after_removal(ok, out, report / "after_removal.png"):
        figures.append(("after_removal.png", "Contacts, compact height and kinetic energy "
                        "against time from matrix removal; dashed: the two instants the "
                        "eliminated contacts are counted at"))
    sections.append("<h2>Figures</h2>" + "".join(
        f'<figure><img src="{n}" alt="{html.escape(c)}"><figcaption>{html.escape(c)}'
        "</figcaption></figure>" for n, c in figures) if figures else
        "<h2>Figures</h2><p>No finished jobs to plot.</p>")
    eq = equivalence_table(ok, margins) if len(ok) else pd.DataFrame()
    sections.append(
        "<h2>Equivalence (TOST, 90 % CI, paired by setup, PSD and seed)</h2>"
        f"<p>Margins: max force ±{margins.max_punch_force_percent:g} % of the pair mean, "
        f"eliminated contacts ±{margins.eliminated_contacts_points:g} points, porosity "
        f"±{margins.porosity_points:g} points.</p>"
        + (_table(eq[["model_a", "model_b", "metric", "n", "mean_diff", "ci_low", "ci_high",
                      "margin", "p_tost", "verdict", "note"]],
                  {"mean_diff": "{:.3g}", "ci_low": "{:.3g}", "ci_high": "{:.3g}",
                   "margin": "{:.3g}", "p_tost": "{:.3g}"}) if len(eq) else
           "<p>No finished jobs.</p>"))
    if len(eq):
        write_text_atomic(report / "equivalence.csv", eq.to_csv(index=False))
    sections.append(_parity_section(ok))
    sections.append(_porosity_section(ok))
    cross = cross_simulator(ok)
    if len(cross):
        write_text_atomic(report / "parity.csv", cross.to_csv(index=False))
    findings = paper_findings(ok) if len(ok) else []
    sections.append("<h2>The paper's findings, checked</h2>" + (_table(pd.DataFrame(
        [{"statement": f.statement, "verdict": f.verdict, "evidence": f.evidence}
         for f in findings])) if findings else "<p>No finished jobs.</p>"))
    tc = timestep_convergence(df, out) if len(df) else pd.DataFrame()
    sections.append(
        "<h2>Stability and timestep convergence (setups 1–6)</h2>"
        + (_table(tc, {"rayleigh_percent": "{:.1f}", "max_punch_force": "{:.0f}",
                       "force change at dt/2": "{:+.2%}"}) if len(tc) else
           "<p>No finished job of the timestep setups 1–6: dt convergence not measured; "
           "run them, then <code>cohesion-study converge DIR/&lt;job_id&gt;</code>.</p>")
        + (f"<p>{html.escape(figure5_paragraph(tc))}</p>"))
    if len(ok):
        summary = ok.groupby(["setup", "psd", "model"])[
            ["max_punch_force", "eliminated_contacts_percent", "porosity_initial",
             "porosity_final", "wall_time"]].agg(["mean", "std", "count"])
        summary.columns = [f"{a} {b}" for a, b in summary.columns]
        summary["unstable jobs"] = ok.assign(_u=flagged_unstable(ok)).groupby(
            ["setup", "psd", "model"])["_u"].sum()
        sections.append("<h2>Results per setup, PSD and model (over seeds)</h2>"
                        + _table(summary.reset_index(), dict.fromkeys(summary.columns,
                                                                       "{:.4g}")))
    write_text_atomic(report / "results.csv", df.to_csv(index=False))
    sections.append('<p>Data: <a href="results.csv">results.csv</a> (one row per job)'
                    + (', <a href="equivalence.csv">equivalence.csv</a>' if len(eq) else "")
                    + ".</p>")
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>cohesion-study report"
            f"</title><style>{STYLE}</style></head><body>{''.join(sections)}</body></html>\n")
    path = report / "index.html"
    write_text_atomic(path, page)
    return path
