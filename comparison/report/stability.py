"""Stability of every job and timestep convergence of the timestep setups 1–6.

A job is flagged unstable when its kinetic energy grew without a matching punch
work (:mod:`comparison.measure.stability`); it ran *beyond its timestep limit* when its
timestep exceeds the largest stable one of its bed at maximum compaction
(:mod:`comparison.measure.results.limit`, ``results.json`` ``timestep_limit_ratio`` > 1).
``cohesion-study converge`` reruns a job at dt/2 and records whether each metric is
dt-converged.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from comparison.report.data import FACTORS, model_name
from comparison.targets import CONVERGE


def flagged_unstable(df: pd.DataFrame) -> pd.Series:
    """Per job: True when its results say ``stable`` is false (None/missing: False)."""
    if "stable" not in df:
        return pd.Series(False, index=df.index)
    return df["stable"].map(lambda x: x is not None and not pd.isna(x) and not bool(x))


def beyond_limit(df: pd.DataFrame) -> pd.Series:
    """Per job: True when its timestep exceeds its bed's limit at maximum compaction
    (``timestep_limit_ratio`` > 1; None/missing: False)."""
    if "timestep_limit_ratio" not in df:
        return pd.Series(False, index=df.index)
    return pd.to_numeric(df["timestep_limit_ratio"], errors="coerce").fillna(0.0) > 1.0


def limit_sentence(ok: pd.DataFrame) -> str:
    """Which finished jobs ran beyond their bed's timestep limit, by setup, and why it
    matters (empty when the limit was not measured)."""
    if "timestep_limit_ratio" not in ok:
        return ""
    ratio = pd.to_numeric(ok["timestep_limit_ratio"], errors="coerce")
    if ratio.isna().all():
        return ""
    measured = ok[ratio.notna()]
    over = ok[beyond_limit(ok)]
    if over.empty:
        return (f"Every one of the {len(measured)} finished jobs with a measured limit ran below "
                "its bed's timestep limit at maximum compaction (largest dt / limit "
                f"{ratio.max():.2f}; comparison.measure.results.limit).")
    by_setup = [f"setup {k} ({len(g)} job{'' if len(g) == 1 else 's'}, dt / limit "
                f"{g['timestep_limit_ratio'].min():.2f}–{g['timestep_limit_ratio'].max():.2f})"
                for k, g in over.assign(timestep_limit_ratio=ratio[over.index]).groupby("setup")]
    return (f"{len(over)} of {len(measured)} finished jobs ran beyond their bed's timestep "
            "limit at maximum compaction: " + "; ".join(by_setup) + ". There the compacted "
            "bed's heavily damped spin modes grow under the explicit scheme, in every DEM code "
            "alike and at the same rate (comparison.measure.results.limit; cohesion-study "
            "hold), until sliding caps them: their max force may still be dt-converged, but "
            "what they measure after maximum compaction (eliminated contacts, final "
            "porosity) carries a numerical instability; check it at dt/2 (cohesion-study "
            "converge).")


def unstable_sentence(ok: pd.DataFrame) -> str:
    """The finished jobs flagged unstable (or that there are none), then
    :func:`limit_sentence`."""
    limit = limit_sentence(ok)
    return _unstable(ok) + (" " + limit if limit else "")


def _unstable(ok: pd.DataFrame) -> str:
    bad = ok[flagged_unstable(ok)]
    if bad.empty:
        return ("No finished job is flagged unstable (kinetic energy against the punch's "
                "work, comparison.measure.stability).")
    items = []
    for _, r in bad.sort_values(["setup", "psd", "model", "seed"]).iterrows():
        gap = r.get("instability_gap")
        where = f", below {1000.0 * float(gap):.1f} mm" if gap is not None and not pd.isna(
            gap) else ""
        items.append(f"{r['job_id']} (setup {r['setup']}, {r['psd']}, {r['model']}, seed "
                     f"{r['seed']}{where})")
    return (f"{len(bad)} of {len(ok)} finished jobs are flagged unstable — their kinetic "
            "energy grew without a matching punch work (comparison.measure.stability), so what "
            "they measure from that gap on is numerical, not physical: " + "; ".join(items) + ".")


def timestep_convergence(df: pd.DataFrame, out: Path) -> pd.DataFrame:
    """The timestep setups' finished and failed jobs with stability and dt convergence
    (from converge.json where ``cohesion-study converge`` ran)."""
    from comparison.diagnostics import converge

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
            "dt / limit": pd.to_numeric(r.get("timestep_limit_ratio"), errors="coerce"),
            "force change at dt/2": force["changes"][0] if force and force["changes"][0]
            is not None else math.nan,
            "max force dt-converged": verdicts.get("max_punch_force", "not measured"),
            "all metrics dt-converged": ("converged" if rec["converged"] else
                                         "not converged") if rec else "not measured",
        })
    return pd.DataFrame(rows)


def figure5_paragraph(tc: pd.DataFrame) -> str:
    """What stability and dt convergence say about the paper's Figure 5 finding."""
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
    ratio = tc["dt / limit"].dropna() if "dt / limit" in tc else pd.Series(dtype=float)
    if len(ratio):
        over = tc.loc[ratio.index][ratio > 1.0]
        setups = ", ".join(map(str, sorted(set(over["setup"])))) or "none"
        parts.append(f"{len(over)} of the {len(ratio)} with a measured timestep limit ran beyond "
                     f"their bed's limit at maximum compaction (setups {setups}; dt / limit "
                     f"{ratio.min():.2f}–{ratio.max():.2f}): there the explicit scheme "
                     "amplifies the compacted bed's damped spin modes. ")
    if len(failed):
        pct = sorted({round(float(x), 1) for x in failed["rayleigh_percent"]})
        parts.append(f"{len(failed)} failed outright (at {', '.join(f'{x:g}' for x in pct)} % "
                     "Rayleigh; their reasons are listed above). ")
    if len(measured):
        tol = 100.0 * CONVERGE["max_punch_force"][1]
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
