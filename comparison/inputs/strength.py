"""The diametral compression ("Brazilian") test: its platens and its stop, as data
(standard library only: YADE imports it).

After the rest, two flat vertical platens close on the standing compact across the x
axis, each at ``platen_speed`` towards the axis (``process.strength``). They stand from
the start of the job at x = -(R + c) (``platen_a``, facing +x) and x = +(R + c)
(``platen_b``, facing -x), R the die cavity's radius and c the ``clearance``: outside
the die, touching nothing, until the stage moves them. Both backends run the same
:class:`StrengthPlan` (``setup.json``'s ``derived.strength``):

* the stage lasts at most ``max_steps`` (the gap closed to (1 - ``max_strain``) x die
  diameter);
* its stop is checked at every saved row from ``first_check`` steps after its start
  (the gap has closed to (1 - ``min_strain``) x die diameter): the platen
  force F (the mean of the two platens' forces along x, positive in compression) at
  each check, its peak so far P; the test ends at the first check with P > 0 and
  F <= ``force_fraction`` x P (reason ``force_drop``), else at the last check
  (``strain``). :func:`strength_end` is that rule, executed on the forces a run
  recorded (YADE's stage loop and the check of LIGGGHTS's deck loop).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

#: The platens' mesh names (also the STL stems and LIGGGHTS fix ids), in x order.
PLATENS = ("platen_a", "platen_b")
#: The stage's name in the schedule and the step plan.
STAGE = "strength"
#: Why a test ended.
END_REASONS = ("force_drop", "strain")


@dataclass(frozen=True)
class StrengthPlan:
    """The numbers of one job's diametral test (SI; steps counted from the stage start)."""

    platen_speed: float
    platen_material: str
    die_diameter: float
    clearance: float
    #: the platens' height (z from 0, the lower punch face) and half width along y [m]
    platen_height: float
    platen_half_width: float
    force_fraction: float
    min_strain: float
    max_strain: float
    #: steps from the stage start to the first check (the gap closed by min_strain)
    first_check: int
    #: steps of the stage at most (the gap closed by max_strain)
    max_steps: int

    @property
    def gap0(self) -> float:
        """The platen gap before the test [m]: die diameter + 2 clearances."""
        return self.die_diameter + 2.0 * self.clearance

    def platen_x(self) -> tuple[float, float]:
        """x of platen_a and platen_b before the test [m]."""
        half = 0.5 * self.gap0
        return -half, half

    def check_steps(self, start: int, every: int) -> list[int]:
        """The absolute steps of the checks of a stage starting at ``start``: the saved
        rows (multiples of ``every``) from ``start + first_check`` to ``start + max_steps``."""
        first = -(-(start + self.first_check) // every) * every
        return list(range(first, start + self.max_steps + 1, every))

    def as_dict(self) -> dict[str, Any]:
        """Plain data (``setup.json``'s ``derived.strength``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StrengthPlan:
        """Inverse of :meth:`as_dict`."""
        return cls(
            float(d["platen_speed"]), str(d["platen_material"]), float(d["die_diameter"]),
            float(d["clearance"]), float(d["platen_height"]), float(d["platen_half_width"]),
            float(d["force_fraction"]), float(d["min_strain"]), float(d["max_strain"]),
            int(d["first_check"]), int(d["max_steps"]),
        )


def strength_plan(
    strength: dict[str, Any], *, die_diameter: float, height: float, half_width: float,
    wall_material: str, dt: float,
) -> StrengthPlan:
    """The plan of ``process.strength`` (as spec data) for a die and a timestep."""
    v = float(strength["platen_speed"])
    c = float(strength["clearance"])
    strain = float(strength["max_strain"])
    travel = c + 0.5 * strain * die_diameter  # each platen's travel at most
    before = c + 0.5 * float(strength["min_strain"]) * die_diameter  # to the first check
    material = strength.get("platen_material") or wall_material
    return StrengthPlan(
        v, str(material), float(die_diameter), c, float(height), float(half_width),
        float(strength["force_fraction"]), float(strength["min_strain"]), strain,
        round(before / v / dt), round(travel / v / dt),
    )


def duration(strength: dict[str, Any], die_diameter: float) -> float:
    """The stage's longest duration [s] (the gap closed by ``max_strain``)."""
    v = float(strength["platen_speed"])
    return (float(strength["clearance"]) + 0.5 * float(strength["max_strain"]) * die_diameter) / v


def platen_force(force_a_x: float, force_b_x: float) -> float:
    """The platen force [N]: the mean of the two platens' x forces (the particles' push on
    each), positive when they squeeze (platen_a pushed towards -x, platen_b towards +x)."""
    return 0.5 * (force_b_x - force_a_x)


def strength_end(plan: StrengthPlan, start: int, every: int,
                 force: dict[int, float]) -> tuple[int, str, float]:
    """Where the test ends, from the platen force at the check steps (module doc).

    ``force`` maps steps to the platen force [N] (at least every check step up to the
    end). Returns ``(step, reason, peak)``: the first check at which the force has fallen
    to ``force_fraction`` of a positive peak, ``force_drop``; else the last check,
    ``strain``; ``peak`` the largest force at the checks up to that step. A check missing
    from ``force`` before the end raises KeyError.
    """
    checks = plan.check_steps(start, every)
    if not checks:
        raise ValueError("the stage has no check step (max_strain too small for the clearance)")
    peak = 0.0
    for step in checks:
        f = float(force[step])
        peak = max(peak, f)
        if peak > 0.0 and f <= plan.force_fraction * peak:
            return step, "force_drop", peak
    return checks[-1], "strain", peak


def strength_record(plan: StrengthPlan, start: int, step: int, reason: str, peak: float, *,
                    dt: float, simulator: str) -> dict[str, Any]:
    """``raw/strength.json``: where the test started and ended (the same keys from both
    codes)."""
    return {
        "start_step": int(start),
        "end_step": int(step),
        "start_time": float(f"{start * dt:.12g}"),
        "end_time": float(f"{step * dt:.12g}"),
        "reason": reason,
        "peak_force_checked": float(peak),
        "simulator": simulator,
    }
