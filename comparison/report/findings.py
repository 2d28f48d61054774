"""The paper's findings, each tested per simulator with our data.

A finding gets a verdict per simulator — *agree*, *disagree* or *not
testable* (and why) — and the numbers behind it. Trends over a factor use the
mean over seeds at each level of that factor (setups of Table 2, one PSD at a
time); "no relationship" is a least-squares slope whose p-value is above 0.05;
"falls" is a Spearman rank correlation of −0.8 or below. The paper compared
SJKR/SJKR2 in LIGGGHTS with linear cohesion in EDEM; here every law runs in
both codes, so each statement is tested within each code, and the paper's own
pairing (SJKR2 in one code, linear in the other) is added as a row of its own.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import pandas as pd

from comparison.report.data import FACTORS, PAPER_POROSITY, SIMULATORS, law_order
from comparison.report.stability import flagged_unstable

#: "falls with the factor": Spearman's rank correlation at or below this.
FALLING_RHO = -0.8
#: Figure 5a: the paper's force is flat at small timesteps and falls from ~15 % of the
#: Rayleigh time on; Table 2's levels are ~5, 10, 15, 20, 25, 30 %, so "small" is below 12 %.
FLAT_BELOW = 12.0
#: "no relationship": the least-squares slope's two-sided p-value above this.
TREND_P = 0.05


@dataclass(frozen=True)
class Finding:
    """One of the paper's statements, in one simulator (or pairing), and our verdict."""

    statement: str
    simulator: str
    verdict: str  # agree | disagree | not testable
    evidence: str


def _levels(ok: pd.DataFrame, factor: str, metric: str) -> dict[tuple[str, str], pd.Series]:
    """(law, PSD) -> mean of ``metric`` over seeds per level of ``factor`` (sorted)."""
    setups, xcol, _, _ = FACTORS[factor]
    data = ok[ok["setup"].isin(setups)]
    return {(law, psd): g.groupby(xcol)[metric].mean().sort_index()
            for (law, psd), g in data.groupby(["law", "psd"])}


def _fmt_levels(s: pd.Series, unit: str) -> str:
    return ", ".join(f"{x:.3g}→{v:.3g}" for x, v in s.items()) + f" {unit}"


def _trend(ok: pd.DataFrame, factor: str, metric: str, unit: str, min_levels: int,
           test: Callable[[pd.Series, pd.DataFrame], tuple[bool, str]]) -> tuple[str, str]:
    """Apply ``test`` to every (law, PSD) with ``min_levels`` levels: the verdict and the
    evidence, or "not testable" with the reason."""
    setups, xcol, _, _ = FACTORS[factor]
    lv = {k: s for k, s in _levels(ok, factor, metric).items() if len(s) >= min_levels}
    if not lv:
        have = ok[ok["setup"].isin(setups)]["setup"].nunique()
        return "not testable", (f"needs ≥ {min_levels} of setups {', '.join(map(str, setups))}"
                                f" (finished: {have})")
    verdicts, parts = [], []
    rank = {law: i for i, law in enumerate(law_order(law for law, _ in lv))}
    for (law, psd), s in sorted(lv.items(), key=lambda kv: (rank[kv[0][0]], kv[0][1])):
        jobs = ok[(ok["law"] == law) & (ok["psd"] == psd) & ok["setup"].isin(setups)]
        good, why = test(s, jobs.assign(_x=jobs[xcol]))
        verdicts.append(good)
        parts.append(f"{law}/{psd}: {_fmt_levels(s, unit)} ({why})")
    return ("agree" if all(verdicts) else "disagree"), "; ".join(parts)


def _spearman(s: pd.Series) -> float:
    from scipy import stats

    if s.nunique() < 2:
        return float("nan")  # constant: no rank correlation
    return float(stats.spearmanr(s.index, s.to_numpy()).statistic)


def _slope_p(jobs: pd.DataFrame, metric: str, log_x: bool) -> tuple[float, float]:
    import numpy as np
    from scipy import stats

    x = np.log10(jobs["_x"].to_numpy(float)) if log_x else jobs["_x"].to_numpy(float)
    y = jobs[metric].to_numpy(float)
    if len(set(x)) < 2 or len(y) < 3:
        return float("nan"), float("nan")
    fit = stats.linregress(x, y)
    return float(fit.slope), float(fit.pvalue)


