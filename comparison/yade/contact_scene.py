"""Two-body contact scenarios inside YADE (``yade_scripts/contact.py SCENARIO.json WORKDIR
[...]``): one, or several in turn in one process (:func:`run_batch`).

SCENARIO.json is written by :mod:`comparison.yade_backend.contact` (the
resolved scenario plus the derived run numbers: output schedule, wall facets).
Writes ``WORKDIR/<raw_output>`` (one row per output step: step, sphere states
at that step, the contact force on each sphere, and diagnostics of YADE's
Hertz–Mindlin interaction) and ``WORKDIR/<summary>`` (callback cost, wall
time). Any error, or a non-finite value, ends the run with a non-zero code.

Timing (YADE's leapfrog, see :mod:`comparison.yade_backend.contact`): the recorder runs at step n
between the cohesion callback and the NewtonIntegrator, so it sees x(n), the
complete contact force F(n) computed from x(n), and v(n-1/2); it writes
v(n) = v(n-1/2) + (F(n)/m + g) dt/2 (and omega likewise). At step 0 the
initial velocity is v(0); after recording, the recorder sets the stored
velocity to v(0) - a(0) dt/2, so that the integrator's v(1/2) = v(0) +
a(0) dt/2 is velocity Verlet's (LIGGGHTS's) first half-step. At step 0 it also
takes back the shear increment Mindlin made for a contact that exists at t = 0
(:func:`_undo_first_shear_increment`).

The model is a study's (:class:`comparison.yade.model.ContactModel` from the scenario's
interaction switches, as :mod:`comparison.yade.scene` builds a job's): the document's
``run`` section carries ``secant_shear`` (the scenario's ``yade_secant_shear``),
``unclip_normal`` (not ``clip_normal_force``) and ``wall_cohesion``. A wall meets the
sphere as a study's walls do by default (``--surfaces mesh``): a LIGGGHTS mesh of the
two triangles, computed by the cohesion callback (:class:`comparison.yade.walls.MeshWall`,
LIGGGHTS's contact and shear history); no YADE body stands for it, and the diagnostics
columns count its contact in ``n_contacts`` only.

Private test hooks, keys of the document's ``run`` section that the harness's
``cohesion-study contact`` never writes: ``yade_facets`` (the wall as two YADE facets,
whose contact YADE's Mindlin rules give: incremental history, YADE's cap; what the
scenarios ran before they took the study's walls; the backend's ``simulate(...,
yade_facets=True)``), ``avoid_granular_ratcheting`` (YADE's default sphere–sphere
kinematics, a negative control) and ``liggghts_shear_history``
(:class:`LiggghtsShearHistory`, a positive control on YADE's facets; it rewrites YADE's
own interactions, so with it the callback leaves the sphere–facet contacts to YADE).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from comparison.io import write_json_atomic
from comparison.layout import YADE_LOG_FILE
from comparison.yade import engines as yc
from comparison.yade import mesh as mesh_mod
from comparison.yade import walls as walls_mod
from comparison.yade.io import write_csv
from comparison.yade.model import DEFAULT_SKIN_RADII, ContactModel

#: Columns of each sphere in a raw row (suffixed 1, 2), then the diagnostics of sphere 1's
#: contacts (YADE's Hertz–Mindlin state).
BODY = ("x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "fx", "fy", "fz", "tx", "ty", "tz")
DIAGNOSTICS = ("n_contacts", "hertz_normal", "shear_elastic", "shear_force", "sliding")
#: How a batched scenario's log ends when it failed (then ``: TYPE: MESSAGE``).
BATCH_ERROR = "[contact] ERROR"


class Recorder:
    """Writes one row every ``every`` steps; converts v(0) to v(-1/2) at step 0."""

    def __init__(
        self, sphere_ids: Sequence[int], every: int, dt: float, gravity: Sequence[float]
    ) -> None:
        from yade import Vector3

        #: the cohesion callback, whose sphere pairs the diagnostics read (None: YADE's)
        self.callback: Any = None
        self.ids = list(sphere_ids)
        self.every = int(every)
        self.dt = float(dt)
        self.g = Vector3(*gravity)
        self.rows: list[list[Any]] = []

    def __call__(self) -> None:
        from yade import O

        step = O.iter
        if step == 0:
            _undo_first_shear_increment()
        if step % self.every == 0:
            self.rows.append(self.row(step))
        if step == 0:
            for i in self.ids:
                b = O.bodies[i]
                st = b.state
                st.vel = st.vel - (O.forces.f(i) / st.mass + self.g) * (0.5 * self.dt)
                st.angVel = st.angVel - _div(O.forces.t(i), st.inertia) * (0.5 * self.dt)

    def row(self, step: int) -> list[Any]:
        """Step, then position, v, omega, force, torque of each sphere, then diagnostics."""
        from yade import O

        out: list[Any] = [step]
        half = 0.0 if step == 0 else 0.5 * self.dt
        for i in self.ids:
            st = O.bodies[i].state
            f = O.forces.f(i)
            t = O.forces.t(i)
            v = st.vel + (f / st.mass + self.g) * half
            w = st.angVel + _div(t, st.inertia) * half
            for vec in (st.pos, v, w, f, t):
                out.extend((vec[0], vec[1], vec[2]))
        diag = _diagnostics(self.ids[0])
        if self.callback is not None:  # sphere-sphere contacts are the callback's
            pair = self.callback.pair_state(self.ids[0])
            walls = sum(w.n_contacts for w, _, _ in self.callback.mesh_walls.values())
            diag = [diag[0] + pair[0] + walls, diag[1] + pair[1], diag[2] + pair[2],
                    diag[3] + pair[3], max(diag[4], pair[4])]  # fmt: skip
        out.extend(diag)
        return out


class LiggghtsShearHistory:
    """Test hook: LIGGGHTS's tangential history in place of Mindlin's (a positive control).

    ``tangential_model_history.h``: s += v_t dt with the normal part projected out,
    elastic force k_t(δ_n)·s (secant), cap on the elastic part, rescaled with
    s = F/k_t when sliding, tangential damping added while sticking. YADE's Mindlin
    increments the force instead (tangent). Runs after the InteractionLoop and the
    cohesion callback, keeps s per interaction, and replaces the shear force YADE
    applied (force and torque at the contact point) by this one. The cap is YADE's,
    tan(phi)·|F_n| of the interaction: exact with YADE's own cap and the callback's
    "tan" mode, with the clipped normal force (``clip_normal_force: true``).
    """

    def __init__(self, beta: float) -> None:
        self.beta = float(beta)
        self.shear: dict[tuple[int, int], Any] = {}

    def __call__(self) -> None:
        from yade import O, Vector3

        dt = O.dt
        live = {}
        for inter in O.interactions:
            if not inter.isReal:
                continue
            key = (inter.id1, inter.id2)
            geom, phys = inter.geom, inter.phys
            n = geom.normal
            inc = geom.shearInc  # (v2 - v1)_t dt at the contact point
            s = self.shear.get(key)
            if s is None:  # LIGGGHTS's step-0 force does not advance the history
                s = Vector3(0, 0, 0) if O.iter == 0 else -inc
            else:
                s = s - inc
            s = s - n * s.dot(n)
            ks = phys.ks
            elastic = s * ks  # YADE's sign: the force on id1 is -shearForce
            cap = phys.normalForce.norm() * phys.tangensOfFrictionAngle
            if elastic.norm() > cap:
                elastic = elastic * (cap / elastic.norm())
                s = elastic / ks
                force = Vector3(elastic)
                sliding = True
            else:
                m = [O.bodies[i].state.mass if O.bodies[i].dynamic else 0.0 for i in key]
                mbar = m[0] * m[1] / (m[0] + m[1]) if min(m) > 0.0 else max(m)
                force = elastic - inc * (2.0 * math.sqrt(mbar * ks) * self.beta / dt)
                sliding = False
            live[key] = s
            change = Vector3(phys.shearForce) - force  # on id1: -shearForce -> -force
            cp = geom.contactPoint
            for body_id, sign in ((inter.id1, 1.0), (inter.id2, -1.0)):
                O.forces.addF(body_id, change * sign)
                O.forces.addT(body_id, (cp - O.bodies[body_id].state.pos).cross(change * sign))
            phys.shearElastic = elastic
            phys.shearForce = force
            phys.isSliding = sliding
        self.shear = live


def _undo_first_shear_increment() -> None:
    """At step 0: take back the shear increment YADE's Mindlin made (LIGGGHTS makes none).

    A contact that exists at t = 0 gets its first elastic shear increment
    -k_s(δ) v(0) dt in YADE's step 0; LIGGGHTS's setup force at step 0 does not
    advance the shear history (its first increment, with v(1/2), comes at step
    1, as YADE's second). So here, after YADE's InteractionLoop of step 0, the
    elastic part is removed from the force and torque YADE applied (at the
    contact point) and the shear history is zeroed: the damping part of the
    force, the step-0 force LIGGGHTS applies, stays. A contact YADE slid at
    step 0 (cap below |k_s v(0) dt|) is left alone.
    """
    from yade import O, Vector3

    zero = Vector3(0, 0, 0)
    for inter in O.interactions:
        if not inter.isReal:
            continue
        p = inter.phys
        if p.isSliding:
            continue
        se = Vector3(p.shearElastic)
        cp = inter.geom.contactPoint
        # YADE applied -shearForce on id1 and +shearForce on id2 at the contact point
        for body_id, sign in ((inter.id1, 1.0), (inter.id2, -1.0)):
            body = O.bodies[body_id]
            O.forces.addF(body_id, se * sign)
            O.forces.addT(body_id, (cp - body.state.pos).cross(se * sign))
        p.shearForce = p.shearForce - se
        p.shearElastic = zero
        p.usElastic = zero
        p.usTotal = zero


def _div(a: Any, b: Any) -> Any:
    """Component-wise a / b of two Vector3."""
    from yade import Vector3

    return Vector3(a[0] / b[0], a[1] / b[1], a[2] / b[2])


def _diagnostics(body_id: int) -> list[Any]:
    """YADE's Hertz–Mindlin state of sphere 1's contacts (one contact in these scenarios)."""
    from yade import O, Vector3

    inters = O.interactions.withBody(body_id)
    fn = 0.0
    se = Vector3(0, 0, 0)
    sf = Vector3(0, 0, 0)
    sliding = 0
    for inter in inters:
        p = inter.phys
        fn += p.normalForce.norm()
        se += p.shearElastic
        sf += p.shearForce
        sliding = max(sliding, int(p.isSliding))
    return [len(inters), fn, se.norm(), sf.norm(), sliding]


def main(argv: list[str]) -> None:
    """Run the scenarios of ``argv`` = [script, SCENARIO.json, WORKDIR, ...]; write each
    one's output in its WORKDIR.

    One pair: the scenario runs as the process (an error ends it with a traceback and a
    non-zero status). Several pairs: a batch (:func:`run_batch`).
    """
    pairs = argv[1:]
    if not pairs or len(pairs) % 2:
        raise SystemExit("usage: yade -n -x contact.py SCENARIO.json WORKDIR "
                         "[SCENARIO.json WORKDIR ...]")
    if len(pairs) == 2:
        run_scenario(Path(pairs[0]), Path(pairs[1]))
    else:
        items = [(Path(a), Path(b)) for a, b in zip(pairs[::2], pairs[1::2], strict=True)]
        failed = run_batch(items)
        if failed:
            raise SystemExit(1)


def run_batch(items: Sequence[tuple[Path, Path]]) -> int:
    """Run each (SCENARIO.json, WORKDIR) in turn in this process; returns how many failed.

    Each scenario starts from a reset scene (``O.reset()``) and writes what a scenario
    run alone writes; the process's output (standard output and error, YADE's own
    messages included) goes to the log a YADE run has in its WORKDIR
    (:data:`comparison.layout.YADE_LOG_FILE`) while it runs. A scenario
    that raises ends its log with its traceback and a ``[contact] ERROR: ...`` line, and
    the batch goes on with the next. The harness tells the three ends apart by the
    files: a summary (done), a log with that line (failed), a log without it (running
    when the process ended), no log (not reached).
    """
    import os
    import sys
    import traceback

    from yade import O

    failed = 0
    saved = (os.dup(1), os.dup(2))
    try:
        for scenario, workdir in items:
            O.reset()
            sys.stdout.flush()
            sys.stderr.flush()
            with open(Path(workdir) / YADE_LOG_FILE, "w") as log:
                os.dup2(log.fileno(), 1)
                os.dup2(log.fileno(), 2)
                try:
                    run_scenario(scenario, Path(workdir))
                except Exception as err:  # recorded in its own log; the batch goes on
                    failed += 1
                    traceback.print_exc()
                    print(f"{BATCH_ERROR}: {type(err).__name__}: {err}", flush=True)
                finally:
                    sys.stdout.flush()
                    sys.stderr.flush()
                    os.dup2(saved[0], 1)
                    os.dup2(saved[1], 2)
    finally:
        for fd in saved:
            os.close(fd)
    O.reset()
    return failed


def run_scenario(scenario_json: Path, workdir: Path) -> None:
    """Run one scenario (its input document, written by the harness) in the current
    scene; write its raw output and summary in ``workdir``."""
    from yade import O, PyRunner, Vector3, utils

    import __main__

    t_start = time.perf_counter()
    cfg = json.loads(Path(scenario_json).read_text())
    sc = cfg["scenario"]
    run = cfg["run"]
    model = ContactModel(
        law=sc["law"],
        cohesion_energy_density=sc["cohesion_energy_density"],
        friction=sc["friction"],
        restitution=sc["restitution"],
        friction_cap=sc["friction_cap"],
        wall_cohesion=run["wall_cohesion"],
        unclip_normal=run["unclip_normal"],
        callback_cap=run["callback_cap"],
        secant_shear=bool(run["secant_shear"]),  # the scenario's yade_secant_shear
        # private test hook (the agreement tests' negative control): YADE's default
        # sphere-sphere kinematics instead of LIGGGHTS's; not in the scenario schema
        ratcheting=bool(run.get("avoid_granular_ratcheting", False)),
    )
    mats = {}

    def material(name: str, wall: bool) -> Any:
        key = (name, wall)
        if key not in mats:
            m = sc["materials"][name]
            mat = yc.frict_mat(
                model,
                m["young"],
                m["poisson"],
                m["density"],
                wall=wall,
                label=f"{name}-{'wall' if wall else 'particle'}",
            )
            O.materials.append(mat)
            mats[key] = mat
        return mats[key]

    spheres = [b for b in sc["bodies"] if b["shape"] == "sphere"]
    ids = []
    for b in spheres:
        body = utils.sphere(
            tuple(b["position"]), b["radius"], material=material(b["material"], False)
        )
        body.state.vel = Vector3(*b["velocity"])
        body.state.angVel = Vector3(*b["angular_velocity"])
        ids.append(O.bodies.append(body))
    facet_ids = []
    mesh_walls = []
    wall = run["wall"]
    # private test hooks: YADE's own facets for the wall (LiggghtsShearHistory needs them)
    yade_facets = bool(run.get("yade_facets") or run.get("liggghts_shear_history"))
    if wall is not None:
        verts = wall["vertices"]
        if yade_facets:
            wmat = material(sc["bodies"][1]["material"], True)
            for face in wall["faces"]:
                tri = [tuple(verts[k]) for k in face]
                facet_ids.append(O.bodies.append(utils.facet(tri, fixed=True, material=wmat)))
        else:  # a study's wall: LIGGGHTS's mesh contact, computed by the callback
            m = sc["materials"][sc["bodies"][1]["material"]]
            triangles = np.array([[verts[k] for k in face] for face in wall["faces"]], float)
            mesh = walls_mod.MeshWall(
                "wall", mesh_mod.topology(triangles), model.wall_material(m["young"], m["poisson"]),
                DEFAULT_SKIN_RADII * min(b["radius"] for b in spheres),
            )  # fmt: skip
            mesh_walls.append((mesh, None))

    recorder = Recorder(ids, run["every"], sc["dt"], sc["gravity"])
    __main__._contact_recorder = recorder
    extra = [PyRunner(command="_contact_recorder()", iterPeriod=1, initRun=True, label="recorder")]
    callback_facets = facet_ids
    if run.get("liggghts_shear_history"):  # private test hook, not in the scenario schema
        __main__._contact_shear = LiggghtsShearHistory(model.beta)
        extra.insert(0, PyRunner(command="_contact_shear()", iterPeriod=1, initRun=True))
        # the hook rewrites YADE's own interactions: YADE keeps the sphere–facet contacts
        if facet_ids and (model.k_wall > 0.0 or model.unclip_normal):
            raise ValueError("liggghts_shear_history needs clipped walls without cohesion")
        callback_facets = []
    engines, callback = yc.install(
        model,
        [b["radius"] for b in spheres],
        facet_ids=callback_facets,
        gravity=sc["gravity"],
        extra_engines=extra,
        mesh_walls=mesh_walls,
    )
    if callback is not None:  # LIGGGHTS's step 0 makes no shear increment
        callback.skip_first_increment = True
        recorder.callback = callback
    # the same hook for YADE's own sphere contacts (a scene without a callback)
    ratcheting = run.get("avoid_granular_ratcheting")
    if ratcheting is not None:
        loop = next(e for e in engines if type(e).__name__ == "InteractionLoop")
        for functor in loop.geomDispatcher.functors:
            if type(functor).__name__ == "Ig2_Sphere_Sphere_ScGeom":
                functor.avoidGranularRatcheting = bool(ratcheting)
    O.engines = engines
    O.dt = sc["dt"]
    steps = int(run["steps"])
    t0 = time.perf_counter()
    O.run(steps + 1, True)  # the row of step `steps` is written during that step
    wall_time = time.perf_counter() - t0

    header = ["step"]
    for k in range(1, len(ids) + 1):
        header.extend(f"{c}{k}" for c in BODY)
    header.extend(DIAGNOSTICS)
    bad = [r[0] for r in recorder.rows if not all(math.isfinite(v) for v in r)]
    write_csv(workdir / run["raw_output"], header, recorder.rows)
    if bad:
        raise RuntimeError(
            f"non-finite value in the YADE history from step {bad[0]} "
            f"(t = {bad[0] * sc['dt']!r} s): diverged (timestep too large, or bodies "
            "starting on top of each other?)"
        )
    summary = {
        "ok": True,
        "steps": steps,
        "rows": len(recorder.rows),
        "wall_time": wall_time,
        "engines": [type(e).__name__ for e in O.engines],
        "model": model.describe(),
        "materials": {
            f"{k[0]}-{'wall' if k[1] else 'particle'}": {
                "young": m.young,
                "poisson": m.poisson,
                "density": m.density,
                "frictionAngle": m.frictionAngle,
            }
            for k, m in mats.items()
        },
        "callback": callback.stats() if callback is not None else None,
        "facets": len(facet_ids),
        "mesh_walls": len(mesh_walls),
        # the scenario's own time in this process (its build, run and output): a
        # batch's share of the process
        "scenario_time": time.perf_counter() - t_start,
    }
    write_json_atomic(workdir / run["summary"], summary)
