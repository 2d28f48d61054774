"""The contact scenario file: two bodies, one law, one timestep.

Units are SI throughout: metres, seconds, kilograms, pascals, J/m³.
See ``configs/contact/`` for examples and docs/how-to/contact-scenarios.md for the key reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from comparison.config.fields import in_range, non_empty, non_negative, positive, spec
from comparison.config.located import Located
from comparison.config.schema import Vector, load
from comparison.config.sections import Material, Switches  # the same as a study's
from comparison.laws import CapName, LawName


@dataclass(frozen=True)
class SphereBody:
    """A free sphere."""

    shape: Literal["sphere"] = spec("body kind")
    radius: float = spec("sphere radius", unit="m", check=positive)
    material: str = spec("name of a material under `materials`")
    position: Vector = spec("initial centre", unit="m")
    velocity: Vector = spec("initial velocity", unit="m/s", default=(0.0, 0.0, 0.0))
    angular_velocity: Vector = spec(
        "initial angular velocity", unit="rad/s", default=(0.0, 0.0, 0.0)
    )


@dataclass(frozen=True)
class WallBody:
    """A fixed flat wall, made of facets (YADE) or a mesh (LIGGGHTS)."""

    shape: Literal["wall"] = spec("body kind")
    material: str = spec("name of a material under `materials`")
    point: Vector = spec("a point on the wall plane", unit="m")
    normal: Vector = spec("wall normal, pointing towards the sphere")


@dataclass(frozen=True)
class Scenario(Switches):
    """A two-body contact scenario.

    Its interaction switches (``wall_cohesion``, ``clip_normal_force``,
    ``yade_secant_shear``) are a study's (:class:`comparison.config.sections.Switches`):
    the same keys, the same defaults, so that a scenario runs what a study's jobs run.
    """

    law: LawName = spec("cohesion law: none | sjkr | sjkr2 | sjkr2_paper | linear")
    dt: float = spec("timestep", unit="s", check=positive)
    duration: float = spec("simulated time", unit="s", check=positive)
    output_interval: float = spec("time between output rows", unit="s", check=positive)
    restitution: float = spec(
        "coefficient of restitution", check=in_range(0.05, 1.0, lo_open=True)
    )
    friction: float = spec("coefficient of (static) friction mu = tan(phi)", check=non_negative)
    cohesion_energy_density: float = spec(
        "cohesion energy density k of F = k A", unit="J/m^3", check=non_negative
    )
    gravity: Vector = spec("gravitational acceleration", unit="m/s^2")
    materials: dict[str, Material] = spec("materials by name", check=non_empty)
    bodies: tuple[SphereBody | WallBody, ...] = spec("exactly two bodies, the first a sphere")
    friction_cap: CapName | None = spec(
        "Coulomb cap: hertz | hertz_minus_cohesion (default per law)", default=None
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file; raises InputError (exit 2) on bad input."""
    scenario, doc = load(Scenario, path)
    _cross_checks(scenario, doc)
    return scenario


def rayleigh_time(s: Scenario) -> tuple[float, int]:
    """The smallest Rayleigh time of the scenario's spheres [s], and which body has it.

    Paper Eq. (1), :func:`comparison.laws.rayleigh_time`, with G = E / (2 (1 + ν)).
    """
    from comparison.laws import rayleigh_time as eq1

    times = []
    for i, b in enumerate(s.bodies):
        if isinstance(b, SphereBody) and b.material in s.materials:
            m = s.materials[b.material]
            times.append((eq1(b.radius, m.density, m.young / (2.0 * (1.0 + m.poisson)),
                              m.poisson), i))
    return min(times)


def _cross_checks(s: Scenario, doc: Located) -> None:
    if len(s.bodies) != 2:
        raise doc.error(("bodies",), f"must list exactly two bodies (got {len(s.bodies)})")
    if not isinstance(s.bodies[0], SphereBody):
        raise doc.error(("bodies", 0, "shape"), "the first body must be a sphere",
                        fix="list the sphere first, the wall second")
    for i, b in enumerate(s.bodies):
        if b.material not in s.materials:
            raise doc.error(("bodies", i, "material"), f"unknown material {b.material!r}",
                            fix="define it under `materials`: " + ", ".join(s.materials))
    wall = s.bodies[1]
    if isinstance(wall, WallBody) and sum(c * c for c in wall.normal) < 1e-24:
        raise doc.error(("bodies", 1, "normal"), "must not be the zero vector")
    t_r, body = rayleigh_time(s)
    if s.dt > t_r:
        raise doc.error(("dt",), f"timestep {s.dt:g} s is above the Rayleigh time {t_r:.4g} s "
                        f"of bodies[{body}] (radius {s.bodies[body].radius:g} m, material "
                        f"{s.bodies[body].material!r})", fix=f"use a timestep of at most "
                        f"{0.3 * t_r:.3g} s (30 % of the Rayleigh time), less for accuracy")
    if s.output_interval < s.dt:
        raise doc.error(("output_interval",), "must be >= dt")
    if s.duration < s.output_interval:
        raise doc.error(("duration",), "must be >= output_interval")
    ratio = s.output_interval / s.dt
    if abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise doc.error(("output_interval",), f"must be a whole number of timesteps "
                        f"(output_interval/dt = {ratio:g})", fix="pick a multiple of dt")