def _force_timestep(s: pd.Series, _: pd.DataFrame) -> tuple[bool, str]:
    low, high = s[s.index < FLAT_BELOW], s[s.index >= FLAT_BELOW]
    if len(low) < 2 or not len(high):
        return False, (f"needs two levels below {FLAT_BELOW:g} % Rayleigh and one from "
                       "there on")
    spread = 100.0 * (low.max() - low.min()) / low.mean()
    fall = 100.0 * (high.iloc[-1] - low.iloc[-1]) / low.iloc[-1]
    return spread <= 5.0 and fall < -5.0, (
        f"spread below {FLAT_BELOW:g} % Rayleigh {spread:.1f} %, from there on "
        f"{fall:+.0f} %")


def _no_trend(metric: str, log_x: bool, unit: str) -> Callable[[pd.Series, pd.DataFrame],
                                                                tuple[bool, str]]:
    def test(_: pd.Series, jobs: pd.DataFrame) -> tuple[bool, str]:
        slope, p = _slope_p(jobs, metric, log_x)
        per = " per decade" if log_x else " per level unit"
        return (not p < TREND_P), f"slope {slope:+.3g} {unit}{per}, p = {p:.2g}"
    return test


def _falls(s: pd.Series, _: pd.DataFrame) -> tuple[bool, str]:
    rho = _spearman(s)
    ratio = s.iloc[0] / s.iloc[-1]
    return rho <= FALLING_RHO + 1e-9, f"Spearman ρ = {rho:+.2f}, ×{ratio:.2g} first/last"


def _force_tolerance(s: pd.Series, _: pd.DataFrame) -> tuple[bool, str]:
    need = {0.001, 0.1, 1.0}
    if not need <= {round(x, 6) for x in s.index}:
        return False, "needs 0.001, 0.1 and 1 mm"
    f = {round(x, 6): v for x, v in s.items()}
    slight, big = f[0.1] - f[0.001], f[1.0] - f[0.1]
    return (big > abs(slight) and f[1.0] > f[0.001]), (
        f"0.001→0.1 mm {slight:+.0f} N, 0.1→1 mm {big:+.0f} N")


def _cost_tolerance(s: pd.Series, _: pd.DataFrame) -> tuple[bool, str]:
    steps = s.diff().dropna()
    rho = _spearman(s)
    first = float(steps.iloc[0]) if len(steps) else float("nan")
    biggest = bool(len(steps)) and first == steps.min()
    return (rho <= FALLING_RHO + 1e-9 and biggest), (f"Spearman ρ = {rho:+.2f}; largest drop "
                                              f"{'first' if biggest else 'not first'}")


def _tolerance_optimum(s: pd.Series, jobs: pd.DataFrame) -> tuple[bool, str]:
    f = {round(x, 6): v for x, v in s.items()}
    c = jobs.groupby("_x")["wall_time"].mean()
    c = {round(x, 6): v for x, v in c.items()}
    if not {0.001, 0.01} <= set(f):
        return False, "needs 0.001 and 0.01 mm"
    df = 100.0 * (f[0.01] - f[0.001]) / f[0.001]
    return (abs(df) <= 5.0 and c[0.01] < c[0.001]), (
        f"force 0.01 vs 0.001 mm {df:+.1f} %, cost ×{c[0.01] / c[0.001]:.2f}")


def _sjkr_min_at(speed: float) -> Callable[[pd.Series, pd.DataFrame], tuple[bool, str]]:
    def test(s: pd.Series, _: pd.DataFrame) -> tuple[bool, str]:
        at = s.idxmin()
        return abs(at - speed) < 1e-12, f"lowest at {at:g} m/s"
    return test


