"""Stability of a die-compaction run, measured from its timeseries (pure functions).

A numerically unstable dense bed does not blow up at once: its kinetic energy (mostly
spin) grows while the punch keeps pushing, and the punch force falls short. :func:`assess`
compares the kinetic energy E with what the punch explains, eta = E / (1/2 M v^2 + F v tau),
over the loaded compaction rows. The criterion, its constants and their calibration:
``docs/stability.md``.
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
#: The keys :func:`of_strength` fills: the same criterion on the diametral test's rows
#: (``strength_instability_gap`` is the platen gap); None without a test.
STRENGTH_FIELDS = ("stable", "instability_gap", "instability_time", "max_energy_ratio",
                   "max_energy_growth")
STRENGTH_RESULT_KEYS = tuple(f"strength_{k}" for k in STRENGTH_FIELDS)


def bed_mass(setup: dict[str, Any]) -> float:
    """Mass of the particles [kg] from setup.json (solid volume, mass fractions, densities)."""
    spec, derived = setup["spec"], setup["derived"]
    mats = spec["materials"]
    return float(derived["solid_volume"]) / sum(
        w / float(mats[m]["density"]) for m, w in derived["mass_fractions"].items())


def of_strength(ts: Any, setup: dict[str, Any]) -> dict[str, Any]:
    """:func:`assess` on the diametral test's rows (``process.strength``): the platens
    play the punch, their gap closing at twice the platen speed and the platen force
    doing the work (E_ref = 1/2 M (2v)^2 + F 2v tau: both platens push). The keys of
    :data:`STRENGTH_RESULT_KEYS`, all None without a test."""
    out: dict[str, Any] = dict.fromkeys(STRENGTH_RESULT_KEYS)
    if "strength" not in setup["derived"] or "platen_force" not in ts:
        return out
    start = next(s["start"] for s in setup["derived"]["schedule"] if s["name"] == "strength")
    cols = ["time", "platen_gap", "platen_force", "kinetic_energy"]
    ts = ts[np.isfinite(ts[cols].to_numpy(float)).all(axis=1)]
    time = ts["time"].to_numpy(float)
    rot = ts["kinetic_energy_rotational"] if "kinetic_energy_rotational" in ts else None
    verdict = assess(time, ts["platen_gap"].to_numpy(float),
                     ts["platen_force"].to_numpy(float), ts["kinetic_energy"].to_numpy(float),
                     None if rot is None else rot.to_numpy(float), mass=bed_mass(setup),
                     tau=float(setup["derived"]["rayleigh_time"]),
                     compaction=time >= start - 1e-9).as_dict()
    return {f"strength_{k}": verdict[k] for k in STRENGTH_FIELDS}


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
