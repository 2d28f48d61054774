"""Jobs: the study matrix expanded, each job resolved, hashed and prepared.

A job is one setup × PSD × law × simulator × seed (:mod:`comparison.jobs.job`: its spec,
id and derived numbers); what a study derives once for all its jobs is
:mod:`comparison.jobs.derived`; :mod:`comparison.jobs.prepared` writes and verifies a
job's directory. The names below are the package's face.
"""

from comparison.jobs.derived import check_packings
from comparison.jobs.job import Job, expand, plan_row, select, settling_plan
from comparison.jobs.prepared import particle_text, prepare, render_job, resolved_setup
from comparison.layout import PARTICLE_FILE  # the packing file a prepared job holds

__all__ = [
    "PARTICLE_FILE",
    "Job",
    "check_packings",
    "expand",
    "particle_text",
    "plan_row",
    "prepare",
    "render_job",
    "resolved_setup",
    "select",
    "settling_plan",
]
