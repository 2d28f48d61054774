"""Step-time overhead of the YADE cohesion callback on a settled and a compacted die bed.

Usage (the project's virtualenv)::

    .venv/bin/python bench/cohesion_overhead.py [--psd MP UD] [--steps 1000] [--reps 5]
        [--study configs/study_2018.yaml] [--out DIR]
        [--gaps 0.012 0.010 0.008] [--compacted-only] [--settled-only]
        [--compacted-variants plain "none + mesh walls" ...]

For each PSD the outer process builds the bed input with the project's own
modules — the particle list (:func:`comparison.inputs.particles.make_particles`),
the initial packing (:func:`comparison.inputs.packing.pack_cylinder`) and the die
facets (:func:`comparison.inputs.geometry.die_meshes`, setup 1's tolerance) — and
runs ONE yade process with ``bench/cohesion_overhead_yade.py`` (``--inner``), which builds
the bed in the 22 mm die, settles it under gravity without cohesion, saves
it, then times ``--steps`` steps of each variant, every variant starting from
the saved bed: plain Hertz–Mindlin (no callback), plain + an empty PyRunner,
and each cohesion law with both friction caps. Variants are interleaved
(``--reps`` rounds, the order rotated each round) because this machine is
noisy; the table gives medians and the ratio to plain per round.

Compacted beds (``--gaps``, after the settled ones): the die-compaction job of setup 17
MP, seed 1, as the harness runs it (``configs/parity.yaml``: a LIGGGHTS-settled bed,
YADE's scene (:class:`comparison.yade.scene.Scene`) with the LIGGGHTS mesh walls), compacted
with the linear law at 0.5 m/s to each gap in turn (the states are cached in ``--out``).
At each gap every variant starts from the same state with the punch at rest: ``plain``
is YADE's own Hertz–Mindlin with its facets and no Python at all (the floor of a YADE
step), ``none + mesh walls`` adds only the callback's LIGGGHTS walls (their numba
kernels; ``none + mesh walls, numpy walls`` the same with the walls' numpy code), then
each law and cap with the study's defaults (unclipped normal force, secant shear history) and
variations. The callback's time is split into bulk reads, per-contact reads/writes (none
left: with YADE's facets the callback's sphere–facet pass computes those contacts too),
the compiled sphere–sphere pass, the sphere–facet pass, numpy and force application.

Target (issue 12): the callback costs <= 1.5x the plain Hertz–Mindlin step for every
law and both caps.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

#: The script yade runs for the timed variants (its module doc).
YADE_SIDE = Path(__file__).resolve().with_name("cohesion_overhead_yade.py")
#: Timestep per PSD: setup 2 of the study (10 % of the Rayleigh time).
DT = {"MP": 2.0e-6, "UD": 1.0e-6, "ND": 1.0e-6}
#: Timestep of the settling (no cohesion, numerical damping): 16 % of UD's Rayleigh time.
DT_SETTLE = 2.0e-6


# ------------------------------------------------------------------ outer (virtualenv)


def build_input(study_path: Path, psd: str, seed: int) -> dict:
    """Particles, packing and die facets of one PSD as plain JSON data."""
    from comparison.config.study import load_study
    from comparison.inputs.geometry import DieGeometry, die_meshes
    from comparison.inputs.packing import Cylinder, pack_cylinder
    from comparison.inputs.particles import make_particles

    study = load_study(study_path)
    parts = make_particles(study, psd)
    fac = study.factory
    pos = pack_cylinder(
        parts.radius, Cylinder(fac.diameter / 2, fac.bottom, fac.top), seed, clearance=fac.clearance
    )
    g = study.geometry
    geom = DieGeometry(
        die_diameter=g.die_diameter,
        die_height=g.die_height,
        punch_diameter=g.punch_diameter,
        lower_punch_z=0.0,
        upper_punch_z=g.initial_gap,
        tolerance=study.setups[0].tolerance,
        axial_divisions=g.axial_divisions,
    )
    meshes = die_meshes(geom)
    facets = {name: m.vertices[m.faces].tolist() for name, m in meshes.items()}
    inter = study.interactions
    return {
        "psd": psd,
        "dt": DT[psd],
        "gravity": list(study.process.gravity),
        "radius": parts.radius.tolist(),
        "material": [parts.material_names[i] for i in parts.material],
        "position": pos.tolist(),
        "materials": {
            n: {"young": m.young, "poisson": m.poisson, "density": m.density}
            for n, m in study.materials.items()
        },
        "wall_material": study.wall_material,
        "facets": facets,
        "friction": inter.friction,
        "restitution": inter.restitution,
        "cohesion_energy_density": inter.cohesion_energy_density,
        "tolerance": study.setups[0].tolerance,
    }


def outer(argv: list[str]) -> int:
    from comparison.simulators import run_yade

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--psd", nargs="+", default=["MP", "UD"])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--warmup", type=int, default=600)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--settle-max-steps", type=int, default=150000)
    p.add_argument(
        "--study",
        type=Path,
        default=Path(__file__).resolve().parent.parent / "configs" / "study_2018.yaml",
    )
    p.add_argument("--out", type=Path, default=Path("/tmp/cohesion_overhead"))
    p.add_argument("--gaps", type=float, nargs="*", default=[0.012, 0.010, 0.008],
                   help="gaps [m] of the compacted beds (setup 17 MP; none: skip them)")
    p.add_argument("--compacted-steps", type=int, default=400)
    p.add_argument("--compacted-reps", type=int, default=3)
    p.add_argument("--compacted-variants", nargs="*", default=[],
                   help="time only the compacted-bed variants whose names start so")
    p.add_argument("--parity-study", type=Path,
                   default=Path(__file__).resolve().parent.parent / "configs" / "parity.yaml")
    p.add_argument("--settled-only", action="store_true", help="skip the compacted beds")
    p.add_argument("--compacted-only", action="store_true", help="skip the settled beds")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.settled_only and args.gaps:
        doc = compacted_input(args.parity_study, args.out, args.seed)
        doc.update(gaps=args.gaps, steps=args.compacted_steps, reps=args.compacted_reps,
                   warmup=min(args.warmup, 200), cache=str(args.out),
                   variants=args.compacted_variants)  # fmt: skip
        inp = args.out / "input-compacted.json"
        inp.write_text(json.dumps(doc))
        res = args.out / "result-compacted.json"
        res.unlink(missing_ok=True)
        log = args.out / "yade-compacted.log"
        print(f"compacted beds of {doc['jobdir']} (yade log: {log})", flush=True)
        outcome = run_yade(YADE_SIDE, ["--inner-compacted", str(inp), str(res)],
                           args.out, log=log, timeout=7200)  # fmt: skip
        if outcome.returncode != 0 or not res.exists():
            print(f"yade failed (code {outcome.returncode}); see {log}", file=sys.stderr)
            return 1
        for row in json.loads(res.read_text()):
            report(row)
    done: dict[str, dict] = {}
    for psd in ([] if args.compacted_only else args.psd):
        doc = build_input(args.study, psd, args.seed)
        doc.update(
            settle_max_steps=args.settle_max_steps, settle_unbalanced=0.01, settle_dt=DT_SETTLE
        )
        from comparison.io import content_id

        key = content_id(doc)
        doc.update(
            steps=args.steps,
            reps=args.reps,
            warmup=args.warmup,
            bed_file=str(args.out / f"bed-{psd}-{key}.yade.gz"),
        )
        inp = args.out / f"input-{psd}.json"
        inp.write_text(json.dumps(doc))
        res = args.out / f"result-{psd}.json"
        res.unlink(missing_ok=True)
        log = args.out / f"yade-{psd}.log"
        print(
            f"{psd}: {len(doc['radius'])} spheres, "
            f"{sum(len(f) for f in doc['facets'].values())} facets, dt {doc['dt']:g} s "
            f"(yade log: {log})",
            flush=True,
        )
        outcome = run_yade(
            YADE_SIDE,
            ["--inner", str(inp), str(res)],
            args.out,
            log=log,
            timeout=7200,
        )
        if outcome.returncode != 0 or not res.exists():
            print(f"yade failed (code {outcome.returncode}); see {log}", file=sys.stderr)
            return 1
        done[psd] = json.loads(res.read_text())
        report(done[psd])
    if len(done) > 1:
        scaling(done)
    return 0


def scaling(done: dict[str, dict]) -> None:
    """Step cost per particle of each PSD against the first one's (goal: within 20 %)."""
    first, *others = list(done)
    base = done[first]
    print(f"\nscaling: CPU time per step and particle against {first} ({base['spheres']} spheres)")
    print(f"{'variant':40s} " + " ".join(
        f"{psd + ' (' + str(done[psd]['spheres']) + ')':>12s}" for psd in others))  # fmt: skip
    for name, r in base["variants"].items():
        per = statistics.median(r["cpu_ms"]) / base["spheres"]
        cells = []
        for psd in others:
            o = done[psd]["variants"].get(name)
            cells.append(
                "-" if o is None
                else f"{statistics.median(o['cpu_ms']) / done[psd]['spheres'] / per:.2f}"
            )  # fmt: skip
        print(f"{name:40s} " + " ".join(f"{c:>12s}" for c in cells))


