"""Jobs: the study matrix expanded, each job resolved, hashed and prepared.

A job is one setup × PSD × law × simulator × seed. Its *resolved setup* is a
plain JSON document holding everything that defines it (materials, contact
parameters, geometry, process, PSD, timestep, tolerance, punch speed, law,
friction cap, simulator, seed). The job id is the first 16 hex digits of the
SHA-256 of that document's canonical JSON, so a job directory named by it is
never computed twice and any change to a defining value gives a new id.

``prepare`` renders a job's inputs in memory (``{filename: text}``) and writes
them into ``DIR/<job_id>/``: ``particles.txt`` (the shared initial packing),
``matrix.stl``, ``lower_punch.stl``, ``upper_punch.stl`` and ``setup.json``
(the resolved setup plus derived numbers), ``setup.json`` last.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from comparison import laws
from comparison.config.errors import InputError
from comparison.config.schema import to_plain
from comparison.config.study import Setup, Study, included
from comparison.inputs import geometry
from comparison.inputs.packing import Cylinder, PackingError, pack_cylinder, solid_fraction
from comparison.inputs.particles import (
    ParticleList,
    make_particles,
    rayleigh_time_study,
    reference_particles,
)
from comparison.inputs.schedule import Schedule, SettlingPlan, punch_schedule, steps
from comparison.inputs.schedule import settling_plan as _settling_plan
from comparison.inputs.stepplan import StepPlanError, with_step_plan
from comparison.io import content_id, write_text_atomic
from comparison.laws import rayleigh_time_strict
from comparison.layout import PARTICLE_FILE, RESULTS_FILE, SETUP_FILE, STL_FILES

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
        return punch_schedule(
            settling_time=nominal_settling_time(self.study), initial_gap=g.initial_gap,
            compaction_gap=p.compaction_gap, retraction_gap=p.retraction_gap,
            punch_speed=self.setup.punch_speed, rest_time=p.rest_time,
        )


def nominal_settling_time(study: Study) -> float:
    """Settling time of the schedule: ``settling_time``, else ``settling.max_time`` [s]."""
    p = study.process
    if p.settling_time is not None:
        return p.settling_time
    assert p.settling is not None
    return p.settling.max_time


def process_spec(study: Study) -> dict[str, Any]:
    """The process as spec data; the settling key not given is left out.

    A study gives one of ``settling_time`` (fixed) and ``settling`` (until rest).
    Leaving the other out (rather than writing null) keeps the ids of jobs
    defined before ``settling`` existed; a study that settles until rest has new
    ids, as any change of a defining value gives.
    """
    out = to_plain(study.process)
    for key in ("settling_time", "settling"):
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


def check_packings(study: Study) -> None:
    """Pack every PSD for every seed once; InputError naming the factory when one fails."""
    for psd in study.psds:
        for seed in study.seeds:
            packing(study, psd, seed)


def expand(study: Study) -> list[Job]:
    """Every job: setups × PSDs × laws × simulators × seeds, in that nesting order,
    those the study's ``include`` rules select (no rules: all)."""
    return [
        Job(study, setup, psd, law, sim, seed)
        for setup in study.setups
        for psd in study.psds
        for law in study.laws
        for sim in study.simulators
        for seed in study.seeds
        if included(study, setup.id, psd, law, sim, seed)
    ]


def select(jobs: Iterable[Job], **filters: Iterable[Any] | None) -> list[Job]:
    """Jobs whose attributes (setup id, psd, law, simulator, seed) are in the filters."""
    out = []
    for job in jobs:
        values = {"setup": job.setup.id, "psd": job.psd, "law": job.law,
                  "simulator": job.simulator, "seed": job.seed}
        if all(f is None or values[k] in set(f) for k, f in filters.items()):
            out.append(job)
    return out


# ---------------------------------------------------------------- derived, cached


@functools.lru_cache(maxsize=64)
def die_geometry(study: Study, tolerance: float) -> geometry.DieGeometry:
    """The die geometry of ``study`` at ``tolerance``."""
    g = study.geometry
    return geometry.DieGeometry(
        die_diameter=g.die_diameter, die_height=g.die_height,
        punch_diameter=g.punch_diameter, lower_punch_z=0.0, upper_punch_z=g.initial_gap,
        tolerance=tolerance, axial_divisions=g.axial_divisions,
    )


@functools.lru_cache(maxsize=64)
def stl_texts(die: geometry.DieGeometry) -> dict[str, str]:
    """ASCII STL text per mesh name."""
    return {name: geometry.stl_text(mesh, name) for name, mesh in geometry.die_meshes(die).items()}


@functools.lru_cache(maxsize=64)
def facet_counts(die: geometry.DieGeometry) -> dict[str, int]:
    """Facets per mesh."""
    return geometry.facet_counts(geometry.die_meshes(die))


@functools.lru_cache(maxsize=16)
def particles(study: Study, psd: str) -> ParticleList:
    """The particle list of a PSD."""
    return make_particles(study, psd)


def factory_cylinder(study: Study) -> Cylinder:
    """The factory as a :class:`Cylinder`."""
    f = study.factory
    return Cylinder(f.diameter / 2.0, f.bottom, f.top)


