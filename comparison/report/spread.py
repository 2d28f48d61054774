"""The report's section on jobs measured against themselves (``cohesion-study spread``).

Every ``<campaign>/_spread/<job_id>/spread.json`` (the command's default place) gives one
row: the job, its ensemble's mean and standard deviation of max force, eliminated
contacts and final porosity, and, where ``--against`` named another job, that job's
difference from the mean and whether it is within the parity targets.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from comparison.diagnostics.spread import SPREAD_DIR, SPREAD_JSON
from comparison.report.html import escape, table
from comparison.targets import BULK

#: Short names of the metrics in the table.
NAMES = {"max_punch_force": "max force (N)", "eliminated_contacts_percent":
         "eliminated contacts (%)", "porosity_final": "final porosity"}


def spread_records(out: Path) -> list[dict]:
    """Every readable spread.json under ``out/_spread/`` (sorted by path)."""
    recs = []
    for path in sorted((Path(out) / SPREAD_DIR).glob(f"*/{SPREAD_JSON}")):
        try:
            recs.append(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError):
            continue
    return recs


def spread_ensembles(out: Path) -> dict[str, dict]:
    """Job id -> its ensemble's ``metrics`` (mean, sd, n per metric) in the page's units
    (porosities in percent, as :func:`comparison.report.data.ok_jobs` has them), for the
    job-by-job parity (:func:`comparison.report.parity.judge_spreads`)."""
    out_map = {}
    for rec in spread_records(out):
        if not rec.get("job_id"):
            continue
        metrics = {}
        for m, s in rec.get("metrics", {}).items():
            scale = 100.0 if m.startswith("porosity") else 1.0
            metrics[m] = {**s, **{k: scale * s[k] for k in ("mean", "sd")
                                  if s.get(k) is not None}}
        out_map[str(rec["job_id"])] = metrics
    return out_map


def spread_table(out: Path) -> pd.DataFrame:
    """One row per spread.json under ``out/_spread/`` (empty when there is none)."""
    rows = []
    for rec in spread_records(out):
        row = {"job_id": rec.get("job_id"), "model": f"{rec.get('law')}/{rec.get('simulator')}",
               "runs": rec.get("finished")}
        for m, name in NAMES.items():
            s = rec.get("metrics", {}).get(m, {})
            row[f"{name} mean"] = s.get("mean")
            row[f"{name} sd"] = s.get("sd")
        other = rec.get("against")
        row["against"] = None if other is None else \
            f"{other.get('job_id')} ({other.get('law')}/{other.get('simulator')})"
        for m, name in NAMES.items():
            c = (other or {}).get("metrics", {}).get(m, {})
            row[f"{name}: against − mean"] = c.get("difference")
            row[f"{name}: within"] = c.get("within")
        rows.append(row)
    return pd.DataFrame(rows)


def spread_section(spreads: pd.DataFrame) -> str:
    """The section: what a spread is, the targets, the table (or how to get one)."""
    head = "<h2>Jobs against themselves (cohesion-study spread)</h2>"
    if spreads.empty:
        return head + ("<p>No spread measured. <code>cohesion-study spread "
                       "DIR/&lt;job_id&gt; --runs N --against DIR/&lt;other&gt;</code> reruns a "
                       "job with one particle moved by 1e-12 m and compares the other job "
                       "with that ensemble.</p>")
    tol = "; ".join(f"{NAMES[m]} within {t:g}{' relative' if k == 'relative' else ''}"
                    for m, (k, t) in BULK.items())
    text = (head + "<p>Each job rerun from its settled bed with one particle moved by "
            "1e-12 m, a different one each run: the spread of a code against itself, the "
            "floor under any comparison of single runs. The other job is compared with the "
            f"ensemble's mean (targets: {escape(tol)}).</p>")
    formats = {c: "{:.4g}" for c in spreads.columns
               if c.endswith((" mean", " sd", "against − mean"))}
    return text + table(spreads, formats)
