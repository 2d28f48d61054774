"""Deck primitives shared by the LIGGGHTS 3.8.0 decks (compaction, contact) and jinja2.

A deck is rendered in memory as ``{filename: contents}`` (the deck itself, its
``read_data`` file, its STL meshes) and written by :func:`write_files`. Every
number is formatted here, in Python, with :func:`fmt` (``repr`` of the float:
the shortest text that reads back as the same double), so a deck carries the
exact values of the setup. Templates (``comparison/templates/*.j2``) hold no
logic beyond loops over lists of lines prepared here; they are rendered with
:class:`jinja2.StrictUndefined`, so a missing value is an error, never an empty
string.

What lives here, used by the contact deck and the die-compaction deck:

* :func:`granular_model` — the ``pair_style gran`` / ``fix wall/gran`` model
  arguments of a law, from :func:`comparison.laws.liggghts_cohesion` (the one
  mapping of a law onto LIGGGHTS);
* :func:`material_lines` — the ``fix property/global`` lines (Young's modulus,
  Poisson's ratio, restitution, friction, cohesion energy density) over all
  atom types, wall types included;
* :func:`hardness_lines` — ``soft_particles yes`` / ``hard_particles yes`` when a
  Young's modulus lies outside LIGGGHTS's SI sanity range [5e6, 1e9] Pa;
* :func:`data_file` — a ``read_data`` file with exact positions, velocities and
  angular velocities (granular ``Atoms`` lines ``id type diameter density x y z``);
* :func:`square_mesh_stl` — a flat square wall as a two-triangle ASCII STL;
* :func:`render_template` and :func:`write_files`.

What a run leaves (logs, thermo output, dumps) is read by :mod:`comparison.liggghts.io`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import jinja2
import numpy as np
import trimesh

from comparison import laws
from comparison.inputs.geometry import stl_text
from comparison.io import write_text_atomic

TEMPLATES_DIR = Path(__file__).resolve().parent.parent / "templates"

#: LIGGGHTS 3.8.0's sanity range for Young's modulus in SI units
#: (``global_properties.cpp``); outside it the deck needs ``soft_particles yes`` or
#: ``hard_particles yes``.
YOUNG_SOFT_LIMIT = 5e6
YOUNG_HARD_LIMIT = 1e9

Vector = tuple[float, float, float]
PairValue = float | Sequence[Sequence[float]]


# ------------------------------------------------------------------ formatting


def fmt(value: float | int) -> str:
    """Exact text of a number for a deck: ``repr`` of a float, ``str`` of an int.

    ``repr`` is the shortest decimal string that reads back (C ``atof``, as LIGGGHTS
    parses its input) as the same double, e.g. ``0.01``, ``1e-07``, ``48000000000.0``.
    Non-finite values and booleans are refused.
    """
    if isinstance(value, bool):
        raise TypeError(f"refusing to format a bool ({value!r}) as a number")
    if isinstance(value, int | np.integer):
        return str(int(value))
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"refusing to write a non-finite number ({x!r}) into a deck")
    return repr(x + 0.0)  # + 0.0 turns -0.0 into 0.0


def fmt_seq(values: Sequence[float | int]) -> str:
    """Space-separated :func:`fmt` of every value."""
    return " ".join(fmt(v) for v in values)


# ------------------------------------------------------------------ templates


def environment() -> jinja2.Environment:
    """The jinja2 environment for ``comparison/templates``: strict, no autoescape."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES_DIR)),
        undefined=jinja2.StrictUndefined,
        autoescape=False,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def render_template(name: str, **context: object) -> str:
    """Render template ``name`` with ``context``; undefined names raise."""
    return environment().get_template(name).render(**context)


def write_files(files: Mapping[str, str], directory: str | Path) -> list[Path]:
    """Write a rendered set ``{filename: contents}`` into ``directory`` (atomically).

    Returns the written paths in the mapping's order. File names must be plain
    names (no directories), so a rendered set cannot write outside ``directory``.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in files.items():
        if Path(name).name != name or name in ("", ".", ".."):
            raise ValueError(f"rendered file name must be a plain file name (got {name!r})")
        path = directory / name
        write_text_atomic(path, text)
        paths.append(path)
    return paths


# ------------------------------------------------------------------ contact model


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


# ------------------------------------------------------------------ data file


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


# ------------------------------------------------------------------ meshes


def plane_basis(normal: Vector) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normal ``n`` and two unit in-plane vectors ``u``, ``w`` with u x w = n."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(helper, n)
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    return n, u, w


def square_mesh_vertices(
    centre: Vector, normal: Vector, half_size: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (4, 3) and faces (2, 3) of a square of side 2·half_size.

    The square lies in the plane through ``centre`` with unit normal ``normal``;
    both triangles are wound counter-clockwise seen from the side ``normal``
    points to, and they share the diagonal from corner ``-u-w`` to ``+u+w``
    (see :func:`plane_basis`).
    """
    if not half_size > 0:
        raise ValueError(f"half_size must be > 0 (got {half_size!r})")
    _, u, w = plane_basis(normal)
    c = np.asarray(centre, dtype=float)
    h = float(half_size)
    vertices = np.array(
        [c - h * u - h * w, c + h * u - h * w, c + h * u + h * w, c - h * u + h * w]
    )
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return vertices, faces


def square_mesh_stl(centre: Vector, normal: Vector, half_size: float, name: str = "wall") -> str:
    """ASCII STL text of :func:`square_mesh_vertices` (via
    :func:`comparison.inputs.geometry.stl_text`)."""
    vertices, faces = square_mesh_vertices(centre, normal, half_size)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)
    return stl_text(mesh, name)
