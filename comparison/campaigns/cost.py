"""Cost model: the expected CPU time of a job, and of a study.

A job costs ``n_steps × n_particles × rate`` CPU seconds, ``rate`` being the
seconds per particle-step of its simulator. YADE's rate depends on the law and
its friction cap (the cohesion callback runs in Python), so rates are kept per
(simulator, law) where data exists, with one rate per simulator as the
fall-back. A rate is looked up in this order: calibrated (simulator, law),
calibrated simulator, default (simulator, law), default simulator.

Calibration (:func:`calibrate`) reads the finished jobs of campaign
directories (the ``--out`` of ``run``), each through the integrity-checked
readers of :mod:`comparison.integrity`: the rate of a job is its backend's
``wall_time`` (times its ``threads``: core-seconds) / (``n_steps`` it ran ×
``derived.n_particles``), and the rate of a group is the median over its jobs.
Wall time stands for CPU time: on a loaded machine it includes the waits.
``wall_time`` leaves out a shared settling run (recorded apart as
``settle_wall_time``), and ``n_steps`` is what the job ran (compaction only
when it started from a settled bed), so both protocols measure the same thing.
Settling runs (``DIR/_settled/``) are not calibration data: a loose bed has
fewer contacts per particle than a compacted one.

With ``creation: shared`` a job runs only from the settled bed on (its steps
minus the settling steps), and each distinct bed costs one settling run in
``process.settle_simulator``, priced as a work item of its own.
"""

from __future__ import annotations

import heapq
import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison.config.errors import InputError
from comparison.jobs import Job

#: CPU seconds per particle-step, by (simulator, law); law None is the simulator's rate
#: for any law without its own entry. Measured on this machine kind (2-core VM,
#: Debian 12, YADE 2023.02a, LIGGGHTS 3.8.0, one thread per job, two jobs at a time) as
#: the median over the finished jobs of `make demo` from a fresh clone (configs/demo.yaml:
#: setup 17, MP, 556 particles, seeds 1-2, a shared LIGGGHTS-settled bed; 2 jobs per
#: (simulator, law), 6 per simulator; YADE's compiled contact pass with predicted states;
#: 2026-12-25, commit c40a190).
#: Re-measure: run a few jobs (`cohesion-study run configs/demo.yaml --out DIR --jobs 2`),
#: then `cohesion-study plan configs/demo.yaml --cost --calibrate DIR` prints the
#: calibrated rates and how many jobs each came from; copy them here.
DEFAULT_RATES: dict[tuple[str, str | None], float] = {
    ("liggghts", None): 4.34e-7,
    ("liggghts", "linear"): 4.19e-7,
    ("liggghts", "sjkr"): 4.32e-7,
    ("liggghts", "sjkr2"): 4.72e-7,
    ("yade", None): 2.19e-6,
    ("yade", "linear"): 2.11e-6,
    ("yade", "sjkr"): 2.43e-6,
    ("yade", "sjkr2"): 2.16e-6,
}
#: Where the default rates come from (printed beside them).
DEFAULT_SOURCE = "defaults (comparison/campaigns/cost.py)"
#: Seconds in a day: the "one-day run" of ``plan --cost``.
DAY = 86400.0


@dataclass(frozen=True)
class Rate:
    """A rate [CPU s per particle-step] and where it comes from."""

    simulator: str
    law: str | None
    seconds: float
    n_jobs: int = 0
    source: str = DEFAULT_SOURCE

    @property
    def label(self) -> str:
        """``simulator/law``, or ``simulator/*`` for a per-simulator rate."""
        return f"{self.simulator}/{self.law or '*'}"


@dataclass(frozen=True)
class RateTable:
    """Calibrated rates over the defaults (:data:`DEFAULT_RATES`)."""

    calibrated: dict[tuple[str, str | None], Rate]
    defaults: dict[tuple[str, str | None], float]

    def rate(self, simulator: str, law: str | None) -> Rate:
        """The rate of a job of ``simulator`` with ``law`` (lookup order: module doc)."""
        for key in ((simulator, law), (simulator, None)):
            if key in self.calibrated:
                return self.calibrated[key]
        for key in ((simulator, law), (simulator, None)):
            if key in self.defaults:
                return Rate(simulator, key[1], self.defaults[key])
        raise ValueError(f"no rate for simulator {simulator!r}; add it to "
                         "comparison.campaigns.cost.DEFAULT_RATES")


def rate_table(calibrated: dict[tuple[str, str | None], Rate] | None = None,
               defaults: dict[tuple[str, str | None], float] | None = None) -> RateTable:
    """A :class:`RateTable`: ``calibrated`` (default none) over ``defaults``."""
    return RateTable(dict(calibrated or {}), dict(DEFAULT_RATES if defaults is None
                                                  else defaults))


# ---------------------------------------------------------------- calibration


