"""Each code's frozen run: the LIGGGHTS compaction deck without integration, and
``yade_scripts/frozen.py``; both leave the forces of the state by particle id.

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
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import pandas as pd

from comparison import simulators
from comparison.config.errors import ReadError, SimulationFailed
from comparison.diagnostics.frozen.parity import FORCE_COLUMNS
from comparison.layout import OPTIONAL_INPUT_FILES, STL_FILES, YADE_LOG_FILE
from comparison.liggghts import deck as lr
from comparison.liggghts import io as lio
from comparison.liggghts.plan import plan
from comparison.liggghts.render import DECK, Block, mapping, render
from comparison.yade.exits import failure_reason

YADE_SCRIPT = simulators.YADE_SCRIPTS / "frozen.py"
LIGGGHTS_FORCE_DUMP = "frozen_forces.dump"
LIGGGHTS_DUMP_COLUMNS = ("id", "fx", "fy", "fz", "tqx", "tqy", "tqz")


def liggghts_files(
    setup: dict[str, Any], atoms: list[lr.Atom], gap: float, steps: int, *, die: bool
) -> dict[str, str]:
    """The job's compaction deck, frozen: punch at ``gap``, no integration, ``steps`` steps."""
    cols = " ".join(LIGGGHTS_DUMP_COLUMNS)
    fmt = " ".join("%d" if c == "id" else "%.17g" for c in LIGGGHTS_DUMP_COLUMNS)
    commands = (
        "unfix           integrate",
        f"run             {steps}",
        f"write_dump      all custom {LIGGGHTS_FORCE_DUMP} {cols} modify sort id "
        f'format "{fmt}"',
    )
    notes = ["cohesion-study frozen: the compaction deck with the upper punch at the gap,",
             f"no integration (nothing moves) and {steps} step(s) of the timestep; forces dumped"]
    return deck_at_gap(setup, atoms, gap, commands, die=die, gravity=False,
                       heading="frozen state: nothing moves", title="frozen state", notes=notes)


def deck_at_gap(
    setup: dict[str, Any], atoms: list[lr.Atom], gap: float, commands: tuple[str, ...], *,
    die: bool, gravity: bool, heading: str, title: str, notes: list[str],
) -> dict[str, str]:
    """The job's compaction deck from ``atoms`` with the upper punch at ``gap`` (at rest)
    and ``commands`` as its only block; without gravity (``fix gravity`` adds m·g to the
    forces dumped) unless ``gravity``; without the die unless ``die``."""
    spec = setup["spec"]
    initial = float(spec["geometry"]["initial_gap"])
    model = mapping(setup)
    wall_cohesion = bool(spec["interactions"]["wall_cohesion"])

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
        if not gravity:
            ctx["body_forces"] = []  # m·g is in f (YADE's is not in O.forces)
        ctx["reset_timestep"] = []
        ctx["vtk"] = []
        ctx["title"] = f"{title}, law {spec['law']}, gap {lr.fmt(gap)} m" + (
            "" if die else ", without the die"
        )
        ctx["notes"] = notes
        ctx["blocks"] = [Block(0, "0", heading, commands)]

    return render(setup, plan(setup, "from_settled"), atoms, model=model, edit=edit)


def run_deck(jobdir: Path, workdir: Path, files: dict[str, str], outputs: tuple[str, ...],
             timeout: float) -> Path:
    """Run a deck of the job in ``workdir`` (its STL files copied, ``files`` written, stale
    ``outputs`` and thermo removed); the log. LIGGGHTS errors raise SimulationFailed."""
    workdir.mkdir(parents=True, exist_ok=True)
    for name in (*STL_FILES.values(), *OPTIONAL_INPUT_FILES):
        if (Path(jobdir) / name).is_file():  # the platens only with the diametral test
            shutil.copyfile(Path(jobdir) / name, workdir / name)
    lr.write_files(files, workdir)
    for name in (*outputs, lio.THERMO_FILE):
        (workdir / name).unlink(missing_ok=True)
    log = workdir / lio.LOG
    outcome = simulators.run_liggghts(workdir / DECK, workdir, log=log, timeout=timeout)
    lio.check_run(outcome.returncode, log)
    return log


def run_liggghts_frozen(
    jobdir: Path, setup: dict[str, Any], state_file: Path, workdir: Path, *, gap: float,
    steps: int, timeout: float, die: bool,
) -> tuple[pd.DataFrame, dict[str, float]]:
    """Run the frozen deck in ``workdir``: (forces by id, punch forces)."""
    atoms = lio.atoms_from_settled(state_file, setup)
    log = run_deck(jobdir, workdir, liggghts_files(setup, atoms, gap, steps, die=die),
                   (LIGGGHTS_FORCE_DUMP,), timeout)
    try:
        dump = lio.parse_dump(workdir / LIGGGHTS_FORCE_DUMP)
        thermo = pd.concat(lio.parse_thermo(workdir / lio.THERMO_FILE), ignore_index=True)
    except ReadError as err:
        raise SimulationFailed(f"unusable LIGGGHTS output: {err}", log=str(log)) from None
    last = thermo[thermo["step"] == steps]
    if last.empty:
        raise SimulationFailed(f"no thermo row at step {steps}", log=str(log))
    row = last.iloc[-1]
    forces = dump.rename(columns={"tqx": "tx", "tqy": "ty", "tqz": "tz"}).set_index("id")
    walls = {
        "punch_force": float(row["upper_punch_fz"]),
        "lower_punch_force": -float(row["lower_punch_fz"]),
        "punch_z": float(row["upper_punch_z"]),
    }
    return forces[FORCE_COLUMNS], walls


# ------------------------------------------------------------------ YADE


def run_script(jobdir: Path, state_file: Path, workdir: Path, gap: float, extra: list[str],
               timeout: float) -> Path:
    """Run ``yade_scripts/frozen.py`` on the state at ``gap`` with ``extra`` options, in
    ``workdir``; the log. A YADE failure raises SimulationFailed with its reason."""
    workdir.mkdir(parents=True, exist_ok=True)
    log = workdir / YADE_LOG_FILE
    args = [str(Path(jobdir).resolve()), "--state", str(state_file.resolve()),
            "--gap", repr(float(gap)), "--out", str(workdir.resolve()), *extra]
    outcome = simulators.run_yade(YADE_SCRIPT, args, workdir, log=log, timeout=timeout)
    if outcome.returncode != 0:
        raise SimulationFailed(failure_reason(log, outcome.returncode), log=str(log))
    return log


def run_yade_frozen(
    jobdir: Path, state_file: Path, workdir: Path, *, gap: float, steps: int, timeout: float
) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """Run ``yade_scripts/frozen.py``: ({"yade": forces, "yade_nodie": forces}, info)."""
    log = run_script(jobdir, state_file, workdir, gap, ["--steps", str(steps)], timeout)
    try:
        out = {
            key: pd.read_csv(workdir / f"{name}.csv").set_index("id")[FORCE_COLUMNS]
            for key, name in (("yade", "yade_forces"), ("yade_nodie", "yade_forces_nodie"))
        }
        info = json.loads((workdir / "yade_frozen.json").read_text())
    except (OSError, ValueError, KeyError) as err:
        raise SimulationFailed(f"unusable YADE output: {err}", log=str(log)) from None
    return out, info
