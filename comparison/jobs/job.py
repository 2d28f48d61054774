"""A job: one setup × PSD × law × simulator × seed of a study, its resolved spec and id.

A job's *resolved setup* (:attr:`Job.spec`) is a plain JSON document holding everything
that defines it (materials, contact parameters, geometry, process, PSD, timestep,
tolerance, punch speed, law, friction cap, simulator, seed). The job id is the first 16
hex digits of the SHA-256 of that document's canonical JSON, so a job directory named by
it is never computed twice and any change to a defining value gives a new id. Here too:
the matrix expanded (:func:`expand`), filtered (:func:`select`), and the derived numbers
of a job (:func:`settling_plan`, :func:`plan_row`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from comparison import laws
from comparison.config.schema import to_plain
from comparison.config.study import Setup, Study, matrix
from comparison.inputs import geometry
from comparison.inputs.particles import rayleigh_time_study, reference_particles
from comparison.inputs.schedule import Schedule, SettlingPlan, punch_schedule, steps
from comparison.inputs.schedule import settling_plan as _settling_plan
from comparison.inputs.strength import StrengthPlan
from comparison.inputs.strength import duration as strength_duration
from comparison.inputs.strength import strength_plan as _strength_plan
from comparison.io import content_id
from comparison.jobs.derived import die_geometry, facet_counts, particles
from comparison.laws import rayleigh_time_strict

#: Bumped whenever the meaning of a resolved setup changes (invalidates job ids).
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Job:
    """One job of a study."""

    study: Study
    setup: Setup
    psd: str
    law: str
    simulator: str
    seed: int

    @property
    def friction_cap(self) -> str:
        """The friction cap: the study's override for this law, else the law's default."""
        return laws.resolve_cap(self.law, self.study.friction_caps.get(self.law))

    @property
    def timestep(self) -> float:
        """Timestep for this job's PSD [s]."""
        return self.setup.timestep[self.psd]

    @functools.cached_property
    def spec(self) -> dict[str, Any]:
        """The resolved setup: everything that defines the job (hashed for the id)."""
        s = self.study
        return {
            "schema_version": SCHEMA_VERSION,
            "setup_id": self.setup.id,
            "psd_name": self.psd,
            "law": self.law,
            "friction_cap": self.friction_cap,
            "simulator": self.simulator,
            "seed": self.seed,
            "timestep": self.timestep,
            "tolerance": self.setup.tolerance,
            "punch_speed": self.setup.punch_speed,
            "materials": to_plain(s.materials),
            "mixture": dict(s.mixture),
            "wall_material": s.wall_material,
            "interactions": to_plain(s.interactions),
            "geometry": to_plain(s.geometry),
            "factory": to_plain(s.factory),
            "process": process_spec(s),
            "psd": to_plain(s.psds[self.psd]),
        }

    @functools.cached_property
    def job_id(self) -> str:
        """Content hash of :attr:`spec` (16 hex digits)."""
        return content_id(self.spec)

    @property
    def setup_particles(self) -> int:
        """Number of particles of this job's PSD."""
        return self.study.psds[self.psd].count

    @property
    def n_steps(self) -> int:
        """Timesteps of the whole simulation (settling included)."""
        return steps(self.schedule.end, self.timestep)

    @property
    def settle_steps(self) -> int:
        """Timesteps of the settling stage (a shared bed's settling run)."""
        return steps(self.schedule.stage("settling").end, self.timestep)

    @property
    def die(self) -> geometry.DieGeometry:
        """The die geometry at this job's tolerance (upper punch at its start)."""
        return die_geometry(self.study, self.setup.tolerance)

    @property
    def schedule(self) -> Schedule:
        """Stage times of this job, settling for its longest (``settling.max_time``).

        Until rest, settling really ends at the first check where the bed is at
        rest; the run records that time and every later stage moves with it
        (:func:`comparison.inputs.schedule.shift_stages`).
        """
        p, g = self.study.process, self.study.geometry
        st = p.strength
        rest = p.rest_time if st is None or st.start_time is None else st.start_time
        return punch_schedule(
            settling_time=nominal_settling_time(self.study), initial_gap=g.initial_gap,
            compaction_gap=p.compaction_gap, retraction_gap=p.retraction_gap,
            punch_speed=self.setup.punch_speed, rest_time=rest,
            strength_time=None if st is None else steps(
                strength_duration(to_plain(st), g.die_diameter), self.timestep
            ) * self.timestep,
        )


