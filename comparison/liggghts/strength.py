"""The diametral test in the LIGGGHTS deck: the platens' meshes, their output and the
stage's stop loop, from the job's :class:`~comparison.inputs.strength.StrengthPlan`.

The platens are meshes like the punches (``fix mesh/surface/stress``, with the stress
so that ``f_platen_a[1]`` is the x force the particles exert on it and ``[7]`` its
reference point's x), listed in the ``fix wall/gran`` from the start (they stand
outside the die and touch nothing until the stage moves them). At the stage's start
each gets a ``fix move/mesh ... linear`` towards the axis and a ``dump custom`` writes
the particles every saved row; then the deck loops over the stage's check steps
(:meth:`StrengthPlan.check_steps`) as it loops over settling's: it evaluates the
platen force (:func:`comparison.inputs.strength.platen_force`), its peak so far, and
ends at the first check where the force is at most ``force_fraction`` of a positive
peak, else after the last check; then it prints :data:`STRENGTH_MARKER` with the step.
The backend checks that step against :func:`comparison.inputs.strength.strength_end`
on the thermo rows of the checks.
"""

from __future__ import annotations

from pathlib import Path

from comparison.inputs.strength import PLATENS, StrengthPlan
from comparison.layout import PLATEN_FILES
from comparison.liggghts import deck as lr
from comparison.liggghts.io import marker_step

#: The marker line the deck prints when the test ends.
STRENGTH_MARKER = "cohesion-study strength end:"
#: The dump of the particles at every saved row of the test.
STRENGTH_DUMP = "liggghts_strength.dump"
STRENGTH_DUMP_COLUMNS = ("id", "radius", "x", "y", "z")
#: Extra thermo keywords of a deck with the test, and their column names.
THERMO_COLUMNS: dict[str, str] = {
    "f_platen_a[1]": "platen_a_fx",
    "f_platen_b[1]": "platen_b_fx",
    "f_platen_a[7]": "platen_a_x",
    "f_platen_b[7]": "platen_b_x",
    "f_lower_punch[1]": "lower_punch_fx",
    "f_lower_punch[2]": "lower_punch_fy",
}


def mesh_lines(test: StrengthPlan, mesh_type: int) -> list[str]:
    """The platens' mesh fixes (atom type ``mesh_type``), reference points at their x."""
    return [
        f"fix             {name} all mesh/surface/stress file {PLATEN_FILES[name]} type "
        f"{mesh_type} stress on reference_point {lr.fmt(x)} 0.0 0.0"
        for name, x in zip(PLATENS, test.platen_x(), strict=True)
    ]


def output_lines(test: StrengthPlan, every: int) -> list[str]:
    """The stage's own output (after the platens' motions): the particles' dump."""
    cols = " ".join(STRENGTH_DUMP_COLUMNS)
    fmt = " ".join("%d" if c == "id" else "%.17g" for c in STRENGTH_DUMP_COLUMNS)
    return [
        f"dump            strength all custom {every} {STRENGTH_DUMP} {cols}",
        f'dump_modify     strength sort id format "{fmt}"',
    ]


def loop_lines(test: StrengthPlan, start: int, every: int) -> list[str]:
    """The stop loop of a stage starting at step ``start`` (relative run lengths: the
    same for any settled step, which is a whole number of save intervals)."""
    checks = test.check_steps(start, every)
    frac = lr.fmt(test.force_fraction)
    return [
        "variable        strength_step equal step",
        "variable        strength_force equal 0.5*(f_platen_b[1]-f_platen_a[1])",
        "variable        strength_peak equal 0.0",
        # equal-style: LIGGGHTS's `if` compares numbers but computes nothing
        f"variable        strength_drop equal (v_strength_peak>0.0)&&"
        f"(v_strength_now<={frac}*v_strength_peak)",
        f"variable        strength_k loop {len(checks)}",
        f"run             {checks[0] - start}",
        "label           strength_check",
        "variable        strength_now equal ${strength_force}",
        'if              "${strength_now} > ${strength_peak}" then '
        '"variable strength_peak equal ${strength_now}"',
        'if              "${strength_drop} == 1" then "jump SELF strength_done"',
        "next            strength_k",
        "jump            SELF strength_run",
        "jump            SELF strength_done",
        "label           strength_run",
        f"run             {every}",
        "jump            SELF strength_check",
        "label           strength_done",
        f'print           "{STRENGTH_MARKER} step ${{strength_step}} peak ${{strength_peak}}"',
    ]


def end_step_of_log(log: Path) -> int:
    """The step at which the deck's test ended (its marker line in the log)."""
    return marker_step(log, STRENGTH_MARKER, "strength")
