"""The stage loop of one YADE compaction run and its raw output (``yade_scripts/compaction.py``).

The stages of ``derived.schedule``: settling (punch at rest), compaction (upper punch
at -v), retraction (+v), rest (the matrix facets are erased at its start). Stage
boundaries are the steps of the job's step plan (:mod:`comparison.yade.plan`, the
steps LIGGGHTS's deck runs); t = step * dt from the start of settling, also in mode
from_settled (which starts at the step where settling ended and first runs one step
with a vanishing dt so that its first row holds the settled bed's contact forces), so
times match the full schedule. The steps are run with ``O.step()`` in a loop:
``O.run(n, True)`` polls for its end every 40 ms, which cost more than the simulation
of a small job.

Settling until rest (``derived.settling.until == "rest"``, modes full and settle): the
kinetic energy of the spheres (translational + rotational) is computed at every check
step (``derived.settling``: every ``check_every`` steps from ``first_check`` to
``max_step``, the steps LIGGGHTS's deck checks at); settling ends at the first check
where it is at most ``kinetic_energy_threshold``, else at ``max_step``, and every later
stage starts that many steps earlier (the plan with the settled step). A from_settled
run starts at the step recorded in the ``settling.json`` beside its initial state.
``raw/settling.json`` (and ``yade_run.json``'s ``settling``) records the step, the row
time, the kinetic energy, the threshold and whether the bed was at rest.

Output (``comparison.measure.results``, columns from ``comparison.formats``):
``raw/timeseries.csv`` at every save interval, ``raw/snapshot_<name>.csv`` at the
exact steps of the snapshots, ``raw/settled.csv`` in mode settle, ``raw/yade_run.json``
(steps, loop wall time, engine timings, interaction counts at the snapshots, callback
statistics), ``vtk/`` with ``--vtk`` (spheres and facets at every save interval).
``punch_force`` is the z force on the upper punch (what the particles exert, positive
pushing the punch up); ``lower_punch_force`` is minus that sum on the lower punch
(positive pushing it down). Row times are k * save_interval, equal to step * dt within
an ulp (the numbers the LIGGGHTS backend writes).
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from comparison.formats import (
    SETTLED_COLUMNS,
    SNAPSHOT_COLUMNS,
    STRENGTH_COLUMNS,
    TIMESERIES_COLUMNS,
)
from comparison.inputs.process import speed_along
from comparison.inputs.schedule import settled_row_time, settling_end, settling_record
from comparison.inputs.strength import platen_force, strength_end, strength_record
from comparison.io import write_json_atomic
from comparison.layout import (
    RAW_TIMESERIES,
    SETTLED_FILE,
    SETTLING_FILE,
    STRENGTH_FILE,
    STRENGTH_STATE_COLUMNS,
    STRENGTH_STATES,
    snapshot_file,
)
from comparison.layout import YADE_RUN_FILE as RUN_FILE
from comparison.yade.exits import NonFinite
from comparison.yade.io import write_csv
from comparison.yade.options import parse_options
from comparison.yade.plan import plan, stage_at
from comparison.yade.scene import Scene


class CompactionRun(Scene):
    """The scene of one job, its stage loop (:meth:`run`) and what it writes."""

    def __init__(self, opts: argparse.Namespace, closed_servers: list[str] | None = None) -> None:
        super().__init__(opts)
        #: the remote servers the script closed (``yade_run.json``'s ``closed_servers``)
        self.closed_servers = list(closed_servers or [])
        self.iter_offset = 0
        #: wall time and steps of each stage (settling, compaction, ...)
        self.stage_times: dict[str, dict[str, float]] = {}
        self.rows: list[list[float]] = []
        self.counts: dict[str, dict[str, dict[str, int]]] = {}
        #: the diametral test: platen force at its checks, the particles at its saved
        #: rows, and how it ended (raw/strength.json)
        self.strength_forces: dict[int, float] = {}
        self.strength_states: list[list[float]] = []
        self.strength_done: dict[str, Any] | None = None

    def build(self) -> None:
        """The scene, and the VTK exporter with ``--vtk``.

        The callback predicts the spheres' states from its own forces
        (:meth:`~comparison.yade.callback.CohesionCallback.predict_states`: YADE's
        NewtonIntegrator bit for bit, checked every thousand steps): nothing but the
        callback moves a sphere here, and a call then reads no sphere from YADE.
        """
        super().build()
        if self.callback is not None:
            self.callback.predict_states()
        #: meshes taken out of the scene so far (process stages' removals)
        self.removed: set[str] = set()
        if self.opts.vtk:
            from yade import export

            (self.jobdir / "vtk").mkdir(exist_ok=True)
            self.vtk = export.VTKExporter(str(self.jobdir / "vtk" / "compaction"))
        else:
            self.vtk = None

    # ---------------------------------------------------------- output

    def record(self, step: int) -> None:
        """One timeseries row (TIMESERIES_COLUMNS); a non-finite value raises NonFinite."""
        ke_trans, ke_rot = self.kinetic_energies()  # at the full step, as LIGGGHTS's
        ke = ke_trans + ke_rot
        p = self.plan
        row = [
            step // p["save_every"] * p["save_interval"],  # = step * dt within an ulp
            self.punch_z(),
            self.wall_force_z("upper_punch"),
            0.0 - self.wall_force_z("lower_punch"),
            ke,
            ke_trans,
            ke_rot,
            int(self.active.sum()),
            self.contact_count(),
            self.bed_top(),
        ]
        if self.strength is not None:
            fa, fb = self.wall_force("platen_a", 0), self.wall_force("platen_b", 0)
            row += [
                self.platen_x("platen_b") - self.platen_x("platen_a"),
                platen_force(fa, fb),
                0.0 - fa,  # no "-0"
                fb,
                math.hypot(self.wall_force("lower_punch", 0), self.wall_force("lower_punch", 1)),
            ]
        if not all(math.isfinite(v) for v in row):
            raise NonFinite(f"non-finite measurement {row} at step {step}")
        self.rows.append(row)

    def snapshot(self, name: str) -> None:
        """``raw/snapshot_<name>.csv``: the active spheres (SNAPSHOT_COLUMNS)."""
        from yade import O

        rows = []
        for i in np.flatnonzero(self.active).tolist():
            s = O.bodies[i].state
            p, v = s.pos, s.vel
            rows.append(
                [self.particle_ids[i], float(self.radius[i]), p[0], p[1], p[2], v[0], v[1], v[2]]
            )
        write_csv(self.raw / snapshot_file(name), SNAPSHOT_COLUMNS, rows)

    def settled(self) -> None:
        """``raw/settled.csv``: the state a from_settled run starts from (SETTLED_COLUMNS)."""
        from yade import O

        rows = []
        for i in np.flatnonzero(self.active).tolist():
            s = O.bodies[i].state
            p, v, w = s.pos, s.vel, s.angVel
            rows.append(
                [self.particle_ids[i], float(self.radius[i]), self.density[i], self.material[i],
                 p[0], p[1], p[2], v[0], v[1], v[2], w[0], w[1], w[2]]
            )
        write_csv(self.raw / SETTLED_FILE, SETTLED_COLUMNS, rows)

    def export_vtk(self, step: int) -> None:
        """Spheres (with velocities) and the remaining facets to ``vtk/``."""
        from yade import O

        ids = np.flatnonzero(self.active).tolist()
        self.vtk.exportSpheres(
            ids=ids,
            numLabel=step,
            what={"velocity": "b.state.vel", "angular_velocity": "b.state.angVel"},
        )
        facets = [i for v in self.stl.values() for i in v if O.bodies[i] is not None]
        self.vtk.exportFacets(ids=facets, numLabel=step)

    def write_timeseries(self) -> None:
        """``raw/timeseries.csv``: the rows recorded so far."""
        columns = TIMESERIES_COLUMNS + (STRENGTH_COLUMNS if self.strength is not None else [])
        write_csv(self.raw / RAW_TIMESERIES, columns, self.rows)

    def strength_state(self, step: int) -> None:
        """The active spheres at a saved row of the diametral test (STRENGTH_STATE_COLUMNS)."""
        x = self.positions()
        for i in np.flatnonzero(self.active).tolist():
            self.strength_states.append([step, self.particle_ids[i], float(self.radius[i]),
                                         float(x[0, i]), float(x[1, i]), float(x[2, i])])

    def strength_check(self, step: int) -> bool:
        """At a saved row of the diametral test: keep the particles, and at a check step
        the platen force; True when the test ends here (the stop rule of
        :func:`comparison.inputs.strength.strength_end`)."""
        test = self.strength
        if test is None or self.opts.mode == "settle":
            return False
        start = self.plan["strength_start"]
        if step < start or step not in self.plan["saves"]:
            return False
        self.strength_state(step)
        checks = test.check_steps(start, self.plan["save_every"])
        if step not in checks:
            return False
        fa, fb = self.wall_force("platen_a", 0), self.wall_force("platen_b", 0)
        self.strength_forces[step] = platen_force(fa, fb)
        peak = max(self.strength_forces.values())
        last = step == checks[-1]
        if not (last or (peak > 0.0 and self.strength_forces[step]
                         <= test.force_fraction * peak)):
            return False
        end, reason, peak = strength_end(test, start, self.plan["save_every"],
                                         self.strength_forces)
        if end != step:
            raise RuntimeError(f"the test stopped at step {step}, its rule says {end}")
        self.strength_done = strength_record(test, start, step, reason, peak,
                                             dt=self.plan["dt"], simulator="yade")
        print(f"[compaction] diametral test ended at step {step} ({reason}): peak platen "
              f"force {peak:.6g} N", flush=True)
        return True

    # ---------------------------------------------------------- stage loop

    def prepare_chunk(self, step: int) -> None:
        """Engine settings for the steps starting at ``step``."""
        s = stage_at(self.plan["stages"], step)
        if s["first"] == step or step == self.plan["start"]:
            done = step - self.plan["start"]
            rate = done / (time.perf_counter() - self.t_start) if done else 0.0
            print(
                f"[compaction] t = {step * self.plan['dt']:.6g} s (step {step}): {s['name']}, "
                f"punch velocity {s['punch_velocity']:g} m/s; {rate:.0f} steps/s so far",
                flush=True,
            )
        stage = self.stages[s["name"]]  # the process as data: its motions and removals
        for mesh, engine in self.motions.items():
            v = stage.motions.get(mesh, (0.0, 0.0, 0.0))
            engine.velocity = speed_along(v, self.motion_axes[mesh])
        for other in self.plan["stages"]:  # the removals of every stage begun, once
            if other["first"] <= step:
                for mesh in self.stages[other["name"]].removes:
                    if mesh not in self.removed:
                        self.remove_mesh(mesh)
                        self.removed.add(mesh)

    def at_event(self, step: int, snapshots: bool = True) -> None:
        """What happens at an event step: parking, rows, VTK, snapshots, end of settling."""
        p = self.plan
        self.check_and_park(step)
        if step in p["saves"]:
            self.record(step)
            if self.vtk is not None:
                self.export_vtk(step)
        if snapshots:
            self.snapshots_at(step)
        if self.settling is None and not p["settle_loop"] and step == p["stages"][0]["last"]:
            # the fixed protocol: settling ends here
            trans, rot = self.kinetic_energies()
            self.settled_at(step, None, trans + rot)

    def snapshots_at(self, step: int) -> None:
        """The snapshots due at ``step``, with the interaction counts of each."""
        for name, s in self.plan["snapshots"].items():
            if s == step:
                self.snapshot(name)
                self.counts[name] = self.interaction_counts()

    def settled_at(self, step: int, at_rest: bool | None, kinetic_energy: float) -> None:
        """Record how settling ended (raw/settling.json)."""
        p, sp = self.plan, self.plan["settling"]
        nominal_end = float(self.setup["derived"]["schedule"][0]["end"])
        row_time = settled_row_time(step, p["save_every"], p["save_interval"], sp.max_step,
                                    nominal_end)
        self.settling = settling_record(sp, step, at_rest, kinetic_energy, time=row_time,
                                        simulator="yade", dt=p["dt"])

    def run_steps(self, step: int, event: int) -> None:
        """Run from ``step`` to ``event``; check YADE's step count."""
        from yade import O

        run_step = O.step  # O.step() in a loop: O.run(n, True) polls for the end every 40 ms
        for _ in range(event - step):
            run_step()
        if O.iter - self.iter_offset != event - self.plan["start"]:
            raise RuntimeError(f"YADE ran {O.iter} steps, expected {event - self.plan['start']}")

    def settle_until_rest(self, step: int) -> int:
        """Settle until the bed is at rest: the kinetic energy (translational +
        rotational) at every check step against the threshold, at the latest to the
        last check; then the plan from the settled step on. Returns that step."""
        p = self.plan
        sp = p["settling"]
        checks = sp.check_steps()
        events = sorted({*(s for s in p["saves"] if s <= sp.max_step), *checks})
        ke: dict[int, float] = {}
        self.prepare_chunk(step)
        for event in events:
            if event <= step:
                continue
            self.run_steps(step, event)
            step = event
            self.at_event(step, snapshots=False)
            if step in checks:
                trans, rot = self.kinetic_energies()
                ke[step] = trans + rot
                print(
                    f"[compaction] settling check t = {step * p['dt']:.6g} s (step {step}): "
                    f"kinetic energy {ke[step]:.6g} J (threshold "
                    f"{sp.kinetic_energy_threshold:.6g} J)",
                    flush=True,
                )
                if ke[step] <= sp.kinetic_energy_threshold or step >= sp.max_step:
                    break
        settled, at_rest = settling_end(sp, ke)
        if settled != step:
            raise RuntimeError(f"settling stopped at step {step}, the criterion says {settled}")
        self.settled_at(step, at_rest, ke[step])
        assert self.settling is not None
        print(
            f"[compaction] settled at t = {self.settling['time']:.6g} s (step {step}): kinetic "
            f"energy {ke[step]:.6g} J, threshold {sp.kinetic_energy_threshold:.6g} J, "
            f"{'at rest' if at_rest else 'NOT at rest (max_time reached)'}",
            flush=True,
        )
        self.plan = plan(self.setup, self.opts.mode, step)
        self.snapshots_at(step)
        return step

    def run(self) -> float:
        """Run every stage of the plan; returns the loop's wall time [s]."""
        from yade import O

        p = self.plan
        t0 = self.t_start = time.perf_counter()
        step = p["start"]
        if self.opts.mode == "from_settled":
            # one step with a vanishing dt (nothing moves; dt = 0 gives NaN in YADE) so that
            # the first row holds the settled bed's contact forces, as a full run's row at
            # that time does (and LIGGGHTS's, which runs one step with dt = 0)
            O.dt = 1e-9 * p["dt"]
            O.step()
            O.dt = p["dt"]
            self.iter_offset = 1
        self.at_event(step)
        if p["settle_loop"]:
            step = self.settle_until_rest(step)
            p = self.plan
        for event in p["events"]:
            if event <= step:
                continue
            self.prepare_chunk(step)
            t_chunk = time.perf_counter()
            self.run_steps(step, event)
            stage = self.stage_times.setdefault(
                stage_at(p["stages"], step)["name"], {"seconds": 0.0, "steps": 0}
            )
            stage["seconds"] += time.perf_counter() - t_chunk
            stage["steps"] += event - step
            step = event
            self.at_event(step)
            if self.strength_check(step):
                break
        if self.opts.mode == "settle":
            self.settled()
        return time.perf_counter() - t0

    # ---------------------------------------------------------- the run's account

    def engine_timings(self) -> dict[str, dict[str, float]]:
        """Seconds and calls of each engine (``O.timingEnabled``)."""
        from yade import O

        out = {}
        for e in O.engines:
            name = e.label or type(e).__name__
            out[name] = {"seconds": e.execTime * 1e-9, "count": e.execCount}
        return out

    def info(self, loop_seconds: float, status: str, reason: str | None = None) -> dict[str, Any]:
        """The run's account (``raw/yade_run.json``)."""
        from yade import O

        p = self.plan
        steps = O.iter - self.iter_offset
        inter = O.interactions
        return {
            "status": status,
            "failure_reason": reason,
            "mode": self.opts.mode,
            "n_steps": int(steps),
            "loop_wall_time": loop_seconds,
            "steps_per_second": steps / loop_seconds if loop_seconds else None,
            "start_step": p["start"],
            "end_step": p["end"],
            "timestep": p["dt"],
            "verlet_dist": self.verlet,
            "n_interactions_last": len(inter),
            "n_real_interactions_last": inter.countReal(),
            "particles_out_of_box": self.escaped,
            "interaction_counts": self.counts,
            "snapshot_steps": p["snapshots"],
            "callback": self.callback.stats() if self.callback is not None else None,
            "engines": self.engine_timings(),
            "stages": self.stage_times,
            "closed_servers": self.closed_servers,
            "settling": self.settling,
            "strength": self.strength_done,
            "surfaces": self.opts.surfaces,
            "contact_model": self.model.describe(),
            "threads": O.numThreads,
        }