@functools.lru_cache(maxsize=32)
def packing(study: Study, psd: str, seed: int) -> np.ndarray:
    """Initial positions (N×3) of a PSD's particles for a seed.

    Raises InputError naming the study file and the factory when they do not fit.
    """
    try:
        return pack_cylinder(particles(study, psd).radius, factory_cylinder(study), seed,
                             clearance=study.factory.clearance)
    except PackingError as err:
        raise InputError(f"PSD {psd!r}, seed {seed}: {err}", file=study.source or None,
                         key="factory", fix=f"enlarge the factory or lower psds.{psd}.count"
                         ) from None


# ---------------------------------------------------------------- plan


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


# ---------------------------------------------------------------- prepare


def particle_text(job: Job) -> str:
    """``particles.txt``: one line per particle, exact (``repr``) floats, SI units.

    Columns: ``id radius density material x y z`` with ``material`` the mixture
    material's name; ids count from 1 as in LIGGGHTS's data files.
    """
    plist = particles(job.study, job.psd)
    pos = packing(job.study, job.psd, job.seed)
    lines = ["# id radius density material x y z  (SI units: m, kg/m^3)"]
    for i in range(plist.count):
        x, y, z = pos[i]
        lines.append(
            f"{i + 1} {float(plist.radius[i])!r} {float(plist.density[i])!r} "
            f"{plist.material_names[plist.material[i]]} {float(x)!r} {float(y)!r} {float(z)!r}"
        )
    return "\n".join(lines) + "\n"


def resolved_setup(job: Job) -> dict[str, Any]:
    """``setup.json``: the job's spec, id and derived numbers, its step plan included
    (``derived.step_plan``, :func:`comparison.inputs.stepplan.step_plan`)."""
    sched = job.schedule
    plist = particles(job.study, job.psd)
    setup = {
        "job_id": job.job_id,
        "study": job.study.name,
        "spec": job.spec,
        "derived": {
            **plan_row(job),
            "schedule": [dataclasses.asdict(s) for s in sched.stages],
            "matrix_removal_time": sched.matrix_removal,
            "settling": settling_plan(job).as_dict(),
            "facets": facet_counts(job.die),
            "cross_section_area": geometry.cross_section_area(job.die),
            "factory_solid_fraction": solid_fraction(plist.radius, factory_cylinder(job.study)),
            "mass_fractions": plist.mass_fractions(),
            "solid_volume": float(plist.volume.sum()),
            "files": {"particles": PARTICLE_FILE, **STL_FILES},
        },
    }
    try:
        return with_step_plan(setup)
    except StepPlanError as err:
        raise InputError(str(err), key=err.key) from None


def render_job(job: Job) -> dict[str, str]:
    """All input files of a job, in memory: ``{filename: text}``; setup.json last.

    setup.json records the SHA-256 of the other files and of itself
    (:func:`comparison.campaigns.integrity.seal_setup`); that block is not part of the spec,
    so it leaves the job id alone.
    """
    from comparison.campaigns.integrity import seal_setup

    files = {PARTICLE_FILE: particle_text(job)}
    for name, text in stl_texts(job.die).items():
        files[STL_FILES[name]] = text
    setup = seal_setup(resolved_setup(job), files)
    files[SETUP_FILE] = json.dumps(setup, indent=2, sort_keys=True) + "\n"
    return files


def write_files(files: dict[str, str], directory: Path) -> None:
    """Write a rendered set into ``directory``, each file atomically, in order."""
    directory.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        write_text_atomic(directory / name, text)


def _existing(job: Job, directory: Path) -> bool:
    """Whether ``directory`` already holds ``job``, verified; TamperedJob when it lies.

    A directory without setup.json (written last) was interrupted while being
    prepared and is written again. One prepared by an older version (no input
    hashes) gets them once its files match a fresh render.
    """
    from comparison.campaigns.integrity import (
        INPUT_FILES,
        TamperedJob,
        verify_inputs,
        verify_results,
    )

    if not (directory / SETUP_FILE).exists():
        return False
    setup = verify_inputs(directory, legacy_ok=True)
    if "integrity" not in setup:
        files = render_job(job)
        for name in INPUT_FILES:
            path = directory / name
            if not path.is_file() or path.read_text() != files[name]:
                raise TamperedJob("input file differs from what its spec renders to",
                                  file=str(path), fix="delete the job directory and "
                                  "prepare it again")
        write_text_atomic(directory / SETUP_FILE, files[SETUP_FILE])
    if (directory / RESULTS_FILE).exists():
        verify_results(directory)
    return True


def prepare(jobs: Iterable[Job], out: Path) -> Iterator[tuple[Job, Path, bool]]:
    """Prepare each job in ``out/<job_id>``; yields (job, dir, written).

    A directory that already holds the job is left alone (``written`` False),
    so preparing twice is idempotent and never touches results a finished job
    left there. Every existing directory is verified first (its spec against
    its name, its files against the hashes in setup.json, a results.json
    against its digest): a tampered one raises
    :class:`comparison.campaigns.integrity.TamperedJob` before anything is written.
    """
    jobs = list(jobs)
    done = {job.job_id: _existing(job, out / job.job_id) for job in jobs}
    for job in jobs:
        directory = out / job.job_id
        if done[job.job_id]:
            yield job, directory, False
            continue
        write_files(render_job(job), directory)
        yield job, directory, True
