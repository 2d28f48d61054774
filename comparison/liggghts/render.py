"""The die-compaction deck: ``in.compaction`` (``templates/compaction.in.j2``) and its
``read_data`` file, from a run's plan and the job's contact model.

:func:`render` writes every value exactly (:func:`comparison.liggghts.deck.fmt`);
the stage boundaries and snapshot steps are the plan's
(:class:`comparison.liggghts.plan.Plan`, from ``derived.step_plan``), the contact
model :func:`mapping`'s. What the deck does is described in :mod:`comparison.liggghts`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from comparison.config.errors import InputError
from comparison.config.sections import spec_process
from comparison.domain import domain_box
from comparison.inputs.process import ProcessStage, process_stages
from comparison.layout import STL_FILES
from comparison.liggghts import deck as lr
from comparison.liggghts import strength as strength_deck
from comparison.liggghts.io import (
    SETTLED_DUMP,
    SETTLED_DUMP_COLUMNS,
    SETTLED_MARKER,
    SNAPSHOT_DUMP_COLUMNS,
    THERMO_COLUMNS,
    THERMO_FILE,
    snapshot_dump,
)
from comparison.liggghts.plan import Plan

DECK = "in.compaction"
DATA_FILE = "data.compaction"
VTK_DIR = "vtk"
#: Mesh fix ids, in the order they are declared (also the STL stems).
MESHES = ("matrix", "lower_punch", "upper_punch")
#: Neighbour skin in smallest particle radii.
SKIN_RADII = 0.5


def _dump_format(columns: tuple[str, ...]) -> str:
    ints = ("id", "type")
    return " ".join("%d" if c in ints else "%.17g" for c in columns)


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
    process): the schema's default, resolved on read
    (:func:`comparison.config.sections.spec_process`). Without it,
    :func:`comparison.backends.run_job` settles the bed in a separate ``settle`` run
    and compacts ``from_settled``; a ``full`` run cannot follow that protocol and is
    refused.
    """
    on = bool(spec_process(spec)["settling_cohesion"])
    if not on and mode == "full":
        raise InputError(
            "process.settling_cohesion is false: the bed settles without "
            "cohesion in a separate run",
            key="process.settling_cohesion",
            fix="run the job through comparison.backends.run_job (settle, then from_settled)",
        )
    return on


def _cohesion_matrix(n_types: int, k: float, wall_cohesion: bool,
                     n_walls: int = 1) -> list[list[float]]:
    """k between particle types; against the wall types (the last ``n_walls``) k or 0."""
    first_wall = n_types - n_walls
    return [
        [k if (i < first_wall and j < first_wall) or wall_cohesion else 0.0
         for j in range(n_types)]
        for i in range(n_types)
    ]


def _box(setup: dict[str, Any], atoms: list[lr.Atom]) -> lr.Box:
    """The simulation box: the job's domain box (:func:`comparison.domain.domain_box`)."""
    lo, hi = domain_box(setup["spec"], [a.position for a in atoms], [a.radius for a in atoms])
    return lr.Box(lo, hi)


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


def _motion_fix(mesh: str) -> str:
    """The ``fix move/mesh`` id of a mesh's motion (``move_upper`` for the upper punch)."""
    return "move_upper" if mesh == "upper_punch" else f"move_{mesh}"


def stage_lines(stages: list[ProcessStage], k: int, walls: Callable[[list[str]], str],
                meshes: list[str], vtk: bool, every: int, test: Any) -> list[str]:
    """The commands at the first step of stage ``k`` of ``stages`` (the process as data,
    :mod:`comparison.inputs.process`): ``unfix`` the motions of the stage before, take
    the meshes it removes out (output, contact fix, mesh; ``walls(rest)`` is the new
    contact fix of the ``rest`` of ``meshes``), then ``fix move/mesh`` each motion and the
    stage's own output. ``meshes`` is updated (the meshes left)."""
    stage = stages[k]
    lines = [f"unfix           {_motion_fix(m)}" for m in (stages[k - 1].motions if k else {})]
    if stage.removes:
        names = " and ".join(stage.removes)
        lines.append(f"# {names} removal: drop its output and contact fix, then the mesh")
        lines.extend(f"undump          vtk_{m}" for m in stage.removes if vtk)
        lines.append("unfix           walls")
        lines.extend(f"unfix           {m}" for m in stage.removes)
        meshes[:] = [m for m in meshes if m not in stage.removes]
        lines.append(walls(meshes))
    for mesh, v in stage.motions.items():
        lines.append(f"fix             {_motion_fix(mesh)} all move/mesh mesh {mesh} linear "
                     f"{lr.fmt_seq(v)}")
    if stage.stop == "force_drop":
        lines.extend(strength_deck.output_lines(test, every))
    return lines


