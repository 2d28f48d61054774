"""Cost per particle-step of YADE with and without the cohesion callback, 1x to 40x the MP bed.

Usage (the project's virtualenv)::

    .venv/bin/python bench/scaling.py [--sizes 556 5560 22240] [--steps 2000] [--reps 5]
    .venv/bin/python bench/scaling.py --from-runs /tmp/bench_scaling/runs.json  # tables again

The bed is a box of MP spheres (r = 1.05 mm, the study's material) on a cubic lattice
pressed by 1 % of a diameter, under no gravity, held by its own outer shell (those
spheres not dynamic: YADE moves them only by their velocity, zero): the interior is in
equilibrium and nothing moves,
so every variant and size meets the same contacts (2.6–2.9 pairs per sphere: each
interior sphere touches its six neighbours) and the work per sphere is the same at
every size. (Pressed less, cohesion is stiffer than Hertz at the overlap and the lattice
collapses; free, it flies apart: either changes the contacts while the steps are timed.)

Each run is one yade process, as a job is (``--inner``): it builds the lattice, installs
one variant, steps 20 times and times ``--steps`` steps (``--steps`` × the first size /
n at the larger sizes, at least 20). The variants: plain Hertz–Mindlin (YADE alone) and
every law and cap with the study's defaults (unclipped normal force, LIGGGHTS's shear
history) and with the YADE-native switches, and sjkr2 with the study's defaults whose
callback predicts the sphere states instead of reading them, as a compaction job's does
(:data:`PREDICTED`). ``--reps`` rounds, each running every size
and variant once in a rotated order. (One process timing every variant in turn, the
scene reloaded for each, measures the heap it fragments: plain YADE's NewtonIntegrator
took 5x per body at 5 560 spheres there.)

It prints the CPU time per step and particle of each variant at each size and against
the first (target: within ±20 %; nothing grows as O(n²)), the callback's split (YADE
calls: the bulk read and ``addF``/``addT``; the compiled pass; the rest) and plain
YADE's own InteractionLoop per interaction and NewtonIntegrator per body (YADE's engine
timers, on for 20 more steps after the timed ones), with the yade process's peak memory.

Each round also runs LIGGGHTS's plain Hertz–Mindlin on the same lattice, timed by its own
run loop (``--no-liggghts`` leaves it out): a code that keeps its particles and contacts
in contiguous arrays, so its growth is what the caches alone do on this machine. The
last line gives each variant's change over LIGGGHTS's, that share taken out.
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
#: The variant whose callback predicts the sphere states (``predict_states``, as in a
#: compaction job) instead of reading them every step; its model is sjkr2's with the
#: study's defaults.
PREDICTED = "sjkr2 / hertz_minus_cohesion, predicted states"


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
    out[PREDICTED] = out["sjkr2 / hertz_minus_cohesion"]
    return out


def lattice(n: int) -> tuple[list[tuple[float, float, float]], list[bool]]:
    """The bed of ``n`` spheres: their centres and whether each is in the held shell.

    A cubic lattice, x fastest, pressed by 1 % of a diameter (Hertz stiffer than any
    law's cohesion at that overlap), each centre nudged by 1e-7 radii; the shell is the
    outer layer and the top two, which do not move.
    """
    import numpy as np

    side = round(n ** (1.0 / 3.0))
    nx, ny = side, side
    nz = int(np.ceil(n / (nx * ny)))
    spacing = 2.0 * R * (1.0 - 1e-2)
    rng = np.random.default_rng(1)
    centres: list[tuple[float, float, float]] = []
    shell: list[bool] = []
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if len(centres) == n:
                    break
                p = np.array([i, j, k], float) * spacing + rng.normal(0.0, 1e-7 * R, 3)
                centres.append((float(p[0]), float(p[1]), float(p[2])))
                shell.append(min(i, j, k) == 0 or i == nx - 1 or j == ny - 1 or k >= nz - 2)
    return centres, shell


def inner(n: int, name: str, steps: int, out: Path) -> None:
    """Inside yade: the lattice of ``n`` spheres, variant ``name`` installed and timed."""
    from yade import O, utils

    from comparison.yade import engines as yc

    model = variants()[name]
    mat = yc.frict_mat(model, YOUNG, NU, RHO, wall=False, label="particle")
    O.materials.append(mat)
    for centre, held in zip(*lattice(n), strict=True):
        b = utils.sphere(centre, R, material=mat)
        # the shell holds the lattice pressed: not dynamic (blocked DOFs would do the
        # same, but a callback that predicts the states refuses them)
        b.dynamic = not held
        O.bodies.append(b)
    O.dt = 2e-6
    engines, cb = yc.install(model, [R] * n)
    O.engines = engines
    if name == PREDICTED:
        cb.predict_states()  # checked against a read every 1 000 calls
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


def liggghts_lattice(n: int, steps: int, workdir: Path) -> dict[str, Any]:
    """LIGGGHTS's plain Hertz–Mindlin on the same lattice, timed by its own run loop.

    The reference of a code that keeps its particles and contacts in contiguous arrays:
    what the caches alone do to the cost per particle-step as the bed grows. The shell
    is not integrated (its own atom type, no ``nve/sphere``); the neighbour skin is
    YADE's ``verletDist`` here (half a radius); 20 steps, then ``steps`` timed (the
    wall time LIGGGHTS prints for that ``run``).
    """
    import numpy as np

    from comparison.liggghts import io as liggghts_io
    from comparison.liggghts.deck.bodies import Atom, Box, data_file
    from comparison.liggghts.deck.model import granular_model, material_lines
    from comparison.liggghts.deck.text import fmt
    from comparison.simulators import run_liggghts

    centres, shell = lattice(n)
    atoms = [Atom(i + 1, 2 if held else 1, R, RHO, c)
             for i, (c, held) in enumerate(zip(centres, shell, strict=True))]  # fmt: skip
    box = Box.around(np.array(centres), 4.0 * R)
    (workdir / "data.lattice").write_text(data_file(atoms, 2, box, f"lattice of {n} spheres"))
    deck = [
        "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
        "communicate single vel yes", "units si", "read_data data.lattice",
        f"neighbor {fmt(0.5 * R)} bin", "neigh_modify delay 0",
        *material_lines([YOUNG, YOUNG], [NU, NU], restitution=E_REST, friction=MU),
        granular_model("none", "hertz", 0.0).pair_style(), "pair_coeff * *",
        "timestep 2e-06", "group interior type 1", "fix integrate interior nve/sphere",
        "compute contacts all contact/atom", "compute ncontacts all reduce sum c_contacts",
        "thermo_style custom step atoms c_ncontacts", "thermo_modify norm no",
        f"thermo {steps}", "run 20", f"run {steps}",
    ]  # fmt: skip
    (workdir / "in.lattice").write_text("\n".join(deck) + "\n")
    log = workdir / liggghts_io.LOG
    outcome = run_liggghts(workdir / "in.lattice", workdir, log=log, timeout=3600)
    loops = liggghts_io.loop_times(log.read_text()) if log.exists() else []
    if outcome.returncode != 0 or len(loops) != 2:
        raise RuntimeError(f"liggghts failed: {n} spheres ({outcome.returncode}); see {log}")
    seconds, timed = loops[-1]
    # the thermo's last column: the contact count, each pair on both its atoms
    contacts = liggghts_io.parse_thermo(log)[-1].iloc[-1, -1] / 2.0
    return {"n": n, "steps": timed, "wall_s_per_step": seconds / timed,
            "contacts": float(contacts)}  # fmt: skip


def report(runs: list[dict[str, Any]], sizes: list[int], names: list[str],
           lig: list[dict[str, Any]] | None = None) -> None:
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
    worst = {"plain": 0.0, "laws": 0.0, "plain median": 0.0, "laws median": 0.0,
             "plain vs LIGGGHTS": 0.0, "laws vs LIGGGHTS": 0.0}  # fmt: skip
    # LIGGGHTS on the same lattice: what the caches alone do to a code's cost per particle
    lig_us = [1e6 * min(r["wall_s_per_step"] for r in lig if r["n"] == n) / n
              for n in sizes] if lig else []  # fmt: skip
    growth: list[list[float]] = []
    for v in names:
        kind = "plain" if v == "plain" else "laws"
        us = [1e6 * min(r["cpu_s_per_step"] for r in by[(n, v)]) / n for n in sizes]
        median = [1e6 * per(n, v) / n for n in sizes]
        worst[kind] = max(worst[kind], change(us))
        worst[f"{kind} median"] = max(worst[f"{kind} median"], change(median))
        if lig_us:
            relative = change([x / y for x, y in zip(us, lig_us, strict=True)])
            worst[f"{kind} vs LIGGGHTS"] = max(worst[f"{kind} vs LIGGGHTS"], relative)
        print(f"{v:40s} " + " ".join(f"{x:10.3f}" for x in us)
              + "   " + " ".join(f"{x / us[0]:9.2f}" for x in us[1:]))  # fmt: skip
        if kind == "laws":
            growth.append([x / us[0] for x in us[1:]])
    if growth:  # the laws do nearly the same work: their median says less of the noise
        medians = [statistics.median(g) for g in zip(*growth, strict=True)]
        print(f"{'the laws and caps, median':40s} {'':{11 * len(sizes) - 1}s}   "
              + " ".join(f"{g:9.2f}" for g in medians))  # fmt: skip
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
    if lig:
        us = lig_us
        cps = [min(r["contacts"] for r in lig if r["n"] == n) / n for n in sizes]
        print("\nLIGGGHTS, plain Hertz–Mindlin on the same lattice (its run loop's wall time), "
              "the fastest round:")  # fmt: skip
        print(f"{'':40s} {head}   " + " ".join(f"{'x' + str(n):>9s}" for n in sizes[1:]))
        print(f"{'per particle-step [us]':40s} " + " ".join(f"{x:10.3f}" for x in us)
              + "   " + " ".join(f"{x / us[0]:9.2f}" for x in us[1:]))  # fmt: skip
        print(f"{'contacts per sphere':40s} " + " ".join(f"{x:10.2f}" for x in cps))
        worst["liggghts"] = change(us)
    groups = [(key, label) for key, label, present in (
        ("laws", "every law and cap", bool(laws)), ("plain", "plain YADE", "plain" in names))
        if present]  # fmt: skip
    parts_worst = [
        f"{label} {100 * worst[key]:.0f} % (by the median of the rounds "
        f"{100 * worst[key + ' median']:.0f} %)"
        for key, label in groups
    ]
    if lig:
        parts_worst.append(f"LIGGGHTS {100 * worst['liggghts']:.0f} %")
    print("\nlargest change per particle-step (target <= 20 %): " + ", ".join(parts_worst))
    if lig:
        print("largest change per particle-step over LIGGGHTS's on the same lattice (the caches' "
              "share taken out): " + ", ".join(
                  f"{label} {100 * worst[key + ' vs LIGGGHTS']:.0f} %" for key, label in groups))


def main(argv: list[str]) -> int:
    from comparison.simulators import run_yade

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[556, 5560, 22240])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--variants", nargs="+", metavar="NAME", help="only these (default: all)")
    p.add_argument("--out", type=Path, default=Path("/tmp/bench_scaling"))
    p.add_argument("--no-liggghts", action="store_true",
                   help="leave out LIGGGHTS's run of the same lattice (the caches' reference)")
    p.add_argument("--from-runs", type=Path, metavar="RUNS_JSON",
                   help="print the tables of a finished bench (its OUT/runs.json); run nothing")
    args = p.parse_args(argv)
    if args.from_runs is not None:
        saved = json.loads(args.from_runs.read_text())
        yade_runs = saved["yade"]
        sizes = sorted({r["n"] for r in yade_runs})
        known = [v for v in variants() if any(r["variant"] == v for r in yade_runs)]
        report(yade_runs, sizes, known, saved["liggghts"])
        return 0
    names = list(variants())
    unknown = sorted(set(args.variants or ()) - set(names))
    if unknown:
        p.error(f"--variants: unknown {', '.join(unknown)}; known: {', '.join(names)}")
    names = [v for v in names if v in (args.variants or names)]
    args.out.mkdir(parents=True, exist_ok=True)
    runs: list[dict[str, Any]] = []
    lig: list[dict[str, Any]] = []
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
            if not args.no_liggghts:
                work = args.out / f"liggghts-{rep}-{n}"
                work.mkdir(exist_ok=True)
                try:
                    lig.append(liggghts_lattice(n, steps, work))
                except RuntimeError as exc:
                    print(exc, file=sys.stderr)
                    return 1
            print(f"round {rep + 1}: {n} spheres, {steps} steps, {len(names)} variants", flush=True)
    (args.out / "runs.json").write_text(json.dumps({"yade": runs, "liggghts": lig}))
    report(runs, args.sizes, names, lig)
    return 0


if __name__ == "__main__":
    if "--inner" in sys.argv:
        i = sys.argv.index("--inner")
        a = sys.argv[i + 1 : i + 5]
        sys.path.insert(0, str(ROOT))
        inner(int(a[0]), a[1], int(a[2]), Path(a[3]))
        sys.exit(0)
    sys.exit(main(sys.argv[1:]))
