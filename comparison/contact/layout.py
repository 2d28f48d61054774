"""What both contact backends derive from a scenario in the same way.

The output schedule and the wall square: sphere 1's initial projection on the
wall plane sits at (+h/2, −h/2) in the square's (u, w) frame, h/2 from two
edges and h/√2 from the diagonal the two triangles share, so the contact
stays inside one triangle (no edge contact; LIGGGHTS's ``area_ratio`` is 1);
the half side ``h`` is at least :data:`WALL_HALF_SIZE_RADII` radii and twice
the in-plane travel bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from comparison.config.sections import SWITCHES
from comparison.contact import physics
from comparison.contact.scenario import Scenario, SphereBody, WallBody
from comparison.inputs.geometry import planes

#: Half side of the wall square in sphere radii (at least).
WALL_HALF_SIZE_RADII = 10.0


@dataclass(frozen=True)
class Schedule:
    """Output every ``every`` steps; ``rows`` rows after the one at step 0."""

    every: int
    rows: int

    @property
    def steps(self) -> int:
        """Total number of steps, ``rows * every``."""
        return self.rows * self.every


def schedule(scenario: Scenario) -> Schedule:
    """``every = round(output_interval/dt)``, ``rows = round(duration/output_interval)``."""
    return Schedule(
        round(scenario.output_interval / scenario.dt),
        round(scenario.duration / scenario.output_interval),
    )


def run_meta(scenario: Scenario, simulator: str, friction_cap: str,
             details: dict[str, Any], wall_time: float, *,
             yade_facets: bool = False) -> dict[str, Any]:
    """The metadata of a contact run, the same keys in both backends; ``details`` goes
    under the simulator's own key (what it ran: engines, contact model); ``yade_facets``:
    the YADE run's wall was YADE's own facets (:func:`physics.differences`)."""
    from comparison.simulators import version

    return {
        "simulator": simulator,
        "version": version(simulator),
        "law": scenario.law,
        "friction_cap": friction_cap,
        "dt": scenario.dt,
        "output_interval": scenario.output_interval,
        "steps": schedule(scenario).steps,
        "cohesion_energy_density": scenario.cohesion_energy_density,
        "geometry": "sphere-wall" if wall(scenario) is not None else "sphere-sphere",
        **{key: getattr(scenario, key) for key in SWITCHES},
        # the terms YADE computes otherwise than LIGGGHTS (comparison.contact.physics)
        "differences": [
            d.as_dict() for d in physics.differences(scenario, yade_facets=yade_facets)
        ],
        "not_applicable": physics.not_applicable(scenario),
        simulator: details,
        "wall_time": round(wall_time, 3),
    }


def spheres(scenario: Scenario) -> list[SphereBody]:
    """The scenario's spheres (one or two)."""
    return [b for b in scenario.bodies if isinstance(b, SphereBody)]


def wall(scenario: Scenario) -> WallBody | None:
    """The wall, if the second body is one."""
    b = scenario.bodies[1]
    return b if isinstance(b, WallBody) else None


def speed_bound(scenario: Scenario) -> float:
    """An upper bound of any sphere speed during the run [m/s]."""
    v = max(
        float(np.linalg.norm(b.velocity)) + float(np.linalg.norm(b.angular_velocity)) * b.radius
        for b in spheres(scenario)
    )
    return 2.0 * v + float(np.linalg.norm(scenario.gravity)) * scenario.duration


def wall_square(scenario: Scenario) -> tuple[np.ndarray, float]:
    """Centre and half side of the wall square (see the module docstring)."""
    w = wall(scenario)
    if w is None:
        raise ValueError("the scenario has no wall")
    s1 = scenario.bodies[0]
    n, u, v = planes.plane_basis(w.normal)
    p0 = np.asarray(s1.position, float)
    proj = p0 - float(np.dot(p0 - np.asarray(w.point, float), n)) * n
    travel = speed_bound(scenario) * scenario.duration
    half = max(WALL_HALF_SIZE_RADII * s1.radius, 2.0 * (travel + 2.0 * s1.radius))
    return proj - 0.5 * half * u + 0.5 * half * v, half
