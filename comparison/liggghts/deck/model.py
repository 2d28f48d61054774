"""The contact model of a law in a LIGGGHTS deck, and the material properties it reads.

:func:`granular_model` maps a law and its friction cap onto the ``pair_style gran`` /
``fix wall/gran`` model arguments (from :func:`comparison.laws.liggghts_cohesion`, the
one mapping of a law onto LIGGGHTS); :func:`material_lines` writes the ``fix
property/global`` lines (Young's modulus, Poisson's ratio, restitution, friction,
cohesion energy density) over all atom types, wall types included;
:func:`hardness_lines` adds ``soft_particles yes`` / ``hard_particles yes`` when a
Young's modulus lies outside LIGGGHTS's SI sanity range [5e6, 1e9] Pa.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from comparison import laws
from comparison.liggghts.deck.text import fmt_seq

#: LIGGGHTS 3.8.0's sanity range for Young's modulus in SI units
#: (``global_properties.cpp``); outside it the deck needs ``soft_particles yes`` or
#: ``hard_particles yes``.
YOUNG_SOFT_LIMIT = 5e6
YOUNG_HARD_LIMIT = 1e9

PairValue = float | Sequence[Sequence[float]]


@dataclass(frozen=True)
class GranularModel:
    """The LIGGGHTS contact model of one law: Hertz, tangential history, cohesion.

    Build it with :func:`granular_model`. ``mapping`` is the result of
    :func:`comparison.laws.liggghts_cohesion`; ``cap`` the resolved friction cap.
    """

    law: str
    cap: str
    mapping: laws.LiggghtsCohesion
    #: Clip the Hertz + damping normal force at >= 0 (``limitForce on``; YADE's Mindlin
    #: always clips). LIGGGHTS's default is off.
    clip: bool = False

    @property
    def cohesion(self) -> str | None:
        """``"sjkr"``, ``"sjkr2"`` or None (no cohesion keyword)."""
        return self.mapping.model

    @property
    def tangential_reduce(self) -> bool:
        """Whether ``tangential_reduce on`` is written (cap includes cohesion)."""
        return self.mapping.tangential_reduce

    @property
    def energy_density(self) -> float:
        """The value written for ``cohesionEnergyDensity`` [J/m³]."""
        return self.mapping.energy_density

    def model_args(self, *, cohesion: bool = True) -> str:
        """``model hertz tangential history [cohesion X]``: the model selection.

        With ``cohesion=False`` the cohesion keyword is left out (a wall without
        cohesion).
        """
        args = ["model hertz", "tangential history"]
        if cohesion and self.cohesion is not None:
            args.append(f"cohesion {self.cohesion}")
        return " ".join(args)

    def settings_args(self, *, cohesion: bool = True) -> str:
        """The model settings: ``tangential_reduce on``, ``limitForce on``, or nothing.

        ``tangential_reduce`` is a setting of the cohesion model, so it exists
        only with one; ``limitForce`` one of the Hertz model. LIGGGHTS's defaults
        are ``off``.
        """
        out = []
        if cohesion and self.cohesion is not None and self.tangential_reduce:
            out.append("tangential_reduce on")
        if self.clip:
            out.append("limitForce on")
        return " ".join(out)

    def pair_style(self) -> str:
        """The ``pair_style gran ...`` line (model selection, then settings)."""
        return " ".join(
            filter(None, ["pair_style      gran", self.model_args(), self.settings_args()])
        )

    def wall_gran(
        self, fix_id: str, meshes: Sequence[str], *, cohesion: bool = False, group: str = "all"
    ) -> str:
        """A ``fix wall/gran`` line for mesh fixes ``meshes``; no cohesion unless asked.

        LIGGGHTS 3.8.0 parses the model selection first, then its own keywords
        (``mesh n_meshes N meshes ...``), then hands the rest to the model as
        settings: ``tangential_reduce on`` must come after the meshes.
        """
        if not meshes:
            raise ValueError("fix wall/gran needs at least one mesh")
        parts = [
            f"fix             {fix_id} {group} wall/gran",
            self.model_args(cohesion=cohesion),
            f"mesh n_meshes {len(meshes)} meshes {' '.join(meshes)}",
            self.settings_args(cohesion=cohesion),
        ]
        return " ".join(filter(None, parts))

    def meta(self, *, wall_cohesion: bool | None = None) -> dict[str, object]:
        """The mapping actually used, for ``meta.json``."""
        out: dict[str, object] = {
            "model": "hertz",
            "tangential": "history",
            "cohesion": self.cohesion,
            "tangential_reduce": self.tangential_reduce,
            "cohesion_energy_density": self.energy_density,
            "pair_style": self.pair_style().split(None, 1)[1],
            "limit_force": self.clip,
        }
        if wall_cohesion is not None:
            out["wall_cohesion"] = bool(wall_cohesion and self.cohesion is not None)
        return out


def granular_model(law: str, cap: str | None, k: float, *, clip: bool = False) -> GranularModel:
    """The contact model of ``law`` with friction cap ``cap`` (None: the law's default).

    ``clip`` clips the Hertz + damping normal force at >= 0 (``limitForce on``).

    ``k`` is the scenario's cohesion energy density; the value written into the
    deck is :attr:`GranularModel.energy_density` (half of ``k`` for
    ``sjkr2_paper``, see :func:`comparison.laws.liggghts_cohesion`).
    """
    resolved = laws.resolve_cap(law, cap)
    return GranularModel(law, resolved, laws.liggghts_cohesion(law, resolved, k), clip)


# ------------------------------------------------------------------ materials


def pair_matrix(value: PairValue, ntypes: int, name: str) -> list[list[float]]:
    """An ``ntypes`` x ``ntypes`` symmetric matrix from a scalar or a nested sequence."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return [[float(value)] * ntypes for _ in range(ntypes)]
    rows = [[float(v) for v in row] for row in value]  # type: ignore[union-attr]
    if len(rows) != ntypes or any(len(r) != ntypes for r in rows):
        raise ValueError(f"{name} must be a scalar or a {ntypes}x{ntypes} matrix")
    for i in range(ntypes):
        for j in range(i):
            if rows[i][j] != rows[j][i]:
                raise ValueError(f"{name} must be symmetric ([{i}][{j}] != [{j}][{i}])")
    return rows


def material_lines(
    young: Sequence[float],
    poisson: Sequence[float],
    *,
    restitution: PairValue,
    friction: PairValue,
    cohesion_energy_density: PairValue | None = None,
) -> list[str]:
    """``fix property/global`` lines for atom types 1..N (wall types included).

    ``young`` and ``poisson`` are per atom type; ``restitution``, ``friction`` and
    ``cohesion_energy_density`` are per type pair (a scalar for every pair or an
    N x N symmetric matrix, written row by row). ``cohesion_energy_density`` None
    leaves the property out (a deck without a cohesion model).
    """
    n = len(young)
    if n == 0 or len(poisson) != n:
        raise ValueError("young and poisson must list one value per atom type")
    lines = [
        f"fix             m_young all property/global youngsModulus peratomtype {fmt_seq(young)}",
        f"fix             m_poisson all property/global poissonsRatio peratomtype "
        f"{fmt_seq(poisson)}",
    ]
    pairs: list[tuple[str, str, PairValue]] = [
        ("m_restitution", "coefficientRestitution", restitution),
        ("m_friction", "coefficientFriction", friction),
    ]
    if cohesion_energy_density is not None:
        pairs.append(("m_cohesion", "cohesionEnergyDensity", cohesion_energy_density))
    for fix_id, prop, value in pairs:
        flat = [v for row in pair_matrix(value, n, prop) for v in row]
        lines.append(
            f"fix             {fix_id} all property/global {prop} peratomtypepair {n} "
            f"{fmt_seq(flat)}"
        )
    return lines


def hardness_lines(young: Sequence[float]) -> list[str]:
    """``soft_particles yes`` / ``hard_particles yes`` as the Young's moduli need."""
    lines = []
    if any(y < YOUNG_SOFT_LIMIT for y in young):
        lines.append("soft_particles  yes")
    if any(y > YOUNG_HARD_LIMIT for y in young):
        lines.append("hard_particles  yes")
    return lines
