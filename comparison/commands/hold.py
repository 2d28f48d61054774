"""``cohesion-study hold JOBDIR --gap G [--state FILE] [--timestep DT | --ratio X] --out DIR``."""

from __future__ import annotations

import argparse
from pathlib import Path

from comparison.commands.frozen import add_state_options


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``hold`` subcommand."""
    from comparison.targets import HOLD

    p = sub.add_parser(
        "hold",
        help="hold one compacted state in both simulators: does its spin grow as predicted?",
        description="Take one state (the job's snapshot at the gap, or --state FILE), hold "
        "both punches, bring it to rest at half its predicted timestep limit, then run it "
        "at the timestep in YADE and LIGGGHTS and compare each code's rotational kinetic "
        "energy with the linear prediction (comparison/measure/results/limit.py): at rest "
        "below the limit, growing at the predicted rate above it (within a factor "
        f"{HOLD['rate_factor']:g}). Writes DIR/hold.json and "
        "DIR/hold.csv. Exit 0 when both codes behave as predicted, 1 when not (or a "
        "simulator failed), 2 on bad input.",
    )
    p.add_argument("jobdir", type=Path, help="a job directory (its setup.json and snapshots)")
    add_state_options(p)
    step = p.add_mutually_exclusive_group()
    step.add_argument("--timestep", type=float, default=None, metavar="DT",
                      help="the hold's timestep [s] (default: the job's)")
    step.add_argument("--ratio", type=float, default=None, metavar="X",
                      help="the hold's timestep as X times the state's predicted limit")
    p.add_argument("--steps", type=int, default=2000, help="steps held at the timestep")
    p.add_argument("--rest-steps", dest="rest_steps", type=int, default=4000,
                   help="steps at half the predicted limit first (to rest)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output directory")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from comparison.diagnostics.hold import HOLD_JSON, Options, run

    options = Options(gap=args.gap, state=args.state, timestep=args.timestep,
                      ratio=args.ratio, steps=args.steps, rest_steps=args.rest_steps)
    report = run(args.jobdir, args.out, options)  # a failed simulator: cli.py's error line
    p = report["predicted"]
    parts = []
    for code in ("liggghts", "yade"):
        c = report[code]
        rate = c["growth_per_step"]
        parts.append(f"{code} {'grew' if c['grew'] else 'stayed at rest'}"
                     + (f" at {rate:.3g}/step" if rate is not None else "")
                     + f", saturating at {c['saturation']:.3g} J of spin")
    print(f"{args.out / HOLD_JSON}: timestep {report['timestep']:.4g} s = {p['ratio']:.3f} x "
          f"the predicted limit {p['timestep_limit']:.4g} s (predicted growth "
          f"{p['growth_per_step']:.3g}/step); " + "; ".join(parts) + "; "
          + ("as predicted" if report["passed"] else "NOT as predicted"))
    return 0 if report["passed"] else 1
