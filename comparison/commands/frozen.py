"""``cohesion-study frozen JOBDIR --gap G [--state FILE] [--velocities] [--histories]``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``frozen`` subcommand."""
    from comparison.targets import frozen_text

    p = sub.add_parser(
        "frozen",
        help="forces of one frozen state in both simulators, and their differences",
        description="Compute one step of contact forces of one state (the job's snapshot "
        "at the gap, or --state FILE) in YADE and in LIGGGHTS, nothing moving, and write "
        "DIR/frozen.json and DIR/frozen_particles.csv (see comparison/diagnostics/frozen/). Exit 0 "
        f"when every difference is within the parity tolerances ({frozen_text()}), "
        "1 when not (or a simulator failed), 2 on bad input.",
    )
    p.add_argument("jobdir", type=Path, help="a prepared job directory (its setup.json)")
    add_state_options(p)
    p.add_argument("--velocities", action="store_true", help="keep the state's v and ω")
    p.add_argument(
        "--histories",
        action="store_true",
        help="run HISTORY_STEPS (comparison/diagnostics/frozen/command.py) frozen steps: each "
        "contact builds a tangential history at its "
        "frozen relative velocity (histories cannot be given to LIGGGHTS 3.8)",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output directory")
    p.set_defaults(func=_run)


def add_state_options(p: argparse.ArgumentParser) -> None:
    """``--gap G`` and ``--state FILE``: the state a diagnostic of one state starts from
    (frozen, hold; :func:`comparison.diagnostics.frozen.state.state_at_gap`)."""
    from comparison.formats import SETTLED_COLUMNS

    p.add_argument(
        "--gap", required=True, type=float, metavar="G", help="upper punch face height [m]"
    )
    p.add_argument(
        "--state",
        type=Path,
        default=None,
        metavar="FILE",
        help=f"state CSV ({','.join(SETTLED_COLUMNS)}); default: the job's snapshot at the gap",
    )


def _run(args: argparse.Namespace) -> int:
    from comparison.diagnostics.frozen import FROZEN_JSON, Options, run

    options = Options(
        gap=args.gap, velocities=args.velocities, histories=args.histories, state=args.state
    )
    report = run(args.jobdir, args.out, options)  # a failed simulator: cli.py's error line
    g = report["particles"]
    w = report["walls"]
    print(
        f"{args.out / FROZEN_JSON}: {report['n_particles']} particles, mean contact force "
        f"{report['mean_contact_force']:.4g} N; max |dF| / mean: away from the die "
        f"{_g(g['away_from_die']['max_dF_relative'])}, at the die "
        f"{_g(g['at_die']['max_dF_relative'])}; punch {_g(w['punch_force']['relative_difference'])}"
        f", lower punch {_g(w['lower_punch_force']['relative_difference'])}, radial die "
        f"{_g(w['die_radial_force']['relative_difference'])} relative; "
        f"{'all within tolerance' if report['passed'] else 'NOT all within tolerance'}"
    )
    return 0 if report["passed"] else 1


def _g(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"
