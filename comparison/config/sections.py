"""The sections of a study file: one frozen schema dataclass per mapping.

Materials, contact parameters (interactions), the die (geometry), the particle
factory, the process stages and their settling protocol, particle size
distributions, the setup table, the report's equivalence margins and the rules of
``include``. Each field states its documentation, unit, default and check
(:func:`comparison.config.fields.spec`); the whole file, and the checks across its
sections, are :mod:`comparison.config.study`. All quantities are SI: metres, seconds,
kilograms, pascals, J/m³; percentages are 0–100.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from comparison.config.fields import (
    all_of,
    in_range,
    non_empty,
    non_negative,
    positive,
    spec,
    unique,
)
from comparison.config.schema import Vector, with_defaults
from comparison.laws import LawName

SimulatorName = Literal["yade", "liggghts"]


@dataclass(frozen=True)
class Material:
    """Elastic properties and density of one material (paper Table 1)."""

    density: float = spec("density", unit="kg/m^3", check=positive)
    young: float = spec("Young's modulus", unit="Pa", check=positive)
    poisson: float = spec("Poisson's ratio", check=in_range(0.0, 0.5, hi_open=True))

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + ν))."""
        return self.young / (2.0 * (1.0 + self.poisson))


@dataclass(frozen=True, kw_only=True)
class Switches:
    """The interaction switches: the keys that choose a contact model's physics beyond its
    parameters, the same keys with the same defaults in a study's ``interactions`` and in a
    contact scenario (:class:`comparison.contact.scenario.Scenario`), so that a scenario
    runs what a study's jobs run. Defined here once; both schemas inherit them."""

    wall_cohesion: bool = spec("apply cohesion to particle-wall contacts too", default=False)
    clip_normal_force: bool = spec(
        "clip the Hertz + damping normal force at >= 0 in both simulators (YADE's Mindlin "
        "always does, LIGGGHTS with `limitForce on`); false: the viscous part may attract at "
        "the end of a contact, as LIGGGHTS 3.8 and EDEM compute it",
        default=False,
    )
    yade_secant_shear: bool = spec(
        "YADE only: rescale each sphere-sphere contact's elastic shear force to the stiffness "
        "of its current overlap every step, i.e. LIGGGHTS's shear history (stored "
        "displacement x current stiffness); false: YADE's own Mindlin history, a sum of "
        "increments at each step's stiffness (3-4 % lower max force on the compacted bed, "
        "cheaper)",
        default=True,
    )


#: The names of the interaction switches (:class:`Switches`), in the order of the schema.
SWITCHES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Switches))


@dataclass(frozen=True)
class Interactions(Switches):
    """Contact parameters, the same for every pair (paper §2.2), and the interaction
    switches (:class:`Switches`)."""

    friction: float = spec("coefficient of static friction mu = tan(phi)", check=non_negative)
    restitution: float = spec(
        "coefficient of restitution", check=in_range(0.05, 1.0, lo_open=True)
    )
    rolling_friction: float = spec(
        "coefficient of rolling friction (only 0 is supported)", check=in_range(0.0, 0.0)
    )
    cohesion_energy_density: float = spec(
        "cohesion energy density k of F = k A, particle-particle", unit="J/m^3",
        check=non_negative,
    )


@dataclass(frozen=True)
class Geometry:
    """The die: matrix (cavity), lower punch at z = 0, upper punch above it."""

    die_diameter: float = spec("matrix cavity diameter", unit="m", check=positive)
    die_height: float = spec("matrix wall height above the lower punch face", unit="m",
                             check=positive)
    punch_diameter: float = spec("diameter of both punch faces", unit="m", check=positive)
    initial_gap: float = spec("upper punch height above the lower punch at the start",
                              unit="m", check=positive)
    axial_divisions: int = spec(
        "rings the matrix wall is split into along the axis (tighter facet bounding boxes)",
        check=positive, default=1,
    )


@dataclass(frozen=True)
class Factory:
    """The cylindrical region particles are created in (inside the die)."""

    diameter: float = spec("factory diameter", unit="m", check=positive)
    bottom: float = spec("factory bottom height above the lower punch", unit="m",
                         check=non_negative)
    top: float = spec("factory top height above the lower punch", unit="m", check=positive)
    clearance: float = spec(
        "minimum gap between created particles and to the factory walls", unit="m",
        check=non_negative, default=0.0,
    )


#: Default of ``process.settling.kinetic_energy_ratio``, chosen from LIGGGHTS settles of
#: the demo's MP bed (docs/explanation/settling.md): below 1e-4 the pour is over in every law
#: (lower punch load constant, rms particle speed ~2 mm/s, 1-2 % of the slowest demo
#: punch speed) and what still moves are a few rattlers.
REST_KINETIC_ENERGY_RATIO = 1e-4


