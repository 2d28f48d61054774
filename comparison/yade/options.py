"""The options of one compaction run in YADE: from the command line or a yade-batch line.

Command line (``yade_scripts/compaction.py``)::

    JOBDIR [--mode full|settle|from_settled] [--initial-state FILE] [--vtk]
           [--surfaces mesh|stl] [--verlet-radii X]

When ``YADE_BATCH`` is set the options are one line of a ``yade-batch`` table
(:mod:`comparison.campaigns.batch`), read with YADE's ``readParamsFromTable``:
columns ``jobdir``, ``mode``, ``initial_state``, ``vtk`` and optionally ``surfaces``.
Bad options raise :class:`comparison.yade.exits.InputProblem`.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from comparison.formats import MODES
from comparison.layout import RAW_DIR, SETTLED_FILE
from comparison.yade.exits import InputProblem

#: Collider Verlet distance in units of the smallest radius. Measured on the demo bed
#: (556 spheres, compaction): 0.02-0.2 cost the same, YADE's default 0.5 costs 50 % more.
VERLET_RADII = 0.2
#: How the walls meet the particles (:mod:`comparison.yade.scene`, "Walls"); the first
#: is the default.
SURFACES = ("mesh", "stl")


def parse_options(argv: list[str]) -> argparse.Namespace:
    """Options from the command line, or from the yade-batch table line (``YADE_BATCH``).

    ``jobdir`` becomes an absolute path; in mode from_settled ``initial_state``
    defaults to the job's own ``raw/settled.csv``.
    """
    if os.environ.get("YADE_BATCH"):
        opts = _batch_options()
    else:
        opts = parser().parse_args(argv)
    if not opts.jobdir:
        raise InputProblem("no job directory given")
    if opts.mode not in MODES:
        raise InputProblem(f"mode {opts.mode!r}; allowed: {', '.join(MODES)}")
    if opts.surfaces not in SURFACES:
        raise InputProblem(f"surfaces {opts.surfaces!r}; allowed: {', '.join(SURFACES)}")
    opts.jobdir = Path(opts.jobdir).resolve()
    if opts.mode == "from_settled":
        opts.initial_state = Path(opts.initial_state or opts.jobdir / RAW_DIR / SETTLED_FILE)
    elif opts.initial_state:
        raise InputProblem("--initial-state needs --mode from_settled")
    return opts


def parser() -> argparse.ArgumentParser:
    """The command-line parser of ``yade_scripts/compaction.py``."""
    p = argparse.ArgumentParser(
        prog="compaction.py",
        description="One die-compaction job in YADE 2023.02a, from a prepared job directory.",
    )
    p.add_argument("jobdir")
    p.add_argument("--mode", default="full", choices=MODES)
    p.add_argument("--initial-state", dest="initial_state", default=None)
    p.add_argument("--vtk", action="store_true")
    p.add_argument(
        "--surfaces",
        dest="surfaces",
        default=SURFACES[0],
        choices=SURFACES,
        help="mesh: LIGGGHTS's mesh contacts; stl: YADE's facet contacts (module doc)",
    )
    p.add_argument(
        "--verlet-radii",
        dest="verlet_radii",
        type=float,
        default=VERLET_RADII,
        help="collider verletDist in smallest radii (performance only)",
    )
    return p


def _batch_options() -> argparse.Namespace:
    """The options of this job's line of the yade-batch table (inside ``yade`` only)."""
    from yade import utils

    utils.readParamsFromTable(
        jobdir="",
        mode="full",
        initial_state=None,
        vtk=False,
        surfaces=SURFACES[0],
        noTableOk=False,
    )
    from yade.params import table

    return argparse.Namespace(
        jobdir=table.jobdir,
        mode=table.mode,
        initial_state=table.initial_state,
        vtk=bool(table.vtk),
        verlet_radii=VERLET_RADII,
        surfaces=table.surfaces,
    )