def _factor_findings(ok: pd.DataFrame) -> list[tuple[str, str, str]]:
    """(statement, verdict, evidence) of the per-factor findings for one simulator."""
    rows = []
    verdict, ev = _trend(ok, "timestep", "max_punch_force", "N", 4, _force_timestep)
    unstable = ok[ok["setup"].isin(FACTORS["timestep"][0]) & flagged_unstable(ok)]
    if len(unstable):
        ev += (f". {len(unstable)} of these jobs are flagged unstable (setups "
               f"{', '.join(map(str, sorted(set(unstable['setup']))))}): their force is "
               "numerical, see the stability section")
    rows.append(("Fig. 5a: max force flat at small timesteps, falling from ~15 % Rayleigh on",
                 verdict, ev))
    rows.append(("Fig. 5b: eliminated contacts do not depend on the timestep",
                 *_trend(ok, "timestep", "eliminated_contacts_percent", "%", 3,
                         _no_trend("eliminated_contacts_percent", False, "points"))))
    rows.append(("Fig. 5c: cost falls as the timestep grows",
                 *_trend(ok, "timestep", "wall_time", "s", 3, _falls)))
    rows.append(("Fig. 6a: max force rises with the tolerance, slightly up to 0.1 mm, "
                 "strongly from 0.1 to 1 mm",
                 *_trend(ok, "tolerance", "max_punch_force", "N", 3, _force_tolerance)))
    rows.append(("Fig. 6c: cost falls as the tolerance grows, most from 0.001 to 0.01 mm",
                 *_trend(ok, "tolerance", "wall_time", "s", 3, _cost_tolerance)))
    rows.append(("§3.2: 0.01 mm is the optimum tolerance (force within 5 % of 0.001 mm's, "
                 "lower cost)",
                 *_trend(ok, "tolerance", "max_punch_force", "N", 2, _tolerance_optimum)))
    rows.append(("Fig. 7a: no relationship between punch speed and max force",
                 *_trend(ok, "punch_speed", "max_punch_force", "N", 3,
                         _no_trend("max_punch_force", True, "N"))))
    sjkr = ok[ok["law"] == "sjkr"]
    rows.append(("Fig. 7b: eliminated contacts lowest at 0.1 m/s for SJKR",
                 *_trend(sjkr, "punch_speed", "eliminated_contacts_percent", "%", 3,
                         _sjkr_min_at(0.1))))
    rows.append(("Fig. 7c: cost falls strongly as the punch speed grows",
                 *_trend(ok, "punch_speed", "wall_time", "s", 3, _falls)))
    return rows