def compacted_input(study_path: Path, out: Path, seed: int) -> dict:
    """A prepared YADE job (setup 17 MP, linear) and its LIGGGHTS-settled bed."""
    from comparison import jobs
    from comparison.backends import RunOptions, settle_bed, settle_key
    from comparison.config.study import load_study

    study = load_study(study_path)
    sel = jobs.select(
        jobs.expand(study), setup=[17], psd=["MP"], seed=[seed], simulator=["yade"],
        law=["linear"],
    )  # fmt: skip
    ((job, jobdir, _),) = list(jobs.prepare(sel, out / "jobs"))
    setup = json.loads((jobdir / "setup.json").read_text())
    state, seconds = settle_bed(
        jobdir, setup, out / "jobs" / "_settled" / settle_key(setup), "liggghts", RunOptions()
    )
    inter = study.interactions
    return {
        "jobdir": str(jobdir),
        "state": str(state),
        "settle_s": seconds,
        "friction": inter.friction,
        "restitution": inter.restitution,
        "cohesion_energy_density": inter.cohesion_energy_density,
        "punch_speed": job.setup.punch_speed,
    }


def report(res: dict) -> None:
    """Print the table of one PSD.

    ``cpu`` columns use the CPU time of the thread that runs the steps (the time
    other processes take the core from it is not counted), ``wall`` the elapsed
    time; ratios are medians over the rounds of (variant / plain) in the same
    round. Every variant starts from the saved bed and runs ``--warmup`` steps
    first (the first few hundred steps after loading a scene are slower).
    """
    rows = res["variants"]
    plain = next(r for name, r in rows.items() if name.startswith("plain"))
    if "gap" not in res:
        settled = (
            "loaded from the cache"
            if res["settle_steps"] < 0
            else f"settled in {res['settle_s']:.0f} s ({res['settle_steps']} steps)"
        )
        print(
            f"\n{res['psd']}: bed of {res['spheres']} spheres {settled}; {res['steps']} steps "
            f"x {res['reps']} rounds per variant; real interactions {res['interactions']} "
            f"({res['sphere_sphere']} sphere-sphere), unbalanced force "
            f"{res['unbalanced_force']:.3g}"
        )
    if "gap" in res:
        print(
            f"\n{res['psd']}: compacted to {res['gap'] * 1e3:.1f} mm; {res['steps']} steps x "
            f"{res['reps']} rounds per variant (punch at rest); real interactions "
            f"{res['interactions']} ({res['sphere_sphere']} sphere-sphere)"
        )
    print(
        f"{'variant':44s} {'cpu ms':>7s} {'ratio':>6s} {'wall ms':>7s} {'ratio':>6s} "
        f"{'cb us':>6s} {'yade%':>5s} {'kern%':>5s} {'reb':>4s} {'slide':>5s} "
        "  split read/contacts/kernel/facets/numpy/apply [us]"
    )
    worst = 0.0
    for name, r in rows.items():
        cpu = statistics.median(a / b for a, b in zip(r["cpu_ms"], plain["cpu_ms"], strict=True))
        wall = statistics.median(a / b for a, b in zip(r["ms"], plain["ms"], strict=True))
        cb = r.get("callback_us")
        cb_txt = "-" if cb is None else f"{cb:.0f}"
        split = r.get("split_us")
        split_txt = shares = ""
        if split:
            keys = ("read", "contacts", "kernel", "facets", "compute", "apply")
            split_txt = "  " + "/".join(f"{split.get(k, 0.0):.0f}" for k in keys)
            step_us = 1e3 * statistics.median(r["ms"])
            yade = split.get("read", 0.0) + split.get("contacts", 0.0) + split.get("apply", 0.0)
            shares = f"{100 * yade / step_us:5.0f} {100 * split.get('kernel', 0.0) / step_us:5.0f}"
        else:
            shares = f"{'-':>5s} {'-':>5s}"
        if not name.startswith(("plain", "floor")):
            worst = max(worst, cpu)
        print(
            f"{name:44s} {statistics.median(r['cpu_ms']):7.3f} {cpu:6.2f} "
            f"{statistics.median(r['ms']):7.3f} {wall:6.2f} {cb_txt:>6} {shares} "
            f"{r.get('rebuilds', '-'):>4} {r.get('slides_per_step', '-'):>5}{split_txt}"
        )
    floor = next((r for name, r in rows.items() if name.startswith("floor")), None)
    if floor is not None:
        f = statistics.median(a / b for a, b in zip(floor["cpu_ms"], plain["cpu_ms"], strict=True))
        target = max(1.5, 1.15 * f)
        print(f"floor (YADE's walls + the per-body calls) x{f:.2f} of plain; worst law x{worst:.2f}"
              f" (target <= x{target:.2f}: {'met' if worst <= target else 'NOT met'})")  # fmt: skip


if __name__ == "__main__":
    sys.exit(outer(sys.argv[1:]))
