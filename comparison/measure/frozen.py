"""Frozen-state force parity: one state, one step of forces in both codes, the differences.

``cohesion-study frozen JOBDIR --gap G [--state FILE] [--velocities] [--histories]
--out DIR`` (:func:`run`) takes one particle state, the job's setup and the upper
punch at gap ``G``, and lets each simulator compute the contact forces of exactly that
state; nothing moves in either code (LIGGGHTS: the compaction deck without
``fix nve/sphere`` and gravity; YADE: the compaction scene without the
``NewtonIntegrator``, ``yade_scripts/frozen.py``). Both run ``steps`` steps of the
job's timestep: one by default, so every contact is new and its tangential history
is v_t·dt in both codes; with ``--histories`` :data:`HISTORY_STEPS` steps, so that
every contact carries the history of that many steps at its frozen relative
velocity (N·v_t·dt while it sticks, the Coulomb cap once it slides). The punches are
at rest in both codes. With spins the two histories part: YADE turns a contact's shear
history about its normal by dt·n·(ω1 + ω2)/2 every step (``ScGeom::rotate``), LIGGGHTS
3.8 only projects it onto the tangent plane (``tangential_model_history.h``), a
difference linear in the spin (measured in ``tests/test_frozen.py``).

Why histories are built in place and not transferred: LIGGGHTS 3.8 has no input
command that sets a contact's shear history. ``fix contacthistory`` (and
``contacthistory/mesh`` for walls) fills it only from the pair/wall force loop or
from a binary restart file (``fix_contact_history.cpp``: ``restart_peratom = 1``,
``unpack_restart``); the ``set`` command knows no history. It can be read out:
``compute pair/gran/local id force history`` with ``dump local`` gives id1, id2, a
periodic flag, the force and the three shear-displacement components per pair
(checked; ``wall/gran/local`` does the same per mesh triangle). A history taken from a
run could therefore go LIGGGHTS → YADE only (``MindlinPhys.shearElastic = −k_t·shear``
after a first vanishing step has created YADE's interactions, the punch triangles'
histories summed onto YADE's one punch facet), with LIGGGHTS evaluated inside the run
that made the history (the job's deck cut at the snapshot step); the reverse needs a
restart file written by hand or a LIGGGHTS built with a fix that sets histories.

The state: ``--state FILE`` (:data:`comparison.formats.SETTLED_COLUMNS`), or the
job's own snapshot at ``G`` (``raw/snapshot_compaction_start.csv`` at the initial
gap, ``raw/snapshot_max_compaction.csv`` at the compaction gap; both backends write
them at full precision, density and material come from ``particles.txt`` and the
spins, which snapshots lack, are zero). Without ``--velocities`` every velocity and
spin is set to zero. The state both codes read is written to ``DIR/state.csv``.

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

The tolerances (:data:`TOLERANCES`) are issue 8's: per-particle |ΔF| ≤ 1e-5 of the
mean contact force at rest, ≤ 1e-4 with velocities; punch, lower-punch and die forces
≤ 1e-4 relative. ``frozen.json`` holds ``checks`` (value, tolerance, passed) and
``passed``; the command exits 0 when every check passes, 1 when one does not or a
simulator fails, 2 on bad input.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison import laws, simulators
from comparison.backends import load_setup
from comparison.config.errors import InputError, ReadError, SimulationFailed
from comparison.formats import SETTLED_COLUMNS, SNAPSHOT_COLUMNS
from comparison.io import write_json_atomic, write_text_atomic
from comparison.layout import PARTICLE_FILE, STL_FILES
from comparison.liggghts import deck as lr
from comparison.liggghts import io as lio
from comparison.liggghts.plan import plan
from comparison.liggghts.render import DECK, Block, mapping, render
from comparison.measure import results

FROZEN_JSON = "frozen.json"
PARTICLES_CSV = "frozen_particles.csv"
STATE_FILE = "state.csv"
YADE_SCRIPT = simulators.YADE_SCRIPTS / "frozen.py"
#: Frozen steps with ``--histories``: each contact carries this many steps of history.
HISTORY_STEPS = 50
FORCE_COLUMNS = ["fx", "fy", "fz", "tx", "ty", "tz"]
LIGGGHTS_FORCE_DUMP = "frozen_forces.dump"
LIGGGHTS_DUMP_COLUMNS = ("id", "fx", "fy", "fz", "tqx", "tqy", "tqz")
#: issue 8: per-particle |ΔF| / mean contact force at rest and moving; walls relative.
TOLERANCES = {"particles_at_rest": 1e-5, "particles_moving": 1e-4, "walls": 1e-4}
#: A particle whose die force exceeds this fraction of the mean contact force touches
#: the die (in either code); below it the difference of two evaluations is round-off.
AT_DIE_FRACTION = 1e-9
#: Snapshots taken while the matrix is there, and the spec key of their gap.
SNAPSHOT_GAPS = {"compaction_start": "initial_gap", "max_compaction": "compaction_gap"}


@dataclass(frozen=True)
class Options:
    """What one frozen comparison does (see the module doc)."""

    gap: float
    velocities: bool = False
    histories: bool = False
    state: Path | None = None
    timeout: float = 1800.0

    @property
    def steps(self) -> int:
        return HISTORY_STEPS if self.histories else 1


# ------------------------------------------------------------------ the state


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
    particles = pd.read_csv(
        Path(jobdir) / PARTICLE_FILE, sep=r"\s+", comment="#", header=None,
        names=["id", "radius", "density", "material", "x", "y", "z"],
    )
    merged = snap.merge(particles[["id", "density", "material"]], on="id", how="left")
    if merged["material"].isna().any():
        raise InputError(f"snapshot ids not in {PARTICLE_FILE}", file=str(path))
    for c in ("wx", "wy", "wz"):
        merged[c] = 0.0
    df = merged[SETTLED_COLUMNS].copy()
    _check_state(df, setup, str(path))
    return df, str(path)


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


# ------------------------------------------------------------------ pure measures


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
    wt = TOLERANCES["walls"]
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


# ------------------------------------------------------------------ LIGGGHTS


def liggghts_files(
    setup: dict[str, Any], atoms: list[lr.Atom], gap: float, steps: int, *, die: bool
) -> dict[str, str]:
    """The job's compaction deck, frozen: punch at ``gap``, no integration, ``steps`` steps."""
    spec = setup["spec"]
    initial = float(spec["geometry"]["initial_gap"])
    model = mapping(setup)
    wall_cohesion = bool(spec["interactions"]["wall_cohesion"])
    cols = " ".join(LIGGGHTS_DUMP_COLUMNS)
    fmt = " ".join("%d" if c == "id" else "%.17g" for c in LIGGGHTS_DUMP_COLUMNS)

    def edit(ctx: dict[str, Any]) -> None:
        meshes = list(ctx["meshes"])
        k = [i for i, m in enumerate(meshes) if m.split()[1:2] == ["upper_punch"]]
        end = f" reference_point 0.0 0.0 {lr.fmt(initial)}"
        if len(k) != 1 or not meshes[k[0]].endswith(end):
            raise RuntimeError(f"unexpected upper punch mesh line(s) in the deck: {meshes}")
        line = meshes[k[0]][: -len(end)]
        meshes[k[0]] = re.sub(
            r"( type \d+)", rf"\1 move 0.0 0.0 {lr.fmt(gap - initial)}", line, count=1
        ) + f" reference_point 0.0 0.0 {lr.fmt(gap)}"
        ctx["meshes"] = meshes
        if not die:
            ctx["wall_gran"] = model.wall_gran(
                "walls", ["lower_punch", "upper_punch"], cohesion=wall_cohesion
            )
        ctx["body_forces"] = []  # gravity adds m·g to f: left out (YADE's is not in O.forces)
        ctx["reset_timestep"] = []
        ctx["vtk"] = []
        ctx["title"] = f"frozen state, law {spec['law']}, gap {lr.fmt(gap)} m" + (
            "" if die else ", without the die"
        )
        ctx["notes"] = [
            "cohesion-study frozen: the compaction deck with the upper punch at the gap,",
            f"no integration (nothing moves) and {steps} step(s) of the timestep; forces dumped",
        ]
        ctx["blocks"] = [
            Block(
                0,
                "0",
                "frozen state: nothing moves",
                (
                    "unfix           integrate",
                    f"run             {steps}",
                    f"write_dump      all custom {LIGGGHTS_FORCE_DUMP} {cols} modify sort id "
                    f'format "{fmt}"',
                ),
            )
        ]

    return render(setup, plan(setup, "from_settled"), atoms, model=model, edit=edit)


