"""What a deck places: the atoms of a ``read_data`` file in their box.

:func:`data_file` writes exact positions, velocities and angular velocities (granular
``Atoms`` lines ``id type diameter density x y z``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comparison.liggghts.deck.text import fmt, fmt_seq

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class Atom:
    """One granular atom of a ``read_data`` file (SI units)."""

    id: int
    type: int
    radius: float
    density: float
    position: Vector
    velocity: Vector = (0.0, 0.0, 0.0)
    omega: Vector = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Box:
    """An axis-aligned simulation box ``[lo, hi]`` per axis [m]."""

    lo: Vector
    hi: Vector

    def __post_init__(self) -> None:
        for a, (lo, hi) in enumerate(zip(self.lo, self.hi, strict=True)):
            if not hi > lo:
                raise ValueError(f"box axis {a}: hi ({hi!r}) must exceed lo ({lo!r})")

    @classmethod
    def around(cls, points: np.ndarray, margin: float) -> Box:
        """The bounding box of ``points`` (shape (n, 3)) grown by ``margin`` on each side."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        lo = pts.min(axis=0) - margin
        hi = pts.max(axis=0) + margin
        return cls(tuple(map(float, lo)), tuple(map(float, hi)))  # type: ignore[arg-type]


def data_file(atoms: Sequence[Atom], ntypes: int, box: Box, title: str) -> str:
    """A ``read_data`` file for ``atom_style granular`` with Atoms and Velocities.

    Atoms lines are ``id type diameter density x y z`` (LIGGGHTS reads the
    diameter and halves it, which is exact in binary); Velocities lines are
    ``id vx vy vz wx wy wz`` (angular velocity, not angular momentum).
    """
    if not atoms:
        raise ValueError("a data file needs at least one atom")
    for a in atoms:
        if not 1 <= a.type <= ntypes:
            raise ValueError(f"atom {a.id}: type {a.type} outside 1..{ntypes}")
    axes = ("x", "y", "z")
    lines = [
        f"LIGGGHTS data file: {title}",
        "",
        f"{len(atoms)} atoms",
        f"{ntypes} atom types",
        "",
        *(f"{fmt(box.lo[i])} {fmt(box.hi[i])} {ax}lo {ax}hi" for i, ax in enumerate(axes)),
        "",
        "Atoms",
        "",
        *(
            f"{a.id} {a.type} {fmt(2.0 * a.radius)} {fmt(a.density)} {fmt_seq(a.position)}"
            for a in atoms
        ),
        "",
        "Velocities",
        "",
        *(f"{a.id} {fmt_seq(a.velocity)} {fmt_seq(a.omega)}" for a in atoms),
    ]
    return "\n".join(lines) + "\n"
