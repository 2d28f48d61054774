"""How far one job's metrics move when its bed moves by a picometre: its own spread.

A compacted bed is chaotic: two runs of the same code from states that differ by
round-off end with visibly different contact networks. Before a difference between
two codes (or two laws) is read as theirs, it must exceed what one code gives against
itself. ``cohesion-study spread JOBDIR [--runs N] [--against OTHER] [--out DIR]``
(:func:`run`) reruns a job ``N`` times from its settled bed with one particle moved by
:data:`DISPLACEMENT` along x (a different particle each run), through
:func:`comparison.backends.run_job` like any job, and writes each metric's values,
mean and standard deviation (``DIR/spread.json``, ``DIR/spread.csv``). With
``--against`` another job of the same bed (the other code, another law) is compared
with that ensemble: its difference from the ensemble mean, in standard deviations too,
and whether that difference is within the parity targets
(:data:`comparison.targets.BULK`).

The job must start from a settled bed (``creation: shared``, or ``per-simulator`` with
``settling_cohesion: false``): the perturbed bed replaces it in a copy of the job's
settling directory, so the job's own inputs stay as sealed. Each run lives in
``DIR/<k>/`` (default ``<campaign>/_spread/<job_id>/``, which ``collect`` skips);
finished runs are kept. Exit 0 when every run finished (and, with ``--against``,
when the other job is within the targets of the ensemble mean), 1 when not, 2 on bad
input.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from comparison import backends
from comparison.backends import load_setup, run_job
from comparison.config.errors import InputError
from comparison.io import finite, write_json_atomic, write_text_atomic
from comparison.layout import (
    CLAIM_FILE,
    INPUT_FILES,
    OPTIONAL_INPUT_FILES,
    RESULTS_FILE,
    SETTLED_FILE,
    SETUP_FILE,
)
from comparison.measure import results
from comparison.targets import BULK

SPREAD_DIR = "_spread"
SPREAD_JSON = "spread.json"
SPREAD_CSV = "spread.csv"
#: How far the one particle moves [m]: round-off of a position, far below any physics.
DISPLACEMENT = 1e-12
#: The metrics of the ensemble (the diametral test's where the job runs one, None
#: otherwise: the report's strength section judges YADE against LIGGGHTS by them).
METRICS = ("max_punch_force", "eliminated_contacts_percent", "porosity_initial",
           "porosity_final", "contacts_t1", "contacts_t2", "strength_peak_force",
           "tensile_strength", "strength_plateau_force")


@dataclass(frozen=True)
class Options:
    """What one spread does (see the module doc)."""

    runs: int = 5
    against: Path | None = None
    out: Path | None = None


def settled_start(jobdir: Path, setup: dict[str, Any]) -> Path:
    """The job's settling directory (with ``raw/settled.csv``); InputError when the job
    has none (it settles and compacts in one run) or its bed is not settled yet."""
    where = backends.settle_location(jobdir, setup)
    if where is None:
        raise InputError(
            "the job settles and compacts in one run: there is no settled bed to perturb",
            file=str(jobdir / SETUP_FILE), key="process.creation",
            fix="use creation: shared (or settling_cohesion: false) for the study")
    settle_dir = where[0]
    if not (settle_dir / results.RAW_DIR / SETTLED_FILE).is_file():
        raise InputError("the job's bed is not settled yet", file=str(settle_dir),
                         fix="run the job first (cohesion-study run-job JOBDIR)")
    return settle_dir


def perturbed_ids(ids: list[int], runs: int) -> list[int]:
    """The particle moved in each run: spread evenly over the ids."""
    ordered = sorted(ids)
    return [ordered[(k + 1) * len(ordered) // (runs + 1)] for k in range(runs)]


def perturb(state: pd.DataFrame, pid: int) -> pd.DataFrame:
    """``state`` with particle ``pid`` moved by :data:`DISPLACEMENT` along x."""
    out = state.copy()
    row = out["id"] == pid
    if row.sum() != 1:
        raise ValueError(f"particle {pid} is not once in the state")
    out.loc[row, "x"] = out.loc[row, "x"] + DISPLACEMENT
    return out


def summary(values: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Per metric: the values, mean, standard deviation (ddof 1), min, max."""
    out = {}
    for m in METRICS:
        v = pd.to_numeric(values[m], errors="coerce").dropna().to_numpy(float)
        out[m] = {"values": v.tolist(), "n": int(v.size),
                  "mean": float(v.mean()) if v.size else None,
                  "sd": float(v.std(ddof=1)) if v.size > 1 else None,
                  "min": float(v.min()) if v.size else None,
                  "max": float(v.max()) if v.size else None}
    return out


def against(stats: dict[str, dict[str, Any]], other: dict[str, Any]) -> dict[str, Any]:
    """The other job's difference from the ensemble mean, per target metric."""
    out = {}
    for m, (kind, tol) in BULK.items():
        value, mean, sd = other.get(m), stats[m]["mean"], stats[m]["sd"]
        if value is None or mean is None:
            out[m] = {"value": value, "difference": None, "within": None}
            continue
        diff = float(value) - mean
        scale = abs(mean) if kind == "relative" else 1.0
        out[m] = {"value": float(value), "difference": diff,
                  "relative_difference": diff / mean if mean else None,
                  "in_sd": diff / sd if sd else None,
                  "within": bool(abs(diff) <= tol * scale), "target": tol, "kind": kind}
    return out


