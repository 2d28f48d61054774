"""Forces of one frozen state in YADE 2023.02a (the YADE side of ``cohesion-study frozen``).

Run by :mod:`comparison.diagnostics.frozen` through ``yade_scripts/frozen.py``::

    yade -n -x yade_scripts/frozen.py JOBDIR --state FILE --gap G --out DIR [--steps N]

The scene is the job's compaction scene (:class:`comparison.yade.scene.Scene` in mode
``from_settled`` with ``--state`` as the initial state: the same particles, materials,
contact model, callback and die), with the upper punch moved to the gap ``G`` and
the ``NewtonIntegrator`` taken out, so that nothing moves: ``N`` steps (default 1) of
the job's timestep then evaluate the contact forces of exactly that state, each step
adding v_t·dt to every contact's tangential history (the ``ForceResetter`` runs first,
so the forces read after the last step are that step's). The same is done a second
time without the die (:meth:`~comparison.yade.scene.Scene.remove_matrix`): the
difference of the two is each particle's die-wall force, whatever the die's contact
model.

Output in DIR: ``yade_forces.csv`` and ``yade_forces_nodie.csv`` (id, fx, fy, fz, tx,
ty, tz: the total force and torque on each particle, exact floats) and
``yade_frozen.json`` (punch and lower-punch z forces of both passes, the punch
position, interaction counts, the contact model). Exit codes as the compaction
script's (:mod:`comparison.yade.exits`).

With ``--hold N`` (the YADE side of ``cohesion-study hold``, :mod:`comparison.diagnostics.hold`)
the same scene integrates instead, the punches held at the gap: ``--rest-steps M`` steps
at ``--rest-timestep`` (the state comes to rest and builds its contact histories), then
``N`` steps at ``--timestep``. Output: ``yade_rest.csv`` (the state after the rest
steps, :data:`~comparison.formats.SNAPSHOT_COLUMNS`), ``yade_hold.csv`` (step,
kinetic_energy_translational, kinetic_energy_rotational every :data:`HOLD_EVERY` steps
of the hold, from its start) and ``yade_hold.json`` (the punch force at the end).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from comparison.formats import SNAPSHOT_COLUMNS
from comparison.io import write_json_atomic
from comparison.yade.exits import InputProblem
from comparison.yade.io import write_csv
from comparison.yade.options import parse_options
from comparison.yade.scene import Scene

FORCE_COLUMNS = ["id", "fx", "fy", "fz", "tx", "ty", "tz"]
#: Steps between two kinetic-energy rows of a hold.
HOLD_EVERY = 10
HOLD_COLUMNS = ["step", "kinetic_energy_translational", "kinetic_energy_rotational"]


def parse(argv: list[str]) -> argparse.Namespace:
    """The options of ``yade_scripts/frozen.py``; bad values raise InputProblem."""
    p = argparse.ArgumentParser(prog="frozen.py",
                                description="Forces of one frozen state in YADE 2023.02a "
                                "(the YADE side of ``cohesion-study frozen``).")
    p.add_argument("jobdir")
    p.add_argument("--state", required=True, help="state CSV (comparison.formats.SETTLED_COLUMNS)")
    p.add_argument("--gap", required=True, type=float, help="upper punch face height [m]")
    p.add_argument("--out", required=True)
    p.add_argument("--steps", type=int, default=1, help="frozen steps (histories build up)")
    p.add_argument("--hold", type=int, default=0, help="integrate N steps, punches held")
    p.add_argument("--rest-steps", dest="rest_steps", type=int, default=0)
    p.add_argument("--rest-timestep", dest="rest_timestep", type=float, default=None)
    p.add_argument("--timestep", type=float, default=None, help="the hold's timestep [s]")
    args = p.parse_args(argv)
    if args.steps < 1:
        raise InputProblem(f"--steps must be >= 1 (got {args.steps})")
    if args.hold < 0 or args.rest_steps < 0:
        raise InputProblem("--hold and --rest-steps must be >= 0")
    for key in ("rest_timestep", "timestep"):
        value = getattr(args, key)
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise InputProblem(f"--{key.replace('_', '-')} must be a positive time (got {value!r})")
    if not (math.isfinite(args.gap) and args.gap > 0.0):
        raise InputProblem(f"--gap must be a positive length (got {args.gap!r})")
    return args


def face_z(job: Scene) -> float:
    """Height of the upper punch face the particles touch.

    Mesh walls (the default) read the STL text in double precision and follow the
    punch facets' displacement: ``job.punch_z()``. YADE's own facets (``--surfaces stl``)
    come from ``ymport.stl``, which reads single precision (0.01 becomes
    0.009999999776482582): their vertices.
    """
    from yade import O

    if job.opts.surfaces == "mesh":
        return float(job.punch_z())
    z = []
    for i in job.stl["upper_punch"]:
        b = O.bodies[i]
        z += [b.state.pos[2] + (b.state.ori * v)[2] for v in b.shape.vertices]
    if max(z) - min(z) > 1e-12:
        raise InputProblem(f"the upper punch face is not flat ({min(z)!r}..{max(z)!r})")
    return math.fsum(z) / len(z)


def _scene_at_gap(args: argparse.Namespace) -> Scene:
    """The job's scene from the state, the upper punch face at the gap, at rest."""
    from yade import O, Vector3

    opts = parse_options([args.jobdir, "--mode", "from_settled", "--initial-state", args.state])
    job = Scene(opts)
    job.build()
    # the face the particles touch goes to the gap exactly (see face_z)
    dz = args.gap - face_z(job)
    for i in job.punch.ids:
        O.bodies[i].state.pos += Vector3(0.0, 0.0, dz)
    if abs(face_z(job) - args.gap) > 1e-14 * args.gap:
        raise RuntimeError(f"punch face at {face_z(job)!r}, expected {args.gap!r}")
    job.punch.velocity = 0.0
    return job


