"""Particle lists from a PSD: exact counts per size class, a material per particle.

The 2018 study gives only the totals (MP 556, UD 922, ND 698) and Figure 3's
bar charts. We reconstruct the classes (docs/explanation/jobs.md, "Particle lists"):
the count of class i is proportional to its mass fraction divided by the mass
of one particle (w_i / d_i³), scaled to the stated total and rounded by the
largest-remainder method so the total is exact. With ten classes 1.2–3.0 mm and
equal mass per class the same solid volume as MP gives 921.4 particles (UD,
922); a Gaussian of mean 2.1 mm and sd 0.4 mm gives 697.9 (ND, 698).

Materials are assigned within each size class so that the mixture's mass
fractions (80/20 by mass in the study) hold as closely as whole particles
allow; the assignment depends on nothing random. The seed only moves particles
(see :mod:`comparison.inputs.packing`).

Also the Rayleigh time of a PSD as the paper reports it (Eq. 1 is in
:mod:`comparison.laws`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from comparison.laws import rayleigh_time

if TYPE_CHECKING:
    from comparison.config.sections import PSD
    from comparison.config.study import Study


def largest_remainder(weights: np.ndarray, total: int) -> np.ndarray:
    """Integers proportional to ``weights`` summing exactly to ``total``.

    Ties in the remainders go to the lower index, so the result is deterministic.
    """
    w = np.asarray(weights, dtype=float)
    if total < 0 or w.size == 0 or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("need non-negative weights with a positive sum and total >= 0")
    quota = w / w.sum() * total
    base = np.floor(quota).astype(int)
    short = total - int(base.sum())
    order = sorted(range(w.size), key=lambda i: (-(quota[i] - base[i]), i))
    for i in order[:short]:
        base[i] += 1
    return base


def class_counts(psd: PSD) -> np.ndarray:
    """Number of particles per size class, summing exactly to ``psd.count``."""
    d = np.asarray(psd.diameters, dtype=float)
    return largest_remainder(psd.fractions() / d**3, psd.count)


@dataclass(frozen=True)
class ParticleList:
    """Particles of one PSD, ordered by size class (largest first), then material.

    Arrays have one entry per particle; ``material`` indexes ``material_names``.
    """

    psd: str
    radius: np.ndarray
    material: np.ndarray
    material_names: tuple[str, ...]
    density: np.ndarray

    @property
    def count(self) -> int:
        """Number of particles."""
        return int(self.radius.size)

    @property
    def volume(self) -> np.ndarray:
        """Volume of each particle [m³]."""
        return 4.0 / 3.0 * math.pi * self.radius**3

    @property
    def mass(self) -> np.ndarray:
        """Mass of each particle [kg]."""
        return self.volume * self.density

    def mass_fractions(self) -> dict[str, float]:
        """Achieved mass fraction per material."""
        m = self.mass
        return {
            name: float(m[self.material == i].sum() / m.sum())
            for i, name in enumerate(self.material_names)
        }


def make_particles(study: Study, psd_name: str) -> ParticleList:
    """The particle list of ``psd_name`` with materials split as ``study.mixture``."""
    psd = study.psds[psd_name]
    counts = class_counts(psd)
    names = tuple(study.mixture)
    rho = np.array([study.materials[n].density for n in names])
    frac = np.array([study.mixture[n] for n in names])
    order = np.argsort(-np.asarray(psd.diameters), kind="stable")
    radius, material = [], []
    for c in order:
        n = int(counts[c])
        if n == 0:
            continue
        # equal volumes within a class: number ∝ mass fraction / density
        split = largest_remainder(frac / rho, n)
        for m, k in enumerate(split):
            radius.extend([psd.diameters[c] / 2.0] * int(k))
            material.extend([m] * int(k))
    mat = np.array(material, dtype=int)
    return ParticleList(
        psd=psd_name,
        radius=np.array(radius, dtype=float),
        material=mat,
        material_names=names,
        density=rho[mat],
    )


# ---------------------------------------------------------------- Rayleigh time


def reference_particles(study: Study, psd_name: str) -> tuple[np.ndarray, list[str]]:
    """Class radii of a PSD and the mixture's material names (for Rayleigh bounds)."""
    psd = study.psds[psd_name]
    return np.asarray(psd.diameters, dtype=float) / 2.0, list(study.mixture)


def rayleigh_time_study(study: Study, psd_name: str) -> float:
    """The Rayleigh time as the 2018 study reports it (Table 2's percentages).

    Eq. (1) with the smallest particle radius of the PSD and the mixture's main
    material (largest mass fraction, Material 1): 2.13e-5 s for MP and 1.22e-5 s
    for UD/ND. Material 2 (lighter) gives a smaller time; see
    :func:`comparison.laws.rayleigh_time_strict`.
    """
    radii, _ = reference_particles(study, psd_name)
    main = max(study.mixture, key=lambda n: (study.mixture[n], n))
    m = study.materials[main]
    return rayleigh_time(float(np.min(radii)), m.density, m.shear_modulus, m.poisson)
