"""What a LIGGGHTS run reads and leaves: stateless readers and parsers.

* inputs: :func:`atoms_from_particles` (``particles.txt``), :func:`atoms_from_settled`
  (a settled state, :data:`comparison.formats.SETTLED_COLUMNS`), :func:`initial_atoms`;
* the log: :func:`log_error`, :func:`check_run` (a failed run raises),
  :func:`settled_step_of_log` (where the deck's settling loop ended), :func:`loop_times`
  (each ``run``'s wall time and steps);
* the output: :func:`parse_thermo` (thermo file -> one frame per ``run``),
  :func:`parse_dump` (``dump custom`` / ``write_dump`` files, also the contact deck's),
  and the raw CSVs of :mod:`comparison.measure.results`: :func:`timeseries_frame`,
  :func:`snapshot_frame`, :func:`settled_frame`, :func:`csv_text`.

The names of the files and thermo columns the compaction deck writes are defined
here, where they are read back.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison.backends import RunOptions
from comparison.config.errors import InputError, ReadError, SimulationFailed
from comparison.formats import PARTICLE_COLUMNS, SETTLED_COLUMNS, STRENGTH_COLUMNS, particle_lines
from comparison.layout import PARTICLE_FILE
from comparison.liggghts.deck import Atom
from comparison.liggghts.plan import Plan
from comparison.measure import results

LOG = "liggghts.log"
THERMO_FILE = "liggghts_thermo.txt"
#: thermo keyword -> column name of the parsed thermo frame.
THERMO_COLUMNS: dict[str, str] = {
    "step": "step",
    "atoms": "atoms",
    "f_upper_punch[3]": "upper_punch_fz",
    "f_lower_punch[3]": "lower_punch_fz",
    "f_upper_punch[9]": "upper_punch_z",
    "c_ke": "ke_translational",
    "c_erot": "ke_rotational",
    "f_dt_check[1]": "rayleigh_fraction",
    "f_dt_check[3]": "skin_fraction",
    "c_ncontacts": "contacts_twice",  # contact/atom counts a pair on both of its particles
    "c_top": "bed_top",
}
#: The header LIGGGHTS prints for the keywords it renames.
_THERMO_HEADERS = {"Step": "step", "Atoms": "atoms"}
#: Columns LIGGGHTS writes into a snapshot / the settled state (``write_dump ... custom``).
SNAPSHOT_DUMP_COLUMNS = ("id", "radius", "x", "y", "z", "vx", "vy", "vz")
SETTLED_DUMP_COLUMNS = (
    "id", "type", "radius", "density", "x", "y", "z", "vx", "vy", "vz",
    "omegax", "omegay", "omegaz",
)  # fmt: skip


def snapshot_dump(name: str) -> str:
    """File name of the LIGGGHTS dump of snapshot ``name``."""
    return f"liggghts_snapshot_{name}.dump"


SETTLED_DUMP = "liggghts_settled.dump"
#: The deck's marker line when settling ends (parsed by :func:`settled_step_of_log`).
SETTLED_MARKER = "cohesion-study settled:"


# ------------------------------------------------------------------ inputs


def atoms_from_particles(path: Path, setup: dict[str, Any]) -> list[Atom]:
    """The prepared particles (``particles.txt``: id radius density material x y z)."""
    types = _material_types(setup)
    atoms = []
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise InputError(f"cannot read the particle file: {err}", file=str(path)) from None
    for lineno, f in particle_lines(text):
        if len(f) != len(PARTICLE_COLUMNS) or f[3] not in types:
            raise InputError(
                f"expected `{' '.join(PARTICLE_COLUMNS)}` with a mixture "
                f"material ({', '.join(types)})",
                file=str(path),
                line=lineno,
            )
        atoms.append(
            Atom(
                int(f[0]),
                types[f[3]],
                float(f[1]),
                float(f[2]),
                (float(f[4]), float(f[5]), float(f[6])),
            )
        )
    if not atoms:
        raise InputError("no particles", file=str(path))
    return atoms


def atoms_from_settled(path: Path, setup: dict[str, Any]) -> list[Atom]:
    """A settled state (:data:`SETTLED_COLUMNS`) as atoms with velocities and spins.

    The state is another run's output, so a broken one raises :class:`ReadError`
    (``run_job`` records it as a failed job).
    """
    types = _material_types(setup)
    try:
        df = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise ReadError(f"{path}: cannot read the settled state: {err}") from None
    missing = [c for c in SETTLED_COLUMNS if c not in df.columns]
    if missing:
        raise ReadError(
            f"{path}: settled state lacks columns {missing} (expected {' '.join(SETTLED_COLUMNS)})"
        )
    unknown = sorted(set(df["material"]) - set(types))
    if unknown:
        raise ReadError(f"{path}: unknown materials {unknown}; the mixture has {list(types)}")
    values = df[["radius", "density", *SETTLED_COLUMNS[4:]]].to_numpy(float)
    if not np.isfinite(values).all():
        raise ReadError(f"{path}: settled state holds non-finite values")
    return [
        Atom(
            int(r.id),
            types[r.material],
            float(r.radius),
            float(r.density),
            (float(r.x), float(r.y), float(r.z)),
            (float(r.vx), float(r.vy), float(r.vz)),
            (float(r.wx), float(r.wy), float(r.wz)),
        )
        for r in df.itertuples(index=False)
    ]


def initial_atoms(jobdir: Path, setup: dict[str, Any], options: RunOptions) -> list[Atom]:
    """The atoms a run starts from: particles.txt, or the settled state for from_settled."""
    if options.mode == "from_settled":
        if options.initial_state is None:
            raise InputError("mode from_settled needs options.initial_state (a settled.csv)")
        return atoms_from_settled(Path(options.initial_state), setup)
    return atoms_from_particles(Path(jobdir) / PARTICLE_FILE, setup)


def _material_types(setup: dict[str, Any]) -> dict[str, int]:
    return {name: i + 1 for i, name in enumerate(setup["spec"]["mixture"])}


# ------------------------------------------------------------------ the log


_ERROR_LINE = re.compile(r"^(ERROR.*)$", re.MULTILINE)


#: LIGGGHTS's summary line of each ``run``: its wall time and steps.
LOOP_TIME = re.compile(r"^Loop time of (\S+) on \d+ procs for (\d+) steps", re.M)


def loop_times(text: str) -> list[tuple[float, int]]:
    """(wall seconds, steps) of every ``run`` in a LIGGGHTS log, in order."""
    return [(float(m.group(1)), int(m.group(2))) for m in LOOP_TIME.finditer(text)]


def log_error(log: Path) -> str | None:
    """The first ``ERROR ...`` line of a LIGGGHTS log, or None."""
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return None
    m = _ERROR_LINE.search(text)
    return m.group(1).strip() if m else None


def check_run(returncode: int, log: Path) -> None:
    """Raise :class:`~comparison.config.errors.SimulationFailed` for a failed LIGGGHTS run.

    The log's ``ERROR`` line is the reason when there is one (LIGGGHTS can exit
    0 after an error), else a non-zero exit code.
    """
    error = log_error(log)
    if error:
        raise SimulationFailed(f"LIGGGHTS reported: {error}", log=str(log))
    if returncode != 0:
        raise SimulationFailed(f"LIGGGHTS exited with code {returncode}", log=str(log))


def marker_step(log: Path, marker: str, loop: str) -> int:
    """The step of the last ``<marker> step N`` line a deck's ``loop`` printed to its log;
    ReadError naming the log when there is none (the loop did not end)."""
    text = Path(log).read_text(errors="replace") if Path(log).exists() else ""
    found = re.findall(rf"^{re.escape(marker)} step (\d+) ", text, re.M)
    if not found:
        raise ReadError(f"{log}: no line {marker!r} (the {loop} loop did not end)")
    return int(found[-1])


def settled_step_of_log(log: Path) -> int:
    """The step at which the deck's settling loop ended (its marker line in the log)."""
    return marker_step(log, SETTLED_MARKER, "settling")


