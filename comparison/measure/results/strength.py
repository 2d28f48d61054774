"""The diametral compression ("Brazilian") test's metrics: pure functions of a run's rows
and particle states, the same for both simulators.

force against displacement
    the rows of the ``strength`` stage: ``platen_force`` (the mean of the two platens'
    x forces, positive squeezing) against ``platen_displacement``, how much the platen
    gap has closed since the stage started [m].
peak
    the largest platen force F of the curve averaged over :data:`FORCE_WINDOW` of closure
    (:func:`smoothed_force`), its displacement and time; the largest single row's force
    too (``strength_peak_force_raw``). A row is one step's force: the platens' few dozen
    contacts rattle, and on a compact that yields rather than breaks a row's force
    fluctuates by about 15 % about the curve, so the largest row is the largest of many
    draws and grows with the number of rows a test saves (four times as many at a
    quarter of the speed). The averaged curve's peak does not.
plateau
    a compact that yields rather than breaks carries a plateau, not a peak: the plateau
    force is the mean platen force of the rows from the first at which the averaged
    force reaches half its peak to the end (:func:`plateau`; its closure there too).
the compact's size
    D and t measured from the particles at the start of the test (snapshot ``final``,
    the end of the rest): the largest cluster of touching spheres
    (:func:`comparison.measure.results.spheres.largest_cluster`), D = twice the largest
    distance of a sphere surface from the vertical axis through its centroid, t = its
    highest sphere top minus its lowest sphere bottom (the compact's envelope,
    :func:`~comparison.measure.results.spheres.compact_envelope`).
tensile strength
    sigma_t = 2 F / (pi D t) (:func:`tensile_strength`).
broken contacts
    particle pairs (by id) overlapping at the start of the test that no longer overlap at
    the peak row and at the end (:func:`broken_contacts`).
fragments
    connected components of the contact network (overlap > 0) at the end, single
    particles included: their number and sizes in particles, largest first
    (:func:`fragments`).
gravity and the lower punch
    the compact stands on the lower punch: its weight W = sum m g presses it there, and
    the punch's friction can hold about mu W horizontally against the platens' squeeze
    (mu N with N the punch's load, ``lower_punch_force``: W plus what the platens'
    friction presses down); ``lower_punch_shear`` (|horizontal force| on the lower punch)
    is what it does hold. All are reported next to F (:func:`gravity_and_friction`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from comparison.measure.results.spheres import compact_envelope, contact_pairs

#: results.json keys of the test (None without one).
RESULT_KEYS = (
    "strength_peak_force", "strength_peak_displacement", "strength_peak_time",
    "strength_peak_force_raw", "strength_plateau_force", "strength_plateau_from",
    "strength_diameter", "strength_thickness", "tensile_strength",
    "strength_end_reason", "strength_end_time", "strength_end_displacement",
    "strength_contacts_start", "strength_contacts_broken_peak", "strength_contacts_broken_end",
    "strength_fragments", "strength_largest_fragment", "strength_fragment_sizes",
    "strength_weight", "strength_friction_limit", "strength_lower_punch_shear_at_peak",
    "strength_lower_punch_load_at_peak",
)


#: The closure over which the platen force is averaged for the peak [m] (a centred window
#: over the saved rows): about a quarter of the study's particle diameter, 25 rows at the
#: default platen speed and save interval (docs/explanation/strength.md measures why).
FORCE_WINDOW = 5.0e-4
#: How far a window's edge is widened, relative to the window (:func:`smoothed_force`).
EDGE = 1e-4


def force_curve(rows: pd.DataFrame) -> pd.DataFrame:
    """The test's rows (``time``, ``platen_gap``, ``platen_force``) with
    ``platen_displacement``: the gap's closure since the first row [m]."""
    out = rows.copy()
    out["platen_displacement"] = float(rows["platen_gap"].iloc[0]) - rows["platen_gap"]
    return out


def smoothed_force(curve: pd.DataFrame, window: float = FORCE_WINDOW) -> np.ndarray:
    """The platen force of :func:`force_curve`'s rows averaged over the rows whose
    closure lies within ``window`` / 2 of each row's (fewer rows near the ends). A row
    at the window's edge is in it: where the rows are evenly spaced and the half window
    is a whole number of rows, round-off (the timeseries' written digits) must not
    decide it, so the edge is widened by 1e-4 of the window (far below a row's spacing)."""
    x = curve["platen_displacement"].to_numpy(float)
    f = curve["platen_force"].to_numpy(float)
    if len(x) == 0:
        return f
    order = np.argsort(x, kind="stable")
    xs, fs = x[order], f[order]
    half = 0.5 * window * (1.0 + EDGE)
    lo = np.searchsorted(xs, x - half, side="left")
    hi = np.searchsorted(xs, x + half, side="right")
    total = np.concatenate([[0.0], np.cumsum(fs)])
    return (total[hi] - total[lo]) / (hi - lo)


def peak(curve: pd.DataFrame, smooth: np.ndarray) -> dict[str, float]:
    """The peak of ``smooth`` (the curve's :func:`smoothed_force`: the force F), where and
    when it is, and the largest single row's force."""
    row = curve.iloc[int(smooth.argmax())]
    return {"strength_peak_force": float(smooth.max()),
            "strength_peak_displacement": float(row["platen_displacement"]),
            "strength_peak_time": float(row["time"]),
            "strength_peak_force_raw": float(curve["platen_force"].max())}


