"""LIGGGHTS 3.8.0 backend for die-compaction jobs: render, run, parse.

Three stateless steps, as the backend contract in :mod:`comparison.backends`:

* :func:`render` — the deck (``in.compaction``, from ``templates/compaction.in.j2``)
  and its ``read_data`` file (``data.compaction``) as ``{filename: text}``, every
  value computed here and written exactly (:func:`comparison.liggghts_render.fmt`);
* :func:`comparison.simulators.run_liggghts` inside the job directory (the deck
  reads ``matrix.stl``, ``lower_punch.stl``, ``upper_punch.stl`` there);
* pure parsers: :func:`parse_thermo` (thermo file -> one frame per ``run``),
  :func:`timeseries_frame` (-> ``raw/timeseries.csv``) and
  :func:`comparison.contact.liggghts_backend.parse_dump` for the snapshots.

The deck
--------
Atom types 1..N are the mixture materials in ``spec["mixture"]`` order, type
N+1 is the wall material of all three meshes. Young's modulus and Poisson's
ratio per type; restitution and friction the same for every type pair;
``cohesionEnergyDensity`` is the law's value (``laws.liggghts_cohesion``: half of
k for ``sjkr2_paper``) between particle types and 0 against the wall type unless
``interactions.wall_cohesion``. ``pair_style gran model hertz tangential history``
plus the law's cohesion keywords; one ``fix wall/gran`` over the three meshes
without cohesion (unless ``wall_cohesion``). The punches are
``mesh/surface/stress`` meshes with ``stress on``; the upper punch's
``reference_point`` is its face centre, so ``f_upper_punch[9]`` is the face height
as the mesh actually moved, and ``f_upper_punch[3]`` the z force the particles
exert on it (``mesh_module_stress.cpp`` negates the force on the particle, so it
is positive pushing the punch up: the sign of ``punch_force``). The lower punch's
``f_lower_punch[3]`` is negative when the bed pushes it down, so
``lower_punch_force = -f_lower_punch[3]``. ``kinetic_energy`` is ``compute ke``
(translational, also ``kinetic_energy_translational``) plus ``compute erotate/sphere``
(``kinetic_energy_rotational``); ``n_particles`` is the thermo
``atoms`` count (atoms leaving the box are lost: ``thermo_modify lost ignore``);
``n_contacts`` is half the sum of ``compute contact/atom`` (it counts each
particle–particle pair, overlap ≥ 0, on both particles; walls are not atoms) and
``bed_top`` the largest ``z + radius``.

Stages run as separate ``run`` commands of the job's step plan (``derived.step_plan``,
:mod:`comparison.stepplan`): settling with the upper punch at rest; compaction with
``fix move/mesh ... linear 0 0 -v``; retraction with ``+v`` (a new fix: the
mover is incremental, the mesh keeps its place and ``unfix`` zeroes the mesh
velocity); at the start of rest the matrix is removed (unfix the
wall/gran, unfix the matrix mesh, re-issue wall/gran with the two punches; the
wall contact history is lost). Runs are split further at the snapshot steps,
where ``write_dump`` writes the state (x, v at that step) exactly (``%.17g``).
With ``process.settling_cohesion`` false, :func:`comparison.backends.run_job`
settles the bed in a separate ``settle`` run (written here with cohesion energy
density 0) and compacts ``from_settled``; a ``full`` run of such a setup is refused.

Settling until rest (``derived.settling.until == "rest"``, modes full and settle): the
settling block is a ``label``/``jump`` loop: ``run`` to the first check step, then, while
``(c_ke+c_erot) <= threshold`` (the timeseries' kinetic energy, against the threshold
written exactly) is false and the step is below the last check, ``run`` one check
interval; then a marker line (:data:`SETTLED_MARKER`) prints the settled step. The later
stages' ``run`` lengths are relative, so they start wherever settling ended; the deck's
headers count their steps from ``settled``. After the run, :func:`run` reads the marker,
evaluates the criterion itself on the thermo rows of the check steps
(:func:`comparison.schedule.settling_end`; a disagreement is an unusable output), and
builds the plan from the settled step; ``raw/settling.json`` records it. A from_settled
run starts at the step in the ``settling.json`` beside its initial state.

Timing
------
Step n is t = n·dt from the start of settling; output rows are at the multiples
of ``every = round(save_interval/dt)`` and their time is written as k·save_interval
(k = n/every, equal to n·dt within an ulp). Thermo writes every ``every`` steps
plus the first and last step of every ``run``. LIGGGHTS's run setup does not
reset the mesh stress totals (``MeshModuleStress`` zeroes them in ``pre_force``,
which setup skips): the first row of the first run reads 0 and the first row of
every later run double-counts. :func:`timeseries_frame` therefore keeps the
first row of each step, i.e. the previous run's last row. A ``full`` run starts
with no particle touching a wall (the packing keeps a clearance), so its row at
t = 0 is right. A ``from_settled`` run reads the settled state, calls
``reset_timestep`` to one step before the step where its settling ended (the
settling record beside the state) and runs that one step with dt = 0 (nothing
moves; positions, velocities and spins stay those read), so the row at the settled
time holds the settled bed's wall forces and all output times match a ``full`` run.
``write_dump`` snapshots come between runs, at exactly the snapshot steps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison import liggghts_render as lr
from comparison import results, schedule
from comparison.backends import SETTLED_FILE, RunOptions
from comparison.contact.liggghts_backend import parse_dump
from comparison.errors import InputError, ReadError, SimulationFailed
from comparison.formats import SETTLED_COLUMNS, SETTLING_FILE
from comparison.io import write_json_atomic, write_text_atomic
from comparison.jobs import PARTICLE_FILE, STL_FILES
from comparison.schedule import SettlingPlan, settled_row_time, settling_end, settling_record
from comparison.simulators import run_liggghts, version
from comparison.stepplan import StepPlanError, step_plan_of

DECK = "in.compaction"
DATA_FILE = "data.compaction"
LOG = "liggghts.log"
THERMO_FILE = "liggghts_thermo.txt"
VTK_DIR = "vtk"
#: Mesh fix ids, in the order they are declared (also the STL stems).
MESHES = ("matrix", "lower_punch", "upper_punch")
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
#: Box margin around the die and the particles, in largest particle diameters.
BOX_MARGIN_DIAMETERS = 4.0
#: Neighbour skin in smallest particle radii.
SKIN_RADII = 0.5
MODES = ("full", "settle", "from_settled")


def snapshot_dump(name: str) -> str:
    """File name of the LIGGGHTS dump of snapshot ``name``."""
    return f"liggghts_snapshot_{name}.dump"


SETTLED_DUMP = "liggghts_settled.dump"


def _dump_format(columns: tuple[str, ...]) -> str:
    ints = ("id", "type")
    return " ".join("%d" if c in ints else "%.17g" for c in columns)


# ------------------------------------------------------------------ plan


@dataclass(frozen=True)
class Plan:
    """Step numbers of one run, all from the job's derived schedule.

    ``stages`` maps each stage to its (first, last) step; ``snapshots`` maps each
    snapshot the run writes to its step; the run covers ``first_step`` to
    ``last_step`` with output every ``every`` steps.
    """

    mode: str
    dt: float
    every: int
    save_interval: float
    stages: dict[str, tuple[int, int]]
    snapshots: dict[str, int]
    first_step: int
    last_step: int
    #: When settling may end and its rest criterion (setup.json's derived.settling).
    settling: SettlingPlan
    #: Whether the deck settles until rest (a label/jump loop): step numbers from the
    #: end of settling on are then those of a settling of ``settling.max_step`` steps
    #: until :func:`plan` is given the settled step.
    settle_loop: bool = False

    @property
    def n_steps(self) -> int:
        """Steps this run integrates (the zero-length first step not counted)."""
        return self.last_step - self.first_step

    @property
    def start_step(self) -> int:
        """Step the deck starts at: ``first_step`` or, after a settled state, one before.

        See the module doc: a deck starting after step 0 first runs one step with
        dt = 0 so that the output row at ``first_step`` holds the wall forces.
        """
        return self.first_step - 1 if self.first_step > 0 else 0

    @property
    def grid(self) -> np.ndarray:
        """Output steps: the multiples of ``every`` in [first_step, last_step]."""
        start = -(-self.first_step // self.every) * self.every
        return np.arange(start, self.last_step + 1, self.every, dtype=np.int64)


def plan(setup: dict[str, Any], mode: str, settled_step: int | None = None) -> Plan:
    """The plan of ``setup`` in ``mode`` (full, settle, from_settled): the job's step plan
    (``derived.step_plan``, :func:`comparison.stepplan.step_plan_of`), which the YADE
    script executes too.

    ``settled_step``: the step at which settling ended (a from_settled run's start,
    or what a run that settled until rest found); None: the planned end of settling
    (``settling.max_step``). A setup whose times make no step plan raises
    :class:`InputError` naming the key.
    """
    if mode not in MODES:
        raise InputError(f"unknown run mode {mode!r}; allowed: {', '.join(MODES)}")
    try:
        sp = step_plan_of(setup)
        first, last = sp.span(mode, settled_step)
    except StepPlanError as err:
        raise InputError(str(err), key=err.key) from None
    return Plan(
        mode,
        sp.dt,
        sp.save_every,
        sp.save_interval,
        sp.stage_steps(settled_step),
        sp.run_snapshots(mode, settled_step),
        first,
        last,
        sp.settling,
        sp.settling.until == "rest" and mode != "from_settled",
    )


# ------------------------------------------------------------------ inputs


def atoms_from_particles(path: Path, setup: dict[str, Any]) -> list[lr.Atom]:
    """The prepared particles (``particles.txt``: id radius density material x y z)."""
    types = _material_types(setup)
    atoms = []
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as err:
        raise InputError(f"cannot read the particle file: {err}", file=str(path)) from None
    for lineno, line in enumerate(lines, 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        f = line.split()
        if len(f) != 7 or f[3] not in types:
            raise InputError(
                f"expected `id radius density material x y z` with a mixture "
                f"material ({', '.join(types)})",
                file=str(path),
                line=lineno,
            )
        atoms.append(
            lr.Atom(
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


def atoms_from_settled(path: Path, setup: dict[str, Any]) -> list[lr.Atom]:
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
        lr.Atom(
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


def initial_atoms(jobdir: Path, setup: dict[str, Any], options: RunOptions) -> list[lr.Atom]:
    """The atoms a run starts from: particles.txt, or the settled state for from_settled."""
    if options.mode == "from_settled":
        if options.initial_state is None:
            raise InputError("mode from_settled needs options.initial_state (a settled.csv)")
        return atoms_from_settled(Path(options.initial_state), setup)
    return atoms_from_particles(Path(jobdir) / PARTICLE_FILE, setup)


def _material_types(setup: dict[str, Any]) -> dict[str, int]:
    return {name: i + 1 for i, name in enumerate(setup["spec"]["mixture"])}


# ------------------------------------------------------------------ rendering


def mapping(setup: dict[str, Any]) -> lr.GranularModel:
    """The LIGGGHTS contact model of the job's law and friction cap."""
    spec = setup["spec"]
    inter = spec["interactions"]
    return lr.granular_model(
        spec["law"],
        spec["friction_cap"],
        inter["cohesion_energy_density"],
        clip=bool(inter["clip_normal_force"]),
    )


