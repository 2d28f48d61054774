"""The YADE contact-scenario backend (harness side): render, run, parse.

Three stateless steps, as the LIGGGHTS backend (:mod:`comparison.liggghts.contact`):

* :func:`render` — ``scenario.json``: the resolved scenario (the friction cap
  resolved by :func:`comparison.laws.resolve_cap`) and the derived run numbers
  (output schedule, wall facets), everything ``yade_scripts/contact.py`` needs;
* :func:`comparison.simulators.run_yade` runs ``yade -n -x contact.py
  scenario.json WORKDIR`` (log ``yade.log``);
* :func:`read_raw` (the script's CSV -> DataFrame) and :func:`contact_frame`
  (-> the ``contact.csv`` history), both pure.

The model is :mod:`comparison.yade` (``docs/yade-cohesion.md``): YADE's Hertz–Mindlin with
LIGGGHTS's damping and a Python cohesion callback; the scene inside YADE is
:mod:`comparison.yade.contact_scene`.

Output timing. YADE integrates with leapfrog: at step ``n`` the
InteractionLoop and the cohesion callback see x(n) and v(n-1/2), the
NewtonIntegrator then computes v(n+1/2) and x(n+1). The script records each
row at step ``n`` after the callback, so a row holds x(n), the contact force
computed from x(n) (its damping and shear increment use v(n-1/2), as in
LIGGGHTS), and the full-step v(n) = v(n-1/2) + a(n) dt/2 (omega likewise).
At step 0 it records the given v(0) and then sets the stored velocity to
v(0) − a(0) dt/2, so that YADE's first half-step is velocity Verlet's: the
sequence x(n) is LIGGGHTS's even when a force acts at t = 0 (gravity, an
initial overlap). A contact that exists at t = 0 gets its first shear
increment (v(0) dt) in YADE's step 0 but in LIGGGHTS's step 1 (its step-0
force does not advance the history); the script takes YADE's back at step 0
(force, torque and history), so both histories start at step 1.

The contact force on sphere 1 is its body force (YADE keeps gravity out of
the force container); ``normal_force`` = F·n with n from body 2's centre (or
the wall plane) to sphere 1, positive repulsive; ``tangential_force`` =
|F − (F·n)n|; ``overlap`` is geometric, r1 + r2 − |x1 − x2| or r − distance to
the plane; all three are 0 when not touching.

Beyond :data:`comparison.contact.runner.COLUMNS` the frame carries diagnostics
(``runner`` writes only the required columns; the raw CSV stays in the work
directory): ``hertz_normal_force`` (YADE's clipped Hertz + damping normal
force, always >= 0; the callback adds the attractive part unless the
scenario's ``clip_normal_force``), ``shear_elastic``, ``shear_force``,
``sliding``, ``n_contacts`` and ``cohesion_force`` (k A from the overlap,
:func:`comparison.laws.cohesion_force`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison import laws
from comparison.config.errors import ReadError, SimulationFailed
from comparison.config.schema import to_plain
from comparison.contact import layout
from comparison.contact.runner import ContactRun, expected_columns
from comparison.contact.scenario import Scenario
from comparison.inputs.geometry import planes
from comparison.io import write_json_atomic
from comparison.layout import YADE_LOG_FILE as LOG_FILE
from comparison.simulators import YADE_SCRIPTS, run_yade
from comparison.yade.contact_scene import (
    BATCH_ERROR,
    DIAGNOSTICS,  # noqa: F401  (the raw output's)
)
from comparison.yade.exits import failure_reason

SCRIPT = YADE_SCRIPTS / "contact.py"
INPUT = "scenario.json"
RAW = "yade_contact.csv"
SUMMARY = "yade_summary.json"
LOG = LOG_FILE
#: A batch's own output (:func:`simulate_many`), in its first workdir.
BATCH_LOG = "yade-batch.log"


def wall_square(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (4, 3) and faces (2, 3) of the wall: the two-triangle square of
    :func:`comparison.contact.layout.wall_square`, the same as LIGGGHTS's."""
    w = layout.wall(scenario)
    if w is None:
        raise ValueError("the scenario has no wall")
    centre, half = layout.wall_square(scenario)
    return planes.square_mesh_vertices(tuple(centre), w.normal, half)


