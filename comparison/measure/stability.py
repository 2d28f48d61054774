"""Stability of a die-compaction run, measured from its timeseries (pure functions).

A numerically unstable dense bed does not blow up at once: its kinetic energy (mostly
spin) grows exponentially while the punch keeps pushing at the same rate, the contact
forces get noisy and the punch force falls short. The Rayleigh criterion does not see
this; the energy does. :func:`assess` decides from the series of one run (time, punch
gap, punch force, kinetic energy) whether the kinetic energy grew *without a cause*.

The criterion
-------------
Only the compaction stage is judged (the punch moves down and does work on the bed;
settling, retraction and rest have no work input to compare with). At every saved row
the kinetic energy E is compared with what the punch can explain::

    E_ref = 1/2 M v^2  +  F v tau        eta = E / E_ref

``M`` the bed mass, ``v`` the punch speed (from the gap series), ``F`` the punch force
(positive part), ``tau`` the Rayleigh time of the job: the bed moving with the punch,
plus the work the punch puts in during one Rayleigh time, the time in which contact
damping removes it. A stable bed keeps ``eta`` below about 1 and, as the force grows
during compaction, ``eta`` *falls* (measured, MP bed in LIGGGHTS at 0.1 m/s and
dt = 1e-6 s: E stays 1e-5 to 1e-4 J while F v tau grows from 1e-4 to 8e-3 J). An
unstable bed makes ``eta`` *rise* by orders of magnitude (dt = 2.5e-6 s: from 0.02 to
12 between gaps of 12.4 and 8.1 mm). So the run is unstable when

* the rows are *loaded*: the punch-work term dominates, ``F v tau >= LOADED * 1/2 M v^2``
  with F the highest force so far (before that the bed is pushed into shape and its
  energy is the bulk motion, with bursts of ``eta`` ~ 1-4 when the punch first meets it;
  a bed that blows apart loses its force, not its energy), and
* the *sustained* ``eta`` (its minimum over :data:`SUSTAIN_ROWS` consecutive rows:
  rearrangement bursts last one row at the study's save interval) has risen above its
  *baseline*, the running minimum of the sustained ``eta`` over the loaded rows before
  (not below :data:`ETA_FLOOR`: tiny baselines would turn noise into growth), either

  - by :data:`GROWTH` times, to at least :data:`ETA_MIN` (growth to a negligible level
    is not flagged), or
  - by :data:`RISE` times, to at least :data:`ETA_MAX`: more kinetic energy than the
    punch supplies, and rising (a bed still calming down from its pour when the punch
    meets it has a large but *falling* ``eta``).

A single row with ``eta >= ETA_EXPLODE`` that grew :data:`GROWTH` times over every
earlier compaction row flags the run too, loaded or not (a bed that blows apart within a
save interval, then loses its particles).

``instability_gap`` is the punch gap at the last row before the first flagged row
whose ``eta`` was within :data:`ONSET` times the baseline: where the growth left the
noise band. ``peak_kinetic_energy`` (and its rotational part) are the maxima over the
compaction stage, whatever the verdict.

Calibration (LIGGGHTS, linear law, seed 1). MP bed (556 spheres) at 0.1 m/s: dt = 1e-6 s
stays stable (sustained ``eta`` at most 0.22 when loaded, growth x1.4); dt = 2e-6 s
(10 % Rayleigh) grows from 8.7 mm on (rotational energy x600 in the last 0.5 mm, growth
x48, max force 4 % below dt = 1e-6 s); dt = 2.5e-6 s from 12 mm (``eta`` up to 11, max
force 49 % below dt/2); at 0.2 m/s dt = 3.125e-6 s from 12 mm (``eta`` 24, max force 49 %
below dt/2). The tiny test die (24 spheres, 0.5 m/s): 1e-6 and 2e-6 s stable (sustained
``eta`` <= 0.05); 4e-6, 5e-6 and 6.25e-6 s flagged (sustained ``eta`` 3.2-8.3, max force
63-74 % below dt = 1e-6 s); 1e-5 s blows apart within a row (``eta`` 6e3) and loses
particles. YADE: the tiny die stable at 2e-6 s (``eta`` <= 0.11); at 6.25e-6 s at the edge
(``eta`` 51-170: flagged or not by round-off), flagged at 6.76e-6 s (``eta`` 250);
the MP bed at 0.2 m/s stable at 2e-6 s (``eta`` <= 0.15), flagged from
12.4 mm at 3.125e-6 s (``eta`` 143, 71 % spin at the peak; max force 47 % below dt/2).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: Rows count as loaded when the punch work in one Rayleigh time exceeds the bulk motion
#: energy this many times (stable beds show sustained ``eta`` up to 1.7 below that).
LOADED = 3.0
#: Consecutive rows the growth must last (rearrangement bursts are single rows).
SUSTAIN_ROWS = 3
#: Growth of ``eta`` over its baseline that flags a run: a stable bed's sustained ``eta``
#: varies by less than x2 when loaded; the instabilities measured grow x5 to x600.
GROWTH = 10.0
#: Lowest ``eta`` flagged by growth alone: growth to below this is negligible.
ETA_MIN = 0.03
#: ``eta`` above which the energy exceeds what the punch supplies (stable: <= 0.22,
#: unstable: >= 3.2 measured) ...
ETA_MAX = 1.0
#: ... which flags a run when it also rose this many times over the baseline.
RISE = 2.0
#: ``eta`` of a single row that flags a run when it also grew :data:`GROWTH` times over
#: every earlier compaction row: a bed blowing apart (stable runs: single rows up to ~13,
#: a burst when the punch first meets the bed; a bed that explodes: 6e3).
ETA_EXPLODE = 100.0
#: Lowest baseline ``eta`` growth is measured from.
ETA_FLOOR = 2e-3
#: The onset is where ``eta`` was last within this factor of the baseline.
ONSET = 2.0


@dataclass(frozen=True)
class Stability:
    """The verdict on one run (the ``results.json`` keys of the same names)."""

    stable: bool | None
    instability_gap: float | None
    instability_time: float | None
    peak_kinetic_energy: float | None
    peak_kinetic_energy_rotational: float | None
    rotational_share_at_peak: float | None
    max_energy_ratio: float | None
    max_energy_growth: float | None

    def as_dict(self) -> dict[str, Any]:
        """The fields, for results.json."""
        return asdict(self)


def reference_energy(v: np.ndarray, force: np.ndarray, mass: float, tau: float) -> np.ndarray:
    """``E_ref = 1/2 M v^2 + F v tau`` per row (see the module doc)."""
    v = np.abs(np.asarray(v, float))
    return 0.5 * mass * v * v + np.clip(np.asarray(force, float), 0.0, None) * v * tau


def punch_speed(time: np.ndarray, gap: np.ndarray) -> np.ndarray:
    """Downward punch speed per row from the gap series (central differences)."""
    time, gap = np.asarray(time, float), np.asarray(gap, float)
    if len(time) < 2:
        return np.zeros(len(time))
    return -np.gradient(gap, time)


def assess(time: np.ndarray, gap: np.ndarray, force: np.ndarray, kinetic: np.ndarray,
           rotational: np.ndarray | None, *, mass: float, tau: float,
           compaction: np.ndarray | None = None) -> Stability:
    """Whether the kinetic energy grew without a cause during compaction.

    ``compaction`` marks the rows of the compaction stage (default: the rows where
    the punch moves down). ``rotational`` may be None (raw output that predates the
    split); the verdict uses the total ``kinetic``.
    """
    time = np.asarray(time, float)
    gap = np.asarray(gap, float)
    force = np.asarray(force, float)
    kinetic = np.asarray(kinetic, float)
    if compaction is None:
        compaction = punch_speed(time, gap) > 0.0
    idx = np.flatnonzero(np.asarray(compaction, bool))
    v = np.zeros(len(time))
    v[idx] = punch_speed(time[idx], gap[idx])  # within the stage: its last row included
    idx = idx[v[idx] > 0.0]
    if idx.size == 0:
        return Stability(None, None, None, None, None, None, None, None)
    e = kinetic[idx]
    rot = None if rotational is None else np.asarray(rotational, float)[idx]
    k_peak = int(np.argmax(e))
    peak = float(e[k_peak])
    share = float(rot[k_peak] / peak) if rot is not None and peak > 0 else None
    e_ref = reference_energy(v[idx], force[idx], mass, tau)
    eta = e / np.where(e_ref > 0.0, e_ref, math.inf)
    # loaded once the force has been high: an exploding bed's force collapses, its energy not
    held = np.maximum.accumulate(np.clip(force[idx], 0.0, None))
    loaded = LOADED * 0.5 * mass * v[idx] ** 2 <= held * v[idx] * tau
    n = len(idx)
    sustained = np.array([eta[max(0, i - SUSTAIN_ROWS + 1):i + 1].min()
                          if i + 1 >= SUSTAIN_ROWS else 0.0 for i in range(n)])
    baseline = math.inf
    first = None
    growth_max = 1.0
    base_at_first = math.nan
    for i in range(n):
        if not loaded[i]:
            continue
        start = i - SUSTAIN_ROWS + 1
        window_loaded = start >= 0 and loaded[start:i + 1].all()
        if window_loaded and math.isfinite(baseline):
            b = max(baseline, ETA_FLOOR)
            growth_max = max(growth_max, sustained[i] / b)
            grew = sustained[i] >= GROWTH * b and sustained[i] >= ETA_MIN
            above = sustained[i] >= RISE * b and sustained[i] >= ETA_MAX
            if first is None and (grew or above):
                first = i
                base_at_first = b
        if window_loaded:
            baseline = min(baseline, sustained[i])
    # a bed blowing apart within a row or two, loaded or not (explosion)
    prior = np.minimum.accumulate(np.concatenate([[math.inf], eta[:-1]]))
    blown = np.flatnonzero((eta >= ETA_EXPLODE)
                           & (eta >= GROWTH * np.maximum(prior, ETA_FLOOR)))
    if blown.size and (first is None or blown[0] < first):
        first = int(blown[0])  # the onset: where eta left the typical level before it
        base_at_first = max(float(np.median(eta[:first])), ETA_FLOOR)
    gap_at = t_at = None
    if first is not None:
        j = first
        while j > 0 and eta[j] > ONSET * base_at_first:
            j -= 1
        gap_at, t_at = float(gap[idx[j]]), float(time[idx[j]])
    return Stability(
        stable=first is None,
        instability_gap=gap_at,
        instability_time=t_at,
        peak_kinetic_energy=peak,
        peak_kinetic_energy_rotational=None if rot is None else float(rot.max()),
        rotational_share_at_peak=share,
        max_energy_ratio=float(eta[loaded].max()) if loaded.any() else None,
        max_energy_growth=float(growth_max),
    )


#: The results.json keys :func:`of_timeseries` fills (all None when not measurable).
RESULT_KEYS = tuple(Stability.__dataclass_fields__)


def bed_mass(setup: dict[str, Any]) -> float:
    """Mass of the particles [kg] from setup.json (solid volume, mass fractions, densities)."""
    spec, derived = setup["spec"], setup["derived"]
    mats = spec["materials"]
    return float(derived["solid_volume"]) / sum(
        w / float(mats[m]["density"]) for m, w in derived["mass_fractions"].items())


def of_timeseries(ts: Any, setup: dict[str, Any]) -> Stability:
    """:func:`assess` on a job's timeseries (``timeseries.csv`` with ``stage``, or the raw
    series with ``punch_z``, whose stages follow from the setup's schedule)."""
    numeric = [c for c in ("time", "punch_gap", "punch_z", "punch_force", "kinetic_energy",
                           "kinetic_energy_rotational") if c in ts]
    ts = ts[np.isfinite(ts[numeric].to_numpy(float)).all(axis=1)]  # a failed run's NaN rows
    gap = ts["punch_gap"] if "punch_gap" in ts else ts["punch_z"]  # lower punch at z = 0
    time = ts["time"].to_numpy(float)
    if "stage" in ts:
        compaction = (ts["stage"] == "compaction").to_numpy()
    else:
        stage = next(s for s in setup["derived"]["schedule"] if s["name"] == "compaction")
        compaction = (time > stage["start"] + 1e-12) & (time <= stage["end"] + 1e-12)
    rot = ts["kinetic_energy_rotational"] if "kinetic_energy_rotational" in ts else None
    return assess(time, gap.to_numpy(float), ts["punch_force"].to_numpy(float),
                  ts["kinetic_energy"].to_numpy(float),
                  None if rot is None else rot.to_numpy(float), mass=bed_mass(setup),
                  tau=float(setup["derived"]["rayleigh_time"]), compaction=compaction)