def _settling_cohesion(spec: dict[str, Any], mode: str) -> bool:
    """Whether the law acts while the bed settles (``process.settling_cohesion``).

    Setups prepared before the key existed settled with cohesion (the paper's
    process). Without it, :func:`comparison.backends.run_job` settles the bed in a
    separate ``settle`` run and compacts ``from_settled``; a ``full`` run cannot
    follow that protocol and is refused.
    """
    on = bool(spec["process"].get("settling_cohesion", True))
    if not on and mode == "full":
        raise InputError(
            "process.settling_cohesion is false: the bed settles without "
            "cohesion in a separate run",
            key="process.settling_cohesion",
            fix="run the job through comparison.backends.run_job (settle, then from_settled)",
        )
    return on


def _cohesion_matrix(n_types: int, k: float, wall_cohesion: bool) -> list[list[float]]:
    """k between particle types; against the wall type k or 0."""
    wall = n_types - 1
    return [
        [k if (i != wall and j != wall) or wall_cohesion else 0.0 for j in range(n_types)]
        for i in range(n_types)
    ]


def _box(setup: dict[str, Any], atoms: list[lr.Atom]) -> lr.Box:
    spec = setup["spec"]
    g, f, p = spec["geometry"], spec["factory"], spec["process"]
    r_die = max(g["die_diameter"], g["punch_diameter"]) / 2.0
    top = max(g["die_height"], g["initial_gap"], p["retraction_gap"], f["top"])
    pts = [(-r_die, -r_die, 0.0), (r_die, r_die, top)]
    for a in atoms:
        pts.append(tuple(c - a.radius for c in a.position))
        pts.append(tuple(c + a.radius for c in a.position))
    dmax = 2.0 * max(a.radius for a in atoms)
    return lr.Box.around(np.array(pts), BOX_MARGIN_DIAMETERS * dmax)