def render(
    scenario: Scenario,
    *,
    wall_cohesion: bool = False,
    callback_cap: bool | None = None,
    yade_facets: bool = False,
) -> dict[str, Any]:
    """The script's input document (written as ``scenario.json``).

    The scenario's interaction switches become the model's, as a study's do
    (:mod:`comparison.yade.scene`): ``yade_secant_shear`` its ``secant_shear``,
    ``clip_normal_force`` its ``unclip_normal`` (the negation: YADE's Mindlin
    clips, the callback adds the attractive part back unless the scenario clips).
    The keyword options are those of :class:`comparison.yade.model.ContactModel`:
    ``wall_cohesion`` (cohesion on the wall too; the runner passes the scenario's
    key) and ``callback_cap`` (force (True) or forbid (False) the friction cap in
    the callback; None: the model's choice); and ``yade_facets``: the wall as two
    YADE facets with YADE's own Mindlin contact (incremental history, YADE's cap)
    instead of a study's LIGGGHTS mesh wall (a check of YADE's own physics; the
    runner never sets it).
    """
    sched = layout.schedule(scenario)
    plain = to_plain(scenario)
    plain["friction_cap"] = laws.resolve_cap(scenario.law, scenario.friction_cap)
    wall = None
    if layout.wall(scenario) is not None:
        wall_body = layout.wall(scenario)
        assert wall_body is not None
        n, _, _ = planes.plane_basis(wall_body.normal)
        dist = float(np.dot(np.subtract(scenario.bodies[0].position, wall_body.point), n))
        if not dist > 0.0:
            raise SimulationFailed(
                f"sphere 1 starts on the wrong side of the wall (signed distance {dist!r} m); "
                "the wall normal must point towards the sphere"
            )
        vertices, faces = wall_square(scenario)
        wall = {"vertices": vertices.tolist(), "faces": faces.tolist(), "normal": n.tolist()}
    return {
        "scenario": plain,
        "run": {
            "every": sched.every,
            "rows": sched.rows,
            "steps": sched.steps,
            "wall_cohesion": bool(wall_cohesion),
            "unclip_normal": not scenario.clip_normal_force,
            "secant_shear": scenario.yade_secant_shear,
            "yade_facets": bool(yade_facets),
            "callback_cap": callback_cap,
            "wall": wall,
            "raw_output": RAW,
            "summary": SUMMARY,
        },
    }


# ------------------------------------------------------------------ parsing


def read_raw(path: str | Path) -> pd.DataFrame:
    """The script's raw CSV (one row per output step); raises :class:`ReadError`."""
    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except (OSError, ValueError) as err:
        raise ReadError(f"{path}: cannot read the YADE output: {err}") from None
    if "step" not in frame.columns or frame.empty:
        raise ReadError(f"{path}: no rows or no 'step' column")
    return frame


