"""Cost per particle-step of YADE with and without the cohesion callback, 1x to 40x the MP bed.

Usage (the project's virtualenv)::

    .venv/bin/python bench/scaling.py [--sizes 556 5560 22240] [--steps 2000] [--reps 5]

The bed is a box of MP spheres (r = 1.05 mm, the study's material) on a cubic lattice
pressed by 1 % of a diameter, under no gravity, held by its own outer shell (those
spheres' degrees of freedom blocked): the interior is in equilibrium and nothing moves,
so every variant and size meets the same contacts (2.6–2.9 pairs per sphere: each
interior sphere touches its six neighbours) and the work per sphere is the same at
every size. (Pressed less, cohesion is stiffer than Hertz at the overlap and the lattice
collapses; free, it flies apart: either changes the contacts while the steps are timed.)

Each run is one yade process, as a job is (``--inner``): it builds the lattice, installs
one variant, steps 20 times and times ``--steps`` steps (``--steps`` × the first size /
n at the larger sizes, at least 20). The variants: plain Hertz–Mindlin (YADE alone) and
every law and cap with the study's defaults (unclipped normal force, LIGGGHTS's shear
history) and with the YADE-native switches. ``--reps`` rounds, each running every size
and variant once in a rotated order. (One process timing every variant in turn, the
scene reloaded for each, measures the heap it fragments: plain YADE's NewtonIntegrator
took 5x per body at 5 560 spheres there.)

It prints the CPU time per step and particle of each variant at each size and against
the first (target: within ±20 %; nothing grows as O(n²)), the callback's split (YADE
calls: the bulk read and ``addF``/``addT``; the compiled pass; the rest) and plain
YADE's own InteractionLoop per interaction and NewtonIntegrator per body (YADE's engine
timers, on for 20 more steps after the timed ones), with the yade process's peak memory.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
LAWS = ("none", "sjkr", "sjkr2", "sjkr2_paper", "linear")
CAPS = ("hertz", "hertz_minus_cohesion")
R, RHO, YOUNG, NU, MU, E_REST, K = 1.05e-3, 3500.0, 2.6e8, 0.3, 0.5, 0.2, 3.0e6


def variants() -> dict[str, Any]:
    """The timed variants: name -> ContactModel (plain YADE first)."""
    from comparison.yade.model import ContactModel

    out: dict[str, ContactModel] = {
        "plain": ContactModel("none", 0.0, MU, E_REST, friction_cap="hertz"),
        # law none: the study's defaults, and YADE's own contacts through the pass
        "none / hertz": ContactModel(
            "none", 0.0, MU, E_REST, friction_cap="hertz", unclip_normal=True, secant_shear=True
        ),
        "none, native (the pass as YADE)": ContactModel(
            "none", 0.0, MU, E_REST, friction_cap="hertz_minus_cohesion", callback_cap=True
        ),
    }
    for law in LAWS[1:]:
        for cap in CAPS:
            out[f"{law} / {cap}"] = ContactModel(
                law, K, MU, E_REST, friction_cap=cap, unclip_normal=True, secant_shear=True
            )
            out[f"{law} / {cap}, native"] = ContactModel(law, K, MU, E_REST, friction_cap=cap)
    return out


def inner(n: int, name: str, steps: int, out: Path) -> None:
    """Inside yade: the lattice of ``n`` spheres, variant ``name`` installed and timed."""
    import numpy as np
    from yade import O, utils

    from comparison.yade import engines as yc

    side = round(n ** (1.0 / 3.0))
    nx, ny = side, side
    nz = int(np.ceil(n / (nx * ny)))
    spacing = 2.0 * R * (1.0 - 1e-2)  # pressed: Hertz stiffer than any law's cohesion
    rng = np.random.default_rng(1)
    model = variants()[name]
    mat = yc.frict_mat(model, YOUNG, NU, RHO, wall=False, label="particle")
    O.materials.append(mat)
    count = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if count == n:
                    break
                p = np.array([i, j, k], float) * spacing + rng.normal(0.0, 1e-7 * R, 3)
                b = utils.sphere(tuple(p), R, material=mat)
                if min(i, j, k) == 0 or i == nx - 1 or j == ny - 1 or k >= nz - 2:
                    b.state.blockedDOFs = "xyzXYZ"  # the shell holds the lattice pressed
                O.bodies.append(b)
                count += 1
    O.dt = 2e-6
    engines, cb = yc.install(model, [R] * n)
    O.engines = engines
    for _ in range(20):  # warm-up (the compiled kernels' cache, the first collider runs)
        O.step()
    s0, w0 = (dict(cb.split), cb.seconds) if cb is not None else ({}, 0.0)
    c0 = time.thread_time()
    p0 = time.process_time()
    for _ in range(steps):
        O.step()
    c = time.thread_time() - c0
    if c < 0.5 * (time.process_time() - p0):  # the steps ran in another thread
        c = time.process_time() - p0
    res: dict[str, Any] = {"n": n, "variant": name, "steps": steps, "cpu_s_per_step": c / steps}
    if cb is None:
        res["contacts"] = O.interactions.countReal()
        O.timingEnabled = True  # YADE's own engines, timed by YADE
        for _ in range(20):
            O.step()
        O.timingEnabled = False
        res["engine_ns_per_step"] = {type(e).__name__: e.execTime / 20 for e in O.engines}
        res["interactions"] = len(O.interactions)
    else:
        res["contacts"] = cb.touching
        res["split_s_per_step"] = {
            **{part: (cb.split[part] - s0[part]) / steps for part in ("read", "apply", "kernel")},
            "callback": (cb.seconds - w0) / steps,
        }
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out.write_text(json.dumps(res))


def report(runs: list[dict[str, Any]], sizes: list[int], names: list[str]) -> None:
    """Print the tables of the runs.

    The time of a variant at a size is its fastest round (as ``timeit`` takes it: this
    machine only ever adds time, up to ±25 % between one-process runs), the parts and
    engine timers their medians; the last line gives the largest change by the median too.
    """
    by = {
        (n, v): [r for r in runs if r["n"] == n and r["variant"] == v] for n in sizes for v in names
    }

    def per(n: int, v: str, get: Callable[[dict[str, Any]], float] | None = None) -> float:
        rows = by[(n, v)]
        return statistics.median(get(r) if get else r["cpu_s_per_step"] for r in rows)

    def change(us: list[float]) -> float:
        return max(abs(x / us[0] - 1.0) for x in us[1:])

    head = " ".join(f"{n:>10d}" for n in sizes)
    rounds = len(by[(sizes[0], names[0])])
    print(f"\nCPU time per particle-step [us], the fastest of {rounds} rounds, "
          f"and against {sizes[0]} spheres")  # fmt: skip
    print(f"{'variant':40s} {head}   " + " ".join(f"{'x' + str(n):>9s}" for n in sizes[1:]))
    worst = {"plain": 0.0, "laws": 0.0, "plain median": 0.0, "laws median": 0.0}
    for v in names:
        kind = "plain" if v == "plain" else "laws"
        us = [1e6 * min(r["cpu_s_per_step"] for r in by[(n, v)]) / n for n in sizes]
        median = [1e6 * per(n, v) / n for n in sizes]
        worst[kind] = max(worst[kind], change(us))
        worst[f"{kind} median"] = max(worst[f"{kind} median"], change(median))
        print(f"{v:40s} " + " ".join(f"{x:10.3f}" for x in us)
              + "   " + " ".join(f"{x / us[0]:9.2f}" for x in us[1:]))  # fmt: skip
    cps = []
    for n in sizes:
        c = [r["contacts"] / n for r in runs if r["n"] == n]
        cps.append(f"{n}: {min(c):.2f}-{max(c):.2f}")
    print("\ncontacts per sphere (every run; min-max):  " + ",  ".join(cps))
    print("\nthe callback per particle-step [us], range over the laws and caps:")
    print(f"{'part':40s} {head}")
    parts = (
        ("read", "YADE: bulk read of the states"),
        ("apply", "YADE: addF + addT per body"),
        ("kernel", "compiled pair pass"),
        ("rest", "numpy and the Verlet list"),
        ("callback", "the callback in all"),
        ("yade", "YADE's engines (step - callback)"),
    )
    laws = [v for v in names if v != "plain"]
    for part, label in parts if laws else ():

        def value(r: dict[str, Any], part: str = part) -> float:
            sp = r["split_s_per_step"]
            if part == "rest":
                return sp["callback"] - sp["read"] - sp["apply"] - sp["kernel"]
            if part == "yade":
                return r["cpu_s_per_step"] - sp["callback"]
            return sp[part]

        cells = []
        for n in sizes:
            vals = [1e6 * per(n, v, value) / n for v in laws]
            cells.append(f"{min(vals):.2f}-{max(vals):.2f}")
        print(f"{label:40s} " + " ".join(f"{c:>10s}" for c in cells))
    if "plain" in names:
        print("\nplain YADE, its own engine timers:")
        print(f"{'':40s} {head}")
    rows = (("InteractionLoop [us per interaction]",
             lambda r: 1e-3 * r["engine_ns_per_step"]["InteractionLoop"] / r["interactions"]),
            ("NewtonIntegrator [us per body]",
             lambda r: 1e-3 * r["engine_ns_per_step"]["NewtonIntegrator"] / r["n"]),
            ("interactions (real and potential)", lambda r: r["interactions"]),
            ("yade process peak memory [MB]", lambda r: r["peak_rss_mb"]))  # fmt: skip
    for label, get in rows if "plain" in names else ():
        xs = [per(n, "plain", get) for n in sizes]
        print(f"{label:40s} " + " ".join(f"{x:10.3f}" if x < 100 else f"{x:10.0f}" for x in xs))
    parts_worst = [
        f"{label} {100 * worst[key]:.0f} % (by the median of the rounds "
        f"{100 * worst[key + ' median']:.0f} %)"
        for key, label, present in (
            ("laws", "every law and cap", laws),
            ("plain", "plain YADE", "plain" in names),
        )
        if present
    ]
    print("\nlargest change per particle-step (target <= 20 %): " + ", ".join(parts_worst))


def main(argv: list[str]) -> int:
    from comparison.simulators import run_yade

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[556, 5560, 22240])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--variants", nargs="+", metavar="NAME", help="only these (default: all)")
    p.add_argument("--out", type=Path, default=Path("/tmp/bench_scaling"))
    args = p.parse_args(argv)
    names = list(variants())
    unknown = sorted(set(args.variants or ()) - set(names))
    if unknown:
        p.error(f"--variants: unknown {', '.join(unknown)}; known: {', '.join(names)}")
    names = [v for v in names if v in (args.variants or names)]
    args.out.mkdir(parents=True, exist_ok=True)
    runs: list[dict[str, Any]] = []
    for rep in range(args.reps):
        for n in args.sizes:
            steps = max(20, args.steps * args.sizes[0] // n) if n > args.sizes[0] else args.steps
            k = rep % len(names)
            for i, name in enumerate(names[k:] + names[:k]):
                res = args.out / f"run-{rep}-{n}-{i}.json"
                log = args.out / f"yade-{rep}-{n}-{i}.log"
                res.unlink(missing_ok=True)
                outcome = run_yade(Path(__file__).resolve(),
                                   ["--inner", str(n), name, str(steps), str(res)],
                                   args.out, log=log, timeout=3600)  # fmt: skip
                if outcome.returncode != 0 or not res.exists():
                    print(f"yade failed: {n} spheres, {name} ({outcome.returncode}); see {log}",
                          file=sys.stderr)  # fmt: skip
                    return 1
                runs.append(json.loads(res.read_text()))
            print(f"round {rep + 1}: {n} spheres, {steps} steps, {len(names)} variants", flush=True)
    (args.out / "runs.json").write_text(json.dumps(runs))
    report(runs, args.sizes, names)
    return 0


if __name__ == "__main__":
    if "--inner" in sys.argv:
        i = sys.argv.index("--inner")
        a = sys.argv[i + 1 : i + 5]
        sys.path.insert(0, str(ROOT))
        inner(int(a[0]), a[1], int(a[2]), Path(a[3]))
        sys.exit(0)
    sys.exit(main(sys.argv[1:]))
