"""Equivalence by two one-sided tests (TOST) over seeds, and the study's two questions.

For each pair of models — law A in simulator X against law B in simulator Y —
and each metric, the jobs are matched by (setup, PSD, seed) (matched jobs start
from the same initial packing), d = A − B per match, and the mean of d gets a
90 % t confidence interval. Against the study's margin ±m the verdict is
*equivalent* when the interval lies inside (−m, m) (TOST at α = 0.05, p from
statsmodels), *different* when it lies entirely outside [−m, m], else
*inconclusive*. Margins (the study's ``margins``): max punch force
±``max_punch_force_percent`` % of the pair's mean, eliminated contacts
±``eliminated_contacts_points`` points, porosity ±``porosity_points`` points.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pandas as pd

from comparison.config.sections import Margins
from comparison.report.data import law_order

#: The metrics tested for equivalence.
TESTED = ("max_punch_force", "eliminated_contacts_percent", "porosity_final")
MATCH_KEY = ["setup", "psd", "seed"]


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
    for a, b in itertools.combinations(models, 2):
        for metric in TESTED:
            left = ok[ok["model"] == a].set_index(MATCH_KEY)[metric].dropna()
            right = ok[ok["model"] == b].set_index(MATCH_KEY)[metric].dropna()
            both = left.to_frame("a").join(right.to_frame("b"), how="inner")
            if metric == "max_punch_force":
                scale = float(np.mean(np.abs(both.to_numpy()))) if len(both) else 0.0
                margin = margins.max_punch_force_percent / 100.0 * scale
            elif metric == "eliminated_contacts_percent":
                margin = margins.eliminated_contacts_points
            else:
                margin = margins.porosity_points
            res = tost((both["a"] - both["b"]).to_numpy(), margin)
            law_a, sim_a = a.split("/")
            law_b, sim_b = b.split("/")
            rows.append({"model_a": a, "model_b": b, "law_a": law_a, "simulator_a": sim_a,
                         "law_b": law_b, "simulator_b": sim_b, "metric": metric, **res})
    return pd.DataFrame(rows)


def _verdicts(rows: pd.DataFrame) -> dict[str, Any]:
    """metric -> "verdict (mean diff [CI], n)" for one model pair's rows."""
    out: dict[str, Any] = {}
    for _, r in rows.iterrows():
        unit = "N" if r["metric"] == "max_punch_force" else "points"
        if r["n"] == 0:
            out[r["metric"]] = "no matched jobs"
            continue
        ci = ("" if math.isnan(r["ci_low"]) else
              f" [{r['ci_low']:+.3g}, {r['ci_high']:+.3g}]")
        out[r["metric"]] = (f"{r['verdict']}: {r['mean_diff']:+.3g}{ci} {unit} "
                            f"(margin ±{r['margin']:.3g}, n={r['n']})")
    return out


def same_law_across_simulators(eq: pd.DataFrame) -> pd.DataFrame:
    """Question (a): per law, YADE against LIGGGHTS (rows of the equivalence table with
    the same law in both simulators; differences YADE − LIGGGHTS)."""
    if eq.empty:
        return pd.DataFrame()
    sel = eq[(eq["law_a"] == eq["law_b"]) & (eq["simulator_a"] != eq["simulator_b"])]
    rows = []
    for law in law_order(sel["law_a"]):
        g = sel[sel["law_a"] == law].copy()
        if (g["simulator_a"] == "liggghts").all():  # a − b is LIGGGHTS − YADE: flip
            flipped = 0.0 - g[["mean_diff", "ci_high", "ci_low"]].to_numpy()  # no "-0"
            g[["mean_diff", "ci_low", "ci_high"]] = flipped
        rows.append({"law": law, **_verdicts(g)})
    return pd.DataFrame(rows)


def laws_within_simulator(eq: pd.DataFrame) -> pd.DataFrame:
    """Question (b): per simulator and pair of laws, the equivalence verdicts."""
    if eq.empty:
        return pd.DataFrame()
    sel = eq[(eq["simulator_a"] == eq["simulator_b"]) & (eq["law_a"] != eq["law_b"])]
    rows = []
    for (sim, a, b), g in sel.groupby(["simulator_a", "law_a", "law_b"], sort=True):
        rows.append({"simulator": sim, "laws": f"{a} − {b}", **_verdicts(g)})
    return pd.DataFrame(rows)
