"""LIGGGHTS 3.8.0: die-compaction and contact-scenario backends, one package.

A setup followed through a run stays here:

* :mod:`comparison.liggghts.plan` — the run's :class:`~comparison.liggghts.plan.Plan`:
  the job's step plan (:mod:`comparison.inputs.stepplan`, ``setup.json``'s
  ``derived.step_plan``, the steps YADE executes too) for one mode and settled step;
* :mod:`comparison.liggghts.deck` — deck primitives shared by both decks: exact number
  formatting, templates, the contact model of a law (:class:`GranularModel`),
  material lines, ``read_data`` files, square wall meshes;
* :mod:`comparison.liggghts.render` — the die-compaction deck (``in.compaction``,
  ``templates/compaction.in.j2``) and its data file, from a plan and a contact model;
* :mod:`comparison.liggghts.io` — what the run reads and writes: the prepared
  particles and settled states, the log, thermo output and dumps, the raw CSVs;
* :mod:`comparison.liggghts.compaction` — the backend (:func:`run`, the contract
  :class:`comparison.backends.Backend`): plan once, render, run, parse, check settling;
* :mod:`comparison.liggghts.contact` — the contact-scenario backend
  (``simulate``, :mod:`comparison.contact.runner`).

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

Stages run as separate ``run`` commands of the step plan's lengths
(``derived.step_plan``): settling with the upper punch at rest; compaction with ``fix
move/mesh ... linear 0 0 -v``; retraction with ``+v`` (a new fix: the mover is
incremental, the mesh keeps its place and ``unfix`` zeroes the mesh velocity); at the
start of rest the matrix is removed (unfix the wall/gran, unfix the matrix mesh,
re-issue wall/gran with the two punches; the wall contact history is lost). Runs are
split further at the snapshot steps, where ``write_dump`` writes the state (x, v at that
step) exactly (``%.17g``). With ``process.settling_cohesion`` false,
:func:`comparison.backends.run_job` settles the bed in a separate ``settle`` run
(written here with cohesion energy density 0) and compacts ``from_settled``; a ``full``
run of such a setup is refused.

Settling until rest (``derived.settling.until == "rest"``, modes full and settle): the
settling block is a ``label``/``jump`` loop: ``run`` to the first check step, then,
while ``(c_ke+c_erot) <= threshold`` (the timeseries' kinetic energy, against the
threshold written exactly) is false and the step is below the last check, ``run`` one
check interval; then a marker line (:data:`comparison.liggghts.io.SETTLED_MARKER`)
prints the settled step. The later stages' ``run`` lengths are relative, so they start
wherever settling ended; the deck's headers count their steps from ``settled``. After
the run, :func:`comparison.liggghts.compaction.run` reads the marker, evaluates the
criterion itself on the thermo rows of the check steps
(:func:`comparison.inputs.schedule.settling_end`; a disagreement is an unusable output), and
builds the plan from the settled step; ``raw/settling.json`` records it. A from_settled
run starts at the step in the ``settling.json`` beside its initial state.

Timing
------
Step n is t = n·dt from the start of settling; output rows are at the multiples of
``every = round(save_interval/dt)`` and their time is written as k·save_interval (k =
n/every, equal to n·dt within an ulp). Thermo writes every ``every`` steps plus the
first and last step of every ``run``. LIGGGHTS's run setup does not reset the mesh
stress totals (``MeshModuleStress`` zeroes them in ``pre_force``, which setup skips):
the first row of the first run reads 0 and the first row of every later run
double-counts. :func:`comparison.liggghts.io.timeseries_frame` therefore keeps the first
row of each step, i.e. the previous run's last row. A ``full`` run starts with no
particle touching a wall (the packing keeps a clearance), so its row at t = 0 is right.
A ``from_settled`` run reads the settled state, calls ``reset_timestep`` to one step
before the step where its settling ended (the settling record beside the state) and runs
that one step with dt = 0 (nothing moves; positions, velocities and spins stay those
read), so the row at the settled time holds the settled bed's wall forces and all output
times match a ``full`` run. ``write_dump`` snapshots come between runs, at exactly the
snapshot steps.
"""
