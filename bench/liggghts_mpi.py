"""LIGGGHTS start-up and step time with our Open MPI settings and with Open MPI's defaults.

``simulators.simulator_env`` starts LIGGGHTS as an isolated MPI singleton with
shared-memory transport only (no ``orted``, no listening socket);
``COHESION_STUDY_MPI=system`` keeps Open MPI's defaults (an ``orted`` and TCP
listeners on all interfaces). This measures what that changes, alternating the
two settings run by run:

* start-up: a deck with one ``print`` command, ``--reps`` times each;
* step time: LIGGGHTS's own "Loop time" of a prepared job (default: the demo's
  setup 17, MP, linear, seed 1, 100 000 steps; ``--tiny`` for a 24-sphere die),
  ``--job-reps`` times each.

Usage::

    .venv/bin/python bench/liggghts_mpi.py [--reps 10] [--job-reps 2] [--tiny]
        [--out /tmp/liggghts_mpi]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from comparison import jobs, simulators
from comparison.backends import RunOptions, run_job
from comparison.config.study import load_study
from comparison.liggghts import io as liggghts_io

MODES = ("loopback", "system")


def _with_mode(mode: str) -> None:
    os.environ[simulators.MPI_MODE_VARIABLE] = mode
    for var in simulators.MPI_LOOPBACK_ENV:
        os.environ.pop(var, None)


def startup(out: Path, reps: int) -> dict[str, list[float]]:
    """Wall time of a one-line deck per mode [s]."""
    deck = out / "in.print"
    deck.write_text("print hello\n")
    times: dict[str, list[float]] = {m: [] for m in MODES}
    for _ in range(reps):
        for mode in MODES:
            _with_mode(mode)
            t0 = time.perf_counter()
            res = simulators.run_liggghts(deck, out, log=out / f"print-{mode}.log", timeout=120)
            times[mode].append(time.perf_counter() - t0)
            assert res.returncode == 0, (out / f"print-{mode}.log").read_text()
    return times


def loop_time(log: Path) -> tuple[float, int]:
    """Sum of LIGGGHTS's "Loop time of T on 1 procs for N steps" lines: (T, N)."""
    found = liggghts_io.loop_times(log.read_text())
    return sum(t for t, _ in found), sum(n for _, n in found)


def steps(out: Path, reps: int, tiny: bool) -> dict[str, list[float]]:
    """Seconds per step of a whole job per mode."""
    root = Path(__file__).resolve().parent.parent
    if tiny:
        from tiny import tiny_study

        study_path = tiny_study(out)
    else:
        study_path = root / "configs" / "demo.yaml"
    (job,) = jobs.select(jobs.expand(load_study(study_path)), setup=[17], law=["linear"],
                         simulator=["liggghts"], seed=[1])
    per_step: dict[str, list[float]] = {m: [] for m in MODES}
    for rep in range(reps):
        for mode in MODES:
            _with_mode(mode)
            work = out / f"job-{mode}-{rep}"
            ((_, jobdir, _),) = jobs.prepare([job], work)
            res = run_job(jobdir, RunOptions())
            assert res["status"] == "ok", res["failure_reason"]
            t, n = loop_time(jobdir / "liggghts.log")
            per_step[mode].append(t / n)
    return per_step


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=10, help="start-up runs per mode")
    p.add_argument("--job-reps", type=int, default=2, help="whole-job runs per mode")
    p.add_argument("--tiny", action="store_true", help="the 24-sphere test die, not setup 17")
    p.add_argument("--out", type=Path, default=Path("/tmp/liggghts_mpi"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    up = startup(args.out, args.reps)
    st = steps(args.out, args.job_reps, args.tiny) if args.job_reps else {}
    print(f"{'MPI settings':28s} {'start-up median (min) [s]':>26s} "
          f"{'step time median (min) [us]':>30s}")
    for mode in MODES:
        label = "ours (isolated, self,vader)" if mode == "loopback" else "Open MPI defaults"
        step = (f"{1e6 * statistics.median(st[mode]):.1f} ({1e6 * min(st[mode]):.1f}), "
                f"{len(st[mode])} runs" if st else "-")
        print(f"{label:28s} {statistics.median(up[mode]):>18.3f} ({min(up[mode]):.3f})"
              f" {step:>30s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
