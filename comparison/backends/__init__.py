"""Simulator backends for die-compaction jobs, and the one way to run a job.

The package's face; its rooms: the backend contract (:mod:`~comparison.backends.contract`:
:class:`Backend`, :class:`RunOptions`, :func:`backend`, :func:`load_setup`), the job
runner (:mod:`~comparison.backends.run`: :func:`run_job`, provenance) and the
shared-settling cache (:mod:`~comparison.backends.settling`).
"""

from comparison.backends.contract import BACKENDS, Backend, RunOptions, backend, load_setup
from comparison.backends.run import check_escapes, git_commit, provenance, run_job
from comparison.backends.settling import (
    SETTLE_STATUS_FILE,
    SHARED_SETTLE_DIR,
    settle_bed,
    settle_key,
    settle_location,
    settle_spec,
)
from comparison.formats import Mode
from comparison.layout import SETTLED_FILE

__all__ = [  # noqa: RUF022  (grouped as the rooms are)
    "BACKENDS", "Backend", "Mode", "RunOptions", "backend", "load_setup",
    "check_escapes", "git_commit", "provenance", "run_job",
    "SETTLED_FILE", "SETTLE_STATUS_FILE", "SHARED_SETTLE_DIR", "settle_bed", "settle_key",
    "settle_location", "settle_spec",
]