def nominal_settling_time(study: Study) -> float:
    """Settling time of the schedule: ``settling_time``, else ``settling.max_time`` [s]."""
    p = study.process
    if p.settling_time is not None:
        return p.settling_time
    assert p.settling is not None
    return p.settling.max_time


def process_spec(study: Study) -> dict[str, Any]:
    """The process as spec data: every key of the schema, defaults included, but the
    settling key not given (read back with :func:`comparison.config.sections.spec_process`).

    A study gives one of ``settling_time`` (fixed) and ``settling`` (until rest).
    Leaving the other out (rather than writing null) keeps the ids of jobs
    defined before ``settling`` existed; a study that settles until rest has new
    ids, as any change of a defining value gives. ``strength`` (the diametral test)
    is left out when absent for the same reason.
    """
    out = to_plain(study.process)
    for key in ("settling_time", "settling", "strength"):
        if out.get(key) is None:
            out.pop(key, None)
    return out


def settling_plan(job: Job) -> SettlingPlan:
    """When the job's settling may end, and its rest criterion (setup.json's
    ``derived.settling``)."""
    p = job.study.process
    if p.settling is None:
        return _settling_plan(dt=job.timestep, settling_time=p.settling_time)
    st = p.settling
    plist = particles(job.study, job.psd)
    g = math.sqrt(sum(x * x for x in p.gravity))
    weight_times_diameter = float((plist.mass * g * 2.0 * plist.radius).sum())
    return _settling_plan(dt=job.timestep, until=st.until, max_time=st.max_time,
                          check_interval=st.check_interval, min_time=st.min_time,
                          kinetic_energy_ratio=st.kinetic_energy_ratio,
                          weight_times_diameter=weight_times_diameter)


def strength_plan(job: Job) -> StrengthPlan | None:
    """The job's diametral test (setup.json's ``derived.strength``), None without one.

    The platens stand z = 0 .. retraction gap (the upper punch's height during the
    test) and reach one largest particle diameter beyond the die along y.
    """
    st = job.study.process.strength
    if st is None:
        return None
    g = job.study.geometry
    dmax = max(job.study.psds[job.psd].diameters)
    return _strength_plan(to_plain(st), die_diameter=g.die_diameter,
                          height=job.study.process.retraction_gap,
                          half_width=0.5 * g.die_diameter + dmax,
                          wall_material=job.study.wall_material, dt=job.timestep)


def expand(study: Study) -> list[Job]:
    """Every job: setups × PSDs × laws × simulators × seeds, in that nesting order, those
    the study's ``include`` rules select (no rules: all); :func:`comparison.config.study.matrix`."""
    return [Job(study, *values) for values in matrix(study)]


def select(jobs: Iterable[Job], **filters: Iterable[Any] | None) -> list[Job]:
    """Jobs whose attributes (setup id, psd, law, simulator, seed) are in the filters."""
    out = []
    for job in jobs:
        values = {"setup": job.setup.id, "psd": job.psd, "law": job.law,
                  "simulator": job.simulator, "seed": job.seed}
        if all(f is None or values[k] in set(f) for k, f in filters.items()):
            out.append(job)
    return out


def plan_row(job: Job) -> dict[str, Any]:
    """One row of ``cohesion-study plan`` (JSON-able)."""
    t_r = rayleigh_time_study(job.study, job.psd)
    t_strict = rayleigh_time_strict(*reference_particles(job.study, job.psd),
                                    job.study.materials)
    facets = facet_counts(job.die)
    sched = job.schedule
    return {
        "job_id": job.job_id,
        "setup": job.setup.id,
        "psd": job.psd,
        "law": job.law,
        "friction_cap": job.friction_cap,
        "simulator": job.simulator,
        "seed": job.seed,
        "timestep": job.timestep,
        "rayleigh_time": t_r,
        "rayleigh_percent": 100.0 * job.timestep / t_r,
        "rayleigh_time_min": t_strict,
        "tolerance": job.setup.tolerance,
        "n_segments": geometry.die_segments(job.die),
        "n_facets": sum(facets.values()),
        "n_facets_matrix": facets["matrix"],
        "punch_speed": job.setup.punch_speed,
        "n_particles": particles(job.study, job.psd).count,
        "process_time": sched.process_time,
        "simulated_time": sched.end,
        "n_steps": job.n_steps,
    }

