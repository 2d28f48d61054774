"""Prepared job directories: a job's inputs rendered in memory, written, verified.

:func:`prepare` renders a job's inputs (``{filename: text}``, :func:`render_job`) and
writes them into ``DIR/<job_id>/``: ``particles.txt`` (the shared initial packing),
``matrix.stl``, ``lower_punch.stl``, ``upper_punch.stl`` and ``setup.json`` (the
resolved setup plus derived numbers, :func:`resolved_setup`), ``setup.json`` last.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from comparison.config.errors import InputError
from comparison.inputs import geometry
from comparison.inputs.packing import solid_fraction
from comparison.inputs.stepplan import StepPlanError, with_step_plan
from comparison.io import write_text_atomic
from comparison.jobs.derived import facet_counts, factory_cylinder, packing, particles, stl_texts
from comparison.jobs.job import Job, plan_row, settling_plan, strength_plan
from comparison.layout import PARTICLE_FILE, PLATEN_FILES, RESULTS_FILE, SETUP_FILE, STL_FILES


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
            "facets": dict(facet_counts(job.die)),  # a copy: the counts are cached
            "cross_section_area": geometry.cross_section_area(job.die),
            "factory_solid_fraction": solid_fraction(plist.radius, factory_cylinder(job.study)),
            "mass_fractions": plist.mass_fractions(),
            "solid_volume": float(plist.volume.sum()),
            "files": {"particles": PARTICLE_FILE, **STL_FILES},
        },
    }
    test = strength_plan(job)
    if test is not None:  # the diametral test: its plan and its platens
        setup["derived"]["strength"] = test.as_dict()
        derived = setup["derived"]
        derived["files"] = {**derived["files"], **PLATEN_FILES}
        derived["facets"] = {**derived["facets"], **{name: 2 for name in PLATEN_FILES}}
    try:
        return with_step_plan(setup)
    except StepPlanError as err:
        raise InputError(str(err), key=err.key) from None


def render_job(job: Job) -> dict[str, str]:
    """All input files of a job, in memory: ``{filename: text}``; setup.json last.

    setup.json records the SHA-256 of the other files and of itself
    (:func:`comparison.integrity.seal_setup`); that block is not part of the spec,
    so it leaves the job id alone.
    """
    from comparison.integrity import seal_setup

    files = {PARTICLE_FILE: particle_text(job)}
    for name, text in stl_texts(job.die).items():
        files[STL_FILES[name]] = text
    test = strength_plan(job)
    if test is not None:
        meshes = geometry.platen_meshes(test.platen_x(), test.platen_half_width,
                                        test.platen_height)
        for name, mesh in meshes.items():
            files[PLATEN_FILES[name]] = geometry.stl_text(mesh, name)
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
    from comparison.integrity import (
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
    from comparison.claims import held_live

    # a job another writer runs (again, --retry-failed) is checked by that writer's record
    if (directory / RESULTS_FILE).exists() and not held_live(directory):
        verify_results(directory)
    return True


def prepare(jobs: Iterable[Job], out: Path) -> Iterator[tuple[Job, Path, bool]]:
    """Prepare each job in ``out/<job_id>``; yields (job, dir, written).

    A directory that already holds the job is left alone (``written`` False),
    so preparing twice is idempotent and never touches results a finished job
    left there. Every existing directory is verified first (its spec against
    its name, its files against the hashes in setup.json, a results.json
    against its digest): a tampered one raises
    :class:`comparison.integrity.TamperedJob` before anything is written.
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
