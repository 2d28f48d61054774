"""The forces of this checkout's YADE callback against another checkout's, state by state.

Usage (the project's virtualenv)::

    .venv/bin/python bench/callback_exactness.py --old CHECKOUT JOBDIR [JOBDIR ...]
        [--steps 1 3] [--out DIR]

``CHECKOUT`` is another clone or worktree of this repository (e.g. ``git worktree add
--detach /tmp/old 5bb9c0b``, the last commit of the per-contact callback). For each
finished YADE job directory, each of its snapshots (``frozen.state.SNAPSHOT_GAPS``: the
compaction start and the maximum compaction), with the particles at rest and with
velocities, and each ``--steps``, both checkouts' ``yade_scripts/frozen.py`` evaluate the
same state in the same job (``cohesion-study frozen``'s YADE side: the scene built
from the state, ``--steps`` steps without integration) and the per-sphere forces and
torques are compared: max |ΔF| / max |F| and max |ΔT| / max |T| over the spheres.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent

from comparison import simulators  # noqa: E402
from comparison.diagnostics.frozen.state import (  # noqa: E402
    SNAPSHOT_GAPS,
    frozen_state,
    snapshot_state,
    state_csv,
)


def package_of(root: Path, work: Path) -> str:
    """Where the ``comparison`` package lives that YADE imports with checkout ``root``
    first on ``PYTHONPATH`` (``yade -L comparison.yade.loopback`` imports the package
    before any script runs, so the script's own path does not decide it)."""
    work.mkdir(parents=True, exist_ok=True)
    probe = work / "probe.py"
    probe.write_text("import comparison, sys\nprint('PKG', comparison.__file__)\nsys.exit(0)\n")
    log = work / "probe.log"
    simulators.run_yade(probe, [], work, log=log, timeout=300, package_parent=root)
    lines = [x for x in log.read_text().splitlines() if x.startswith("PKG ")]
    return lines[-1][4:] if lines else f"(none: see {log})"


def run(
    root: Path, jobdir: Path, state: Path, gap: float, steps: int, work: Path
) -> pd.DataFrame:
    """Checkout ``root``'s frozen forces (``yade_forces.csv``) of ``state``."""
    work.mkdir(parents=True, exist_ok=True)
    args = [str(jobdir), "--state", str(state), "--gap", repr(gap), "--out", str(work),
            "--steps", str(steps)]  # fmt: skip
    script = root / "yade_scripts" / "frozen.py"
    out = simulators.run_yade(script, args, work, log=work / "yade.log", timeout=1800,
                              package_parent=root)  # fmt: skip
    if out.returncode != 0:
        raise SystemExit(f"{script} failed ({out.returncode}): see {work / 'yade.log'}")
    return pd.read_csv(work / "yade_forces.csv").set_index("id").sort_index()


def compare(a: pd.DataFrame, b: pd.DataFrame, radius: float) -> tuple[float, float, float]:
    """max |ΔF| / max |F|, max |ΔT| / max |T| and max |ΔT| / (max |F| r_max) over the
    spheres (at rest the torques are rounding noise: the last figure scales them by the
    torque a force makes at a sphere's surface)."""
    out = []
    for cols in (["fx", "fy", "fz"], ["tx", "ty", "tz"]):
        x, y = a[cols].to_numpy(), b[cols].to_numpy()
        scale = max(float(np.abs(x).max()), 1e-300)
        out.append((float(np.abs(x - y).max()), scale))
    (df, fs), (dt, ts) = out
    return df / fs, dt / ts, dt / (fs * radius)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old", type=Path, required=True, help="another checkout of the repository")
    p.add_argument("jobdirs", type=Path, nargs="+", help="finished YADE job directories")
    p.add_argument("--steps", type=int, nargs="+", default=[1, 3])
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    old_root, new_root = args.old.resolve(), ROOT
    if not (old_root / "yade_scripts" / "frozen.py").is_file():
        p.error(f"--old {args.old}: no yade_scripts/frozen.py there")
    out = args.out or Path(tempfile.mkdtemp(prefix="callback_exactness-"))
    out.mkdir(parents=True, exist_ok=True)
    pkgs = {name: package_of(root, out / f"probe-{name}")
            for name, root in (("old", old_root), ("new", new_root))}  # fmt: skip
    for name, pkg in pkgs.items():
        print(f"{name}: yade imports {pkg}")
    if pkgs["old"] == pkgs["new"] or not pkgs["old"].startswith(str(old_root)):
        raise SystemExit("both runs would import the same package: the comparison is vacuous")
    print(f"{'job':18s} {'snapshot':18s} {'motion':6s} {'steps':>5s} "
          f"{'max|dF|/max|F|':>15s} {'max|dT|/max|T|':>15s} {'max|dT|/(F r)':>14s}")  # fmt: skip
    rows = []
    for jobdir in args.jobdirs:
        jobdir = jobdir.resolve()
        setup = json.loads((jobdir / "setup.json").read_text())
        spec = setup["spec"]
        radius = max(float(line.split()[1]) for line in (jobdir / "particles.txt").read_text(
        ).splitlines() if line.strip() and not line.startswith("#"))
        for name, key in SNAPSHOT_GAPS.items():
            gap = float(spec["geometry" if key == "initial_gap" else "process"][key])
            state, _ = snapshot_state(jobdir, setup, gap)
            for moving in (False, True):
                path = out / f"{jobdir.name}-{name}-{int(moving)}.csv"
                path.write_text(state_csv(frozen_state(state, moving)))
                for steps in args.steps:
                    tag = f"{jobdir.name}-{name}-{int(moving)}-{steps}"
                    new = run(new_root, jobdir, path, gap, steps, out / f"new-{tag}")
                    old = run(old_root, jobdir, path, gap, steps, out / f"old-{tag}")
                    df, dt, dtr = compare(old, new, radius)
                    rows.append({"job": jobdir.name, "snapshot": name, "moving": moving,
                                 "steps": steps, "force": df, "torque": dt,
                                 "torque_scaled": dtr})  # fmt: skip
                    print(f"{jobdir.name[:18]:18s} {name:18s} {'v' if moving else 'rest':6s} "
                          f"{steps:5d} {df:15.2e} {dt:15.2e} {dtr:14.2e}", flush=True)  # fmt: skip
    worst = max((r["force"] for r in rows), default=math.nan)
    print(f"worst force difference {worst:.2e} (target <= 1e-12); outputs in {out}")
    (out / "exactness.json").write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