@dataclass(frozen=True)
class Block:
    """Commands issued at one step of the deck (ending with ``run`` unless last)."""

    step: int
    time: str
    title: str
    commands: tuple[str, ...]
    #: Where the block sits when its step is not known when the deck is written (after
    #: a settling that ends when the bed is at rest): e.g. ``settled + 2000 steps``.
    label: str = ""

    @property
    def heading(self) -> str:
        """``step N (t = T s)``, or the label."""
        return self.label or f"step {self.step} (t = {self.time} s)"


#: The deck's marker line when settling ends (parsed by :func:`settled_step_of_log`).
SETTLED_MARKER = "cohesion-study settled:"


def settle_loop_lines(pl: Plan) -> list[str]:
    """The settling loop: run to the first check, then one check interval at a time
    until the kinetic energy (c_ke + c_erot, the same sum as the timeseries) is at
    most the threshold or the step reaches the last check; then print the marker."""
    st = pl.settling
    assert st.kinetic_energy_threshold is not None
    thr = lr.fmt(st.kinetic_energy_threshold)
    return [
        "variable        settle_step equal step",
        "variable        settle_ke equal c_ke+c_erot",
        f"variable        settle_rest equal (c_ke+c_erot)<={thr}",
        f"run             {st.first_check}",
        "label           settle_check",
        'if              "${settle_rest} == 1" then "jump SELF settle_done"',
        f'if              "${{settle_step}} >= {st.max_step}" then "jump SELF settle_done"',
        f"run             {st.check_every}",
        "jump            SELF settle_check",
        "label           settle_done",
        f'print           "{SETTLED_MARKER} step ${{settle_step}} kinetic_energy ${{settle_ke}} '
        'at_rest ${settle_rest}"',
    ]


