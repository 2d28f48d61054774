"""Run a contact scenario in LIGGGHTS 3.8.0: render, run, parse.

Three stateless steps:

* :func:`render` — the deck (``in.contact``, from ``templates/contact.in.j2``),
  the ``read_data`` file (``data.particles``: exact positions, velocities,
  angular velocities) and, for a wall, ``wall.stl`` (a two-triangle square of
  the wall plane), as ``{filename: contents}``;
* :func:`comparison.simulators.run_liggghts` in the work directory;
* :func:`comparison.liggghts.io.parse_dump` (dump file -> DataFrame) and
  :func:`contact_frame` (dump frame -> the ``contact.csv`` history), both pure.

Output timing (checked in LIGGGHTS 3.8.0's ``Verlet::run`` and by
``tests/test_contact_liggghts.py``). One step ``n`` runs: ``initial_integrate``
(v(n-1/2) = v(n-1) + a(n-1) dt/2, x(n) = x(n-1) + v(n-1/2) dt), neighbour/comm,
the pair force and ``fix wall/gran``/``fix gravity`` (``post_force``) from
x(n) and the *half-step* velocity v(n-1/2), ``final_integrate`` (v(n) =
v(n-1/2) + a(n) dt/2), then output. So a ``dump custom`` row written at step
``n`` holds x(n), the full-step v(n) and omega(n), and the force computed from
x(n) — exactly the row convention of ``contact.csv`` (time = n·dt). The damping
and tangential-history increment inside that force use v(n-1/2), as in YADE's
leapfrog, where the InteractionLoop at step n sees x(n) and v(n-1/2). Step 0 is
dumped by ``run``'s setup, whose force uses x(0), v(0) and does not advance the
shear history. The velocity-Verlet and leapfrog trajectories are the same
sequence x(n) when the initial velocity is given at t = 0 and no force acts at
t = 0 (LIGGGHTS reads v(0) and steps v(1/2) = v(0) + a(0) dt/2; YADE treats the
initial velocity as v(-1/2)); with a force at t = 0 (gravity, an initial
overlap) the two start half a step apart.

The contact force on sphere 1 is its dumped per-atom force minus m·g (only one
contact exists); ``normal_force`` = F·n with n from body 2's centre (or the wall
plane) to sphere 1, positive repulsive; ``tangential_force`` = |F − (F·n)n|.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from comparison.config.errors import ReadError, SimulationFailed
from comparison.contact import layout
from comparison.contact.runner import ContactRun, expected_columns
from comparison.contact.scenario import Scenario
from comparison.inputs.geometry import planes
from comparison.liggghts import deck as lr
from comparison.liggghts.io import check_run, parse_dump
from comparison.simulators import run_liggghts

DECK = "in.contact"
DATA = "data.particles"
WALL_STL = "wall.stl"
DUMP = "dump.contact"
LOG = "liggghts.log"
#: Columns of the ``dump custom`` (the force is the total per-atom force, gravity included).
DUMP_COLUMNS = (
    "id", "type", "x", "y", "z", "vx", "vy", "vz",
    "omegax", "omegay", "omegaz", "fx", "fy", "fz", "mass", "radius",
)  # fmt: skip
#: Each float of the dump with 17 significant digits: doubles round-trip exactly.
DUMP_FORMAT = " ".join(["%d", "%d"] + ["%.17g"] * (len(DUMP_COLUMNS) - 2))


# ------------------------------------------------------------------ rendering


def model_of(scenario: Scenario) -> lr.GranularModel:
    """The scenario's contact model (``limitForce on`` with ``clip_normal_force``)."""
    return lr.granular_model(
        scenario.law,
        scenario.friction_cap,
        scenario.cohesion_energy_density,
        clip=scenario.clip_normal_force,
    )


def check_runnable(scenario: Scenario) -> None:
    """Geometric checks the schema cannot make; raises :class:`SimulationFailed`."""
    s1 = scenario.bodies[0]
    wall = layout.wall(scenario)
    if wall is not None:
        n, _, _ = planes.plane_basis(wall.normal)
        dist = float(np.dot(np.subtract(s1.position, wall.point), n))
        if not dist > 0.0:
            raise SimulationFailed(
                f"sphere 1 starts on the wrong side of the wall (signed distance {dist!r} m); "
                "the wall normal must point towards the sphere"
            )
        if dist <= 0.5 * s1.radius:
            raise SimulationFailed(
                f"sphere 1 starts with its centre {dist!r} m from the wall, overlap deeper "
                "than half its radius; start it further away"
            )
    else:
        s2 = scenario.bodies[1]
        d = float(np.linalg.norm(np.subtract(s1.position, s2.position)))
        if not d > 0.5 * (s1.radius + s2.radius):
            raise SimulationFailed(
                f"the spheres start {d!r} m apart, overlapping by more than half the sum "
                "of their radii; start them further apart"
            )


