"""A cohesive agglomerate dropped on a plate, in YADE (``examples/agglomerate_drop.py``) and
in LIGGGHTS (:func:`render_liggghts`), from the same particles.

:class:`Agglomerate` holds the parameters (SI) and makes the particles
(:meth:`Agglomerate.particles`: a face-centred cubic ball whose neighbours overlap by the
law's equilibrium overlap, radii jittered by 1 %). The YADE script and the LIGGGHTS deck
read them from here, so the two runs start from the same spheres; both end with the
spheres' positions, from which :func:`comparison.measure.results.spheres.fragment_sizes`
gives the fragments in the same way for both codes. The plate is a fixed square of two
triangles: YADE facets (YADE's own Hertz–Mindlin) and a LIGGGHTS ``mesh/surface``; the
cohesion acts between spheres only. No YADE import.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from comparison import laws

#: Atom types of the LIGGGHTS deck: the spheres, the plate.
SPHERE_TYPE, PLATE_TYPE = 1, 2


@dataclass(frozen=True)
class Agglomerate:
    """The drop test's parameters (SI units)."""

    law: str = "sjkr"
    cohesion_energy_density: float = 4.0e5  #: k [J/m^3]
    friction: float = 0.5
    restitution: float = 0.5
    radius: float = 5.0e-4  #: mean sphere radius [m]
    agglomerate_radius: float = 4.0e-3  #: the ball the spheres fill [m]
    young: float = 1.0e7
    poisson: float = 0.3
    density: float = 2500.0
    plate_young: float = 1.0e8
    plate_poisson: float = 0.3
    impact_speed: float = 3.0  #: downwards, at the start [m/s]
    gap: float = 5.0e-5  #: between the lowest sphere and the plate at the start [m]
    gravity: float = 9.81
    dt: float = 5.0e-6
    duration: float = 0.01
    seed: int = 1

    def tiny(self) -> Agglomerate:
        """The CI version: a ball of about 30 spheres, 800 steps."""
        return replace(self, agglomerate_radius=2.2e-3, duration=4.0e-3)

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)

    def overlap(self) -> float:
        """The law's equilibrium overlap of two mean spheres (0 without cohesion)."""
        ystar = laws.effective_young(self.young, self.poisson)
        k = self.cohesion_energy_density if self.law != "none" else 0.0
        return laws.equilibrium_overlap(self.law, k, ystar, self.radius, self.radius)

    def particles(self) -> np.ndarray:
        """(n, 4): x, y, z, r of the spheres, the ball's lowest point ``gap`` above z = 0."""
        rng = np.random.default_rng(self.seed)
        spacing = 2.0 * self.radius - max(self.overlap(), 1.0e-3 * self.radius)
        a = spacing * math.sqrt(2.0)  # FCC cube edge
        m = math.ceil(self.agglomerate_radius / a) + 1
        basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
        cells = np.array([[i, j, k] for i in range(-m, m + 1) for j in range(-m, m + 1)
                          for k in range(-m, m + 1)], dtype=float)  # fmt: skip
        pts = (cells[:, None, :] + basis[None, :, :]).reshape(-1, 3) * a
        pts = pts[np.linalg.norm(pts, axis=1) <= self.agglomerate_radius - self.radius]
        r = self.radius * (1.0 + 0.01 * rng.uniform(-1.0, 1.0, len(pts)))
        pts[:, 2] += self.gap - float((pts[:, 2] - r).min())
        order = np.lexsort((pts[:, 0], pts[:, 1], pts[:, 2]))
        return np.column_stack([pts[order], r[order]])

    def plate_half_size(self) -> float:
        """Half the side of the square plate: wide enough for any fragment [m]."""
        return 6.0 * self.agglomerate_radius + self.impact_speed * self.duration

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> Agglomerate:
        return cls(**json.loads(text))


def summary(setup: Agglomerate, pos: np.ndarray, radius: np.ndarray) -> dict[str, Any]:
    """What the drop is judged by: the fragments (sizes, largest first) and their share."""
    from comparison.measure.results.spheres import fragment_sizes

    sizes = fragment_sizes(pos, radius)
    n = len(radius)
    return {
        "spheres": n,
        "fragments": len(sizes),
        "largest_fragment": sizes[0] if sizes else 0,
        "largest_fraction": sizes[0] / n if n else 0.0,
        "single_spheres": sum(1 for s in sizes if s == 1),
        "fragment_sizes": sizes,
        "law": setup.law,
        "cohesion_energy_density": setup.cohesion_energy_density,
    }


# ------------------------------------------------------------------ LIGGGHTS