def contact_frame(
    raw: pd.DataFrame, scenario: Scenario, *, wall_cohesion: bool = False
) -> pd.DataFrame:
    """The ``contact.csv`` history (plus diagnostics) from the raw output."""
    sched = layout.schedule(scenario)
    want = np.arange(sched.rows + 1, dtype=np.int64) * sched.every
    steps = raw["step"].to_numpy()
    if not np.array_equal(steps, want):
        raise ReadError(
            f"YADE output has {len(steps)} rows, expected steps 0..{sched.steps} every "
            f"{sched.every} ({len(want)} rows)"
        )
    spheres = layout.spheres(scenario)
    x1 = raw[["x1", "y1", "z1"]].to_numpy()
    force = raw[["fx1", "fy1", "fz1"]].to_numpy()
    r1 = spheres[0].radius
    wall = layout.wall(scenario)
    if wall is None:
        r2: float | None = spheres[1].radius
        d = x1 - raw[["x2", "y2", "z2"]].to_numpy()
        dist = np.linalg.norm(d, axis=1)
        normal = d / dist[:, None]
        overlap = r1 + spheres[1].radius - dist
        k = scenario.cohesion_energy_density
    else:
        r2 = None
        n, _, _ = planes.plane_basis(wall.normal)
        normal = np.broadcast_to(n, x1.shape)
        overlap = r1 - (x1 - np.asarray(wall.point, float)) @ n
        k = scenario.cohesion_energy_density if wall_cohesion else 0.0
    touching = overlap > 0.0
    fn = np.einsum("ij,ij->i", force, normal)
    ft = np.linalg.norm(force - fn[:, None] * normal, axis=1)
    ov = np.where(touching, overlap, 0.0)
    out: dict[str, Any] = {
        "time": want * scenario.dt,
        "overlap": ov,
        "normal_force": np.where(touching, fn, 0.0),
        "tangential_force": np.where(touching, ft, 0.0),
    }
    for j in range(1, len(spheres) + 1):
        for c in ("x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"):
            out[f"{c}{j}"] = raw[f"{c}{j}"].to_numpy()
    law = scenario.law
    out["cohesion_force"] = np.asarray(laws.cohesion_force(law, k, ov, r1, r2)) * np.ones(len(ov))
    out["hertz_normal_force"] = raw["hertz_normal"].to_numpy()
    for c in ("shear_elastic", "shear_force", "n_contacts", "sliding"):
        out[c] = raw[c].to_numpy()
    return pd.DataFrame(out)


# ------------------------------------------------------------------ running


def _log_tail(log: Path, lines: int = 15) -> str:
    try:
        text = log.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return "\n".join(text[-lines:])


def _prepare(scenario: Scenario, workdir: Path, **render_keys: bool) -> None:
    """Write ``workdir``'s input document; remove what an earlier run left there."""
    workdir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(workdir / INPUT, render(scenario, **render_keys))
    for name in (RAW, SUMMARY, LOG):
        (workdir / name).unlink(missing_ok=True)


def _collect(
    scenario: Scenario,
    workdir: Path,
    wall_time: float | None,
    *,
    wall_cohesion: bool,
    yade_facets: bool,
    batch: dict[str, Any] | None = None,
) -> ContactRun:
    """The history and meta of a finished run in ``workdir``; ``wall_time``: the process's
    (None: the scenario's own time in a batch, ``batch``: the batch's numbers)."""
    log = workdir / LOG
    try:
        summary = json.loads((workdir / SUMMARY).read_text())
        frame = contact_frame(read_raw(workdir / RAW), scenario, wall_cohesion=wall_cohesion)
    except (OSError, ValueError, ReadError) as err:
        raise SimulationFailed(f"unusable YADE output: {err}", log=str(log)) from None
    values = frame[expected_columns(scenario)].to_numpy()
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0])
        raise SimulationFailed(
            f"non-finite value in the YADE history from t = {frame['time'][bad]!r} s "
            "(timestep too large?)",
            log=str(log),
        )
    details = {k: summary[k] for k in ("engines", "model", "materials", "callback", "facets",
                                      "mesh_walls")}
    if batch is not None:
        details["batch"] = batch
    cap = laws.resolve_cap(scenario.law, scenario.friction_cap)
    seconds = summary["scenario_time"] if wall_time is None else wall_time
    return ContactRun(frame, layout.run_meta(scenario, "yade", cap, details, seconds,
                                             yade_facets=yade_facets))


def _failed(log: Path, returncode: int) -> SimulationFailed:
    reason = failure_reason(log, returncode)
    return SimulationFailed(
        f"YADE failed: {reason}\n--- {log} (tail) ---\n{_log_tail(log)}", log=str(log)
    )