@dataclass(frozen=True)
class Settling:
    """Settle until the bed is at rest: the same kinetic-energy criterion in both codes."""

    max_time: float = spec(
        "settling ends here at the latest (the job records that the bed was not at rest); "
        "a whole number of check intervals", unit="s", check=positive,
    )
    until: Literal["rest", "time"] = spec(
        "rest: settling ends at the first check (every check_interval, from min_time on) at "
        "which the bed's kinetic energy (translational + rotational, all particles) is at "
        "most kinetic_energy_ratio x sum_i(m_i g d_i), or at max_time when it never is; "
        "time: settle exactly max_time (the fixed protocol)", default="rest",
    )
    kinetic_energy_ratio: float = spec(
        "rest criterion: kinetic energy over sum_i(m_i |g| d_i), the particles' weight times "
        "their diameter (the energy of lifting every particle by its own diameter). 1e-4 "
        "means an rms speed of sqrt(2e-4 |g| d) = 2 mm/s for MP. Measured on the demo's MP "
        "bed in LIGGGHTS (556 x 2.1 mm, setup 17, seed 1, checks every 5 ms from 0.02 s): "
        "the ratio is ~0.5 at t = 0.02 s, the load on the lower punch is steady from "
        "0.06-0.08 s; 1e-3 holds first at 0.065 / 0.07 / 0.09 s (sjkr / sjkr2 / linear), "
        "1e-4 at 0.105 / 0.125 / 0.135 s, 1e-5 at 0.12 / 0.13 / 0.185 s",
        check=positive, default=REST_KINETIC_ENERGY_RATIO,
    )
    check_interval: float = spec(
        "simulated time between two checks of the criterion (a whole number of save "
        "intervals, so settling ends on a saved row)", unit="s", check=positive,
        default=0.005,
    )
    min_time: float = spec(
        "no check before this time: the pour must have started (a bed created at rest in "
        "mid-air has no kinetic energy at t = 0)", unit="s", check=non_negative,
        default=0.02,
    )


#: Default platen speed of the diametral test [m/s]: each platen moves towards the axis
#: at it (the gap closes at twice it). docs/explanation/strength.md gives the measurement
#: behind it (peak force against the speed halved).
STRENGTH_PLATEN_SPEED = 0.01


@dataclass(frozen=True)
class Strength:
    """The diametral compression ("Brazilian") test of the ejected compact.

    Two flat vertical platens stand outside the die, across the x axis, from the start
    of the job; after the rest they close on the standing compact at a constant speed
    until the platen force has fallen to ``force_fraction`` of its peak, or the gap
    has closed by ``max_strain``.
    """

    platen_speed: float = spec(
        "speed of each platen towards the die axis (the platen gap closes at twice it); "
        "the default is quasi-static in the plateau force, see docs/explanation/strength.md",
        unit="m/s",
        check=positive, default=STRENGTH_PLATEN_SPEED,
    )
    platen_material: str | None = spec(
        "material of both platens, a name under `materials` (absent: wall_material)",
        default=None,
    )
    clearance: float = spec(
        "gap between each platen and the die cavity (radius die_diameter/2) where the "
        "platens stand until the test: they touch nothing before it", unit="m",
        check=positive, default=2.0e-4,
    )
    start_time: float | None = spec(
        "time after matrix removal at which the platens start to close; the rest lasts "
        "this long (absent: rest_time)", unit="s", check=positive, default=None,
    )
    force_fraction: float = spec(
        "stop: the test ends at the first saved row (from min_strain on) at which the "
        "platen force is at most this fraction of its peak so far",
        check=in_range(0.0, 1.0, lo_open=True, hi_open=True), default=0.5,
    )
    min_strain: float = spec(
        "stop: no check of the force before the platen gap has closed to (1 - min_strain) x "
        "die_diameter (a first particle pushed aside by a platen is not the compact "
        "failing)", check=in_range(0.0, 1.0, hi_open=True), default=0.01,
    )
    max_strain: float = spec(
        "stop: the test ends at the latest when the platen gap has closed to "
        "(1 - max_strain) x die_diameter",
        check=in_range(0.0, 1.0, lo_open=True, hi_open=True), default=0.2,
    )


@dataclass(frozen=True)
class Process:
    """The process stages: creation, compaction, retraction, matrix removal, rest."""

    gravity: Vector = spec("gravitational acceleration", unit="m/s^2")
    compaction_gap: float = spec("punch gap at the end of compaction", unit="m",
                                 check=positive)
    retraction_gap: float = spec("punch gap at the end of retraction", unit="m",
                                 check=positive)
    rest_time: float = spec("time after the matrix is removed", unit="s", check=positive)
    save_interval: float = spec("interval between saved results", unit="s", check=positive)
    contact_times: tuple[float, float] = spec(
        "times after matrix removal at which contacts are counted (eliminated % between)",
        unit="s", check=non_negative,
    )
    creation: Literal["per-simulator", "shared"] = spec(
        "per-simulator: each simulator settles the bed from the same initial packing; "
        "shared: the bed is settled once (in settle_simulator) and every simulator starts "
        "compaction from that settled state", default="per-simulator",
    )
    settle_simulator: SimulatorName = spec(
        "simulator that settles the shared bed (creation: shared)", default="liggghts"
    )
    settling_cohesion: bool = spec(
        "the job's cohesion law acts while the bed settles (false: settle without cohesion, "
        "switch it on for compaction)", default=True,
    )
    settling_time: float | None = spec(
        "the fixed settling protocol: let the created particles settle for exactly this time "
        "before the punch moves (give this or `settling`, not both)", unit="s",
        check=positive, default=None,
    )
    settling: Settling | None = spec(
        "the settling protocol that ends when the bed is at rest (give this or "
        "`settling_time`, not both); the punch schedule starts when settling ends",
        default=None,
    )
    strength: Strength | None = spec(
        "the diametral compression (Brazilian) test after the rest (absent: no test; "
        "docs/explanation/strength.md)", default=None,
    )


