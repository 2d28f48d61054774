"""Timestep convergence of one job: rerun it at dt/2 (and dt/4), compare every metric.

``cohesion-study converge JOBDIR [--levels 2|3] [--out DIR]`` prepares copies of a
job with the timestep halved (and quartered): proper job directories, whose resolved
setup differs only in ``timestep`` (and the numbers derived from it), so they get
their own content-hash id. They live in ``DIR`` (default
``<campaign>/_converge/<job_id>/``, which ``collect`` skips), each as
``DIR/<job_id>/``; they run through :func:`comparison.backends.run_job` like any job
(finished ones are not run again; the original job is run first if it has no
results). ``DIR/converge.json`` and ``DIR/converge.csv`` then hold every metric at
each level, its change against the next finer level and a verdict.

Verdict per metric: ``converged`` when every change between neighbouring levels is
within the metric's tolerance (:data:`comparison.targets.CONVERGE`), ``not converged``
otherwise (also when a level failed or lacks the value), ``not judged`` for the cost.
The tolerances:

* max punch force: 3 % relative. Measured (LIGGGHTS, MP, linear, seed 1): between
  stable runs the peak moves by up to 1.9 % (2e-6 -> 1e-6 s at 0.2 m/s: 3884 -> 3961 N;
  1.25e-6 vs 1e-6 s at 0.1 m/s: 3934 vs 3862 N; the trajectories are chaotic), while
  runs flagged unstable lose 4 % (2e-6 s at 0.1 m/s, unstable below 8.7 mm) to 50 %.
* porosities: 0.5 percentage points (the report's equivalence margin is 1 point).
* eliminated contacts: 1 percentage point (the equivalence margin).
* stable: the same verdict; instability gap: within 0.5 mm (or absent at both).
* peak kinetic energies: 50 % relative (bursts; unstable runs differ x10-1000).
"""

from __future__ import annotations

import itertools
import json
import math
import shutil
from pathlib import Path
from typing import Any

from comparison.backends import RunOptions, load_setup, run_job
from comparison.config.errors import InputError
from comparison.inputs.schedule import steps
from comparison.inputs.stepplan import with_step_plan
from comparison.io import content_id, write_json_atomic, write_text_atomic
from comparison.layout import PARTICLE_FILE, PLATEN_FILES, SETUP_FILE, STL_FILES
from comparison.measure import results
from comparison.targets import CONVERGE, CONVERGE_STRENGTH

CONVERGE_DIR = "_converge"
CONVERGE_JSON = "converge.json"
CONVERGE_CSV = "converge.csv"
#: Timestep divisors per number of levels.
LEVELS = {2: (1, 2), 3: (1, 2, 4)}
METRICS = tuple(CONVERGE)


def default_dir(jobdir: Path) -> Path:
    """``<campaign>/_converge/<job_id>``."""
    jobdir = Path(jobdir)
    return jobdir.parent / CONVERGE_DIR / jobdir.name


def refined_setup(setup: dict[str, Any], factor: int) -> dict[str, Any]:
    """setup.json of the job at timestep dt / ``factor`` (a new job id, its step plan in
    the finer steps)."""
    spec = {**setup["spec"], "timestep": setup["spec"]["timestep"] / factor}
    derived = dict(setup["derived"])
    dt = spec["timestep"]
    job_id = content_id(spec)
    derived.update(job_id=job_id, timestep=dt,
                   n_steps=steps(derived["simulated_time"], dt))
    if derived.get("rayleigh_time"):
        derived["rayleigh_percent"] = 100.0 * dt / derived["rayleigh_time"]
    if derived.get("settling"):  # the same check times and threshold, in the finer steps
        derived["settling"] = {**derived["settling"], **{
            k: int(derived["settling"][k]) * factor
            for k in ("check_every", "first_check", "max_step")}}
    if derived.get("strength"):  # the diametral test's checks, in the finer steps
        derived["strength"] = {**derived["strength"], **{
            k: int(derived["strength"][k]) * factor for k in ("first_check", "max_steps")}}
    parent = setup.get("converge", {}).get("parent", setup["job_id"])
    return with_step_plan({**setup, "job_id": job_id, "spec": spec, "derived": derived,
                           "converge": {"parent": parent, "factor": factor}})


def prepare_level(jobdir: Path, out: Path, factor: int) -> Path:
    """``out/<id>/``: the job's inputs with the timestep divided by ``factor``."""
    jobdir = Path(jobdir)
    setup = refined_setup(load_setup(jobdir), factor)
    target = Path(out) / setup["job_id"]
    existing = target / SETUP_FILE
    if existing.exists() and json.loads(existing.read_text()).get("spec") == setup["spec"]:
        return target
    target.mkdir(parents=True, exist_ok=True)
    platens = PLATEN_FILES.values() if setup["derived"].get("strength") else ()
    for name in (PARTICLE_FILE, *STL_FILES.values(), *platens):
        shutil.copyfile(jobdir / name, target / name)
    write_text_atomic(existing, json.dumps(setup, indent=2, sort_keys=True) + "\n")
    return target


