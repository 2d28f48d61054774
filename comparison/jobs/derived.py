"""What a study derives, computed once per study: the die at a tolerance, its STL texts
and facet counts, the particle list of a PSD, the factory, the packing of a PSD and seed.

Every function takes the frozen :class:`~comparison.config.study.Study` (hashable) and
is cached on it, so the jobs of one study share their inputs.
"""

from __future__ import annotations

import functools

import numpy as np

from comparison.config.errors import InputError
from comparison.config.study import Study
from comparison.inputs import geometry
from comparison.inputs.packing import Cylinder, PackingError, pack_cylinder
from comparison.inputs.particles import ParticleList, make_particles


@functools.lru_cache(maxsize=64)
def die_geometry(study: Study, tolerance: float) -> geometry.DieGeometry:
    """The die geometry of ``study`` at ``tolerance``."""
    g = study.geometry
    return geometry.DieGeometry(
        die_diameter=g.die_diameter, die_height=g.die_height,
        punch_diameter=g.punch_diameter, lower_punch_z=0.0, upper_punch_z=g.initial_gap,
        tolerance=tolerance, axial_divisions=g.axial_divisions,
    )


@functools.lru_cache(maxsize=64)
def stl_texts(die: geometry.DieGeometry) -> dict[str, str]:
    """ASCII STL text per mesh name."""
    return {name: geometry.stl_text(mesh, name) for name, mesh in geometry.die_meshes(die).items()}


@functools.lru_cache(maxsize=64)
def facet_counts(die: geometry.DieGeometry) -> dict[str, int]:
    """Facets per mesh."""
    return geometry.facet_counts(geometry.die_meshes(die))


@functools.lru_cache(maxsize=16)
def particles(study: Study, psd: str) -> ParticleList:
    """The particle list of a PSD."""
    return make_particles(study, psd)


def factory_cylinder(study: Study) -> Cylinder:
    """The factory as a :class:`Cylinder`."""
    f = study.factory
    return Cylinder(f.diameter / 2.0, f.bottom, f.top)


@functools.lru_cache(maxsize=32)
def packing(study: Study, psd: str, seed: int) -> np.ndarray:
    """Initial positions (N×3) of a PSD's particles for a seed.

    Raises InputError naming the study file and the factory when they do not fit.
    """
    try:
        return pack_cylinder(particles(study, psd).radius, factory_cylinder(study), seed,
                             clearance=study.factory.clearance)
    except PackingError as err:
        raise InputError(f"PSD {psd!r}, seed {seed}: {err}", file=study.source or None,
                         key="factory", fix=f"enlarge the factory or lower psds.{psd}.count"
                         ) from None



def check_packings(study: Study) -> None:
    """Pack every PSD for every seed once; InputError naming the factory when one fails."""
    for psd in study.psds:
        for seed in study.seeds:
            packing(study, psd, seed)
