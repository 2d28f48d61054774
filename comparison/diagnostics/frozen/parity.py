"""The force parity of one frozen state: what is compared, against which tolerances.

What is compared (``DIR/frozen.json``, ``DIR/frozen_particles.csv``):


* per particle the total force and torque, |ΔF| and |ΔT| (YADE − LIGGGHTS), relative
  to the *mean contact force*: the mean Hertz normal force k_n·δ over the state's
  sphere–sphere contacts (:func:`mean_contact_force`; torques relative to it times the
  mean radius); separately for the particles at the die wall and away from it;
* the punch and lower-punch z forces, each code's own measure (the backends');
* the radial die force: every particle's die-wall force is the difference of its
  force with and without the die (a second evaluation of the same state without the
  matrix), and the radial die force is Σ −F_die·r̂ with r̂ = (x, y)/|(x, y)| at the
  particle: the force pushing the die outwards, measured the same way in both codes
  whatever the wall's contact model.

The tolerances (:data:`comparison.targets.FROZEN`): per-particle |ΔF| ≤ 1e-5 of the
mean contact force at rest, ≤ 1e-4 with velocities; punch, lower-punch and die forces
≤ 1e-4 relative (:func:`compare`'s ``checks`` and ``passed``, in ``frozen.json``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from comparison import laws
from comparison.targets import FROZEN

FORCE_COLUMNS = ["fx", "fy", "fz", "tx", "ty", "tz"]
#: A particle whose die force exceeds this fraction of the mean contact force touches
#: the die (in either code); below it the difference of two evaluations is round-off.
AT_DIE_FRACTION = 1e-9


@dataclass(frozen=True)
class ContactScale:
    """The state's sphere–sphere contacts: how many, their mean Hertz force, deepest overlap."""

    mean_force: float
    n_contacts: int
    max_overlap_fraction: float  # max δ / min(r_i, r_j)


def mean_contact_force(state: pd.DataFrame, setup: dict[str, Any]) -> ContactScale:
    """The mean Hertz normal force k_n·δ [N] over the state's sphere–sphere contacts."""
    mats = setup["spec"]["materials"]
    x = state[["x", "y", "z"]].to_numpy(float)
    r = state["radius"].to_numpy(float)
    young = np.array([mats[m]["young"] for m in state["material"]], float)
    poisson = np.array([mats[m]["poisson"] for m in state["material"]], float)
    i, j = np.triu_indices(len(r), 1)
    delta = r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)
    touch = delta > 0.0
    i, j, delta = i[touch], j[touch], delta[touch]
    if not delta.size:
        return ContactScale(0.0, 0, 0.0)
    ystar = 1.0 / ((1.0 - poisson[i] ** 2) / young[i] + (1.0 - poisson[j] ** 2) / young[j])
    rstar = r[i] * r[j] / (r[i] + r[j])
    _, kn = laws.hertz_stiffness(ystar, rstar, delta)  # type: ignore[arg-type]
    return ContactScale(
        float(np.mean(np.asarray(kn) * delta)),
        int(delta.size),
        float(np.max(delta / np.minimum(r[i], r[j]))),
    )


def radial_die_force(xy: np.ndarray, die_forces: np.ndarray) -> np.ndarray:
    """Per particle −F_die·r̂ (r̂ = (x, y)/|(x, y)|): the force pushing the die outwards."""
    xy = np.asarray(xy, float)[:, :2]
    rho = np.hypot(xy[:, 0], xy[:, 1])
    rhat = np.divide(xy, rho[:, None], out=np.zeros_like(xy), where=rho[:, None] > 0.0)
    return -np.einsum("ij,ij->i", np.asarray(die_forces, float)[:, :2], rhat)


def relative(a: float, b: float) -> float:
    """|a − b| / |b| (0 when both vanish, inf when only ``b`` does; None in frozen.json)."""
    if a == b:
        return 0.0
    return abs(a - b) / abs(b) if b != 0.0 else math.inf


