"""File formats shared by both backends (standard library only).

Imported by the harness and by the scripts that run inside ``yade``, so that
the column lists, run modes and exit codes exist once. Units are SI.
"""

from __future__ import annotations

from typing import Literal, get_args

#: particles.txt (:data:`comparison.layout.PARTICLE_FILE`): one particle a line;
#: blank lines and ``#`` comments are skipped.
PARTICLE_COLUMNS = ("id", "radius", "density", "material", "x", "y", "z")
#: raw/timeseries.csv: one row per save interval. ``kinetic_energy`` is the total,
#: translational (sum of m v^2 / 2) plus rotational (sum of I w^2 / 2), of the particles;
#: ``n_contacts`` the particle–particle pairs in contact (overlap > 0 in YADE, >= 0 in
#: LIGGGHTS's ``compute contact/atom``), ``bed_top`` the highest sphere top (max z + r).
TIMESERIES_COLUMNS = ["time", "punch_z", "punch_force", "lower_punch_force",
                      "kinetic_energy", "kinetic_energy_translational",
                      "kinetic_energy_rotational", "n_particles", "n_contacts", "bed_top"]
#: raw/timeseries.csv of a job with the diametral test (``process.strength``) only:
#: ``platen_gap`` (platen_b's x minus platen_a's) [m], ``platen_force`` (the mean of the
#: two platens' x forces, positive squeezing) [N] and each platen's
#: (``platen_force_a``, ``platen_force_b``), ``lower_punch_shear`` (the horizontal force
#: on the lower punch, |(fx, fy)|: what its friction holds) [N].
STRENGTH_COLUMNS = ["platen_gap", "platen_force", "platen_force_a", "platen_force_b",
                    "lower_punch_shear"]
#: Columns raw output written before they existed lacks (readers treat them as optional).
TIMESERIES_OPTIONAL = ("kinetic_energy_translational", "kinetic_energy_rotational",
                       "n_contacts", "bed_top")
#: raw/snapshot_<name>.csv: particle state at the named instants.
SNAPSHOT_COLUMNS = ["id", "radius", "x", "y", "z", "vx", "vy", "vz"]
#: Instants at which backends write snapshots.
SNAPSHOTS = ("compaction_start", "max_compaction", "removal_t1", "removal_t2", "final")
#: raw/settled.csv: the settled bed a ``from_settled`` run starts from.
SETTLED_COLUMNS = ["id", "radius", "density", "material", "x", "y", "z", "vx", "vy", "vz",
                   "wx", "wy", "wz"]
#: Run modes: the whole process; settling only; the process from a settled bed.
Mode = Literal["full", "settle", "from_settled"]
MODES: tuple[str, ...] = get_args(Mode)
#: Exit codes of the YADE scripts (0 ok, 1 any other error): bad input; non-finite state.
EXIT_INPUT, EXIT_NAN = 2, 3


def particle_lines(text: str) -> list[tuple[int, list[str]]]:
    """``(line number, fields)`` of every particle line of a particles.txt text."""
    return [
        (lineno, line.split())
        for lineno, line in enumerate(text.splitlines(), 1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