def _law_means(ok: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Per PSD (rows) and law (columns): the mean of ``metric`` over the (setup, seed)
    pairs every law of the PSD ran."""
    out = {}
    for psd, g in ok.groupby("psd"):
        keys = [set(zip(m["setup"], m["seed"], strict=True)) for _, m in g.groupby("law")]
        common = set.intersection(*keys) if keys else set()
        sel = g[[(a, b) in common for a, b in zip(g["setup"], g["seed"], strict=True)]]
        out[psd] = sel.groupby("law")[metric].mean()
    return pd.DataFrame(out).T


def _law_findings(force: pd.DataFrame, elim: pd.DataFrame) -> list[tuple[str, str, str]]:
    rows = []
    if {"sjkr2", "linear"} <= set(force.columns):
        d = (force["sjkr2"] - force["linear"]).dropna()
        rows.append(("Fig. 8a: SJKR2 and linear max forces differ by < 150 N",
                     "agree" if (d.abs() < 150).all() else "disagree",
                     "; ".join(f"{p}: {v:+.0f} N (sjkr2 − linear)" for p, v in d.items())))
    else:
        rows.append(("Fig. 8a: SJKR2 and linear max forces differ by < 150 N", "not testable",
                     "needs both laws"))
    others = [law for law in ("sjkr2", "linear") if law in force.columns]
    if "sjkr" in force.columns and others:
        gaps = {(p, o): force.loc[p, "sjkr"] - force.loc[p, o] for p in force.index
                for o in others}
        rows.append(("Fig. 8a: SJKR's max force exceeds the others' by > 250 N",
                     "agree" if all(v > 250 for v in gaps.values()) else "disagree",
                     "; ".join(f"{p}: sjkr − {o} {v:+.0f} N" for (p, o), v in gaps.items())))
        sj, rest = elim["sjkr"], elim[others]
        rows.append(("Fig. 8b: mean eliminated contacts > 3 % for SJKR, < 1.5 % for SJKR2 "
                     "and linear",
                     "agree" if (sj > 3.0).all() and (rest < 1.5).all().all() else "disagree",
                     "; ".join(f"{p}: " + ", ".join(f"{law} {elim.loc[p, law]:.2f} %"
                                                    for law in ["sjkr", *others])
                               for p in elim.index)))
    else:
        for s in ("Fig. 8a: SJKR's max force exceeds the others' by > 250 N",
                  "Fig. 8b: mean eliminated contacts > 3 % for SJKR, < 1.5 % for SJKR2 and "
                  "linear"):
            rows.append((s, "not testable", "needs SJKR and another law"))
    return rows


def _psd_findings(ok: pd.DataFrame) -> list[tuple[str, str, str]]:
    psds = set(ok["psd"])
    force_s = "§3.4: max force MP > UD > ND"
    cost_s = "§3.4: cost MP < ND < UD"
    if not {"MP", "UD", "ND"} <= psds:
        why = f"needs the MP, UD and ND PSDs (finished: {', '.join(sorted(psds))})"
        return [(force_s, "not testable", why), (cost_s, "not testable", why)]
    both = ok[ok.groupby("setup")["psd"].transform("nunique") == 3]  # setups run on all 3
    f = both.groupby(["law", "psd"])["max_punch_force"].mean().unstack()
    c = both.groupby(["law", "psd"])["wall_time"].mean().unstack()
    setups = ", ".join(map(str, sorted(set(both["setup"]))))
    return [
        (force_s, "agree" if ((f["MP"] > f["UD"]) & (f["UD"] > f["ND"])).all() else "disagree",
         f"setup {setups}: " + "; ".join(f"{law}: MP {r.MP:.0f}, UD {r.UD:.0f}, ND {r.ND:.0f} N"
                                         for law, r in f.iterrows())),
        (cost_s, "agree" if ((c["MP"] < c["ND"]) & (c["ND"] < c["UD"])).all() else "disagree",
         f"setup {setups}: " + "; ".join(f"{law}: MP {r.MP:.0f}, ND {r.ND:.0f}, UD {r.UD:.0f} s"
                                         for law, r in c.iterrows())),
    ]


def _porosity_finding(ok: pd.DataFrame) -> tuple[str, str, str]:
    from comparison.report.porosity import POROSITIES, POROSITY_FIT_POINTS, porosity_table

    statement = "§3.4: porosity 54.5 → 44.7 % (MP; setup 16), some definition within 2 points"
    sel = ok[ok["setup"] == 16] if (ok["setup"] == 16).any() else ok
    table = porosity_table(sel)
    parts, fits = [], []
    for psd, t in table.groupby("psd"):
        paper = PAPER_POROSITY.get(psd)
        if paper is None:
            continue
        for which, ref in zip(("initial", "final"), paper, strict=True):
            cand = t[[POROSITIES[c][3] == which for c in t["definition"]]]
            if cand.empty:
                continue
            best = cand.loc[cand["ours − paper"].abs().idxmin()]
            fits.append(abs(best["ours − paper"]) <= POROSITY_FIT_POINTS)
            parts.append(f"{psd} {which} {ref} %: closest {best['definition']} "
                         f"{best['all models']:.1f} %")
    if not parts:
        return statement, "not testable", "no PSD of the paper"
    where = "setup 16" if (ok["setup"] == 16).any() else "every setup (no setup 16)"
    return statement, "agree" if all(fits) else "disagree", f"{where}: " + "; ".join(parts)


def paper_findings(ok: pd.DataFrame) -> list[Finding]:
    """Every finding the data can test, per simulator, plus the paper's cross-code pairing."""
    out: list[Finding] = []
    for sim in [s for s in SIMULATORS if s in set(ok["simulator"])]:
        mine = ok[ok["simulator"] == sim]
        rows = _factor_findings(mine)
        rows += _law_findings(_law_means(mine, "max_punch_force"),
                              _law_means(mine, "eliminated_contacts_percent"))
        rows += _psd_findings(mine)
        rows.append(_porosity_finding(mine))
        out += [Finding(s, sim, v, e) for s, v, e in rows]
    sims = sorted(set(ok["simulator"]))
    for s2, s1 in itertools.permutations(sims, 2):  # SJKR2 in one code, linear in the other
        a = ok[(ok["law"] == "sjkr2") & (ok["simulator"] == s2)]
        b = ok[(ok["law"] == "linear") & (ok["simulator"] == s1)]
        both = a.merge(b, on=["setup", "psd", "seed"], suffixes=("_a", "_b"))
        if both.empty:
            continue
        d = (both["max_punch_force_a"] - both["max_punch_force_b"]).groupby(both["psd"]).mean()
        out.append(Finding("Fig. 8a: SJKR2 and linear max forces differ by < 150 N "
                           "(the paper's pairing: the two laws in different codes)",
                           f"sjkr2/{s2} vs linear/{s1}",
                           "agree" if (d.abs() < 150).all() else "disagree",
                           "; ".join(f"{p}: {v:+.0f} N over {int((both['psd'] == p).sum())} "
                                     "matched jobs" for p, v in d.items())))
    return out