def run_liggghts_frozen(
    jobdir: Path, setup: dict[str, Any], state_file: Path, workdir: Path, options: Options,
    *, die: bool,
) -> tuple[pd.DataFrame, dict[str, float]]:
    """Run the frozen deck in ``workdir``: (forces by id, punch forces)."""
    workdir.mkdir(parents=True, exist_ok=True)
    for name in STL_FILES.values():
        shutil.copyfile(Path(jobdir) / name, workdir / name)
    atoms = lio.atoms_from_settled(state_file, setup)
    lr.write_files(liggghts_files(setup, atoms, options.gap, options.steps, die=die), workdir)
    for name in (LIGGGHTS_FORCE_DUMP, lio.THERMO_FILE):
        (workdir / name).unlink(missing_ok=True)
    log = workdir / lio.LOG
    outcome = simulators.run_liggghts(workdir / DECK, workdir, log=log, timeout=options.timeout)
    lio.check_run(outcome.returncode, log)
    try:
        dump = lio.parse_dump(workdir / LIGGGHTS_FORCE_DUMP)
        thermo = pd.concat(lio.parse_thermo(workdir / lio.THERMO_FILE), ignore_index=True)
    except ReadError as err:
        raise SimulationFailed(f"unusable LIGGGHTS output: {err}", log=str(log)) from None
    last = thermo[thermo["step"] == options.steps]
    if last.empty:
        raise SimulationFailed(f"no thermo row at step {options.steps}", log=str(log))
    row = last.iloc[-1]
    forces = dump.rename(columns={"tqx": "tx", "tqy": "ty", "tqz": "tz"}).set_index("id")
    walls = {
        "punch_force": float(row["upper_punch_fz"]),
        "lower_punch_force": -float(row["lower_punch_fz"]),
        "punch_z": float(row["upper_punch_z"]),
    }
    return forces[FORCE_COLUMNS], walls


