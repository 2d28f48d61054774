"""What a YADE compaction run reads and writes: the particle files and its raw output.

* inputs: :func:`read_particles` (``particles.txt``, velocities zero) and
  :func:`read_settled` (a settled state, :data:`comparison.formats.SETTLED_COLUMNS`),
  both as particle dicts ``id radius density material pos vel angvel``;
* output: :func:`write_csv` (exact floats, ``repr``), written atomically as the JSON
  files are (:mod:`comparison.io`); :data:`RUN_FILE` is the run's own account.

Standard library only (no pandas inside YADE); the harness reads the output with
:mod:`comparison.measure.results`. Bad input raises
:class:`comparison.yade.exits.InputProblem`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from comparison.formats import PARTICLE_COLUMNS, SETTLED_COLUMNS, particle_lines
from comparison.io import write_text_atomic
from comparison.yade.exits import InputProblem

Particle = dict[str, Any]


def read_particles(path: Path) -> list[Particle]:
    """particles.txt: id radius density material x y z (velocities zero)."""
    rows = []
    for _, f in particle_lines(Path(path).read_text()):
        if len(f) != len(PARTICLE_COLUMNS):
            raise InputProblem(
                f"{path}: expected {len(PARTICLE_COLUMNS)} columns, got {len(f)}: "
                f"{' '.join(f)!r}"
            )
        rows.append(
            {
                "id": int(f[0]),
                "radius": float(f[1]),
                "density": float(f[2]),
                "material": f[3],
                "pos": [float(v) for v in f[4:7]],
                "vel": [0.0, 0.0, 0.0],
                "angvel": [0.0, 0.0, 0.0],
            }
        )
    return rows


def read_settled(path: Path) -> list[Particle]:
    """A settled state (SETTLED_COLUMNS, CSV with a header)."""
    path = Path(path)
    if not path.is_file():
        raise InputProblem(f"initial state {path} does not exist (run mode settle first)")
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    head = lines[0].split(",")
    missing = [c for c in SETTLED_COLUMNS if c not in head]
    if missing:
        raise InputProblem(f"{path}: missing columns {missing}")
    col = {c: head.index(c) for c in SETTLED_COLUMNS}
    rows = []
    for ln in lines[1:]:
        f = ln.split(",")
        rows.append(
            {
                "id": int(float(f[col["id"]])),
                "radius": float(f[col["radius"]]),
                "density": float(f[col["density"]]),
                "material": f[col["material"]],
                "pos": [float(f[col[c]]) for c in ("x", "y", "z")],
                "vel": [float(f[col[c]]) for c in ("vx", "vy", "vz")],
                "angvel": [float(f[col[c]]) for c in ("wx", "wy", "wz")],
            }
        )
    return rows


def csv_text(header: list[str], rows: list[list[Any]]) -> str:
    """CSV text with a header line; strings as they are, numbers exact (``repr``)."""
    lines = [",".join(header)]
    lines += [",".join(v if isinstance(v, str) else repr(v) for v in r) for r in rows]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    """:func:`csv_text` written atomically (the directory is created)."""
    write_text_atomic(path, csv_text(header, rows))