def settled_step_of_log(log: Path) -> int:
    """The step at which the deck's settling loop ended (its marker line in the log)."""
    import re

    text = Path(log).read_text(errors="replace") if Path(log).exists() else ""
    found = re.findall(rf"^{re.escape(SETTLED_MARKER)} step (\d+) ", text, re.M)
    if not found:
        raise ReadError(f"{log}: no line {SETTLED_MARKER!r} (the settling loop did not end)")
    return int(found[-1])


def _blocks(setup: dict[str, Any], pl: Plan, model: lr.GranularModel, vtk: bool) -> list[Block]:
    spec = setup["spec"]
    v = float(spec["punch_speed"])
    walls = model.wall_gran(
        "walls", ["lower_punch", "upper_punch"], cohesion=spec["interactions"]["wall_cohesion"]
    )
    stage_commands: dict[str, list[str]] = {
        "settling": [],
        "compaction": [
            f"fix             move_upper all move/mesh mesh upper_punch linear 0.0 0.0 {lr.fmt(-v)}"
        ],
        "retraction": [
            "unfix           move_upper",
            f"fix             move_upper all move/mesh mesh upper_punch linear 0.0 0.0 {lr.fmt(v)}",
        ],
        "rest": [
            "unfix           move_upper",
            "# matrix removal: drop its output and contact fix, then the mesh",
            *(["undump          vtk_matrix"] if vtk else []),
            "unfix           walls",
            "unfix           matrix",
            walls,
        ],
    }
    stage_titles = {
        "settling": "settling, upper punch at rest",
        "compaction": f"compaction, upper punch down at {lr.fmt(v)} m/s",
        "retraction": f"retraction, upper punch up at {lr.fmt(v)} m/s",
        "rest": "rest: matrix removed, upper punch at rest",
    }
    events: dict[int, list[str]] = {}
    titles: dict[int, list[str]] = {}
    for name, step in pl.snapshots.items():
        titles.setdefault(step, []).append(f"snapshot {name}")
        cols = " ".join(SNAPSHOT_DUMP_COLUMNS)
        events.setdefault(step, []).append(
            f"write_dump      all custom {snapshot_dump(name)} {cols} modify sort id "
            f'format "{_dump_format(SNAPSHOT_DUMP_COLUMNS)}"'
        )
    if pl.mode == "settle":
        titles[pl.last_step].append("settled state")
        events[pl.last_step].append(
            f"write_dump      all custom {SETTLED_DUMP} {' '.join(SETTLED_DUMP_COLUMNS)} "
            f'modify sort id format "{_dump_format(SETTLED_DUMP_COLUMNS)}"'
        )
    for name, (first, _) in pl.stages.items():
        if pl.first_step <= first < pl.last_step:
            titles.setdefault(first, []).append(stage_titles[name])
            events.setdefault(first, []).extend(stage_commands[name])
    events.setdefault(pl.first_step, [])
    titles.setdefault(pl.first_step, [])
    if pl.first_step > 0:
        # LIGGGHTS's run setup does not evaluate mesh stresses (the first row of a deck
        # reads 0, later runs' first rows double-count): one step with dt = 0, in
        # which nothing moves, makes the row at first_step hold the settled state's forces.
        zero = pl.first_step - 1
        titles[zero] = ["zero-length step: the wall forces of the initial state"]
        events[zero] = ["timestep        0.0"]
        events[pl.first_step].insert(0, f"timestep        {lr.fmt(pl.dt)}")
    events.setdefault(pl.last_step, [])
    titles.setdefault(pl.last_step, ["end"])
    steps = sorted(s for s in events if pl.start_step <= s <= pl.last_step)
    settled = pl.stages["settling"][1]
    if pl.settle_loop:
        titles[0] = [
            f"settling until rest: check the kinetic energy every {pl.settling.check_every} "
            f"steps from step {pl.settling.first_check}, at most to step {pl.settling.max_step}"
        ]
    blocks = []
    for i, step in enumerate(steps):
        commands = list(events[step])
        label = ""
        if pl.settle_loop and step == 0:
            commands.extend(settle_loop_lines(pl))  # runs to wherever settling ends
        elif i + 1 < len(steps):
            commands.append(f"run             {steps[i + 1] - step}")
        if pl.settle_loop and step >= settled:
            label = (f"settled + {step - settled} steps (t = t_settled + "
                     f"{(step - settled) * pl.dt:.12g} s)")
        blocks.append(
            Block(
                step,
                f"{step * pl.dt:.12g}",
                "; ".join(titles[step]) or "continue",
                tuple(commands),
                label,
            )
        )
    return blocks