DECK = "in.agglomerate"
DATA = "data.agglomerate"
PLATE_STL = "plate.stl"
DUMP = "dump.agglomerate"
DUMP_COLUMNS = ("id", "type", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay", "omegaz",
                "fx", "fy", "fz", "mass", "radius")  # fmt: skip


def render_liggghts(setup: Agglomerate) -> dict[str, str]:
    """The LIGGGHTS input set ``{filename: contents}`` of the drop (the contact-scenario
    deck template: ``read_data``, one pair style, the plate, gravity, one dump)."""
    from comparison.inputs.geometry import planes
    from comparison.liggghts import deck as lr

    model = lr.granular_model(setup.law, None, setup.cohesion_energy_density)
    parts = setup.particles()
    v = (0.0, 0.0, -setup.impact_speed)
    atoms = [lr.Atom(k + 1, SPHERE_TYPE, float(p[3]), setup.density,
                     (float(p[0]), float(p[1]), float(p[2])), v)
             for k, p in enumerate(parts)]  # fmt: skip
    half = setup.plate_half_size()
    # room for a sphere thrown up at the impact speed for the whole run
    top = float(parts[:, 2].max()) + 2.0 * setup.radius + setup.impact_speed * setup.duration
    corners = np.array([[-half, -half, -2.0 * setup.radius], [half, half, top]])
    young = [setup.young, setup.plate_young]
    files = {
        PLATE_STL: planes.square_mesh_stl((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), half, name="plate"),
        DATA: lr.data_file(atoms, 2, lr.Box.around(corners, setup.radius), "agglomerate drop"),
    }
    every = setup.steps
    files[DECK] = lr.render_template(
        "contact.in.j2",
        title=f"agglomerate drop: law {setup.law}, {len(atoms)} spheres",
        hardness=lr.hardness_lines(young),
        data_file=DATA,
        skin=lr.fmt(0.5 * setup.radius),
        materials=lr.material_lines(
            young,
            [setup.poisson, setup.plate_poisson],
            restitution=setup.restitution,
            friction=setup.friction,
            cohesion_energy_density=model.energy_density if model.cohesion else None,
        ),
        pair_style=model.pair_style(),
        dt=lr.fmt(setup.dt),
        walls=[
            f"fix             plate all mesh/surface file {PLATE_STL} type {PLATE_TYPE}",
            model.wall_gran("plate_contact", ["plate"], cohesion=False),
        ],
        body_forces=[f"fix             gravity all gravity {lr.fmt(setup.gravity)} vector 0 0 -1"],
        dump_id="final",
        dump_every=every,
        dump_file=DUMP,
        dump_columns=" ".join(DUMP_COLUMNS),
        dump_format=" ".join(["%d", "%d"] + ["%.17g"] * (len(DUMP_COLUMNS) - 2)),
        thermo_every=max(1, every // 10),
        steps=every,
    )
    return files


def run_liggghts(setup: Agglomerate, work: Path, *, timeout: float = 1800.0) -> dict[str, Any]:
    """Render, run and read the drop in LIGGGHTS in ``work``: :func:`summary` of its end."""
    from comparison.liggghts import deck as lr
    from comparison.liggghts.io import check_run, parse_dump
    from comparison.simulators import run_liggghts as run

    work.mkdir(parents=True, exist_ok=True)
    lr.write_files(render_liggghts(setup), work)
    log = work / "liggghts.log"
    outcome = run(work / DECK, work, log=log, timeout=timeout)
    check_run(outcome.returncode, log)
    frame = parse_dump(work / DUMP)
    last = frame[frame["step"] == frame["step"].max()].sort_values("id")
    pos = last[["x", "y", "z"]].to_numpy(float)
    return {"simulator": "liggghts", **summary(setup, pos, last["radius"].to_numpy(float))}


def run_yade(setup: Agglomerate, work: Path, *, timeout: float = 1800.0) -> dict[str, Any]:
    """Run ``examples/agglomerate_drop.py`` on ``setup`` in ``work``: :func:`summary`."""
    from comparison.config.errors import SimulationFailed
    from comparison.simulators import PACKAGE_PARENT
    from comparison.simulators import run_yade as run

    work.mkdir(parents=True, exist_ok=True)
    (work / "setup.json").write_text(setup.to_json())
    log = work / "yade.log"
    script = PACKAGE_PARENT / "examples" / "agglomerate_drop.py"
    outcome = run(script, ["--setup", "setup.json", "--out", "end.json"], work, log=log,
                  timeout=timeout)  # fmt: skip
    if outcome.returncode != 0 or not (work / "end.json").exists():
        raise SimulationFailed(f"yade exited with code {outcome.returncode}", log=str(log))
    end = json.loads((work / "end.json").read_text())
    x = np.asarray(end["spheres"], dtype=float)
    return {"simulator": "yade", **summary(setup, x[:, :3], x[:, 3])}
