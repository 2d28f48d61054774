"""ASCII STL files of the die meshes, deterministic to the byte, written atomically.

Readers (checked against the simulators on this machine, see ``tests/test_geometry.py``)
----------------------------------------------------------------------------------------
* YADE 2023.02a's ``STLImporter`` parses coordinates (ASCII or binary) into 32-bit
  floats, so imported vertices carry a relative error of ~6e-8 (< 1e-9 m for a 30 mm
  die); its facet normals follow the vertex winding of the file.
* LIGGGHTS 3.8.0 parses ASCII STL coordinates as doubles (``atof``) and ignores the facet
  normals. The Debian build also reads binary STL (float32), so ASCII is written for
  precision, not by necessity. ``fix mesh/surface`` warns about elements with an angle
  below 0.5 degrees and stops with an error below its ``curvature`` (default 0.256235
  degrees, i.e. ``acos(1 - 1e-5)``); :func:`min_angle_degrees` tells where a mesh stands.
  The study's tolerances (>= 0.001 mm for a 22 mm x 30 mm die) stay above both limits
  with ``axial_divisions=1``; finer ones need more axial divisions (die wall) or a lower
  ``curvature`` (punch fans beyond ~1400 sides).

All lengths are in metres (SI), also inside the STL files.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from comparison.inputs.geometry.die import DieGeometry
from comparison.inputs.geometry.meshes import COORD_DECIMALS, die_meshes, rounded
from comparison.io import write_bytes_atomic

#: Decimals kept for the unit facet normals written into the STL file.
_NORMAL_DECIMALS = 12
#: Significant digits of every number in the STL file (round-trips the rounded values).
_STL_FLOAT = "{:.15g}"


def _fmt(value: float) -> str:
    return _STL_FLOAT.format(value)


def stl_text(mesh: trimesh.Trimesh, name: str | None = None) -> str:
    """The ASCII STL text of ``mesh`` (deterministic formatting).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh; faces are written in order, each with its unit normal.
    name : str, optional
        Solid name; by default ``mesh.metadata["name"]`` or ``"mesh"``.

    Returns
    -------
    str
        ``solid NAME`` ... ``endsolid NAME`` with one ``facet normal`` block per face and
        every number formatted with 15 significant digits.
    """
    if name is None:
        name = str(mesh.metadata.get("name") or "mesh")
    name = "_".join(name.split()) or "mesh"
    vertices = rounded(mesh.vertices, COORD_DECIMALS)
    normals = rounded(mesh.face_normals, _NORMAL_DECIMALS)
    lines = [f"solid {name}"]
    for face, normal in zip(np.asarray(mesh.faces), normals, strict=True):
        lines.append("  facet normal " + " ".join(_fmt(c) for c in normal))
        lines.append("    outer loop")
        for v in face:
            lines.append("      vertex " + " ".join(_fmt(c) for c in vertices[v]))
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append(f"endsolid {name}")
    return "\n".join(lines) + "\n"


def write_stl(mesh: trimesh.Trimesh, path: str | os.PathLike[str]) -> None:
    """Write ``mesh`` as an ASCII STL file, atomically and byte-for-byte deterministic.

    LIGGGHTS 3.8.0 and YADE 2023.02a both read ASCII STL; lengths are written as they
    are in the mesh (metres). Written as every output is
    (:func:`comparison.io.write_bytes_atomic`): readers never see a partial file.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh to write; the solid name is ``mesh.metadata["name"]`` or the file stem.
    path : str or os.PathLike
        Destination file.
    """
    path = Path(path)
    name = str(mesh.metadata.get("name") or path.stem)
    write_bytes_atomic(path, stl_text(mesh, name).encode("ascii"))


def write_die_stls(geom: DieGeometry, directory: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``matrix.stl``, ``lower_punch.stl`` and ``upper_punch.stl`` into ``directory``.

    Parameters
    ----------
    geom : DieGeometry
        The geometry (metres).
    directory : str or os.PathLike
        Output directory, created if missing.

    Returns
    -------
    dict[str, pathlib.Path]
        Path of each written file, keyed like :func:`die_meshes`.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for name, mesh in die_meshes(geom).items():
        paths[name] = directory / f"{name}.stl"
        write_stl(mesh, paths[name])
    return paths