def render(
    setup: dict[str, Any],
    mode: str,
    atoms: list[lr.Atom],
    *,
    vtk: bool = False,
    edit: Callable[[dict[str, Any]], None] | None = None,
    settled_step: int | None = None,
) -> dict[str, str]:
    """The input set ``{filename: text}`` of a job: the deck and its data file.

    ``settled_step``: where a from_settled run starts (its initial state's settling
    record); None: the planned end of settling. ``edit``, if given, may change the
    template context (``compaction.in.j2``'s names: ``meshes``, ``wall_gran``,
    ``body_forces``, ``blocks``, ...) before the deck is rendered: other tools
    (:mod:`comparison.frozen`) reuse the deck this way.
    """
    spec = setup["spec"]
    pl = plan(setup, mode, settled_step)
    model = mapping(setup)
    mats = spec["materials"]
    names = list(spec["mixture"])
    type_names = [*names, spec["wall_material"]]
    n_types = len(type_names)
    wall_type = n_types
    young = [float(mats[n]["young"]) for n in type_names]
    inter = spec["interactions"]
    wall_cohesion = bool(inter["wall_cohesion"])
    k_run = model.energy_density
    settle_cohesion = _settling_cohesion(spec, mode)
    k_deck = k_run if (settle_cohesion or mode == "from_settled") else 0.0
    cohesion = model.cohesion is not None

    materials = lr.material_lines(
        young,
        [float(mats[n]["poisson"]) for n in type_names],
        restitution=float(inter["restitution"]),
        friction=float(inter["friction"]),
        cohesion_energy_density=_cohesion_matrix(n_types, k_deck, wall_cohesion)
        if cohesion
        else None,
    )
    meshes = [
        f"fix             matrix all mesh/surface file {STL_FILES['matrix']} type {wall_type}",
        f"fix             lower_punch all mesh/surface/stress file {STL_FILES['lower_punch']} "
        f"type {wall_type} stress on reference_point 0.0 0.0 0.0",
        f"fix             upper_punch all mesh/surface/stress file {STL_FILES['upper_punch']} "
        f"type {wall_type} stress on reference_point 0.0 0.0 "
        f"{lr.fmt(spec['geometry']['initial_gap'])}",
    ]
    wall_gran = model.wall_gran("walls", list(MESHES), cohesion=wall_cohesion)
    body_forces = []
    gravity = [float(x) for x in spec["process"]["gravity"]]
    g = math.sqrt(sum(x * x for x in gravity))
    if g > 0.0:
        body_forces.append(
            f"fix             gravity all gravity {lr.fmt(g)} vector "
            f"{lr.fmt_seq([x / g for x in gravity])}"
        )
    vtk_lines = []
    if vtk:
        vtk_lines = [
            f"shell           mkdir {VTK_DIR}",
            f"dump            vtk_particles all custom/vtk {pl.every} "
            f"{VTK_DIR}/particles_*.vtk id type radius x y z vx vy vz omegax omegay omegaz "
            "fx fy fz",
            f"dump            vtk_punches all mesh/vtk {pl.every} {VTK_DIR}/punches_*.vtk "
            "lower_punch upper_punch stress",
            f"dump            vtk_matrix all mesh/vtk {pl.every} {VTK_DIR}/matrix_*.vtk matrix id",
        ]
    rmin = min(a.radius for a in atoms)
    if pl.settle_loop:
        s0 = pl.stages["settling"][1]
        st = pl.settling
        assert st.kinetic_energy_threshold is not None
        stage_notes = [
            f"settling    until rest: kinetic energy (c_ke + c_erot) <= "
            f"{lr.fmt(st.kinetic_energy_threshold)} J, checked every {st.check_every} steps "
            f"from step {st.first_check} (t {st.first_check * pl.dt:.12g} s), at most to step "
            f"{st.max_step} (t {st.max_step * pl.dt:.12g} s); the settled step is t_settled",
            *(
                f"{name:<11} steps settled + {a - s0} .. settled + {b - s0}"
                for name, (a, b) in pl.stages.items()
                if name != "settling"
            ),
        ]
        span = f"steps 0 .. at most {pl.last_step}"
    else:
        stage_notes = [
            f"{name:<11} steps {a:>9} .. {b:<9} (t {a * pl.dt:.12g} .. {b * pl.dt:.12g} s)"
            for name, (a, b) in pl.stages.items()
        ]
        span = f"steps {pl.first_step} .. {pl.last_step} ({pl.n_steps} steps)"
    snap_notes = (
        ", ".join(f"{k} at step settled + {s - pl.stages['settling'][1]}"
                  for k, s in pl.snapshots.items())
        if pl.settle_loop
        else ", ".join(f"{k} at step {s}" for k, s in pl.snapshots.items())
    )
    notes = [
        f"mode {mode}: {span}",
        *stage_notes,
        "snapshots (write_dump): " + snap_notes,
        f"law {spec['law']} (friction cap {spec['friction_cap']}): "
        + (
            f"cohesion {model.cohesion}, tangential_reduce "
            f"{'on' if model.tangential_reduce else 'off'}, cohesionEnergyDensity "
            f"{lr.fmt(k_run)} J/m^3 between particles, wall cohesion "
            f"{'on' if wall_cohesion else 'off'}"
            if cohesion
            else "plain Hertz-Mindlin, no cohesion"
        ),
    ]
    if cohesion and k_deck != k_run:
        notes.append(
            "process.settling_cohesion false: the bed settles with cohesionEnergyDensity"
            " 0 (compaction runs from_settled with the law's value)"
        )
    if mode == "from_settled":
        notes.append(
            f"starts from a settled state at step {pl.first_step} (reset_timestep); "
            "contact histories start empty"
        )
    title = f"die compaction, study {setup.get('study', '?')}, law {spec['law']}, mode {mode}"
    keywords = list(THERMO_COLUMNS)
    context: dict[str, Any] = dict(
        title=title,
        deck=DECK,
        data_file=DATA_FILE,
        every=pl.every,
        notes=notes,
        hardness=lr.hardness_lines(young),
        reset_timestep=[f"reset_timestep  {pl.start_step}"] if pl.start_step else [],
        skin=lr.fmt(SKIN_RADII * rmin),
        type_legend=", ".join(f"{i + 1} {n}" for i, n in enumerate(type_names)),
        materials=materials,
        pair_style=model.pair_style(),
        dt=lr.fmt(pl.dt),
        wall_type=wall_type,
        meshes=meshes,
        wall_gran=wall_gran,
        body_forces=body_forces,
        dt_check=f"dt_check all check/timestep/gran {pl.every} 0.1 0.1 warn no",
        thermo_file=THERMO_FILE,
        thermo_legend=" ".join(f"{k}={c}" for k, c in THERMO_COLUMNS.items() if k != c),
        thermo_keywords=" ".join(keywords),
        vtk=vtk_lines,
        blocks=_blocks(setup, pl, model, vtk),
    )
    if edit is not None:
        edit(context)
    deck = lr.render_template("compaction.in.j2", **context)
    data_title = f"job {setup.get('job_id', '?')}: {len(atoms)} particles, mode {mode}"
    data = lr.data_file(atoms, n_types, _box(setup, atoms), data_title)
    return {DECK: deck, DATA_FILE: data}


