"""Re-measure finished jobs from their raw output with this version's metrics.

``python -m comparison.measure.remeasure DIR`` checks every finished job directory under
``DIR`` against its record (:mod:`comparison.integrity`), then recomputes its
``results.json`` and ``timeseries.csv`` from ``raw/`` with
:func:`comparison.measure.results.measure` — nothing is simulated — keeping what only the run
knew (simulator version, wall time, steps, provenance, the backend's extras), and records
what re-measured it (``remeasured_by``: this checkout's commit; the same code gives the
same record again), which the report's gallery names next to the commit that ran the
jobs. It rewrites the records: run it on a copy of a campaign you want to keep as it was.
Failed and unfinished jobs are left alone. Then ``cohesion-study collect DIR`` and
``cohesion-study report DIR``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from comparison import integrity
from comparison.measure import results
from comparison.simulators import git_commit

#: Keys of a results.json that measure computes (everything else came from the run).
MEASURED_HERE = {*results.RESULT_KEYS, "max_punch_force_time", integrity.RECORD_KEY,
                 integrity.OUTPUTS_KEY, "remeasured_by"}
#: What the run knew that measure needs back.
RUN_KEYS = ("simulator_version", "wall_time", "n_steps")


def run_info(stored: dict[str, Any]) -> dict[str, Any]:
    """The run info a stored results.json was measured with."""
    info = {k: v for k, v in stored.items() if k not in MEASURED_HERE}
    info.update({k: stored[k] for k in RUN_KEYS})
    return info


def remeasure(jobdir: Path) -> dict[str, Any] | None:
    """Re-measure one finished job in place; None when it is not a finished job."""
    jobdir = Path(jobdir)
    try:
        stored = json.loads((jobdir / results.RESULTS_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(stored, dict) or stored.get("status") != "ok":
        return None
    setup = integrity.verify_inputs(jobdir)
    integrity.verify_results(jobdir)
    info = run_info(stored)
    info["remeasured_by"] = git_commit()
    return results.measure(jobdir, setup, info)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comparison.measure.remeasure",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("dir", type=Path, help="a campaign directory (a copy: it is rewritten)")
    args = parser.parse_args(argv)
    done = 0
    for d in sorted(p for p in args.dir.iterdir() if p.is_dir() and not p.name.startswith("_")):
        if remeasure(d) is not None:
            done += 1
    print(f"{args.dir}: {done} finished jobs re-measured")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
