"""Bulk parity: YADE against LIGGGHTS job by job (same law, setup, PSD, seed, creation).

With ``creation: shared`` both codes compact the same settled bed, so a
difference is the contact models' (or the harness's); per-simulator creation
adds each code's own settling, which :func:`settling_effect` separates.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from comparison.report.html import escape, table
from comparison.targets import BULK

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
    means = means.rename(columns=DIFF_NAMES).reset_index()
    text = (head + f"<p>Matched jobs: the same law, setup, PSD, seed and creation protocol. "
            f"Parity targets: {escape(tol)}. {n_ok} of {len(cross)} matched pairs are within "
            "every target (each pair: <a href=\"parity.csv\">parity.csv</a>). A single pair "
            "carries both codes' chaos: the compacted bed amplifies any difference (a 1e-12 m "
            "displacement of one particle moves LIGGGHTS's own max force by about 1 % and its "
            "eliminated contacts by about a point), so the mean over seeds below is the "
            "better estimate, and the TOST of question (a) tests it.</p>"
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


def parity_by_law(cross: pd.DataFrame) -> dict[str, str]:
    """Per law: how many matched YADE/LIGGGHTS pairs meet every :data:`PARITY` target,
    and the range of the force difference."""
    out: dict[str, str] = {}
    if cross.empty:
        return out
    for law, g in cross.groupby("law"):
        d = g["d_max_punch_force"]
        out[str(law)] = (f"{int((g['parity'] == 'ok').sum())} of {len(g)} pairs within every "
                         f"target; force {d.min():+.1f} to {d.max():+.1f} %")
    return out