def _blocks(setup: dict[str, Any], pl: Plan, walls: Callable[[list[str]], str],
            meshes: list[str], vtk: bool) -> list[Block]:
    """The deck's blocks: the commands at every event step, each ending with its ``run``.

    The stages are the job's process (:func:`comparison.inputs.process.process_stages`):
    each stage's first step gets :func:`stage_lines` and its title. ``walls(names)`` is
    the ``fix wall/gran`` line of the meshes ``names`` (all of ``meshes`` at the start).
    With the diametral test its stage's block is the last: it ends in the test's stop
    loop (:mod:`comparison.liggghts.strength`).
    """
    stages = process_stages(setup)
    if [s.name for s in stages] != list(pl.stages):
        raise InputError(f"the process's stages {[s.name for s in stages]} are not the "
                         f"step plan's {list(pl.stages)}", key="derived.schedule")
    left = list(meshes)
    stage_commands = {s.name: stage_lines(stages, k, walls, left, vtk, pl.every, pl.strength)
                      for k, s in enumerate(stages)}
    stage_titles = {s.name: s.title for s in stages}
    test = pl.strength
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
    loop_start = None if test is None else pl.stages["strength"][0]
    if loop_start is not None and pl.first_step <= loop_start <= pl.last_step:
        # the test's stop loop runs to wherever the test ends: nothing after its start
        events = {k: v for k, v in events.items() if k <= loop_start}
    else:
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
        elif test is not None and step == loop_start:
            commands.extend(strength_deck.loop_lines(test, step, pl.every))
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
    pl: Plan,
    atoms: list[lr.Atom],
    *,
    model: lr.GranularModel | None = None,
    vtk: bool = False,
    edit: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, str]:
    """The input set ``{filename: text}`` of a job: the deck and its data file.

    ``pl`` is the run's plan (:func:`comparison.liggghts.plan.plan`: mode and the step
    where a from_settled run starts); ``model`` the job's contact model (None:
    :func:`mapping`). ``edit``, if given, may change the template context
    (``compaction.in.j2``'s names: ``meshes``, ``wall_gran``, ``body_forces``,
    ``blocks``, ...) before the deck is rendered: other tools (:mod:`comparison.diagnostics.frozen`)
    reuse the deck this way.
    """
    spec = setup["spec"]
    mode = pl.mode
    model = mapping(setup) if model is None else model
    mats = spec["materials"]
    names = list(spec["mixture"])
    type_names = [*names, spec["wall_material"]]
    wall_type = len(type_names)
    test = pl.strength
    platen_type = wall_type
    if test is not None and test.platen_material != spec["wall_material"]:
        type_names.append(test.platen_material)  # the platens' own atom type
        platen_type = len(type_names)
    n_types = len(type_names)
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
        cohesion_energy_density=_cohesion_matrix(n_types, k_deck, wall_cohesion,
                                                 n_types - len(names))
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
    platens: list[str] = []
    if test is not None:
        meshes.extend(strength_deck.mesh_lines(test, platen_type))
        platens = list(strength_deck.PLATENS)

    def walls(names: list[str]) -> str:
        return model.wall_gran("walls", names, cohesion=wall_cohesion)

    wall_gran = walls([*MESHES, *platens])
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
    if test is not None:
        keywords.extend(strength_deck.THERMO_COLUMNS)
        notes.append(
            f"diametral test: platens (type {platen_type}, {test.platen_material}) from x = "
            f"{lr.fmt_seq(test.platen_x())} m at {lr.fmt(test.platen_speed)} m/s each; the "
            f"force is checked at every saved row from {test.first_check} steps into the "
            f"stage; it ends when the force is at most {lr.fmt(test.force_fraction)} of its "
            f"peak, at the latest after {test.max_steps} steps (strain "
            f"{lr.fmt(test.max_strain)})")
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
        thermo_legend=" ".join(
            f"{k}={c}" for k, c in {**THERMO_COLUMNS, **(
                strength_deck.THERMO_COLUMNS if test is not None else {})}.items() if k != c),
        thermo_keywords=" ".join(keywords),
        vtk=vtk_lines,
        blocks=_blocks(setup, pl, walls, [*MESHES, *platens], vtk),
    )
    if edit is not None:
        edit(context)
    deck = lr.render_template("compaction.in.j2", **context)
    data_title = f"job {setup.get('job_id', '?')}: {len(atoms)} particles, mode {mode}"
    data = lr.data_file(atoms, n_types, _box(setup, atoms), data_title)
    return {DECK: deck, DATA_FILE: data}