def compare(
    state: pd.DataFrame,
    forces: dict[str, pd.DataFrame],
    walls: dict[str, dict[str, float]],
    scale: float,
    tolerance: float,
) -> tuple[dict[str, Any], pd.DataFrame]:
    """Differences of the two codes: (summary, per-particle frame).

    ``forces`` maps ``yade``, ``yade_nodie``, ``liggghts``, ``liggghts_nodie`` to
    frames of :data:`FORCE_COLUMNS` indexed by particle id; ``walls`` maps ``yade``
    and ``liggghts`` to their ``punch_force`` and ``lower_punch_force``; ``scale`` is
    the mean contact force; ``tolerance`` the per-particle bound (relative to it).
    """
    ids = state["id"].to_numpy()
    get = {k: f.loc[ids, FORCE_COLUMNS].to_numpy(float) for k, f in forces.items()}
    fy, fl = get["yade"], get["liggghts"]
    die = {c: get[c][:, :3] - get[f"{c}_nodie"][:, :3] for c in ("yade", "liggghts")}
    xy = state[["x", "y"]].to_numpy(float)
    radial = {c: radial_die_force(xy, die[c]) for c in die}
    eps = AT_DIE_FRACTION * scale
    at_die = (np.linalg.norm(die["yade"], axis=1) > eps) | (
        np.linalg.norm(die["liggghts"], axis=1) > eps
    )
    df = np.linalg.norm(fy[:, :3] - fl[:, :3], axis=1)
    dt = np.linalg.norm(fy[:, 3:] - fl[:, 3:], axis=1)
    torque_scale = scale * float(state["radius"].mean())
    frame = pd.DataFrame({"id": ids, "radius": state["radius"].to_numpy(float)})
    for c in ("x", "y", "z"):
        frame[c] = state[c].to_numpy(float)
    frame["at_die"] = at_die
    for code in ("yade", "liggghts"):
        for k, c in enumerate(FORCE_COLUMNS):
            frame[f"{c}_{code}"] = get[code][:, k]
    frame["dF"] = df
    frame["dF_relative"] = df / scale if scale > 0 else math.inf
    frame["dT"] = dt
    for code in ("yade", "liggghts"):
        for k, c in enumerate(("x", "y", "z")):
            frame[f"die_f{c}_{code}"] = die[code][:, k]
        frame[f"die_radial_{code}"] = radial[code]

    def group(mask: np.ndarray) -> dict[str, Any]:
        if not mask.any():
            return {"n": 0, "max_dF": None, "max_dF_relative": None, "max_dT": None,
                    "max_dT_relative": None}
        return {
            "n": int(mask.sum()),
            "max_dF": float(df[mask].max()),
            "max_dF_relative": float(df[mask].max() / scale) if scale > 0 else math.inf,
            "max_dT": float(dt[mask].max()),
            "max_dT_relative": float(dt[mask].max() / torque_scale)
            if torque_scale > 0
            else math.inf,
        }

    wall = {}
    for key in ("punch_force", "lower_punch_force"):
        y, lg = float(walls["yade"][key]), float(walls["liggghts"][key])
        wall[key] = {"yade": y, "liggghts": lg, "relative_difference": relative(y, lg)}
    y, lg = float(radial["yade"].sum()), float(radial["liggghts"].sum())
    wall["die_radial_force"] = {"yade": y, "liggghts": lg, "relative_difference": relative(y, lg)}
    y, lg = float(-die["yade"][:, 2].sum()), float(-die["liggghts"][:, 2].sum())
    wall["die_axial_force"] = {"yade": y, "liggghts": lg, "relative_difference": relative(y, lg)}
    groups = {
        "all": group(np.ones_like(at_die)),
        "away_from_die": group(~at_die),
        "at_die": group(at_die),
    }
    wt = FROZEN["walls"]
    checks = {
        "particles_away_from_die": _check(groups["away_from_die"]["max_dF_relative"], tolerance),
        "particles_at_die": _check(groups["at_die"]["max_dF_relative"], tolerance),
        "punch_force": _check(wall["punch_force"]["relative_difference"], wt),
        "lower_punch_force": _check(wall["lower_punch_force"]["relative_difference"], wt),
        "die_radial_force": _check(wall["die_radial_force"]["relative_difference"], wt),
    }
    summary = {
        "mean_contact_force": scale,
        "torque_scale": torque_scale,
        "particles": groups,
        "walls": wall,
        "checks": checks,
        "passed": all(c["passed"] for c in checks.values()),
    }
    return summary, frame


def _check(value: float | None, tolerance: float) -> dict[str, Any]:
    ok = value is None or (math.isfinite(value) and value <= tolerance)
    return {"value": value, "tolerance": tolerance, "passed": bool(ok)}