# ------------------------------------------------------------------ YADE


def run_yade_frozen(
    jobdir: Path, state_file: Path, workdir: Path, options: Options
) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """Run ``yade_scripts/frozen.py``: ({"yade": forces, "yade_nodie": forces}, info)."""
    workdir.mkdir(parents=True, exist_ok=True)
    log = workdir / "yade.log"
    args = [str(Path(jobdir).resolve()), "--state", str(state_file.resolve()),
            "--gap", repr(float(options.gap)), "--out", str(workdir.resolve()),
            "--steps", str(options.steps)]
    outcome = simulators.run_yade(YADE_SCRIPT, args, workdir, log=log, timeout=options.timeout)
    if outcome.returncode != 0:
        text = log.read_text(errors="replace") if log.exists() else ""
        lines = re.findall(r"^(?:\[frozen\] ERROR.*|\w*(?:Error|Exception)\b.*)$", text, re.M)
        raise SimulationFailed(
            f"yade exited with status {outcome.returncode}: "
            f"{lines[-1] if lines else 'no error message in the log'}",
            log=str(log),
        )
    try:
        out = {
            key: pd.read_csv(workdir / f"{name}.csv").set_index("id")[FORCE_COLUMNS]
            for key, name in (("yade", "yade_forces"), ("yade_nodie", "yade_forces_nodie"))
        }
        info = json.loads((workdir / "yade_frozen.json").read_text())
    except (OSError, ValueError, KeyError) as err:
        raise SimulationFailed(f"unusable YADE output: {err}", log=str(log)) from None
    return out, info