def plateau(curve: pd.DataFrame, smooth: np.ndarray) -> dict[str, float | None]:
    """The plateau force (the mean platen force of the rows from the first whose averaged
    force ``smooth``, the curve's :func:`smoothed_force`, reaches half its peak, to the
    last) and that first row's closure; None when the force never rises above zero."""
    if len(smooth) == 0 or not smooth.max() > 0.0:
        return {"strength_plateau_force": None, "strength_plateau_from": None}
    first = int(np.argmax(smooth >= 0.5 * smooth.max()))
    rows = curve.iloc[first:]
    return {"strength_plateau_force": float(rows["platen_force"].mean()),
            "strength_plateau_from": float(rows["platen_displacement"].iloc[0])}


def tensile_strength(force: float, diameter: float, thickness: float) -> float:
    """sigma_t = 2 F / (pi D t) [Pa]: the Brazilian test's tensile strength of a disc."""
    return 2.0 * force / (math.pi * diameter * thickness)


def compact_size(snapshot: pd.DataFrame) -> tuple[float | None, float | None]:
    """(D, t) of the compact in ``snapshot`` (module doc), None when no particle is left."""
    env = compact_envelope(snapshot)
    if env["compact_radius"] is None:
        return None, None
    return 2.0 * float(env["compact_radius"]), float(env["compact_height"])


def contact_set(state: pd.DataFrame) -> set[tuple[int, int]]:
    """The overlapping pairs of a particle state (``id``, ``radius``, ``x``, ``y``, ``z``)
    by particle id, smaller id first."""
    ids = state["id"].to_numpy(np.int64)
    pairs, _ = contact_pairs(state[["x", "y", "z"]].to_numpy(float),
                             state["radius"].to_numpy(float))
    a, b = ids[pairs[:, 0]], ids[pairs[:, 1]]
    return {(int(min(i, j)), int(max(i, j))) for i, j in zip(a, b, strict=True)}


def broken_contacts(start: pd.DataFrame, later: pd.DataFrame) -> int:
    """Pairs touching in ``start`` that no longer touch in ``later`` (pairs of which a
    particle is missing from ``later`` count as broken)."""
    return len(contact_set(start) - contact_set(later))


def broken_per_particle(start: pd.DataFrame, later: pd.DataFrame) -> dict[int, int]:
    """For each particle id of ``start``: how many of its contacts there are broken in
    ``later`` (:func:`broken_contacts`, counted at both particles of a pair)."""
    out = dict.fromkeys((int(i) for i in start["id"]), 0)
    for i, j in contact_set(start) - contact_set(later):
        out[i] += 1
        out[j] += 1
    return out


def fragments(state: pd.DataFrame) -> list[int]:
    """Sizes (particles) of the connected components of the contact network of
    ``state``, largest first; a particle touching none is a fragment of one."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(state)
    if n == 0:
        return []
    pairs, _ = contact_pairs(state[["x", "y", "z"]].to_numpy(float),
                             state["radius"].to_numpy(float))
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    return sorted(np.bincount(label).tolist(), reverse=True)


def gravity_and_friction(mass: float, gravity: Any, friction: float) -> dict[str, float]:
    """The compact's weight W = m |g| [N] and the most the lower punch's friction can hold
    against the platens, mu W [N]."""
    g = math.sqrt(sum(float(x) ** 2 for x in gravity))
    w = float(mass) * g
    return {"strength_weight": w, "strength_friction_limit": float(friction) * w}


def strength_results(rows: pd.DataFrame, start: pd.DataFrame, states: pd.DataFrame,
                     record: dict[str, Any], *, dt: float, mass: float, gravity: Any,
                     friction: float) -> tuple[dict[str, Any], pd.DataFrame]:
    """Every key of :data:`RESULT_KEYS` and the test's curve.

    ``rows``: the timeseries rows of the ``strength`` stage (with ``platen_gap``,
    ``platen_force``, ``lower_punch_shear``); ``start``: the particles at its start
    (snapshot ``final``); ``states``: the particles at its saved rows (``step``, ``id``,
    ``radius``, ``x``, ``y``, ``z``); ``record``: raw/strength.json; ``dt`` the timestep
    [s] (row time = step x dt); ``mass``: the compact's mass [kg].
    """
    curve = force_curve(rows)
    smooth = smoothed_force(curve)
    top = peak(curve, smooth)
    d, t = compact_size(start)
    steps = sorted(int(s) for s in states["step"].unique())
    if not steps:
        raise ValueError("no particle state of the diametral test")
    peak_step = min(steps, key=lambda s: abs(s * dt - top["strength_peak_time"]))
    by_step = {s: f.drop(columns="step") for s, f in states.groupby("step")}
    at_peak, at_end = by_step[peak_step], by_step[steps[-1]]
    sizes = fragments(at_end)
    row_peak = curve.iloc[int(smooth.argmax())]
    out = {
        **top,
        **plateau(curve, smooth),
        "strength_diameter": d,
        "strength_thickness": t,
        "tensile_strength": None if d is None or t is None
        else tensile_strength(top["strength_peak_force"], d, t),
        "strength_end_reason": str(record["reason"]),
        "strength_end_time": float(curve["time"].iloc[-1]),
        "strength_end_displacement": float(curve["platen_displacement"].iloc[-1]),
        "strength_contacts_start": len(contact_set(start)),
        "strength_contacts_broken_peak": broken_contacts(start, at_peak),
        "strength_contacts_broken_end": broken_contacts(start, at_end),
        "strength_fragments": len(sizes),
        "strength_largest_fragment": sizes[0] if sizes else None,
        "strength_fragment_sizes": sizes,
        **gravity_and_friction(mass, gravity, friction),
        "strength_lower_punch_shear_at_peak": float(row_peak["lower_punch_shear"]),
        "strength_lower_punch_load_at_peak": float(row_peak["lower_punch_force"])
        if "lower_punch_force" in row_peak else None,
    }
    return out, curve
