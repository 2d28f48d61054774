"""The report's "Compact strength" section: the diametral test's σ_t per law and code.

For a campaign whose jobs ran the diametral test (``process.strength``,
``docs/explanation/strength.md``): σ_t = 2F/(πDt) per PSD, law and simulator (mean and
standard deviation over seeds), YADE against LIGGGHTS per law and law against law within
each code through the report's TOST (:func:`comparison.report.stats.tost`, paired by
setup, PSD and seed, margin :data:`comparison.targets.STRENGTH_MARGIN` of the pair's mean
σ_t), YADE against each code's nudged spread of σ_t where the campaign measured one
(``cohesion-study spread``: :func:`strength_spreads`), and the platen force against
displacement (colour: law; line style: simulator; line: mean over seeds, band: their
range). Nothing here when no job has a σ_t.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pandas as pd

from comparison.layout import TIMESERIES_FILE
from comparison.measure.results.strength import FORCE_WINDOW
from comparison.report.data import law_order
from comparison.report.html import figure, paragraph, table
from comparison.report.spread import spread_ensembles
from comparison.report.stats import MATCH_KEY, tost
from comparison.targets import SPREAD_SDS, STRENGTH_MARGIN

#: The TOST margin of σ_t, percent of the pair's mean.
STRENGTH_MARGIN_PERCENT = 100.0 * STRENGTH_MARGIN
FIGURE = "strength_curve.png"
CAPTION = ("Diametral test: platen force against the platen gap's closure. Colour: law; "
           "solid line LIGGGHTS, dashed YADE; line: mean over seeds, band: range over seeds "
           "(none: one seed).")


#: How the section's tables print (the report's page and the gallery's README alike).
EQUIVALENCE_FORMATS = {"mean diff": "{:+.3g}", "margin": "{:.3g}"}


def table_formats(frame: pd.DataFrame) -> dict[str, str]:
    """The print formats of :func:`strength_table`'s and :func:`strength_spreads`'s
    columns: 4 significant digits, a signed distance in standard deviations."""
    out = {c: "{:.4g}" for c in frame.columns
           if c not in ("setup", "psd", "law", "seed", "simulator", "jobs", "runs",
                        "spread of", "other code", "verdict")}
    if "distance (sd)" in out:
        out["distance (sd)"] = "{:+.2f}"
    return out


def has_strength(ok: pd.DataFrame) -> bool:
    """Whether any finished job has a tensile strength."""
    return "tensile_strength" in ok and ok["tensile_strength"].notna().any()


def strength_table(ok: pd.DataFrame) -> pd.DataFrame:
    """Per PSD, law and simulator: jobs, σ_t (kPa) mean and sd, peak and plateau force (N), D and t
    (mm), contacts broken by the peak, fragments at the end (means over seeds)."""
    rows = []
    sel = ok[ok["tensile_strength"].notna()]
    for (psd, law, sim), g in sel.groupby(["psd", "law", "simulator"]):
        sd = float(g["tensile_strength"].std(ddof=1)) / 1e3 if len(g) > 1 else np.nan
        rows.append({"psd": psd, "law": law, "simulator": sim, "jobs": len(g),
                     "σ_t mean (kPa)": float(g["tensile_strength"].mean()) / 1e3,
                     "σ_t sd (kPa)": sd,
                     "peak force (N)": float(g["strength_peak_force"].mean()),
                     "plateau force (N)": float(pd.to_numeric(
                         g.get("strength_plateau_force"), errors="coerce").mean())
                     if "strength_plateau_force" in g else np.nan,
                     "D (mm)": 1e3 * float(g["strength_diameter"].mean()),
                     "t (mm)": 1e3 * float(g["strength_thickness"].mean()),
                     "broken by peak": float(g["strength_contacts_broken_peak"].mean()),
                     "fragments": float(g["strength_fragments"].mean())})
    out = pd.DataFrame(rows)
    if len(out):
        order = {law: i for i, law in enumerate(law_order(out["law"]))}
        out = out.sort_values(["psd", "law", "simulator"],
                              key=lambda c: c.map(order) if c.name == "law" else c)
    return out.reset_index(drop=True)


#: The metrics the section compares by TOST: column -> (name, unit, scale to the unit).
#: σ_t from the peak force, and the plateau force (the level a compact that yields
#: carries, and the quasi-static one: docs/explanation/strength.md).
COMPARED = {"tensile_strength": ("σ_t", "kPa", 1e-3),
            "strength_plateau_force": ("plateau force", "N", 1.0)}


def strength_equivalence(ok: pd.DataFrame,
                         margin_percent: float = STRENGTH_MARGIN_PERCENT) -> pd.DataFrame:
    """TOST on each metric of :data:`COMPARED`: every law YADE − LIGGGHTS, and every pair
    of laws within each code (paired by setup, PSD and seed; margin ``margin_percent`` of
    the pair's mean)."""
    return pd.DataFrame([row for metric in COMPARED if metric in ok
                         for row in _equivalence(ok, metric, margin_percent)])


def _equivalence(ok: pd.DataFrame, metric: str, margin_percent: float) -> list[dict]:
    name, unit, scale_to = COMPARED[metric]
    sel = ok[pd.to_numeric(ok[metric], errors="coerce").notna()]
    rows = []
    laws = law_order(sel["law"].unique())
    sims = sorted(sel["simulator"].unique())
    pairs = [((law, "yade"), (law, "liggghts"), "YADE − LIGGGHTS") for law in laws
             if {"yade", "liggghts"} <= set(sims)]
    pairs += [((a, sim), (b, sim), f"{a} − {b} in {sim}") for sim in sims
              for a, b in itertools.combinations(laws, 2)]
    for (la, sa), (lb, sb), label in pairs:
        left = sel[(sel["law"] == la) & (sel["simulator"] == sa)].set_index(MATCH_KEY)
        right = sel[(sel["law"] == lb) & (sel["simulator"] == sb)].set_index(MATCH_KEY)
        both = left[metric].astype(float).to_frame("a").join(
            right[metric].astype(float).to_frame("b"), how="inner")
        if both.empty:
            continue
        a, b = both["a"].to_numpy(), both["b"].to_numpy()
        scale = float(np.mean(np.abs(np.concatenate([a, b]))))
        res = tost(a - b, margin_percent / 100.0 * scale)
        rows.append({"metric": name, "unit": unit, "comparison": label,
                     "law": la if la == lb else f"{la} / {lb}", "n": res["n"],
                     "mean diff": res["mean_diff"] * scale_to,
                     "90 % CI": "" if np.isnan(res["ci_low"]) else
                     f"[{res['ci_low'] * scale_to:+.3g}, {res['ci_high'] * scale_to:+.3g}]",
                     "margin": res["margin"] * scale_to, "verdict": res["verdict"]})
    return rows


def strength_spreads(ok: pd.DataFrame, ensembles: dict[str, dict]) -> pd.DataFrame:
    """Each YADE–LIGGGHTS pair of jobs (same PSD, law, seed, setup) one of whose jobs has
    a nudged ensemble with σ_t (``ensembles``: job id -> its spread's metrics,
    :func:`comparison.report.spread.spread_ensembles`), once per such ensemble: the
    ensemble's code, runs, mean and standard deviation of σ_t (kPa), the other code's
    σ_t, its distance from the ensemble mean in standard deviations, and ``within`` when
    that is at most :data:`comparison.targets.SPREAD_SDS` (as the job-by-job parity
    judges the compaction's metrics), else ``outside``."""
    sel = ok[ok["tensile_strength"].notna() & ok["simulator"].isin(["yade", "liggghts"])]
    key = ["setup", "psd", "law", "seed"]
    rows = []
    for k, g in sel.groupby(key):
        by_sim = {str(r["simulator"]): r for _, r in g.iterrows()}
        if set(by_sim) != {"yade", "liggghts"}:
            continue
        for own, other in (("liggghts", "yade"), ("yade", "liggghts")):
            s = (ensembles.get(str(by_sim[own].get("job_id"))) or {}).get("tensile_strength")
            if not s or s.get("mean") is None or not s.get("sd"):
                continue
            value = float(by_sim[other]["tensile_strength"])
            z = (value - float(s["mean"])) / float(s["sd"])
            rows.append({**dict(zip(key, k, strict=True)), "spread of": own,
                         "runs": int(s.get("n") or 0),
                         "ensemble σ_t mean (kPa)": float(s["mean"]) / 1e3,
                         "ensemble σ_t sd (kPa)": float(s["sd"]) / 1e3,
                         "other code": other, "other σ_t (kPa)": value / 1e3,
                         "distance (sd)": z,
                         "verdict": "within" if abs(z) <= SPREAD_SDS else "outside"})
    return pd.DataFrame(rows)


def curves(ok: pd.DataFrame, out: Path) -> dict[tuple[str, str, str], list[pd.DataFrame]]:
    """The test's rows (platen displacement, force) of every job, by PSD, law, simulator."""
    got: dict[tuple[str, str, str], list[pd.DataFrame]] = {}
    for _, row in ok[ok["tensile_strength"].notna()].iterrows():
        try:
            ts = pd.read_csv(Path(out) / row["job_id"] / TIMESERIES_FILE)
        except (OSError, ValueError):
            continue
        if "platen_displacement" not in ts:
            continue
        rows = ts[ts["stage"] == "strength"][["platen_displacement", "platen_force"]].dropna()
        if len(rows):
            got.setdefault((row["psd"], row["law"], row["simulator"]), []).append(rows)
    return got


def figure_strength_curve(ok: pd.DataFrame, out: Path, path: Path) -> bool:
    """Platen force against displacement, one panel per PSD (module doc); False when no
    job has the test's rows."""
    from comparison.report.figures import SIM_STYLE, _legend, _plt, colour

    got = curves(ok, out)
    if not got:
        return False
    psds = sorted({k[0] for k in got})
    plt = _plt()
    fig, axes = plt.subplots(1, len(psds), figsize=(5.5 * len(psds), 4.4), squeeze=False)
    laws, sims = set(), set()
    for ax, psd in zip(axes[0], psds, strict=True):
        for (p, law, sim), runs in sorted(got.items()):
            if p != psd:
                continue
            # to the longest test: a test that ended earlier leaves the mean and the band
            end = max(float(r["platen_displacement"].max()) for r in runs)
            grid = np.linspace(0.0, end, 200)
            ys = np.array([np.interp(grid, r["platen_displacement"], r["platen_force"],
                                     right=np.nan) for r in runs])
            style = SIM_STYLE.get(sim, {}).get("linestyle", "-")
            ax.plot(1e3 * grid, np.nanmean(ys, axis=0), color=colour(law), linestyle=style)
            if len(runs) > 1:
                ax.fill_between(1e3 * grid, np.nanmin(ys, axis=0), np.nanmax(ys, axis=0),
                                color=colour(law), alpha=0.15, linewidth=0)
            laws.add(law)
            sims.add(sim)
        ax.set_xlabel("platen gap closure (mm)")
        ax.set_ylabel("platen force (N)")
        ax.set_title(f"{psd}: diametral test", fontsize=9)
        ax.grid(alpha=0.3)
    _legend(fig, law_order(laws), sorted(sims))
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


PICTURE = "strength_compact.png"
PICTURE_CAPTION = ("The compact seen from above at the peak and at the end of the test "
                   "(the first job with one; platens along x): each sphere coloured by how "
                   "many of its contacts at the start of the test are broken.")


def figure_compact(ok: pd.DataFrame, out: Path, path: Path) -> bool:
    """Top view (x, y) of the first tested compact at its peak row and its last, spheres
    coloured by their broken contacts (:func:`comparison.measure.results.strength.
    broken_per_particle`); False when no job has the test's particle states."""
    import json

    from comparison.layout import RAW_DIR, RESULTS_FILE, STRENGTH_STATES, snapshot_file
    from comparison.measure.results import strength as metrics
    from comparison.report.figures import _plt

    for _, row in ok[ok["tensile_strength"].notna()].sort_values(
            ["setup", "psd", "seed", "law", "simulator"]).iterrows():
        d = Path(out) / row["job_id"]
        try:
            states = pd.read_csv(d / RAW_DIR / STRENGTH_STATES)
            start = pd.read_csv(d / RAW_DIR / snapshot_file("final"))
            res = json.loads((d / RESULTS_FILE).read_text())
            dt = float(json.loads((d / "setup.json").read_text())["spec"]["timestep"])
        except (OSError, ValueError):
            continue
        steps = sorted(int(s) for s in states["step"].unique())
        if not steps:
            continue
        peak = min(steps, key=lambda s: abs(s * dt - float(res["strength_peak_time"])))
        break
    else:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 4.6), squeeze=False)
    for ax, step, label in zip(axes[0], (peak, steps[-1]), ("peak", "end"), strict=True):
        state = states[states["step"] == step]
        broken = metrics.broken_per_particle(start, state)
        c = [broken.get(int(i), 0) for i in state["id"]]
        sc = ax.scatter(1e3 * state["x"], 1e3 * state["y"], c=c, cmap="viridis", s=18,
                        vmin=0, vmax=max(1, max(c) if c else 1))
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm), the loading axis")
        ax.set_ylabel("y (mm)")
        ax.set_title(f"{row['law']}, {row['simulator']}, seed {row['seed']}: {label}",
                     fontsize=9)
        fig.colorbar(sc, ax=ax, label="broken contacts")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def strength_section(ok: pd.DataFrame, out: Path, folder: Path) -> str:
    """The section's HTML (empty when no job has a σ_t); writes ``strength.csv``,
    ``strength_equivalence.csv`` and the figure into ``folder``."""
    if not has_strength(ok):
        return ""
    from comparison.io import write_text_atomic

    tab = strength_table(ok)
    eq = strength_equivalence(ok)
    nudged = strength_spreads(ok, spread_ensembles(out))
    write_text_atomic(Path(folder) / "strength.csv", tab.to_csv(index=False))
    write_text_atomic(Path(folder) / "strength_equivalence.csv", eq.to_csv(index=False))
    if len(nudged):
        write_text_atomic(Path(folder) / "strength_spread.csv", nudged.to_csv(index=False))
    fig = figure(FIGURE, CAPTION) if figure_strength_curve(ok, out, Path(folder) / FIGURE) else ""
    if figure_compact(ok, out, Path(folder) / PICTURE):
        fig += figure(PICTURE, PICTURE_CAPTION)
    return ("<h2>Compact strength</h2>"
            + paragraph("The diametral (Brazilian) test of each ejected compact: σ_t = "
                        "2F/(πDt), F the peak of the platen force averaged over "
                        f"{1e3 * FORCE_WINDOW:g} mm of closure, D and t measured from the "
                        "particles; the plateau force: the mean platen force once it has "
                        "reached half its peak (docs/explanation/strength.md). Mean and "
                        "standard deviation over seeds (strength.csv).", "note")
            + table(tab, table_formats(tab))
            + paragraph("σ_t and the plateau force compared by TOST, paired by setup, PSD "
                        f"and seed (the PSDs pooled), margin ±{STRENGTH_MARGIN_PERCENT:g} % of "
                        "the pairs' mean (provisional; each code's own chaos below; "
                        "strength_equivalence.csv).", "note")
            + (table(eq, EQUIVALENCE_FORMATS)
               if len(eq) else "<p>No matched pairs.</p>")
            + _spread_part(nudged)
            + fig)


def _spread_part(nudged: pd.DataFrame) -> str:
    """The section's part on each code's nudged spread of σ_t (or how to measure one)."""
    if nudged.empty:
        return paragraph("No nudged spread of σ_t: <code>cohesion-study spread "
                         "DIR/&lt;job_id&gt; --runs N</code> reruns a job with one particle "
                         "moved by 1e-12 m; the pair is then judged against it here.", "note")
    return (paragraph(f"YADE against LIGGGHTS by each code's own chaos: the other code's σ_t "
                      f"against a nudged ensemble of one job (cohesion-study spread), within "
                      f"when at most {SPREAD_SDS:g} standard deviations from its mean "
                      "(strength_spread.csv).", "note")
            + table(nudged, table_formats(nudged)))
