"""The state a frozen comparison evaluates, and its checks.

The state: ``--state FILE`` (:data:`comparison.formats.SETTLED_COLUMNS`), or the
job's own snapshot at ``G`` (``raw/snapshot_compaction_start.csv`` at the initial
gap, ``raw/snapshot_max_compaction.csv`` at the compaction gap; both backends write
them at full precision, density and material come from ``particles.txt`` and the
spins, which snapshots lack, are zero). Without ``--velocities`` every velocity and
spin is set to zero. The state both codes read is written to ``DIR/state.csv``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison.config.errors import InputError
from comparison.formats import SETTLED_COLUMNS, SNAPSHOT_COLUMNS
from comparison.layout import PARTICLE_FILE
from comparison.measure import results

#: Snapshots taken while the matrix is there, and the spec key of their gap.
SNAPSHOT_GAPS = {"compaction_start": "initial_gap", "max_compaction": "compaction_gap"}


def read_state(path: Path, setup: dict[str, Any]) -> pd.DataFrame:
    """A state file with :data:`SETTLED_COLUMNS` (bad input: :class:`InputError`)."""
    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise InputError("state file does not exist", file=str(path)) from None
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise InputError(f"cannot read the state: {err}", file=str(path)) from None
    missing = [c for c in SETTLED_COLUMNS if c not in df.columns]
    if missing:
        raise InputError(
            f"state lacks columns {missing}",
            file=str(path),
            fix=f"a CSV with the columns {','.join(SETTLED_COLUMNS)}",
        )
    df = df[SETTLED_COLUMNS].copy()
    _check_state(df, setup, str(path))
    return df


def snapshot_state(jobdir: Path, setup: dict[str, Any], gap: float) -> tuple[pd.DataFrame, str]:
    """The job's own snapshot at ``gap`` with density and material from particles.txt."""
    spec = setup["spec"]
    gaps = {name: float(spec["geometry" if key == "initial_gap" else "process"][key])
            for name, key in SNAPSHOT_GAPS.items()}
    names = [n for n, g in gaps.items() if math.isclose(g, gap, rel_tol=1e-9, abs_tol=0.0)]
    if not names:
        avail = ", ".join(f"{g!r} m ({n})" for n, g in gaps.items())
        raise InputError(
            f"the job has no snapshot at gap {gap!r} m with the die in place",
            key="--gap",
            fix=f"use one of {avail}, or give the state with --state FILE",
        )
    path = results.snapshot_path(Path(jobdir), names[0])
    if not path.is_file():
        raise InputError(
            f"no snapshot {path.name} (has the job run?)",
            file=str(path),
            fix="run the job first (cohesion-study run-job JOBDIR) or give --state FILE",
        )
    try:
        snap = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise InputError(f"cannot read the snapshot: {err}", file=str(path)) from None
    if [c for c in SNAPSHOT_COLUMNS if c not in snap.columns]:
        raise InputError(f"snapshot lacks columns of {SNAPSHOT_COLUMNS}", file=str(path))
    particles = results.particle_table(Path(jobdir))
    merged = snap.merge(particles[["id", "density", "material"]], on="id", how="left")
    if merged["material"].isna().any():
        raise InputError(f"snapshot ids not in {PARTICLE_FILE}", file=str(path))
    for c in ("wx", "wy", "wz"):
        merged[c] = 0.0
    df = merged[SETTLED_COLUMNS].copy()
    _check_state(df, setup, str(path))
    return df, str(path)


def state_at_gap(jobdir: Path, setup: dict[str, Any], gap: float,
                 state_file: Path | None) -> tuple[pd.DataFrame, str]:
    """The state a diagnostic starts from: ``state_file`` (:func:`read_state`) or the
    job's own snapshot at ``gap`` (:func:`snapshot_state`), checked against the gap and
    the die (:func:`check_gap`); with where it came from."""
    if state_file is not None:
        state, source = read_state(Path(state_file), setup), str(state_file)
    else:
        state, source = snapshot_state(jobdir, setup, gap)
    check_gap(state, gap, float(setup["spec"]["geometry"]["die_diameter"]))
    return state, source


def _check_state(df: pd.DataFrame, setup: dict[str, Any], where: str) -> None:
    if df.empty:
        raise InputError("the state holds no particles", file=where)
    if df["id"].duplicated().any():
        raise InputError("the state lists a particle id twice", file=where)
    mats = set(setup["spec"]["mixture"])
    unknown = sorted(set(df["material"].astype(str)) - mats)
    if unknown:
        raise InputError(f"unknown materials {unknown}; the mixture has {sorted(mats)}", file=where)
    values = df.drop(columns="material").to_numpy(float)
    if not np.isfinite(values).all():
        raise InputError("the state holds non-finite values", file=where)
    if not (df["radius"] > 0).all() or not (df["density"] > 0).all():
        raise InputError("radii and densities must be > 0", file=where)


def check_gap(state: pd.DataFrame, gap: float, die_diameter: float) -> None:
    """The state must fit the die with the punch at ``gap``: no centre outside it."""
    if not (math.isfinite(gap) and gap > 0.0):
        raise InputError(f"must be a positive length in metres (got {gap!r})", key="--gap")
    z, r = state["z"].to_numpy(float), state["radius"].to_numpy(float)
    rho = np.hypot(state["x"].to_numpy(float), state["y"].to_numpy(float))
    bad = (z > gap) | (z < 0.0) | (rho > 0.5 * die_diameter)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"particle {int(state['id'].iloc[i])} (z = {float(z[i])!r} m, r = {float(r[i])!r} m, "
            f"{int(bad.sum())} in all) lies outside the die with the punch at {gap!r} m",
            key="--gap",
            fix="give the gap the state was taken at",
        )


def frozen_state(state: pd.DataFrame, velocities: bool) -> pd.DataFrame:
    """The state both codes get: with its velocities and spins, or all zero."""
    out = state.copy()
    if not velocities:
        for c in ("vx", "vy", "vz", "wx", "wy", "wz"):
            out[c] = 0.0
    return out.sort_values("id").reset_index(drop=True)


def state_csv(state: pd.DataFrame) -> str:
    """The state as CSV with exact floats."""
    return state.to_csv(index=False, float_format=lambda x: repr(float(x) + 0.0))