# ------------------------------------------------------------------ output


def parse_dump(path: str | Path) -> pd.DataFrame:
    """Read a LAMMPS/LIGGGHTS text ``dump custom`` file into one long frame.

    Returns one row per atom and snapshot with a ``step`` column followed by the
    dump's own columns (as named in its ``ITEM: ATOMS`` line); ``id``, ``type``
    and ``step`` are integers, the rest floats (``nan``/``inf`` as written).
    Raises :class:`ReadError` if the file is missing, empty or malformed.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise ReadError(f"{path}: cannot read dump file: {err}") from None
    columns: list[str] | None = None
    rows: list[list[str]] = []
    steps: list[int] = []
    i = 0
    try:
        while i < len(lines):
            line = lines[i]
            if line.startswith("ITEM: TIMESTEP"):
                step = int(lines[i + 1])
                i += 2
            elif line.startswith("ITEM: NUMBER OF ATOMS"):
                natoms = int(lines[i + 1])
                i += 2
            elif line.startswith("ITEM: BOX BOUNDS"):
                i += 4
            elif line.startswith("ITEM: ATOMS"):
                cols = line.split()[2:]
                if columns is None:
                    columns = cols
                elif cols != columns:
                    raise ReadError(f"{path}:{i + 1}: columns change between snapshots")
                block = lines[i + 1 : i + 1 + natoms]
                if len(block) != natoms:
                    raise ReadError(f"{path}: snapshot at step {step} is truncated")
                for j, row in enumerate(block):
                    fields = row.split()
                    if len(fields) != len(columns):
                        raise ReadError(
                            f"{path}:{i + 2 + j}: expected {len(columns)} "
                            f"values, found {len(fields)}"
                        )
                    rows.append(fields)
                    steps.append(step)
                i += 1 + natoms
            elif not line.strip():
                i += 1
            else:
                raise ReadError(f"{path}:{i + 1}: unexpected line {line[:60]!r}")
    except (IndexError, ValueError, UnboundLocalError, NameError):
        raise ReadError(f"{path}:{i + 1}: malformed dump header") from None
    if columns is None:
        raise ReadError(f"{path}: no snapshot in dump file")
    frame = pd.DataFrame(rows, columns=columns)
    for c in columns:
        frame[c] = frame[c].astype(int if c in ("id", "type") else float)
    frame.insert(0, "step", np.asarray(steps, dtype=np.int64))
    return frame


def parse_thermo(path: str | Path, columns: Sequence[str] | None = None) -> list[pd.DataFrame]:
    """Thermo output (a ``thermo_log`` file or a screen log) -> one frame per run.

    A block starts at a header line whose first word is ``Step`` and holds the
    following lines with one number per header column; any other line ends it.
    LIGGGHTS truncates the names it prints for ``f_``/``c_`` keywords (two
    ``f_upper_punch[...]`` columns both print as ``upper_pu``), so ``columns``
    names the columns by position (default: :data:`THERMO_COLUMNS`' values when
    the count matches, else the printed names). ``step`` and ``atoms`` are
    integers, the rest floats (``nan``/``inf`` as written). Raises
    :class:`ReadError` if the file is missing or holds no block.
    """
    path = Path(path)
    names = list(THERMO_COLUMNS.values()) if columns is None else list(columns)
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as err:
        raise ReadError(f"{path}: cannot read thermo output: {err}") from None
    blocks: list[pd.DataFrame] = []
    header: list[str] | None = None
    rows: list[list[float]] = []

    def close() -> None:
        if header is not None:
            frame = pd.DataFrame(rows, columns=header, dtype=float)
            for c in ("step", "atoms"):
                if c in frame and np.isfinite(frame[c]).all():
                    frame[c] = frame[c].astype(np.int64)
            blocks.append(frame)

    for line in lines:
        words = line.split()
        if words and words[0] == "Step":
            close()
            header = (
                names if len(names) == len(words) else [_THERMO_HEADERS.get(w, w) for w in words]
            )
            rows = []
            continue
        if header is None:
            continue
        try:
            values = [float(w) for w in words]
        except ValueError:
            values = []
        if len(values) == len(header):
            rows.append(values)
        else:
            close()
            header = None
    close()
    if not blocks:
        raise ReadError(f"{path}: no thermo block (no line starting with 'Step')")
    return blocks


def timeseries_frame(blocks: list[pd.DataFrame], pl: Plan) -> pd.DataFrame:
    """``raw/timeseries.csv`` (:data:`comparison.measure.results.TIMESERIES_COLUMNS`) on the grid.

    Keeps the first row of each step and the steps of :attr:`Plan.grid`; raises
    :class:`ReadError` when a grid step is missing.
    """
    thermo = pd.concat(blocks, ignore_index=True)
    missing = [c for c in THERMO_COLUMNS.values() if c not in thermo.columns]
    if missing:
        raise ReadError(f"thermo output lacks columns {missing}")
    thermo = thermo.drop_duplicates("step", keep="first").set_index("step")
    grid = pl.grid
    absent = np.setdiff1d(grid, thermo.index.to_numpy())
    if absent.size:
        raise ReadError(
            f"thermo output stops before step {int(absent[0])} "
            f"(t = {absent[0] * pl.dt!r} s); {absent.size} of {grid.size} "
            "output rows missing"
        )
    t = thermo.loc[grid]
    extra: dict[str, np.ndarray] = {}
    if pl.strength is not None:
        from comparison.inputs.strength import platen_force

        a_fx = t["platen_a_fx"].to_numpy(float)
        b_fx = t["platen_b_fx"].to_numpy(float)
        extra = {
            "platen_gap": (t["platen_b_x"] - t["platen_a_x"]).to_numpy(float),
            "platen_force": platen_force(a_fx, b_fx),
            "platen_force_a": 0.0 - a_fx,  # no "-0"
            "platen_force_b": b_fx,
            "lower_punch_shear": np.hypot(t["lower_punch_fx"].to_numpy(float),
                                          t["lower_punch_fy"].to_numpy(float)),
        }
    frame = pd.DataFrame(
        {
            "time": (grid // pl.every) * pl.save_interval,
            "punch_z": t["upper_punch_z"].to_numpy(float),
            "punch_force": t["upper_punch_fz"].to_numpy(float),
            "lower_punch_force": -t["lower_punch_fz"].to_numpy(float),
            "kinetic_energy": (t["ke_translational"] + t["ke_rotational"]).to_numpy(float),
            "kinetic_energy_translational": t["ke_translational"].to_numpy(float),
            "kinetic_energy_rotational": t["ke_rotational"].to_numpy(float),
            "n_particles": t["atoms"].to_numpy(np.int64),
            "n_contacts": np.rint(t["contacts_twice"].to_numpy(float) / 2.0).astype(np.int64),
            "bed_top": t["bed_top"].to_numpy(float),
        }
    )[results.TIMESERIES_COLUMNS]
    for name in STRENGTH_COLUMNS if extra else ():
        frame[name] = extra[name]
    return frame


def snapshot_frame(dump: pd.DataFrame) -> pd.DataFrame:
    """A snapshot dump -> :data:`comparison.measure.results.SNAPSHOT_COLUMNS`."""
    return dump[results.SNAPSHOT_COLUMNS].sort_values("id").reset_index(drop=True)


def settled_frame(dump: pd.DataFrame, setup: dict[str, Any]) -> pd.DataFrame:
    """The settled dump -> :data:`SETTLED_COLUMNS` (material by name)."""
    names = list(setup["spec"]["mixture"])
    bad = dump[(dump["type"] < 1) | (dump["type"] > len(names))]
    if len(bad):
        raise ReadError(f"settled dump holds atom types outside 1..{len(names)}")
    out = dump.rename(columns={"omegax": "wx", "omegay": "wy", "omegaz": "wz"})
    out["material"] = [names[t - 1] for t in out["type"]]
    return out[SETTLED_COLUMNS].sort_values("id").reset_index(drop=True)


def _exact(x: float) -> str:
    return repr(float(x) + 0.0)  # shortest text that reads back as the same double; no -0.0


def csv_text(frame: pd.DataFrame) -> str:
    """CSV text with every float exact (``repr``)."""
    return frame.to_csv(index=False, float_format=_exact)