def main(argv: list[str], closed_servers: list[str]) -> None:
    """Build and run the job of the options ``argv``; write its raw output."""
    from yade import O

    opts = parse_options(argv)
    print(
        f"[compaction] job {opts.jobdir} mode {opts.mode}; closed servers: "
        f"{', '.join(closed_servers) or 'none'}",
        flush=True,
    )
    job = CompactionRun(opts, closed_servers)
    job.build()
    O.timingEnabled = True
    seconds = 0.0
    t0 = time.perf_counter()
    try:
        seconds = job.run()
    except NonFinite as err:
        job.write_timeseries()
        write_json_atomic(
            job.raw / RUN_FILE, job.info(time.perf_counter() - t0, "failed", str(err))
        )
        raise
    job.write_timeseries()
    if job.settling is not None:
        write_json_atomic(job.raw / SETTLING_FILE, job.settling)
    if job.strength_done is not None:
        write_csv(job.raw / STRENGTH_STATES, list(STRENGTH_STATE_COLUMNS), job.strength_states)
        write_json_atomic(job.raw / STRENGTH_FILE, job.strength_done)
    write_json_atomic(job.raw / RUN_FILE, job.info(seconds, "ok"))
    steps = O.iter - job.iter_offset
    print(
        f"[compaction] done: {steps} steps in {seconds:.2f} s "
        f"({steps / max(seconds, 1e-9):.0f} steps/s); {len(job.escaped)} particles "
        f"out of the box",
        flush=True,
    )
