"""Bulk parity: YADE against LIGGGHTS job by job (same law, setup, PSD, seed, creation).

With ``creation: shared`` both codes compact the same settled bed, so a
difference is the contact models' (or the harness's); per-simulator creation
adds each code's own settling, which :func:`settling_effect` separates.

A single pair cannot decide a target on its own: the compacted bed is chaotic, and one
run's chaos (about 1 % of force and a point of eliminated contacts on the demo bed) is
about the size of the targets. Where the campaign measured a spread of one of the
pair's jobs (``cohesion-study spread``), :func:`judge_spreads` judges the pair against
it: the other job within :data:`comparison.targets.SPREAD_SDS` standard deviations of
the ensemble's mean in every target metric. Where it has none, :func:`parity_by_law`
says that the pair cannot decide, and gives the command that would.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from comparison.report.html import escape, table
from comparison.targets import BULK, SPREAD_SDS

#: Bulk-parity targets, YADE against LIGGGHTS on the same job (same law, setup, PSD,
#: seed and creation): metric -> (unit of the difference, tolerance), in the page's units
#: (force in % of LIGGGHTS's, porosity in points) from the one definition,
#: :data:`comparison.targets.BULK`.
PARITY = {
    "max_punch_force": ("% of LIGGGHTS", 100.0 * BULK["max_punch_force"][1]),
    "eliminated_contacts_percent": ("points", BULK["eliminated_contacts_percent"][1]),
    "porosity_final": ("points", 100.0 * BULK["porosity_final"][1]),
}
PAIR_KEY = ["creation", "setup", "psd", "law", "seed"]


def cross_simulator(ok: pd.DataFrame) -> pd.DataFrame:
    """YADE − LIGGGHTS per matched job (same creation, setup, PSD, law and seed).

    Columns ``<metric>_yade``, ``<metric>_liggghts``, ``d_<metric>`` (the force in
    percent of LIGGGHTS's, the others in points), ``parity`` (every difference
    within :data:`PARITY`) and, where the table has them, ``job_id_yade`` and
    ``job_id_liggghts``.
    """
    if ok.empty or not {"yade", "liggghts"} <= set(ok["simulator"]):
        return pd.DataFrame()
    frame = ok.copy()
    frame["creation"] = frame["creation"].fillna("per-simulator")
    cols = list(PARITY) + (["job_id"] if "job_id" in frame.columns else [])
    sides = {
        sim: frame[frame["simulator"] == sim].set_index(PAIR_KEY)[cols]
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


def judge_spreads(cross: pd.DataFrame, ensembles: dict[str, dict]) -> pd.DataFrame:
    """``cross`` with each pair judged against a measured spread of one of its jobs.

    ``ensembles``: job id -> its spread's ``metrics`` (``spread.json``: per metric the
    ensemble's ``mean``, ``sd`` and ``n``). A pair one of whose jobs has an ensemble (the
    LIGGGHTS job's first) gets ``spread_of`` (that job's simulator), ``spread_runs``,
    ``sd_<metric>`` (the other job's distance from the ensemble mean in standard
    deviations) and ``spread``: ``within`` when every target metric lies within
    :data:`comparison.targets.SPREAD_SDS` standard deviations, else ``outside``; the
    others get none.
    """
    cross = cross.copy()
    for c in ("spread_of", "spread_runs", "spread", *(f"sd_{m}" for m in PARITY)):
        cross[c] = None
    if cross.empty or "job_id_yade" not in cross.columns:
        return cross
    for i, row in cross.iterrows():
        for own, other in (("liggghts", "yade"), ("yade", "liggghts")):
            ens = ensembles.get(str(row[f"job_id_{own}"]))
            z = _distances(ens, row, other) if ens else None
            if z is None:
                continue
            cross.at[i, "spread_of"] = own
            cross.at[i, "spread_runs"] = min(int(ens[m].get("n") or 0) for m in PARITY)
            for m, v in z.items():
                cross.at[i, f"sd_{m}"] = v
            cross.at[i, "spread"] = ("within" if all(abs(v) <= SPREAD_SDS for v in z.values())
                                     else "outside")
            break
    return cross


def _distances(ens: dict, row: pd.Series, other: str) -> dict[str, float] | None:
    """The other job's distance from the ensemble mean in its standard deviations, per
    target metric; None when the ensemble cannot judge (a metric without mean or sd)."""
    out = {}
    for m in PARITY:
        s = ens.get(m) or {}
        mean, sd, value = s.get("mean"), s.get("sd"), row[f"{m}_{other}"]
        if mean is None or not sd or pd.isna(value):
            return None
        out[m] = (float(value) - float(mean)) / float(sd)
    return out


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


#: Display names with units of the YADE − LIGGGHTS differences.
DIFF_NAMES = {
    "d_max_punch_force": "Δ max punch force (% of LIGGGHTS)",
    "d_eliminated_contacts_percent": "Δ eliminated contacts (points)",
    "d_porosity_final": "Δ porosity at max compaction (points)",
}


def parity_section(cross: pd.DataFrame) -> str:
    """The job-by-job section: targets, the mean over seeds per setup, PSD and law, and
    what settling adds; every pair is in ``parity.csv`` beside the page."""
    head = "<h2>YADE against LIGGGHTS, job by job</h2>"
    if cross.empty:
        return head + "<p>No job finished in both simulators.</p>"
    tol = "; ".join(f"{m.replace('_', ' ')} within {t:g} {u}" for m, (u, t) in PARITY.items())
    n_ok = int((cross["parity"] == "ok").sum())
    d_cols = list(DIFF_NAMES)
    means = cross.groupby(["creation", "setup", "psd", "law"])[d_cols].mean()
    means["pairs (seeds)"] = cross.groupby(["creation", "setup", "psd", "law"]).size()
    means["pairs within every target"] = cross.assign(_ok=cross["parity"] == "ok").groupby(
        ["creation", "setup", "psd", "law"])["_ok"].sum()
    spread = cross["spread"] if "spread" in cross.columns else pd.Series(None, cross.index)
    judged = spread.notna()
    if judged.any():
        counts = cross.assign(_in=spread == "within", _judged=judged).groupby(
            ["creation", "setup", "psd", "law"])[["_in", "_judged"]].sum()
        means["pairs within their spread"] = [
            f"{int(i)} of {int(j)}" if j else "–"
            for i, j in zip(counts["_in"], counts["_judged"], strict=True)]
    means = means.rename(columns=DIFF_NAMES).reset_index()
    text = (head + f"<p>Matched jobs: the same law, setup, PSD, seed and creation protocol. "
            f"Parity targets: {escape(tol)}. {n_ok} of {len(cross)} matched pairs are within "
            "every target (each pair: <a href=\"parity.csv\">parity.csv</a>). A single pair "
            "carries both codes' chaos: the compacted bed amplifies any difference (a 1e-12 m "
            "displacement of one particle moves LIGGGHTS's own max force by about 1 % and its "
            "eliminated contacts by about a point), so the mean over seeds below is the "
            "better estimate, and the TOST of question (a) tests it. "
            + (f"{int((spread == 'within').sum())} of {int(judged.sum())} pairs with a "
               f"measured spread lie within {SPREAD_SDS:g} standard deviations of it in every "
               "target metric (the other job against the ensemble's mean: sd_* in "
               "parity.csv)." if judged.any() else
               "No pair has a measured spread (<code>cohesion-study spread</code>): a single "
               "pair cannot decide a target.") + "</p>"
            + table(means, dict.fromkeys(DIFF_NAMES.values(), "{:+.2f}")))
    effect = settling_effect(cross)
    if not effect.empty:
        shown = effect.rename(columns={f"{c}_{w}": f"{n} {w.replace('_', '-')}"
                                       for c, n in DIFF_NAMES.items()
                                       for w in ("per_simulator", "shared", "settling")})
        fmt = {c: "{:+.2f}" for c in shown.columns if c.startswith("Δ")}
        text += ("<h3>What settling adds</h3><p>The YADE − LIGGGHTS difference with "
                 "per-simulator creation minus the same difference from the shared bed: "
                 "the part of the cross-simulator difference that the settling stage "
                 "makes.</p>" + table(shown, fmt))
    return text


#: Runs of the spread that :func:`parity_by_law` proposes (the job and this many nudged).
SPREAD_RUNS = 6


def parity_by_law(cross: pd.DataFrame, out: str = "DIR") -> dict[str, str]:
    """Per law, the answer's "bulk parity (job by job)" cell, as a user reads it.

    Pairs with a spread (:func:`judge_spreads`) are judged against it; a single pair
    without one cannot decide (its chaos is about the target), and the cell says so with
    the command that would (the LIGGGHTS job's spread against the YADE job, campaign
    directory ``out``); then the range of the force difference.
    """
    result: dict[str, str] = {}
    if cross.empty:
        return result
    if "spread" not in cross.columns:
        cross = judge_spreads(cross, {})
    for law, g in cross.groupby("law"):
        judged = g[g["spread"].notna()]
        alone = g[g["spread"].isna()]
        parts = []
        if len(judged):
            n_in = int((judged["spread"] == "within").sum())
            parts.append(f"{n_in} of {len(judged)} pairs within {SPREAD_SDS:g} s.d. of their "
                         "spread")
        if len(alone):
            lead = (f"{len(alone)} pair{'s' if len(alone) > 1 else ''} without a spread: "
                    if len(judged) else "")
            shared = alone[alone["creation"] == "shared"]
            if len(shared) and "job_id_yade" in shared.columns:
                r = shared.iloc[0]
                parts.append(lead + "a single pair cannot decide (one run's chaos is about the "
                             f"target); to decide: cohesion-study spread {out}/"
                             f"{r['job_id_liggghts']} --runs {SPREAD_RUNS} --against "
                             f"{out}/{r['job_id_yade']}")
            else:
                parts.append(lead + "a single pair cannot decide (one run's chaos is about the "
                             "target); each code settles its own bed here: read the TOST over "
                             "seeds")
        d = g["d_max_punch_force"]
        parts.append(f"force {d.min():+.1f} to {d.max():+.1f} %")
        result[str(law)] = "; ".join(parts)
    return result