@dataclass(frozen=True)
class PSD:
    """A particle size distribution: size classes, their mass fractions, a count."""

    diameters: tuple[float, ...] = spec("diameter of each size class", unit="m",
                                        check=all_of(non_empty, positive, unique))
    count: int = spec("total number of particles (exact)", check=positive)
    mass_fractions: tuple[float, ...] | None = spec(
        "mass fraction of each class, summing to 1 (or give mass_distribution)",
        check=in_range(0.0, 1.0), default=None,
    )
    mass_distribution: Literal["uniform", "normal"] | None = spec(
        "uniform: equal mass per class; normal: mass ∝ Gaussian(mean, sd) at each diameter",
        default=None,
    )
    mean: float | None = spec("Gaussian mean diameter (normal)", unit="m", check=positive,
                              default=None)
    sd: float | None = spec("Gaussian standard deviation (normal)", unit="m", check=positive,
                            default=None)

    def fractions(self) -> np.ndarray:
        """Mass fraction per class, summing to 1."""
        if self.mass_fractions is not None:
            return np.asarray(self.mass_fractions, dtype=float)
        d = np.asarray(self.diameters, dtype=float)
        if self.mass_distribution == "uniform":
            w = np.ones_like(d)
        else:
            assert self.mean is not None and self.sd is not None
            w = np.exp(-0.5 * ((d - self.mean) / self.sd) ** 2)
        return w / w.sum()


@dataclass(frozen=True)
class Setup:
    """One row of the study's setup table (paper Table 2)."""

    id: int = spec("setup number", check=positive)
    timestep: dict[str, float] = spec("timestep per PSD name", unit="s",
                                      check=all_of(non_empty, positive))
    tolerance: float = spec("STL chordal conversion tolerance", unit="m", check=positive)
    punch_speed: float = spec("upper punch speed", unit="m/s", check=positive)
    rayleigh_percent: float | None = spec(
        "nominal timestep as % of the Rayleigh time (as the paper's table; informative)",
        check=in_range(0.0, 100.0), default=None,
    )


@dataclass(frozen=True)
class Margins:
    """Equivalence margins for the cross-simulator report (TOST)."""

    max_punch_force_percent: float = spec("max punch force margin, % of the mean",
                                          check=in_range(0.0, 100.0), default=5.0)
    eliminated_contacts_points: float = spec("eliminated contacts margin, percentage points",
                                             check=in_range(0.0, 100.0), default=1.0)
    porosity_points: float = spec("porosity margin, percentage points",
                                  check=in_range(0.0, 100.0), default=1.0)


@dataclass(frozen=True)
class Selection:
    """One rule of ``include``: the jobs whose values are in every list it gives."""

    setups: tuple[int, ...] | None = spec("setup ids (absent: every setup)", default=None)
    psds: tuple[str, ...] | None = spec("PSD names (absent: every PSD)", default=None)
    laws: tuple[LawName, ...] | None = spec("cohesion laws (absent: every law)", default=None)
    simulators: tuple[SimulatorName, ...] | None = spec(
        "simulators (absent: both)", default=None)
    seeds: tuple[int, ...] | None = spec("seeds (absent: every seed)", default=None)
    note: str = spec("why the rule is there; the report shows it", default="")

    def matches(self, setup: int, psd: str, law: str, simulator: str, seed: int) -> bool:
        """Whether a job with these values falls under this rule."""
        return all(allowed is None or value in allowed for value, allowed in (
            (setup, self.setups), (psd, self.psds), (law, self.laws),
            (simulator, self.simulators), (seed, self.seeds)))


def spec_process(job_spec: Mapping[str, Any]) -> dict[str, Any]:
    """A job spec's ``process`` (``setup.json``) with every key of :class:`Process`.

    A resolved spec carries every process key (:func:`comparison.jobs.job.process_spec`;
    of ``settling_time`` and ``settling`` only the one given, so that old ids hold). A
    job prepared before a key existed (``creation``, ``settle_simulator``,
    ``settling_cohesion`` came with the creation protocols) ran as that key's default
    says: the schema resolves it here, on read. The spec itself, which the job id
    hashes, is not changed.
    """
    return with_defaults(Process, job_spec["process"])