def _box(scenario: Scenario, extra_points: np.ndarray | None) -> lr.Box:
    spheres = layout.spheres(scenario)
    rmax = max(b.radius for b in spheres)
    reach = layout.speed_bound(scenario) * scenario.duration
    pts = [
        np.asarray(b.position, float) + s * (reach + 2.0 * rmax)
        for b in spheres
        for s in (-1.0, 1.0)
    ]
    if extra_points is not None:
        pts.extend(np.asarray(extra_points, float).reshape(-1, 3))
    return lr.Box.around(np.array(pts), 2.0 * rmax)


def render(scenario: Scenario, *, wall_cohesion: bool = False) -> dict[str, str]:
    """The input set ``{filename: contents}`` of a contact scenario.

    Atom types: body i is type i + 1 (sphere 1 type 1; sphere 2 or the wall type
    2), each with its material's Young's modulus and Poisson's ratio;
    restitution, friction and the cohesion energy density are the scenario's for
    every type pair. The wall is a ``fix mesh/surface`` of ``wall.stl`` with
    ``fix wall/gran`` without cohesion unless ``wall_cohesion`` (then with the
    same cohesion model and energy density as the spheres). With the scenario's
    ``clip_normal_force`` both the pair style and the wall get ``limitForce on``.
    """
    check_runnable(scenario)
    model = model_of(scenario)
    sched = layout.schedule(scenario)
    mats = [scenario.materials[b.material] for b in scenario.bodies]
    young = [m.young for m in mats]
    wall = layout.wall(scenario)
    files: dict[str, str] = {}
    walls: list[str] = []
    mesh_points = None
    if wall is not None:
        centre, half = layout.wall_square(scenario)
        files[WALL_STL] = planes.square_mesh_stl(tuple(centre), wall.normal, half, name="wall")
        mesh_points, _ = planes.square_mesh_vertices(tuple(centre), wall.normal, half)
        walls = [
            f"fix             wall all mesh/surface file {WALL_STL} type 2",
            model.wall_gran("wall_contact", ["wall"], cohesion=wall_cohesion),
        ]
    body_forces = []
    g = float(np.linalg.norm(scenario.gravity))
    if g > 0.0:
        body_forces.append(
            f"fix             gravity all gravity {lr.fmt(g)} vector {lr.fmt_seq(scenario.gravity)}"
        )
    atoms = [
        lr.Atom(
            i + 1,
            i + 1,
            b.radius,
            scenario.materials[b.material].density,
            b.position,
            b.velocity,
            b.angular_velocity,
        )
        for i, b in enumerate(layout.spheres(scenario))
    ]
    rmin = min(a.radius for a in atoms)
    title = (
        f"contact scenario: law {scenario.law}, cap {model.cap}, "
        f"{'sphere-wall' if wall is not None else 'sphere-sphere'}"
    )
    files[DATA] = lr.data_file(atoms, len(mats), _box(scenario, mesh_points), title)
    deck = lr.render_template(
        "contact.in.j2",
        title=title,
        hardness=lr.hardness_lines(young),
        data_file=DATA,
        skin=lr.fmt(0.5 * rmin),
        materials=lr.material_lines(
            young,
            [m.poisson for m in mats],
            restitution=scenario.restitution,
            friction=scenario.friction,
            cohesion_energy_density=model.energy_density if model.cohesion else None,
        ),
        pair_style=model.pair_style(),
        dt=lr.fmt(scenario.dt),
        walls=walls,
        body_forces=body_forces,
        dump_id="history",
        dump_every=sched.every,
        dump_file=DUMP,
        dump_columns=" ".join(DUMP_COLUMNS),
        dump_format=DUMP_FORMAT,
        thermo_every=max(sched.every, sched.steps // 10 // sched.every * sched.every),
        steps=sched.steps,
    )
    return {DECK: deck, **files}


# ------------------------------------------------------------------ parsing


def contact_frame(dump: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    """The ``contact.csv`` history from a parsed dump (see the module doc).

    Raises :class:`ReadError` if the dump does not hold exactly the expected
    snapshots (steps 0, every, ..., steps) of every sphere.
    """
    sched = layout.schedule(scenario)
    spheres = layout.spheres(scenario)
    want = np.arange(sched.rows + 1, dtype=np.int64) * sched.every
    per_atom = {}
    for k in range(1, len(spheres) + 1):
        a = dump[dump["id"] == k].sort_values("step")
        if not np.array_equal(a["step"].to_numpy(), want):
            raise ReadError(
                f"atom {k}: dump has {len(a)} snapshots, expected steps "
                f"0..{sched.steps} every {sched.every} ({len(want)} rows)"
            )
        per_atom[k] = a.reset_index(drop=True)
    a1 = per_atom[1]
    x1 = a1[["x", "y", "z"]].to_numpy()
    g = np.asarray(scenario.gravity, float)
    force = a1[["fx", "fy", "fz"]].to_numpy() - a1["mass"].to_numpy()[:, None] * g
    r1 = spheres[0].radius
    wall = layout.wall(scenario)
    if wall is None:
        x2 = per_atom[2][["x", "y", "z"]].to_numpy()
        d = x1 - x2
        dist = np.linalg.norm(d, axis=1)
        normal = d / dist[:, None]
        overlap = r1 + spheres[1].radius - dist
    else:
        n, _, _ = planes.plane_basis(wall.normal)
        normal = np.broadcast_to(n, x1.shape)
        overlap = r1 - (x1 - np.asarray(wall.point, float)) @ n
    touching = overlap > 0.0
    fn = np.einsum("ij,ij->i", force, normal)
    ft = np.linalg.norm(force - fn[:, None] * normal, axis=1)
    out = {
        "time": want * scenario.dt,
        "overlap": np.where(touching, overlap, 0.0),
        "normal_force": np.where(touching, fn, 0.0),
        "tangential_force": np.where(touching, ft, 0.0),
    }
    for k, a in per_atom.items():
        for src, dst in (
            ("x", "x"),
            ("y", "y"),
            ("z", "z"),
            ("vx", "vx"),
            ("vy", "vy"),
            ("vz", "vz"),
            ("omegax", "wx"),
            ("omegay", "wy"),
            ("omegaz", "wz"),
        ):
            out[f"{dst}{k}"] = a[src].to_numpy()
    return pd.DataFrame(out)


# ------------------------------------------------------------------ running


def simulate(
    scenario: Scenario,
    workdir: str | Path,
    *,
    wall_cohesion: bool = False,
    timeout: float = 600.0,
) -> ContactRun:
    """Render, write and run ``scenario`` in ``workdir``; return the history and meta.

    Raises :class:`SimulationFailed` (with the reason and the log path) if the
    scenario cannot be run, LIGGGHTS exits non-zero or writes ``ERROR``, the dump
    is incomplete, or the history holds a non-finite value.
    """
    workdir = Path(workdir).resolve()  # the simulator runs in it: absolute paths only
    files = render(scenario, wall_cohesion=wall_cohesion)
    lr.write_files(files, workdir)
    log = workdir / LOG
    dump_path = workdir / DUMP
    dump_path.unlink(missing_ok=True)
    outcome = run_liggghts(workdir / DECK, workdir, log=log, timeout=timeout)
    check_run(outcome.returncode, log)
    try:
        dump = parse_dump(dump_path)
        frame = contact_frame(dump, scenario)
    except ReadError as err:
        raise SimulationFailed(f"unusable LIGGGHTS output: {err}", log=str(log)) from None
    finite = np.isfinite(dump.drop(columns=["step", "id", "type"]).to_numpy()).all(axis=1)
    finite_rows = np.isfinite(frame[expected_columns(scenario)].to_numpy()).all(axis=1)
    if not (finite.all() and finite_rows.all()):
        steps = np.concatenate(
            [
                dump["step"].to_numpy()[~finite],
                np.flatnonzero(~finite_rows) * layout.schedule(scenario).every,
            ]
        )
        step = int(steps.min())
        raise SimulationFailed(
            f"non-finite value in the LIGGGHTS output from step {step} "
            f"(t = {step * scenario.dt!r} s; timestep too large?)",
            log=str(log),
        )
    model = model_of(scenario)
    details = model.meta(wall_cohesion=wall_cohesion if layout.wall(scenario) else None)
    return ContactRun(frame, layout.run_meta(scenario, "liggghts", model.cap, details,
                                             outcome.wall_time))


def simulate_many(
    items: Sequence[tuple[Scenario, str | Path]], *, timeout: float = 600.0
) -> list[ContactRun | SimulationFailed]:
    """Each ``(scenario, workdir)`` run by :func:`simulate` in turn, as the runner runs
    one (the scenario's ``wall_cohesion``): its run, or the :class:`SimulationFailed` it
    raised (a LIGGGHTS process each: its start is cheap)."""
    out: list[ContactRun | SimulationFailed] = []
    for scenario, workdir in items:
        try:
            out.append(simulate(scenario, workdir, wall_cohesion=scenario.wall_cohesion,
                                timeout=timeout))
        except SimulationFailed as err:
            out.append(err)
    return out