# ------------------------------------------------------------------ parsing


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
    """``raw/timeseries.csv`` (:data:`comparison.results.TIMESERIES_COLUMNS`) on the grid.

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
    return pd.DataFrame(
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


def snapshot_frame(dump: pd.DataFrame) -> pd.DataFrame:
    """A snapshot dump -> :data:`comparison.results.SNAPSHOT_COLUMNS`."""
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


def _csv(frame: pd.DataFrame) -> str:
    """CSV text with every float exact (``repr``)."""
    return frame.to_csv(index=False, float_format=_exact)


# ------------------------------------------------------------------ settling


def start_record(setup: dict[str, Any], options: RunOptions) -> dict[str, Any] | None:
    """A from_settled run's settling record (:func:`comparison.schedule.start_record`)."""
    if options.mode != "from_settled":
        return None
    if options.initial_state is None:
        raise InputError("mode from_settled needs options.initial_state (a settled.csv)")
    try:
        return schedule.start_record(setup, options.initial_state)
    except ValueError as err:
        raise ReadError(str(err)) from None


def _check_energies(blocks: list[pd.DataFrame], steps: list[int]) -> dict[int, float]:
    """Kinetic energy (translational + rotational) of the bed at ``steps``, from thermo."""
    thermo = pd.concat(blocks, ignore_index=True).drop_duplicates("step", keep="first")
    thermo = thermo.set_index("step")
    have = [s for s in steps if s in thermo.index]
    ke = (thermo.loc[have, "ke_translational"] + thermo.loc[have, "ke_rotational"])
    return {int(s): float(v) for s, v in ke.items()}


