"""The step plan of one LIGGGHTS run: the job's :class:`~comparison.inputs.stepplan.StepPlan`
for a mode and a settled step, in the shape the deck and the parsers use.

Every step number comes from ``setup.json``'s ``derived.step_plan``
(:func:`comparison.inputs.stepplan.step_plan_of`), which :mod:`comparison.yade.plan`
executes too; nothing is rounded here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from comparison.config.errors import InputError
from comparison.formats import MODES
from comparison.inputs.schedule import SettlingPlan
from comparison.inputs.stepplan import StepPlanError, step_plan_of
from comparison.inputs.strength import StrengthPlan


@dataclass(frozen=True)
class Plan:
    """Step numbers of one run.

    ``stages`` maps each stage to its (first, last) step; ``snapshots`` maps each
    snapshot the run writes to its step; the run covers ``first_step`` to
    ``last_step`` with output every ``every`` steps.
    """

    mode: str
    dt: float
    every: int
    save_interval: float
    stages: dict[str, tuple[int, int]]
    snapshots: dict[str, int]
    first_step: int
    last_step: int
    #: When settling may end and its rest criterion (setup.json's derived.settling).
    settling: SettlingPlan
    #: Whether the deck settles until rest (a label/jump loop): step numbers from the
    #: end of settling on are then those of a settling of ``settling.max_step`` steps
    #: until :func:`plan` is given the settled step.
    settle_loop: bool = False
    #: The diametral test (``derived.strength``); None without one. With it the deck ends
    #: in the test's stop loop: ``last_step`` is its latest end until :func:`plan` is
    #: given the step it ended at.
    strength: StrengthPlan | None = None

    @property
    def n_steps(self) -> int:
        """Steps this run integrates (the zero-length first step not counted)."""
        return self.last_step - self.first_step

    @property
    def start_step(self) -> int:
        """Step the deck starts at: ``first_step`` or, after a settled state, one before.

        See :mod:`comparison.liggghts`: a deck starting after step 0 first runs one step
        with dt = 0 so that the output row at ``first_step`` holds the wall forces.
        """
        return self.first_step - 1 if self.first_step > 0 else 0

    @property
    def settled_step(self) -> int:
        """The step settling ends at (planned, until a settling loop has found it)."""
        return self.stages["settling"][1]

    @property
    def grid(self) -> np.ndarray:
        """Output steps: the multiples of ``every`` in [first_step, last_step]."""
        start = -(-self.first_step // self.every) * self.every
        return np.arange(start, self.last_step + 1, self.every, dtype=np.int64)


def plan(setup: dict[str, Any], mode: str, settled_step: int | None = None,
         strength_end: int | None = None) -> Plan:
    """The plan of ``setup`` in ``mode`` (full, settle, from_settled).

    ``settled_step``: the step at which settling ended (a from_settled run's start,
    or what a run that settled until rest found); None: the planned end of settling
    (``settling.max_step``). ``strength_end``: the step the diametral test ended at
    (the run's last step; None: its latest end). A setup whose times make no step plan
    raises :class:`InputError` naming the key.
    """
    if mode not in MODES:
        raise InputError(f"unknown run mode {mode!r}; allowed: {', '.join(MODES)}")
    try:
        sp = step_plan_of(setup)
        first, last = sp.span(mode, settled_step)
    except StepPlanError as err:
        raise InputError(str(err), key=err.key) from None
    return Plan(
        mode,
        sp.dt,
        sp.save_every,
        sp.save_interval,
        sp.stage_steps(settled_step),
        sp.run_snapshots(mode, settled_step),
        first,
        last if strength_end is None or mode == "settle" else int(strength_end),
        sp.settling,
        sp.settling.until == "rest" and mode != "from_settled",
        sp.strength,
    )