def simulate(
    scenario: Scenario,
    workdir: str | Path,
    *,
    wall_cohesion: bool = False,
    callback_cap: bool | None = None,
    yade_facets: bool = False,
    timeout: float = 600.0,
) -> ContactRun:
    """Render, write and run ``scenario`` in ``workdir``; return the history and meta.

    The keyword options are :func:`render`'s (all off by default, as ``runner``
    calls it).

    Raises :class:`SimulationFailed` (reason, log path) if YADE exits non-zero,
    leaves no complete output, or the history holds a non-finite value.
    """
    workdir = Path(workdir).resolve()  # the simulator runs in it: absolute paths only
    _prepare(scenario, workdir, wall_cohesion=wall_cohesion, callback_cap=callback_cap,
             yade_facets=yade_facets)
    log = workdir / LOG
    outcome = run_yade(
        SCRIPT, [str(workdir / INPUT), str(workdir)], workdir, log=log, timeout=timeout
    )
    if outcome.returncode != 0:
        raise _failed(log, outcome.returncode)
    return _collect(scenario, workdir, outcome.wall_time, wall_cohesion=wall_cohesion,
                    yade_facets=yade_facets)


def simulate_many(
    items: Sequence[tuple[Scenario, str | Path]],
    *,
    timeout: float = 600.0,
    log: str | Path | None = None,
) -> list[ContactRun | SimulationFailed]:
    """Run each ``(scenario, workdir)`` as the runner runs one (the scenario's
    ``wall_cohesion``), all in one YADE process: a YADE start (~1.5 s) once instead of
    once per scenario. Returns each one's run, or the :class:`SimulationFailed` that
    :func:`simulate` would have raised for it; the others are not affected.

    Each workdir gets what :func:`simulate` leaves there, its ``yade.log`` included (the
    scenario's part of the process's output); ``meta.json``'s ``wall_time`` is the
    scenario's own time in the process, and its ``yade.batch`` the batch's size and
    wall time. The process's own output goes to ``log`` (default: ``BATCH_LOG`` in the
    first workdir). ``timeout`` is per scenario. A scenario that was running when the
    process ended (a crash, the timeout) runs again alone; those not reached run in a
    new batch.
    """
    if not items:
        return []
    dirs = [Path(w).resolve() for _, w in items]
    if len(items) == 1:
        try:
            return [simulate(items[0][0], dirs[0], wall_cohesion=items[0][0].wall_cohesion,
                             timeout=timeout)]
        except SimulationFailed as err:
            return [err]
    for (scenario, _), workdir in zip(items, dirs, strict=True):
        _prepare(scenario, workdir, wall_cohesion=scenario.wall_cohesion)
    process_log = Path(log) if log is not None else dirs[0] / BATCH_LOG
    args = [str(a) for d in dirs for a in (d / INPUT, d)]
    try:
        wall_time: float | None = run_yade(SCRIPT, args, dirs[0], log=process_log,
                                           timeout=timeout * len(items)).wall_time
    except SimulationFailed:  # the timeout: the scenario then running is rerun alone
        wall_time = None
    batch = {"scenarios": len(items),
             "wall_time": None if wall_time is None else round(wall_time, 3)}
    out: list[ContactRun | SimulationFailed | None] = [None] * len(items)
    unreached = []
    for k, ((scenario, _), workdir) in enumerate(zip(items, dirs, strict=True)):
        own_log = workdir / LOG
        if (workdir / SUMMARY).exists():
            try:
                out[k] = _collect(scenario, workdir, None, wall_cohesion=scenario.wall_cohesion,
                                  yade_facets=False, batch=batch)
            except SimulationFailed as err:
                out[k] = err
        elif not own_log.exists():
            unreached.append(k)
        elif BATCH_ERROR in own_log.read_text(errors="replace"):
            out[k] = _failed(own_log, 1)
        else:  # running when the process ended
            out[k] = simulate_many([(scenario, workdir)], timeout=timeout)[0]
    rest = simulate_many([items[k] for k in unreached], timeout=timeout)
    for k, run in zip(unreached, rest, strict=True):
        out[k] = run
    return [run for run in out if run is not None]
