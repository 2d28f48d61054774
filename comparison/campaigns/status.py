"""What a campaign directory holds, read while writers may be running in it.

Each job directory (``DIR/<job_id>/`` with a ``setup.json``) is in one state:

* ``running``: a live writer holds its claim (:mod:`comparison.claims`);
* ``done`` / ``failed``: its ``results.json`` says ``ok`` / anything else;
* ``stale``: no record, and the claim's writer is gone (the next ``run`` takes it over);
* ``left``: no record and no claim.

Nothing is written, locked or verified here (``collect`` and ``report`` verify): a
reader may look at any moment without disturbing the writers.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison import claims
from comparison.campaigns import cost
from comparison.layout import RESULTS_FILE, SETUP_FILE

#: The states, in the order they are listed.
STATES = ("done", "failed", "running", "stale", "left")


@dataclass(frozen=True)
class JobState:
    """One job's state; ``reason``: a failure's reason, or why a claim is stale."""

    job_id: str
    state: str
    simulator: str | None
    law: str | None
    claim: claims.Claim | None
    reason: str | None
    #: Modelled CPU seconds (steps × particles × the default rate of its simulator and law).
    seconds: float

    def row(self, now: float) -> dict[str, Any]:
        """JSON-able row of ``status --json``."""
        c = self.claim
        return {"job_id": self.job_id, "state": self.state, "simulator": self.simulator,
                "law": self.law, "reason": self.reason, "modelled_cpu_s": self.seconds,
                "host": c.host if c else None, "pid": c.pid if c else None,
                "writer": c.writer if c else None,
                "since": claims.iso(c.started) if c else None,
                "heartbeat_age_s": round(now - c.heartbeat, 1) if c else None}


def _json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def job_state(jobdir: Path, rates: cost.RateTable) -> JobState | None:
    """The state of one job directory, None when it is not one."""
    setup = _json(jobdir / SETUP_FILE)
    if setup is None or "spec" not in setup:
        return None
    spec, derived = setup["spec"], setup.get("derived", {})
    sim, law = spec.get("simulator"), spec.get("law")
    try:
        seconds = (float(derived["n_steps"]) * float(derived["n_particles"])
                   * rates.rate(str(sim), law).seconds)
    except (KeyError, TypeError, ValueError):
        seconds = 0.0
    claim = claims.read_claim(jobdir)
    why = claims.gone(claim) if claim is not None else None
    res = _json(jobdir / RESULTS_FILE)
    if claim is not None and why is None:
        state, reason = "running", None
    elif res is not None:
        ok = res.get("status") == "ok"
        state, reason = ("done", None) if ok else ("failed", res.get("failure_reason"))
    elif claim is not None:
        state, reason = "stale", why
    else:
        state, reason = "left", None
    return JobState(jobdir.name, state, sim, law, claim if state in ("running", "stale")
                    else None, reason, seconds)


def campaign_status(out: Path) -> list[JobState]:
    """Every job of a campaign directory with its state, by job id."""
    rates = cost.rate_table()
    found = (job_state(d, rates) for d in sorted(Path(out).iterdir())
             if d.is_dir() and not d.name.startswith("_"))
    return [s for s in found if s is not None]


def render(out: Path, states: list[JobState], now: float | None = None) -> list[str]:
    """The lines of ``cohesion-study status DIR``."""
    now = time.time() if now is None else now
    counts = {s: sum(j.state == s for j in states) for s in STATES}
    lines = [f"{out}: {len(states)} jobs: " + ", ".join(f"{counts[s]} {s}" for s in STATES)]
    for j in states:
        c = j.claim
        if j.state == "running" and c is not None:
            lines.append(f"  running  {j.job_id}  {j.simulator}  {c.host} pid {c.pid} "
                         f"(writer {c.writer})  since {claims.iso(c.started)}  heartbeat "
                         f"{now - c.heartbeat:.0f} s ago")
    for j in states:
        c = j.claim
        if j.state == "stale" and c is not None:
            lines.append(f"  stale    {j.job_id}  {j.simulator}  {c.host} pid {c.pid} since "
                         f"{claims.iso(c.started)}: {j.reason} (the next run takes it over)")
    for j in states:
        if j.state == "failed":
            lines.append(f"  failed   {j.job_id}  {j.simulator}  {j.reason}")
    todo = [j for j in states if j.state in ("left", "stale")]
    if todo:
        lines.append(f"  left: {len(todo)} jobs to run (stale included), about "
                     f"{sum(j.seconds for j in todo):.0f} CPU s by the cost model's default "
                     "rates (comparison/campaigns/cost.py)")
    return lines
