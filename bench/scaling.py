"""Cost per particle-step of YADE with and without the cohesion callback, 1x to 40x the MP bed.

Usage (the project's virtualenv)::

    .venv/bin/python bench/scaling.py [--sizes 556 5560 22240] [--steps 200] [--reps 3]

For each size one yade process (``--inner``) builds a box of MP spheres (r = 1.05 mm,
the study's material) on a cubic lattice barely pressed (overlap 1e-5 of a diameter), so
that every sphere has ~6 contacts and nothing moves (a lattice pressed harder, with no
walls, flies apart and the collider's and the Verlet list's rebuilds dominate), under no
gravity; then
times ``--steps`` steps of plain Hertz–Mindlin (YADE alone) and of every law and cap
with the study's defaults (unclipped normal force, LIGGGHTS's shear history) and with
the YADE-native switches, interleaved (``--reps`` rounds, the order rotated). It prints
the CPU time per step and particle of each variant, and each size's against the first
(target: within ±20 %; nothing grows as O(n²)).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LAWS = ("none", "sjkr", "sjkr2", "sjkr2_paper", "linear")
CAPS = ("hertz", "hertz_minus_cohesion")
R, RHO, YOUNG, NU, MU, E_REST, K = 1.05e-3, 3500.0, 2.6e8, 0.3, 0.5, 0.2, 3.0e6


def inner(n: int, steps: int, reps: int, out: Path) -> None:
    """Inside yade: the lattice of ``n`` spheres and the timed variants."""
    import numpy as np
    from yade import O, utils

    from comparison.yade import engines as yc
    from comparison.yade.model import ContactModel

    side = round(n ** (1.0 / 3.0))
    nx, ny = side, side
    nz = int(np.ceil(n / (nx * ny)))
    spacing = 2.0 * R * (1.0 - 1e-5)  # touching, barely pressed: the lattice stays put
    rng = np.random.default_rng(1)
    plain = ContactModel("none", 0.0, MU, E_REST, friction_cap="hertz")
    mat = yc.frict_mat(plain, YOUNG, NU, RHO, wall=False, label="particle")
    O.materials.append(mat)
    count = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if count == n:
                    break
                p = np.array([i, j, k], float) * spacing + rng.normal(0.0, 1e-7 * R, 3)
                O.bodies.append(utils.sphere(tuple(p), R, material=mat))
                count += 1
    O.dt = 2e-6
    radius = [R] * n
    O.saveTmp("lattice")
    variants: dict[str, ContactModel] = {"plain": plain}
    # law none: the study's defaults, and YADE's own contacts through the pass
    variants["none / hertz"] = ContactModel(
        "none", 0.0, MU, E_REST, friction_cap="hertz", unclip_normal=True, secant_shear=True
    )
    variants["none, native (the pass as YADE)"] = ContactModel(
        "none", 0.0, MU, E_REST, friction_cap="hertz_minus_cohesion", callback_cap=True
    )
    for law in LAWS[1:]:
        for cap in CAPS:
            variants[f"{law} / {cap}"] = ContactModel(
                law, K, MU, E_REST, friction_cap=cap, unclip_normal=True, secant_shear=True
            )
            variants[f"{law} / {cap}, native"] = ContactModel(law, K, MU, E_REST, friction_cap=cap)
    names = list(variants)
    cpu: dict[str, list[float]] = {name: [] for name in names}
    contacts = 0
    for rep in range(reps):
        for name in names[rep % len(names):] + names[: rep % len(names)]:
            O.loadTmp("lattice")
            engines, cb = yc.install(variants[name], radius)
            O.engines = engines
            for _ in range(20):  # warm-up (compilation, the first collider runs)
                O.step()
            c0 = time.thread_time()
            p0 = time.process_time()
            for _ in range(steps):
                O.step()
            c = time.thread_time() - c0
            if c < 0.5 * (time.process_time() - p0):  # the steps ran in another thread
                c = time.process_time() - p0
            cpu[name].append(c / steps)
            if cb is not None:
                contacts = cb.touching
    out.write_text(json.dumps({"n": n, "contacts": contacts, "cpu_s_per_step": cpu}))


def main(argv: list[str]) -> int:
    from comparison.simulators import run_yade

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[556, 5560, 22240])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--out", type=Path, default=Path("/tmp/bench_scaling"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    done = []
    for n in args.sizes:
        res = args.out / f"scaling-{n}.json"
        log = args.out / f"yade-{n}.log"
        steps = max(20, args.steps * args.sizes[0] // n) if n > args.sizes[0] else args.steps
        outcome = run_yade(Path(__file__).resolve(),
                           ["--inner", str(n), str(steps), str(args.reps), str(res)],
                           args.out, log=log, timeout=7200)  # fmt: skip
        if outcome.returncode != 0 or not res.exists():
            print(f"yade failed for {n} spheres ({outcome.returncode}); see {log}", file=sys.stderr)
            return 1
        done.append(json.loads(res.read_text()))
        print(f"{n} spheres: {done[-1]['contacts']} contacts, {steps} steps x {args.reps} rounds",
              flush=True)  # fmt: skip
    base = done[0]
    print(f"\nCPU time per particle-step [us], and against {base['n']} spheres")
    print(f"{'variant':38s} " + " ".join(f"{d['n']:>10d}" for d in done)
          + "   " + " ".join(f"{'x' + str(d['n']):>9s}" for d in done[1:]))  # fmt: skip
    worst = 0.0
    for name in base["cpu_s_per_step"]:
        per = [1e6 * statistics.median(d["cpu_s_per_step"][name]) / d["n"] for d in done]
        rel = [x / per[0] for x in per[1:]]
        worst = max([worst, *(abs(r - 1.0) for r in rel)])
        print(f"{name:38s} " + " ".join(f"{x:10.3f}" for x in per)
              + "   " + " ".join(f"{r:9.2f}" for r in rel))  # fmt: skip
    print(f"largest change per particle-step {100 * worst:.0f} % (target <= 20 %)")
    return 0


if __name__ == "__main__":
    if "--inner" in sys.argv:
        i = sys.argv.index("--inner")
        a = sys.argv[i + 1 : i + 5]
        sys.path.insert(0, str(ROOT))
        inner(int(a[0]), int(a[1]), int(a[2]), Path(a[3]))
        sys.exit(0)
    sys.exit(main(sys.argv[1:]))