@dataclass(frozen=True)
class Sample:
    """One finished job: what it ran and how long it took."""

    job_dir: Path
    simulator: str
    law: str
    cpu_time: float
    n_steps: int
    n_particles: int

    @property
    def rate(self) -> float:
        """CPU seconds per particle-step."""
        return self.cpu_time / (self.n_steps * self.n_particles)


def finished_samples(directory: Path) -> list[Sample]:
    """The finished (status ok) jobs of a campaign directory (or of one job directory).

    Sub-directories starting with ``_`` (shared settling runs, convergence
    levels) are skipped. A job directory that fails its integrity check raises
    :class:`comparison.integrity.TamperedJob` (exit 2).
    """
    from comparison.integrity import SETUP_FILE

    directory = Path(directory)
    if (directory / SETUP_FILE).is_file():
        return samples_of([directory])
    return samples_of(sorted(d for d in directory.iterdir()
                             if d.is_dir() and not d.name.startswith("_")))


def samples_of(job_dirs: Iterable[Path]) -> list[Sample]:
    """The finished (status ok) jobs among ``job_dirs``, read through the integrity check.

    A job run with ``threads`` > 1 counts ``wall_time × threads`` core-seconds.
    """
    from comparison.claims import held_live
    from comparison.integrity import (
        RESULTS_FILE,
        SETUP_FILE,
        verify_inputs,
        verify_results,
    )

    out = []
    for d in job_dirs:
        if not ((d / SETUP_FILE).is_file() and (d / RESULTS_FILE).is_file()):
            continue
        if held_live(d):  # being run again by a writer: its files may be changing
            continue
        setup = verify_inputs(d)
        res = verify_results(d)
        wall, n_steps = res.get("wall_time"), res.get("n_steps")
        n_particles = setup.get("derived", {}).get("n_particles")
        threads = res.get("threads") or 1
        if res.get("status") != "ok" or not _positive(wall, n_steps, n_particles, threads):
            continue
        out.append(Sample(d, str(res["simulator"]), str(res["law"]), float(wall) * threads,
                          int(n_steps), int(n_particles)))
    return out


def _positive(*values: Any) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
               and v > 0 for v in values)


def rates_from(samples: Iterable[Sample], source: str) -> dict[tuple[str, str | None], Rate]:
    """Median rate per (simulator, law) and per simulator (law None)."""
    groups: dict[tuple[str, str | None], list[float]] = {}
    for s in samples:
        for key in ((s.simulator, s.law), (s.simulator, None)):
            groups.setdefault(key, []).append(s.rate)
    return {key: Rate(key[0], key[1], statistics.median(values), len(values), source)
            for key, values in sorted(groups.items(), key=lambda kv: _key_order(kv[0]))}


def calibrate(directories: Sequence[Path]) -> dict[tuple[str, str | None], Rate]:
    """Rates from the finished jobs of ``directories`` (pooled).

    Raises InputError naming the directory when one is not a directory or has
    no finished job (a calibration from nothing would silently be the defaults).
    """
    samples: list[Sample] = []
    for directory in directories:
        if not Path(directory).is_dir():
            raise InputError("not a directory", file=str(directory),
                             fix="give --calibrate a campaign directory (the --out of run)")
        found = finished_samples(Path(directory))
        if not found:
            raise InputError(
                "no finished job to calibrate from (no job directory with a results.json "
                "of status ok)", file=str(directory),
                fix="give --calibrate the --out of a `run` that finished jobs, or drop "
                "--calibrate to use the defaults of comparison/campaigns/cost.py")
        samples += found
    return rates_from(samples, ", ".join(str(d) for d in directories))


def _key_order(key: tuple[str, str | None]) -> tuple[str, int, str]:
    return key[0], key[1] is not None, key[1] or ""


# ---------------------------------------------------------------- work items


@dataclass(frozen=True)
class Item:
    """One unit of work the model prices: a job, or a shared settling run.

    ``job_id`` of a settling run is ``_settled/<hash>`` (its directory in the
    campaign); its ``setup`` and ``seed`` are those of the first job that needs
    it, ``settle_key`` of a job the settling run it starts from (None: none).
    """

    job_id: str
    kind: str
    setup: int
    psd: str
    law: str
    simulator: str
    seed: int
    n_steps: int
    n_particles: int
    rate: Rate
    settle_key: str | None = None

    @property
    def seconds(self) -> float:
        """Expected CPU time [s]: steps × particles × rate."""
        return self.n_steps * self.n_particles * self.rate.seconds

    def row(self) -> dict[str, Any]:
        """JSON-able row of ``plan --cost --json``."""
        return {"job_id": self.job_id, "kind": self.kind, "setup": self.setup,
                "psd": self.psd, "law": self.law, "simulator": self.simulator,
                "seed": self.seed, "n_steps": self.n_steps, "n_particles": self.n_particles,
                "rate": self.rate.seconds, "rate_key": self.rate.label,
                "expected_cpu_s": self.seconds}


