"""The parity targets and the tolerances, defined once (standard library only).

Every judgement the harness passes on a difference reads its bound here: the report's
job-by-job parity and ``cohesion-study spread --against`` (:data:`BULK`, and a pair's
distance from a spread ensemble, :data:`SPREAD_SDS`), ``cohesion-study frozen``
(:data:`FROZEN`), ``cohesion-study hold`` (:data:`HOLD`) and ``cohesion-study converge``
(:data:`CONVERGE`). The help texts and
the report's prose are written from the same numbers (:func:`bulk_text`,
:func:`frozen_text`), so a tolerance changed here changes every sentence that states it.
"""

from __future__ import annotations

#: Bulk parity, YADE against LIGGGHTS on the same job (same law, setup, PSD, seed and
#: creation), or a job against a spread ensemble's mean: metric -> (kind, tolerance in
#: the metric's units; ``relative``: of the reference value).
BULK: dict[str, tuple[str, float]] = {
    "max_punch_force": ("relative", 0.02),
    "eliminated_contacts_percent": ("absolute", 0.5),
    "porosity_final": ("absolute", 0.005),
}

#: A pair judged against a measured spread: YADE lies within the spread when its
#: difference from the other code's ensemble mean is at most this many of the ensemble's
#: standard deviations, or within the :data:`BULK` target (whichever is wider).
SPREAD_SDS = 3.0

#: The report's TOST margin on the diametral test's sigma_t, YADE against LIGGGHTS and law
#: against law: this fraction of the pair's mean (provisional: the max punch force's
#: default margin is 5 %; sigma_t's chaos is measured by ``cohesion-study spread``, and
#: the strength section judges the pairs against it where a campaign has one).
STRENGTH_MARGIN = 0.10

#: Frozen-state force parity: per-particle |ΔF| / mean contact force at rest and with
#: velocities; punch, lower-punch and die forces relative.
FROZEN: dict[str, float] = {"particles_at_rest": 1e-5, "particles_moving": 1e-4, "walls": 1e-4}

#: The held state (``cohesion-study hold``): a hold "grows" when its rotational energy ends
#: ``grown`` times above its start; the fitted growth per step must be within
#: ``rate_factor`` of the predicted one (either way).
HOLD: dict[str, float] = {"grown": 1e6, "rate_factor": 1.5}

#: Timestep convergence: metric -> (kind, tolerance): ``relative`` |a - b| <= tol |b|;
#: ``absolute`` |a - b| <= tol; ``equal``; ``none`` (reported, not judged). Why each
#: value: :mod:`comparison.diagnostics.converge`.
CONVERGE: dict[str, tuple[str, float]] = {
    "max_punch_force": ("relative", 0.03),
    "eliminated_contacts_percent": ("absolute", 1.0),
    "porosity_initial": ("absolute", 0.005),
    "porosity_final": ("absolute", 0.005),
    "stable": ("equal", 0.0),
    "instability_gap": ("absolute", 0.5e-3),
    "peak_kinetic_energy": ("relative", 0.5),
    "peak_kinetic_energy_rotational": ("relative", 0.5),
    "wall_time": ("none", 0.0),
}

#: Timestep convergence of the diametral test (jobs with ``process.strength`` only), as
#: :data:`CONVERGE`: the peak and plateau platen forces and sigma_t as the max punch force
#: (3 %), the displacement at the peak within 10 % (provisional: not yet calibrated on a
#: campaign), the energy flag the same.
CONVERGE_STRENGTH: dict[str, tuple[str, float]] = {
    "strength_peak_force": ("relative", 0.03),
    "strength_plateau_force": ("relative", 0.03),
    "tensile_strength": ("relative", 0.03),
    "strength_peak_displacement": ("relative", 0.1),
    "strength_stable": ("equal", 0.0),
}

#: How a person reads each bulk metric's target.
_BULK_WORDS = {"max_punch_force": "max force", "eliminated_contacts_percent":
               "eliminated contacts", "porosity_final": "final porosity"}


def bulk_text() -> str:
    """``max force within 2 %, eliminated contacts within 0.5 points, final porosity
    within 0.005``: :data:`BULK` in words."""
    parts = []
    for metric, (kind, tol) in BULK.items():
        if kind == "relative":
            value = f"{100.0 * tol:g} %"
        elif metric.endswith("_percent"):
            value = f"{tol:g} points"
        else:
            value = f"{tol:g}"
        parts.append(f"{_BULK_WORDS[metric]} within {value}")
    return ", ".join(parts)


def frozen_text() -> str:
    """:data:`FROZEN` in words (the ``frozen`` command's help)."""
    return (f"per particle |ΔF| <= {_sci(FROZEN['particles_at_rest'])} of the mean contact "
            f"force at rest, {_sci(FROZEN['particles_moving'])} moving; punch and die forces "
            f"{_sci(FROZEN['walls'])} relative")


def _sci(x: float) -> str:
    """``1e-5`` for 1e-05."""
    mantissa, exponent = f"{x:e}".split("e")
    return f"{float(mantissa):g}e{int(exponent)}"