def _results(jobdir: Path) -> dict[str, Any] | None:
    """A finished job's results (stability evaluated if they predate it), else None."""
    try:
        res = json.loads((Path(jobdir) / results.RESULTS_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if res.get("status") == "ok" and "stable" not in res:
        res = {**res, **results.stability_of(Path(jobdir), load_setup(jobdir))}
    return res


def change(kind: str, coarse: Any, fine: Any) -> float | None:
    """Change of a metric from the finer to the coarser level (relative or absolute)."""
    if kind in ("equal", "none") or not _number(coarse) or not _number(fine):
        return None
    if kind == "relative":
        return (coarse - fine) / abs(fine) if fine != 0 else (0.0 if coarse == 0 else math.inf)
    return coarse - fine


def within(kind: str, tol: float, coarse: Any, fine: Any) -> bool:
    """Whether two neighbouring levels agree for a metric of this kind."""
    if kind == "equal":
        return coarse is not None and coarse == fine
    if coarse is None and fine is None:
        return True
    d = change(kind, coarse, fine)
    return d is not None and abs(d) <= tol


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def metrics(strength: bool = False) -> dict[str, tuple[str, float]]:
    """The metrics judged (kind, tolerance): :data:`CONVERGE`, and with the diametral
    test :data:`CONVERGE_STRENGTH` too."""
    return {**CONVERGE, **(CONVERGE_STRENGTH if strength else {})}


def table(levels: list[dict[str, Any]], strength: bool = False) -> list[dict[str, Any]]:
    """One row per metric: values per level, changes to the next finer level, verdict.

    ``levels`` are results.json dicts, coarsest first (a failed level: status failed);
    ``strength``: the job has the diametral test (its metrics are judged too).
    """
    rows = []
    for metric, (kind, tol) in metrics(strength).items():
        values = [lv.get(metric) if lv.get("status") == "ok" else None for lv in levels]
        changes = [change(kind, a, b) for a, b in itertools.pairwise(values)]
        if kind == "none":
            verdict = "not judged"
        elif all(lv.get("status") == "ok" for lv in levels) and all(
                within(kind, tol, a, b) for a, b in itertools.pairwise(values)):
            verdict = "converged"
        else:
            verdict = "not converged"
        rows.append({"metric": metric, "kind": kind, "tolerance": tol, "values": values,
                     "changes": changes, "verdict": verdict})
    return rows


def converge(jobdir: Path, levels: int = 2, out: Path | None = None,
             options: RunOptions | None = None) -> dict[str, Any]:
    """Run the job at dt/2 (and dt/4), write converge.json and converge.csv; return the record."""
    jobdir = Path(jobdir).resolve()
    if levels not in LEVELS:
        raise InputError(f"--levels {levels}: allowed {', '.join(map(str, LEVELS))}")
    setup = load_setup(jobdir)
    if "converge" in setup:
        raise InputError("this is already a convergence level", file=str(jobdir),
                         fix=f"give the original job ({setup['converge']['parent']})")
    out = Path(out).resolve() if out else default_dir(jobdir)
    out.mkdir(parents=True, exist_ok=True)
    dirs = [jobdir] + [prepare_level(jobdir, out, f) for f in LEVELS[levels][1:]]
    recs = []
    for d in dirs:
        res = _results(d)
        if res is None:
            res = run_job(d, options)
        recs.append(res)
    strength = bool(setup["derived"].get("strength"))
    rows = table(recs, strength)
    factors = LEVELS[levels]
    record = {
        "job_id": setup["job_id"],
        "simulator": setup["spec"]["simulator"],
        "law": setup["spec"]["law"],
        "setup": setup["derived"].get("setup"),
        "psd": setup["derived"].get("psd"),
        "seed": setup["spec"].get("seed"),
        "levels": [{"factor": f, "timestep": setup["spec"]["timestep"] / f,
                    "job_id": d.name, "dir": str(d), "status": r.get("status"),
                    "failure_reason": r.get("failure_reason")}
                   for f, d, r in zip(factors, dirs, recs, strict=True)],
        "metrics": rows,
        "converged": all(r["verdict"] != "not converged" for r in rows),
        "tolerances": {k: {"kind": k2, "tolerance": t}
                       for k, (k2, t) in metrics(strength).items()},
    }
    write_json_atomic(out / CONVERGE_JSON, record)
    write_text_atomic(out / CONVERGE_CSV, csv_text(record))
    return record


def _label(factor: int) -> str:
    return "dt" if factor == 1 else f"dt/{factor}"


def csv_rows(record: dict[str, Any]) -> list[dict[str, Any]]:
    """The table of a record, flat: one dict per metric."""
    labels = [_label(lv["factor"]) for lv in record["levels"]]
    out = []
    for row in record["metrics"]:
        flat: dict[str, Any] = {"metric": row["metric"]}
        flat.update({f"value {lab}": v for lab, v in zip(labels, row["values"], strict=True)})
        flat.update({f"change {a} vs {b}": c for a, b, c in
                     zip(labels, labels[1:], row["changes"], strict=False)})
        flat.update(kind=row["kind"], tolerance=row["tolerance"], verdict=row["verdict"])
        out.append(flat)
    return out


def csv_text(record: dict[str, Any]) -> str:
    """converge.csv."""
    import pandas as pd

    return pd.DataFrame(csv_rows(record)).to_csv(index=False)


def render(record: dict[str, Any]) -> str:
    """The table as printed by the command."""
    import pandas as pd

    head = (f"{record['job_id']} ({record['simulator']}, {record['law']}, setup "
            f"{record['setup']}, {record['psd']}): " + ", ".join(
                f"{_label(lv['factor'])} = {lv['timestep']:.4g} s -> {lv['job_id']} "
                f"[{lv['status']}]" for lv in record["levels"]))
    df = pd.DataFrame(csv_rows(record))

    def fmt(v: Any) -> str:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "–"
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    body = df.map(fmt).to_string(index=False)
    tail = "dt-converged" if record["converged"] else "NOT dt-converged"
    return f"{head}\n{body}\n{record['job_id']}: {tail}"


def load(out: Path, job_id: str) -> dict[str, Any] | None:
    """The converge record of ``job_id`` in campaign ``out`` (None if not measured)."""
    try:
        return json.loads((Path(out) / CONVERGE_DIR / job_id / CONVERGE_JSON).read_text())
    except (OSError, json.JSONDecodeError):
        return None