def hold(args: argparse.Namespace, out: Path) -> None:
    """The rest steps, then the hold; write the rest state, the energies, the punch force."""
    from yade import O

    job = _scene_at_gap(args)
    O.dt = args.rest_timestep or job.plan["dt"]
    if args.rest_steps:
        O.run(args.rest_steps, True)
    rest = []
    for i, pid in enumerate(job.particle_ids):
        st = O.bodies[i].state
        rest.append([pid, O.bodies[i].shape.radius, *st.pos, *st.vel])
    write_csv(out / "yade_rest.csv", list(SNAPSHOT_COLUMNS), rest)
    O.dt = args.timestep or job.plan["dt"]
    rows = [[0, *job.kinetic_energies()]]
    for step in range(HOLD_EVERY, args.hold + 1, HOLD_EVERY):
        O.run(HOLD_EVERY, True)
        job.check_and_park(step)
        rows.append([step, *job.kinetic_energies()])
    write_csv(out / "yade_hold.csv", HOLD_COLUMNS, rows)
    write_json_atomic(out / "yade_hold.json", {
        "punch_force": job.wall_force_z("upper_punch"), "rest_timestep": args.rest_timestep,
        "rest_steps": args.rest_steps, "timestep": O.dt, "steps": rows[-1][0],
        "escaped": job.escaped})


def evaluate(args: argparse.Namespace, *, die: bool) -> tuple[list[list[Any]], dict[str, Any]]:
    """Build the scene, freeze it, run the steps; per-particle forces and the punch forces."""
    from yade import O, Vector3

    job = _scene_at_gap(args)
    if not die:
        job.remove_matrix()
    # nothing moves: no NewtonIntegrator (then the collider needs exact bounds, verletDist
    # 0: it cannot see motion); the callback reads the bodies' velocities
    O.engines = [e for e in O.engines if type(e).__name__ != "NewtonIntegrator"]
    job.collider.verletDist = 0.0
    if job.callback is not None:
        job.callback.positions_frozen = True
    O.dt = job.plan["dt"]
    x0 = [Vector3(O.bodies[i].state.pos) for i in range(len(job.particle_ids))]
    for _ in range(args.steps):
        O.step()
        # the NewtonIntegrator syncs the per-thread forces; without it the ForceResetter
        # does not clear what was never synced and the forces add up over the steps
        O.forces.f(0, sync=True)
    rows = []
    for i, pid in enumerate(job.particle_ids):
        f, t = O.forces.f(i), O.forces.t(i)
        rows.append([pid, f[0], f[1], f[2], t[0], t[1], t[2]])
        if O.bodies[i].state.pos != x0[i]:
            raise RuntimeError(f"particle {pid} moved during the frozen steps")
    info = {
        "punch_force": job.wall_force_z("upper_punch"),
        "lower_punch_force": 0.0 - job.wall_force_z("lower_punch"),
        "punch_z": face_z(job),
        "steps": args.steps,
        "dt": O.dt,
        "interaction_counts": job.interaction_counts(),
        "contact_model": job.model.describe(),
        "surfaces": job.opts.surfaces,
    }
    return rows, info


def main(argv: list[str]) -> None:
    """Both passes (with and without the die); write the forces and the account."""
    args = parse(argv)
    args.jobdir = str(Path(args.jobdir).resolve())
    args.state = str(Path(args.state).resolve())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.hold:
        hold(args, out)
        print(f"[hold] {args.rest_steps} rest step(s), {args.hold} held step(s): {out}", flush=True)
        return
    result: dict[str, Any] = {}
    rows: list[list[Any]] = []
    for die, name in ((True, "yade_forces.csv"), (False, "yade_forces_nodie.csv")):
        rows, info = evaluate(args, die=die)
        write_csv(out / name, FORCE_COLUMNS, rows)
        result["with_die" if die else "without_die"] = info
    write_json_atomic(out / "yade_frozen.json", result)
    print(f"[frozen] {len(rows)} particles, {args.steps} frozen step(s): {out}", flush=True)