def run(jobdir: Path, options: Options) -> dict[str, Any]:
    """The spread of one job (see the module doc); writes spread.json and spread.csv."""
    if options.runs < 2:
        raise InputError(f"--runs must be at least 2 (got {options.runs})", key="--runs")
    jobdir = Path(jobdir).resolve()
    setup = load_setup(jobdir)
    settle_dir = settled_start(jobdir, setup)
    other = None
    if options.against is not None:
        other = _finished(Path(options.against).resolve(), "--against")
    out = Path(options.out or jobdir.parent / SPREAD_DIR / setup["job_id"]).resolve()
    own = _finished(jobdir, "JOBDIR") if (jobdir / RESULTS_FILE).is_file() else run_job(jobdir)
    state = pd.read_csv(settle_dir / results.RAW_DIR / SETTLED_FILE)
    ids = perturbed_ids(state["id"].astype(int).tolist(), options.runs)
    rows = [{"run": "original", "moved": None, "status": own.get("status"),
             **{m: own.get(m) for m in METRICS}}]
    for k, pid in enumerate(ids, start=1):
        copy = _prepare(jobdir, setup, settle_dir, perturb(state, pid), out / str(k))
        res = _finished(copy, "run") if (copy / RESULTS_FILE).is_file() else run_job(copy)
        rows.append({"run": k, "moved": pid, "status": res.get("status"),
                     **{m: res.get(m) for m in METRICS}})
    table = pd.DataFrame(rows)
    ok = table[table["status"] == "ok"]
    stats = summary(ok)
    report: dict[str, Any] = {
        "job": str(jobdir), "job_id": setup["job_id"], "simulator": setup["spec"]["simulator"],
        "law": setup["spec"]["law"], "displacement": DISPLACEMENT, "runs": options.runs,
        "finished": len(ok), "metrics": stats,
    }
    passed = len(ok) == len(table)
    if other is not None:
        cmp = against(stats, other)
        report["against"] = {"job": str(options.against), "job_id": other.get("job_id"),
                             "simulator": other.get("simulator"), "law": other.get("law"),
                             "metrics": cmp}
        passed = passed and all(c["within"] for c in cmp.values())
    report["passed"] = passed
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / SPREAD_CSV, table.to_csv(index=False))
    write_json_atomic(out / SPREAD_JSON, finite(report))
    report["_dir"] = str(out)
    return report


def _finished(jobdir: Path, what: str) -> dict[str, Any]:
    try:
        res = json.loads((jobdir / RESULTS_FILE).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise InputError(f"no readable results.json ({err})", file=str(jobdir), key=what,
                         fix="run the job first (cohesion-study run-job JOBDIR)") from None
    return res


def _prepare(jobdir: Path, setup: dict[str, Any], settle_dir: Path, state: pd.DataFrame,
             where: Path) -> Path:
    """A copy of the job in ``where`` whose settled bed is ``state``."""
    copy = where / jobdir.name
    if (copy / RESULTS_FILE).is_file():
        return copy
    copy.mkdir(parents=True, exist_ok=True)
    for name in (SETUP_FILE, *INPUT_FILES, *OPTIONAL_INPUT_FILES):
        if name in OPTIONAL_INPUT_FILES and not (jobdir / name).is_file():
            continue
        shutil.copyfile(jobdir / name, copy / name)
    if settle_dir.parent.name == backends.SHARED_SETTLE_DIR:
        target = where / backends.SHARED_SETTLE_DIR / settle_dir.name
    else:
        target = copy / settle_dir.name
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(settle_dir, target, ignore=shutil.ignore_patterns(".lock", CLAIM_FILE))
    settled = target / results.RAW_DIR / SETTLED_FILE
    write_text_atomic(settled, state.to_csv(index=False, float_format="%.17g"))
    return copy


def _sd_text(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.3g}"


def describe(report: dict[str, Any]) -> str:
    """One paragraph for the command line."""
    parts = []
    for m in ("max_punch_force", "eliminated_contacts_percent", "porosity_final"):
        s = report["metrics"][m]
        if s["mean"] is not None:
            parts.append(f"{m} {s['mean']:.6g} ± {_sd_text(s['sd'])} "
                         f"(range {s['min']:.6g}–{s['max']:.6g})")
    text = (f"{report['finished']} of {report['runs'] + 1} runs finished; " + "; ".join(parts))
    if "against" in report:
        cmp = report["against"]["metrics"]
        bits = []
        for m, c in cmp.items():
            if c["difference"] is None:
                bits.append(f"{m}: not measured")
                continue
            where = "within" if c["within"] else "OUTSIDE"
            bits.append(f"{m} {c['value']:.6g}: {c['difference']:+.3g} from the mean "
                        f"({_sd_text(c['in_sd'])} sd), {where} the target")
        text += f". {report['against']['job_id']}: " + "; ".join(bits)
    return text