def work_items(jobs: Sequence[Job], rates: RateTable) -> list[Item]:
    """One item per job, in order, then one per shared settling run the jobs need."""
    from comparison.backends import SHARED_SETTLE_DIR, settle_key, settle_spec

    items, settles = [], {}
    for job in jobs:
        process = job.study.process
        key = None
        n_steps = job.n_steps
        if process.creation == "shared":
            setup = {"spec": job.spec}
            key = settle_key(setup)
            n_steps -= job.settle_steps
            if key not in settles:
                sim = process.settle_simulator
                law = str(settle_spec(setup, sim)["law"])
                settles[key] = Item(f"{SHARED_SETTLE_DIR}/{key}", "settle", job.setup.id,
                                    job.psd, law, sim, job.seed, job.settle_steps,
                                    job.setup_particles, rates.rate(sim, law))
        items.append(Item(job.job_id, "job", job.setup.id, job.psd, job.law, job.simulator,
                          job.seed, n_steps, job.setup_particles,
                          rates.rate(job.simulator, job.law), key))
    return items + list(settles.values())


# ---------------------------------------------------------------- schedules and totals


def lpt_makespan(durations: Iterable[float], workers: int) -> float:
    """Wall time of ``workers`` running ``durations`` longest first, each on the first free one."""
    if workers < 1:
        raise ValueError("workers must be >= 1")
    free = [0.0] * workers
    for d in sorted(durations, reverse=True):
        heapq.heappush(free, heapq.heappop(free) + d)
    return max(free)


def cores_for(durations: Sequence[float], deadline: float = DAY) -> int | None:
    """Fewest workers whose longest-first schedule ends within ``deadline``.

    None when no number does: the longest item alone takes longer.
    """
    if not durations:
        return 0
    if max(durations) > deadline:
        return None
    m = max(1, math.ceil(sum(durations) / deadline))
    while lpt_makespan(durations, m) > deadline:  # ends: m = len(durations) fits
        m += 1
    return m


@dataclass(frozen=True)
class Total:
    """Expected CPU time of a group of items."""

    name: str
    n_items: int
    seconds: float
    longest: float


def totals(items: Sequence[Item], by: str) -> list[Total]:
    """Totals per value of ``by`` (``simulator``, ``setup``, ...), in sorted order."""
    groups: dict[Any, list[float]] = {}
    for it in items:
        groups.setdefault(getattr(it, by), []).append(it.seconds)
    return [Total(str(k), len(v), sum(v), max(v)) for k, v in sorted(groups.items())]


def longest_first(costs: dict[str, float]) -> list[str]:
    """Names ordered by cost, longest first; ties by name (deterministic)."""
    return sorted(costs, key=lambda name: (-costs[name], name))


# ---------------------------------------------------------------- disk space

#: Bytes a finished job directory holds per particle-step, by simulator: the measure of
#: space the disk-full message uses (``run`` stops on a full disk and says how much the
#: jobs left need). Measured on the tiny test study (tests/tiny.py: 24 particles, ~18 000
#: steps; LIGGGHTS 3.8.0 and YADE 2023.02a, no VTK); rated on the campaign's own finished
#: jobs where there are some (:func:`disk_rates_from`), as the CPU rates are.
DEFAULT_DISK_RATES: dict[str, float] = {"liggghts": 0.30, "yade": 0.17}


def directory_bytes(directory: Path) -> int:
    """Bytes of the files under ``directory`` (0 when it is missing)."""
    total = 0
    for p in Path(directory).rglob("*"):
        try:
            if p.is_file() and not p.is_symlink():
                total += p.stat().st_size
        except OSError:  # removed meanwhile (another writer)
            pass
    return total


def disk_rates_from(job_dirs: Iterable[Path]) -> dict[str, float]:
    """Median bytes per particle-step of the finished (ok) jobs among ``job_dirs``, by
    simulator, over :data:`DEFAULT_DISK_RATES`."""
    groups: dict[str, list[float]] = {}
    for s in samples_of(job_dirs):
        groups.setdefault(s.simulator, []).append(
            directory_bytes(s.job_dir) / (s.n_steps * s.n_particles))
    return {**DEFAULT_DISK_RATES, **{k: statistics.median(v) for k, v in groups.items()}}


def disk_bytes(jobs: Sequence[Job], rates: dict[str, float] | None = None) -> dict[str, float]:
    """Bytes each job's directory needs by the model: steps × particles × its simulator's
    rate (job id -> bytes)."""
    rates = {**DEFAULT_DISK_RATES, **(rates or {})}
    return {j.job_id: j.n_steps * j.setup_particles * rates.get(j.simulator, 0.0)
            for j in jobs}
