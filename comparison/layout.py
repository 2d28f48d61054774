"""The files of a job directory, named once (standard library only: YADE imports it).

A prepared job holds :data:`INPUT_FILES` and :data:`SETUP_FILE` (written last, with
the inputs' hashes); a finished one adds :data:`RESULTS_FILE` (written last, with
the outputs' hashes), :data:`TIMESERIES_FILE` and the simulator's raw output under
:data:`RAW_DIR`.
"""

from __future__ import annotations

SETUP_FILE = "setup.json"
PARTICLE_FILE = "particles.txt"
#: The die's STL meshes, by mesh name.
STL_FILES = {"matrix": "matrix.stl", "lower_punch": "lower_punch.stl",
             "upper_punch": "upper_punch.stl"}
#: The diametral test's platens (``process.strength`` only), by mesh name.
PLATEN_FILES = {"platen_a": "platen_a.stl", "platen_b": "platen_b.stl"}
#: Input files whose hashes setup.json records.
INPUT_FILES = (PARTICLE_FILE, *STL_FILES.values())
#: Input files a job has only with some study keys (the platens): hashed when present.
OPTIONAL_INPUT_FILES = tuple(PLATEN_FILES.values())


def input_files(setup: dict) -> tuple[str, ...]:
    """The input files of a job (its setup.json's ``derived.files``): :data:`INPUT_FILES`
    and the optional ones it lists (the platens of a job with the diametral test)."""
    listed = set(setup.get("derived", {}).get("files", {}).values())
    return (*INPUT_FILES, *(n for n in OPTIONAL_INPUT_FILES if n in listed))


#: raw/strength.json: where the diametral test started and ended, and why.
STRENGTH_FILE = "strength.json"
#: raw/strength_states.csv: the particles (step, id, radius, x, y, z) at every saved row
#: of the diametral test.
STRENGTH_STATES = "strength_states.csv"
STRENGTH_STATE_COLUMNS = ("step", "id", "radius", "x", "y", "z")
RESULTS_FILE = "results.json"
#: A job's claim while a writer runs it: created exclusively (host, pid, start, heartbeat),
#: removed when the job's record is written (comparison.claims).
CLAIM_FILE = "claim.json"
TIMESERIES_FILE = "timeseries.csv"
#: Output files whose hashes results.json records (when present).
OUTPUT_FILES = (TIMESERIES_FILE,)
#: The simulator's own output: snapshots and the raw timeseries.
RAW_DIR = "raw"
RAW_TIMESERIES = "timeseries.csv"
#: The settled state a "settle" run leaves under RAW_DIR (columns: id radius density
#: material x y z vx vy vz wx wy wz) and a "from_settled" run starts from.
SETTLED_FILE = "settled.csv"
#: How settling ended (step, time, kinetic energy, whether at rest) under RAW_DIR, written
#: by every run; a from_settled run copies it from its initial state's directory.
SETTLING_FILE = "settling.json"
#: raw/yade_run.json: steps, loop wall time, engine timings, interaction counts at the
#: snapshots, callback statistics, how settling ended.
YADE_RUN_FILE = "yade_run.json"
#: YADE's log in a job (or a diagnostic's work) directory.
YADE_LOG_FILE = "yade.log"


def snapshot_file(name: str) -> str:
    """The raw snapshot ``name`` (``compaction_start``, ``max_compaction``, ...) under RAW_DIR."""
    return f"snapshot_{name}.csv"