def _settled(
    blocks: list[pd.DataFrame], pl: Plan, setup: dict[str, Any], log: Path
) -> tuple[Plan, dict[str, Any]]:
    """Where the deck's settling loop ended: its marker, checked against the criterion
    evaluated here on the thermo rows of the check steps; the plan from there on."""
    step = settled_step_of_log(log)
    sp = pl.settling
    checks = [s for s in sp.check_steps() if s <= step]
    ke = _check_energies(blocks, checks)
    try:
        expected, at_rest = settling_end(sp, ke)
    except KeyError as err:
        raise ReadError(f"thermo output lacks the check step {err}") from None
    if expected != step:
        raise ReadError(
            f"LIGGGHTS ended settling at step {step}, the criterion holds first at step "
            f"{expected}"
        )
    new = plan(setup, pl.mode, step)
    time = settled_row_time(step, new.every, new.save_interval, sp.max_step,
                            float(setup["derived"]["schedule"][0]["end"]))
    return new, settling_record(sp, step, at_rest, ke[step], time=time,
                                simulator="liggghts", dt=pl.dt)


def _fixed_settling_record(
    blocks: list[pd.DataFrame], pl: Plan, setup: dict[str, Any]
) -> dict[str, Any]:
    """The settling record of a run that settled for the fixed time."""
    step = pl.stages["settling"][1]
    ke = _check_energies(blocks, [step]).get(step)
    return settling_record(pl.settling, step, None, ke,
                           time=float(setup["derived"]["schedule"][0]["end"]),
                           simulator="liggghts", dt=pl.dt)


# ------------------------------------------------------------------ running


def _outputs(pl: Plan) -> list[str]:
    names = [THERMO_FILE, *(snapshot_dump(n) for n in pl.snapshots)]
    return [*names, SETTLED_DUMP] if pl.mode == "settle" else names


