"""Re-run a finished job from its record and compare with the stored results.

The job directory is verified first (:mod:`comparison.integrity`): its spec
must hash to its name and to the recorded ``setup_hash``, its input files and
``results.json`` must match their recorded SHA-256; a directory that does not
is refused with :class:`comparison.integrity.TamperedJob` (exit 2). The inputs
(setup.json, particles.txt, the STL files) are then copied into a scratch
directory and run again with the recorded thread count. The verdict:

``bitwise``    the same simulator version, threads and job: every measured
               number and the whole timeseries must be identical;
``tolerance``  anything else (another version, other threads): each metric
               within ``rtol`` relative (``atol`` absolute for percentages and
               porosities), the timeseries punch force within ``rtol`` of its peak.
"""

from __future__ import annotations

import math
import random
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from comparison.backends import RunOptions, run_job
from comparison.config.errors import InputError
from comparison.io import content_id
from comparison.layout import INPUT_FILES, OPTIONAL_INPUT_FILES, SETUP_FILE
from comparison.measure import results

COMPARED = ("max_punch_force", "eliminated_contacts_percent", "contacts_t1", "contacts_t2",
            "porosity_initial", "porosity_final", "particles_lost", "kinetic_energy_final",
            "n_steps")
INPUTS = (SETUP_FILE, *INPUT_FILES)


@dataclass
class Verdict:
    """Outcome of a reproduction."""

    job_id: str
    mode: str  # bitwise | tolerance
    ok: bool
    mismatches: list[str] = field(default_factory=list)

    def render(self) -> str:
        """One line, then one line per mismatch."""
        head = (f"{self.job_id}: {'reproduced' if self.ok else 'MISMATCH'} "
                f"({self.mode} comparison)")
        return "\n".join([head, *(f"  {m}" for m in self.mismatches)])


def _load(jobdir: Path) -> dict[str, Any]:
    """The verified record of a finished job (TamperedJob when it does not match)."""
    from comparison.integrity import TamperedJob, verify_inputs, verify_results

    setup = verify_inputs(jobdir)
    if not (jobdir / results.RESULTS_FILE).exists():
        raise InputError("no results.json: the job has not finished", file=str(jobdir),
                         fix="run it first (cohesion-study run-job JOBDIR)")
    stored = verify_results(jobdir)
    recorded = stored.get("setup_hash")
    if recorded is not None and recorded != content_id(setup["spec"]):
        raise TamperedJob(f"results.json was produced by setup {recorded}, not by this "
                          f"directory's setup {content_id(setup['spec'])}",
                          file=str(jobdir / results.RESULTS_FILE), key="setup_hash",
                          fix="delete results.json to run the job again")
    return stored


def compare(stored: dict[str, Any], again: dict[str, Any], ts_stored: pd.DataFrame | None,
            ts_again: pd.DataFrame | None, *, bitwise: bool, rtol: float = 1e-6,
            atol: float = 1e-6) -> list[str]:
    """Mismatches between two results (empty when they agree)."""
    out = []
    if stored.get("status") != again.get("status"):
        return [f"status {stored.get('status')} → {again.get('status')} "
                f"({again.get('failure_reason')})"]
    for key in COMPARED:
        a, b = stored.get(key), again.get(key)
        if a is None and b is None:
            continue
        if bitwise:
            if a != b:
                out.append(f"{key}: {a!r} → {b!r}")
        elif a is None or b is None or not math.isclose(a, b, rel_tol=rtol, abs_tol=atol):
            out.append(f"{key}: {a!r} → {b!r} (rtol {rtol:g})")
    if ts_stored is not None and ts_again is not None:
        if len(ts_stored) != len(ts_again):
            out.append(f"timeseries rows {len(ts_stored)} → {len(ts_again)}")
        else:
            fa, fb = ts_stored["punch_force"], ts_again["punch_force"]
            if bitwise:
                diff = ts_stored.compare(ts_again)
                if len(diff):
                    out.append(f"timeseries differs in {len(diff)} rows "
                               f"(first at t = {ts_stored.loc[diff.index[0], 'time']})")
            else:
                peak = max(float(fa.abs().max()), 1e-300)
                worst = float((fa - fb).abs().max())
                if worst > rtol * peak:
                    out.append(f"punch force history differs by {worst:.3g} N "
                               f"({worst / peak:.2e} of the peak)")
    return out


def reproduce(jobdir: Path, *, rtol: float = 1e-6, keep: Path | None = None) -> Verdict:
    """Re-run ``jobdir`` from its record in a scratch copy and compare."""
    jobdir = Path(jobdir).resolve()
    stored = _load(jobdir)
    scratch_root = Path(tempfile.mkdtemp(prefix="reproduce-")) if keep is None else keep
    work = scratch_root / jobdir.name
    work.mkdir(parents=True, exist_ok=True)
    for name in (*INPUTS, *(n for n in OPTIONAL_INPUT_FILES if (jobdir / n).is_file())):
        shutil.copyfile(jobdir / name, work / name)
    settled = jobdir.parent / "_settled"
    if settled.is_dir() and not (scratch_root / "_settled").exists():
        # a shared bed is part of the record: reuse the stored one
        (scratch_root / "_settled").symlink_to(settled.resolve())
    threads = int(stored.get("threads") or 1)
    again = run_job(work, RunOptions(threads=threads))
    from comparison import simulators

    same = (stored.get("simulator_version") == simulators.version(stored["simulator"])
            and threads == int(again.get("threads") or 1))

    def ts(d: Path) -> pd.DataFrame | None:
        p = d / results.TIMESERIES_FILE
        return pd.read_csv(p) if p.exists() else None

    mismatches = compare(stored, again, ts(jobdir), ts(work), bitwise=same, rtol=rtol)
    if keep is None:
        shutil.rmtree(scratch_root, ignore_errors=True)
    return Verdict(stored.get("job_id", jobdir.name), "bitwise" if same else "tolerance",
                   not mismatches, mismatches)


def sample_finished(out: Path, n: int, seed: int = 0) -> list[Path]:
    """Up to ``n`` finished (status ok) job directories, sampled reproducibly."""
    from comparison.campaigns.campaign import job_status

    done = sorted(d for d in Path(out).iterdir() if d.is_dir() and job_status(d) == "ok")
    random.Random(seed).shuffle(done)
    return done[:n]