# ------------------------------------------------------------------ the command


def run(jobdir: Path, out: Path, options: Options) -> dict[str, Any]:
    """Compare the forces of one frozen state in both codes; write frozen.json + CSV."""
    jobdir, out = Path(jobdir), Path(out)
    setup = load_setup(jobdir)
    spec = setup["spec"]
    if options.state is not None:
        state, source = read_state(Path(options.state), setup), str(options.state)
    else:
        state, source = snapshot_state(jobdir, setup, options.gap)
    check_gap(state, options.gap, float(spec["geometry"]["die_diameter"]))
    state = frozen_state(state, options.velocities)
    out.mkdir(parents=True, exist_ok=True)
    state_file = out / STATE_FILE
    write_text_atomic(state_file, state_csv(state))
    forces, yade_info = run_yade_frozen(jobdir, state_file, out / "yade", options)
    walls: dict[str, dict[str, float]] = {
        "yade": {k: yade_info["with_die"][k] for k in ("punch_force", "lower_punch_force")}
    }
    for die, key in ((True, "liggghts"), (False, "liggghts_nodie")):
        f, w = run_liggghts_frozen(
            jobdir, setup, state_file, out / key, options, die=die
        )
        forces[key] = f
        if die:
            walls["liggghts"] = w
    missing = {k: sorted(set(state["id"]) - set(f.index)) for k, f in forces.items()}
    if any(missing.values()):
        raise SimulationFailed(f"particles missing from the output: {missing}")
    contacts = mean_contact_force(state, setup)
    scale = contacts.mean_force
    if not scale > 0.0:
        raise InputError(
            "the state has no sphere–sphere contact: nothing to compare",
            file=source,
            fix="take a compacted state (e.g. the max_compaction snapshot)",
        )
    tolerance = TOLERANCES["particles_moving" if options.velocities else "particles_at_rest"]
    summary, frame = compare(state, forces, walls, scale, tolerance)
    report = {
        "job": str(jobdir),
        "job_id": setup.get("job_id"),
        "law": spec["law"],
        "friction_cap": spec["friction_cap"],
        "state": source,
        "gap": options.gap,
        "velocities": options.velocities,
        "histories": options.histories,
        "steps": options.steps,
        "timestep": float(spec["timestep"]),
        "n_particles": len(state),
        "n_sphere_contacts": contacts.n_contacts,
        "max_overlap_fraction": contacts.max_overlap_fraction,
        "punch_z": {"yade": yade_info["with_die"]["punch_z"],
                    "liggghts": walls["liggghts"]["punch_z"]},
        "yade_interactions": yade_info["with_die"]["interaction_counts"],
        "yade_contact_model": yade_info["with_die"]["contact_model"],
        "versions": {"yade": simulators.version("yade"),
                     "liggghts": simulators.version("liggghts")},
        **summary,
    }
    report = _finite(report)
    write_text_atomic(out / PARTICLES_CSV, state_csv(frame))
    write_json_atomic(out / FROZEN_JSON, report)
    return report


def _finite(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


__all__ = [
    "FROZEN_JSON",
    "HISTORY_STEPS",
    "PARTICLES_CSV",
    "TOLERANCES",
    "ContactScale",
    "Options",
    "check_gap",
    "compare",
    "frozen_state",
    "liggghts_files",
    "mean_contact_force",
    "radial_die_force",
    "read_state",
    "run",
    "snapshot_state",
]