def run(jobdir: Path, setup: dict[str, Any], options: RunOptions) -> dict[str, Any]:
    """Run a prepared job in LIGGGHTS; leave raw/ output; return the run info.

    Raises :class:`SimulationFailed` (reason and log) when LIGGGHTS exits non-zero,
    writes ``ERROR``, times out, or leaves missing, incomplete or non-finite output.
    """
    jobdir = Path(jobdir)
    start = start_record(setup, options)
    settled_step = None if start is None else int(start["step"])
    pl = plan(setup, options.mode, settled_step)
    files = render(
        setup, options.mode, initial_atoms(jobdir, setup, options), vtk=options.vtk,
        settled_step=settled_step,
    )
    for name in _outputs(pl):
        (jobdir / name).unlink(missing_ok=True)
    lr.write_files(files, jobdir)
    if options.vtk:
        (jobdir / VTK_DIR).mkdir(exist_ok=True)
    log = jobdir / LOG
    model = mapping(setup)
    info: dict[str, Any] = {
        "simulator_version": version("liggghts"),
        "wall_time": math.nan,
        "n_steps": pl.n_steps,
        "log": LOG,
        "deck": DECK,
        "mode": options.mode,
        "threads": 1,
        "liggghts_mapping": model.meta(
            wall_cohesion=setup["spec"]["interactions"]["wall_cohesion"]
        ),
    }
    started = time.perf_counter()
    outcome = run_liggghts(jobdir / DECK, jobdir, log=log, timeout=options.timeout)
    info["wall_time"] = time.perf_counter() - started
    lr.check_run(outcome.returncode, log)
    missing = [n for n in _outputs(pl) if not (jobdir / n).exists()]
    if missing:
        raise SimulationFailed(f"LIGGGHTS left no {', '.join(missing)}", log=str(log))
    raw = jobdir / results.RAW_DIR
    try:
        blocks = parse_thermo(jobdir / THERMO_FILE)
        record = start
        if pl.settle_loop:
            pl, record = _settled(blocks, pl, setup, log)
        elif start is None:  # settled for the fixed time
            record = _fixed_settling_record(blocks, pl, setup)
        info["n_steps"] = pl.n_steps
        ts = timeseries_frame(blocks, pl)
        snaps = {n: snapshot_frame(parse_dump(jobdir / snapshot_dump(n))) for n in pl.snapshots}
        settled = (
            settled_frame(parse_dump(jobdir / SETTLED_DUMP), setup) if pl.mode == "settle" else None
        )
    except ReadError as err:
        raise SimulationFailed(f"unusable LIGGGHTS output: {err}", log=str(log)) from None
    values = ts[results.TIMESERIES_COLUMNS].to_numpy(float)
    if not np.isfinite(values).all():
        bad = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
        raise SimulationFailed(
            f"non-finite value in the LIGGGHTS output from t = "
            f"{ts['time'].iloc[bad]!r} s (timestep too large?)",
            log=str(log),
        )
    for name, frame in snaps.items():
        if not np.isfinite(frame.drop(columns="id").to_numpy(float)).all():
            raise SimulationFailed(f"non-finite value in snapshot {name}", log=str(log))
    write_text_atomic(raw / results.RAW_TIMESERIES, _csv(ts))
    write_json_atomic(raw / SETTLING_FILE, record)
    info["settling"] = record
    for name, frame in snaps.items():
        write_text_atomic(results.snapshot_path(jobdir, name), _csv(frame))
    if settled is not None:
        write_text_atomic(raw / SETTLED_FILE, _csv(settled))
    full = pd.concat(blocks, ignore_index=True)
    for key, col in (
        ("rayleigh_fraction_max", "rayleigh_fraction"),
        ("skin_fraction_max", "skin_fraction"),
    ):
        vals = full[col].to_numpy(float)
        info[key] = float(np.nanmax(vals)) if np.isfinite(vals).any() else None
    return info


__all__ = [
    "DATA_FILE",
    "DECK",
    "LOG",
    "SETTLED_COLUMNS",
    "THERMO_COLUMNS",
    "THERMO_FILE",
    "Plan",
    "atoms_from_particles",
    "atoms_from_settled",
    "initial_atoms",
    "mapping",
    "parse_thermo",
    "plan",
    "render",
    "run",
    "settled_frame",
    "snapshot_frame",
    "timeseries_frame",
]
