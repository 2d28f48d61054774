"""Step-time overhead of the YADE cohesion callback on a settled and a compacted die bed.

Usage (the project's virtualenv)::

    .venv/bin/python bench/cohesion_overhead.py [--psd MP UD] [--steps 1000] [--reps 5]
        [--study configs/study_2018.yaml] [--out DIR]
        [--gaps 0.012 0.010 0.008] [--compacted-only] [--settled-only]

For each PSD the outer process builds the bed input with the project's own
modules — the particle list (:func:`comparison.inputs.particles.make_particles`),
the initial packing (:func:`comparison.inputs.packing.pack_cylinder`) and the die
facets (:func:`comparison.inputs.geometry.die_meshes`, setup 1's tolerance) — and
runs ONE yade process with this same file (``--inner``). That process builds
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
step), ``none + mesh walls`` adds only the callback's LIGGGHTS walls, then each law and
cap with the study's defaults (unclipped normal force, secant shear history) and
variations. The callback's time is split into bulk reads, per-contact reads/writes,
numpy and force application.

Target (issue 12): the callback costs <= 1.5x the plain Hertz–Mindlin step for every
law and both caps.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

LAWS = ("sjkr", "sjkr2", "sjkr2_paper", "linear")
CAPS = ("hertz", "hertz_minus_cohesion")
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
    p.add_argument("--parity-study", type=Path,
                   default=Path(__file__).resolve().parent.parent / "configs" / "parity.yaml")
    p.add_argument("--settled-only", action="store_true", help="skip the compacted beds")
    p.add_argument("--compacted-only", action="store_true", help="skip the settled beds")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.settled_only and args.gaps:
        doc = compacted_input(args.parity_study, args.out, args.seed)
        doc.update(gaps=args.gaps, steps=args.compacted_steps, reps=args.compacted_reps,
                   warmup=min(args.warmup, 200), cache=str(args.out))  # fmt: skip
        inp = args.out / "input-compacted.json"
        inp.write_text(json.dumps(doc))
        res = args.out / "result-compacted.json"
        res.unlink(missing_ok=True)
        log = args.out / "yade-compacted.log"
        print(f"compacted beds of {doc['jobdir']} (yade log: {log})", flush=True)
        outcome = run_yade(Path(__file__).resolve(), ["--inner-compacted", str(inp), str(res)],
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
            Path(__file__).resolve(),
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
        f"{'variant':40s} {'cpu ms':>7s} {'ratio':>6s} {'wall ms':>7s} {'ratio':>6s} "
        f"{'cb us':>9s} {'rebuilds':>8s} {'slides/step':>11s}"
        + ("  callback split read/contacts/numpy/apply [us]" if "gap" in res else "")
    )
    for name, r in rows.items():
        cpu = statistics.median(a / b for a, b in zip(r["cpu_ms"], plain["cpu_ms"], strict=True))
        wall = statistics.median(a / b for a, b in zip(r["ms"], plain["ms"], strict=True))
        cb = r.get("callback_us")
        cb_txt = "-" if cb is None else f"{cb:.0f}"
        split = r.get("split_us")
        split_txt = "" if not split else "  " + "/".join(
            f"{split[k]:.0f}" for k in ("read", "contacts", "compute", "apply")
        )
        print(
            f"{name:40s} {statistics.median(r['cpu_ms']):7.3f} {cpu:6.2f} "
            f"{statistics.median(r['ms']):7.3f} {wall:6.2f} {cb_txt:>9} "
            f"{r.get('rebuilds', '-'):>8} {r.get('slides_per_step', '-'):>11}{split_txt}"
        )


def _measure(r: dict, cb: object, steps: int, warmup: int) -> None:
    """Time ``steps`` steps after ``warmup`` into ``r`` (wall and thread CPU per step)."""
    from yade import O

    for _ in range(warmup):
        O.step()
    s0 = cb.stats() if cb else None
    # O.step() runs the engines in this thread: its CPU time is the step's cost,
    # whatever else the machine is doing (the wall time is reported too)
    t, c, pc = time.perf_counter(), time.thread_time(), time.process_time()
    for _ in range(steps):
        O.step()
    wall, cpu = time.perf_counter() - t, time.thread_time() - c
    if cpu < 0.5 * (time.process_time() - pc):  # the steps ran in another thread
        cpu = time.process_time() - pc
    r["ms"].append(wall / steps * 1e3)
    r["cpu_ms"].append(cpu / steps * 1e3)
    if cb is not None:
        s1 = cb.stats()
        calls = s1["calls"] - s0["calls"]
        r.setdefault("cb_us", []).append(1e6 * (s1["seconds"] - s0["seconds"]) / calls)
        r.setdefault("split", []).append(
            {k: 1e6 * (v - s0["split_seconds"][k]) / calls for k, v in s1["split_seconds"].items()}
        )
        r.setdefault("rebuild_list", []).append(s1["verlet_rebuilds"] - s0["verlet_rebuilds"])
        r.setdefault("slides", []).append((s1["cap_corrections"] - s0["cap_corrections"]) / steps)
        r["contacts"] = s1["cohesive_contacts_last"]


def _summarise(results: dict) -> None:
    """Medians over the rounds of the callback's numbers."""
    for r in results.values():
        if "cb_us" in r:
            r["callback_us"] = statistics.median(r.pop("cb_us"))
            splits = r.pop("split")
            r["split_us"] = {k: statistics.median(x[k] for x in splits) for k in splits[0]}
            r["rebuilds"] = max(r.pop("rebuild_list"))
            r["slides_per_step"] = round(statistics.median(r.pop("slides")), 1)


def inner_compacted(inp: Path, out: Path) -> None:
    """Variants on the compaction job's bed at each gap (see the module doc)."""
    from yade import O

    import comparison
    from comparison.yade import engines as yc
    from comparison.yade.model import ContactModel
    from comparison.yade.options import parse_options
    from comparison.yade.scene import Scene  # the job's own scene

    # (inside yade, __file__ is yade's own: find the scripts from the package)
    sys.path.insert(0, str(Path(comparison.__file__).resolve().parent.parent / "yade_scripts"))
    import compaction  # noqa: F401  (closes YADE's servers, as the job's script does)

    cfg = json.loads(inp.read_text())
    opts = parse_options([cfg["jobdir"], "--mode", "from_settled", "--initial-state", cfg["state"]])
    job = Scene(opts)
    job.build()
    default_model = job.model
    mu, e, k = cfg["friction"], cfg["restitution"], cfg["cohesion_energy_density"]
    # compact once with the job's own model, keeping the state at each gap
    job.punch.velocity = -float(cfg["punch_speed"])
    states = {}
    for gap in sorted(cfg["gaps"], reverse=True):
        # cached per job (its id is the content hash of everything the bed depends on)
        path = Path(cfg["cache"]) / f"gap-{Path(cfg['jobdir']).name}-{gap * 1e3:.1f}mm.yade.gz"
        if not path.exists():
            while job.punch_z() > gap:
                O.step()
            O.save(str(path))
        states[gap] = path
    plain = ContactModel("none", 0.0, mu, e)

    def model(law: str, cap: str | None, **kw: bool) -> ContactModel:
        base = {"unclip_normal": default_model.unclip_normal,
                "secant_shear": default_model.secant_shear}  # fmt: skip
        return ContactModel(law, k, mu, e, friction_cap=cap, **{**base, **kw})

    variants: dict[str, tuple[ContactModel, str]] = {
        "plain (YADE facets, no callback)": (plain, "stl"),
        "none + mesh walls": (plain, "mesh"),
    }
    for law in ("sjkr", "sjkr2", "linear"):
        for cap in CAPS:
            variants[f"{law} / {cap}"] = (model(law, cap), "mesh")
    variants["linear / hertz, no secant"] = (model("linear", "hertz", secant_shear=False), "mesh")
    variants["sjkr2 / hertz_minus_cohesion, no secant"] = (
        model("sjkr2", "hertz_minus_cohesion", secant_shear=False), "mesh",
    )  # fmt: skip
    steps, warmup, reps = int(cfg["steps"]), int(cfg["warmup"]), int(cfg["reps"])
    names = list(variants)
    pmats = [m for m in O.materials if m.label != "wall"]
    wmats = [m for m in O.materials if m.label == "wall"]
    report_rows = []
    for gap, path in states.items():
        results: dict[str, dict] = {name: {"ms": [], "cpu_ms": []} for name in names}
        info = {}
        for rep in range(reps):
            for name in names[rep % len(names) :] + names[: rep % len(names)]:
                O.load(str(path))
                job.model, job.opts.surfaces = variants[name]
                job.punch.velocity = 0.0
                job.install()
                yc.set_friction_angles(job.model, pmats, wmats)
                _measure(results[name], job.callback, steps, warmup)
                if name.startswith("plain"):
                    n = len(job.radius)
                    ss = sum(1 for i in O.interactions if i.id1 < n and i.id2 < n and i.isReal)
                    info = {"interactions": O.interactions.countReal(), "sphere_sphere": ss}
        _summarise(results)
        report_rows.append({
            "psd": "MP", "gap": gap, "spheres": len(job.radius), "steps": steps,
            "reps": reps, **info, "variants": results,
        })  # fmt: skip
    out.write_text(json.dumps(report_rows, indent=2))


# ------------------------------------------------------------------ inner (yade)


def inner(inp: Path, out: Path) -> None:
    from yade import O, PyRunner, utils

    import __main__
    from comparison.yade import engines as yc
    from comparison.yade.model import ContactModel

    cfg = json.loads(inp.read_text())
    mu, e, k = cfg["friction"], cfg["restitution"], cfg["cohesion_energy_density"]
    plain = ContactModel("none", 0.0, mu, e)
    mats = {}
    for name, m in cfg["materials"].items():
        wall = name == cfg["wall_material"]
        mat = yc.frict_mat(
            plain,
            m["young"],
            m["poisson"],
            m["density"],
            wall=wall,
            label=("wall-" if wall else "particle-") + name,
        )
        O.materials.append(mat)
        mats[name] = mat
    radius = cfg["radius"]
    for x, r, mname in zip(cfg["position"], radius, cfg["material"], strict=True):
        O.bodies.append(utils.sphere(tuple(x), r, material=mats[mname]))
    facet_ids = []
    groups = []
    wmat = mats[cfg["wall_material"]]
    for tris in cfg["facets"].values():
        groups.append([])
        for tri in tris:
            fid = O.bodies.append(utils.facet([tuple(v) for v in tri], fixed=True, material=wmat))
            facet_ids.append(fid)
            groups[-1].append(fid)
    g = cfg["gravity"]

    # settle: gravity, no cohesion, numerical damping to speed it up; cached on disk
    engines, _ = yc.install(plain, radius, facet_ids=facet_ids, gravity=g)
    O.engines = engines
    O.dt = cfg["dt"]
    bed = Path(cfg["bed_file"])
    t0 = time.perf_counter()
    info_file = Path(str(bed) + ".json")
    if bed.exists() and info_file.exists():
        O.load(str(bed))
        settle_steps = -1
        unbalanced = json.loads(info_file.read_text())["unbalanced_force"]
    else:
        O.engines[-1].damping = 0.4
        O.dt = cfg["settle_dt"]
        for _ in range(int(cfg["settle_max_steps"]) // 1000):
            O.run(1000, True)
            if O.iter >= 20000 and utils.unbalancedForce() < cfg["settle_unbalanced"]:
                break
        O.engines[-1].damping = 0.0
        O.dt = cfg["dt"]
        settle_steps = O.iter
        unbalanced = utils.unbalancedForce()
        O.save(str(bed))
        info_file.write_text(json.dumps({"unbalanced_force": unbalanced, "steps": settle_steps}))
    settle_s = time.perf_counter() - t0
    O.saveTmp("bed")

    def particle_mats() -> list:
        return [m for m in O.materials if m.label.startswith("particle-")]

    def wall_mats() -> list:
        return [m for m in O.materials if m.label.startswith("wall-")]

    variants: dict[str, ContactModel | None] = {"plain": plain, "plain+PyRunner": None}
    for law in LAWS:
        for cap in CAPS:
            variants[f"{law} / {cap}"] = ContactModel(law, k, mu, e, friction_cap=cap)
    # LIGGGHTS's unclipped normal force (optional): alone, and with a law and each cap
    variants["none + unclip"] = ContactModel("none", 0.0, mu, e, unclip_normal=True)
    for cap in CAPS:
        variants[f"sjkr2 / {cap} + unclip"] = ContactModel(
            "sjkr2", k, mu, e, friction_cap=cap, unclip_normal=True
        )
    # LIGGGHTS's shear history (yade_secant_shear), on top of the unclipped default
    for law, cap in (("linear", "hertz"), ("sjkr2", "hertz_minus_cohesion")):
        variants[f"{law} / {cap} + unclip + secant"] = ContactModel(
            law, k, mu, e, friction_cap=cap, unclip_normal=True, secant_shear=True
        )
    __main__._bench_noop = lambda: None
    results: dict[str, dict] = {name: {"ms": [], "cpu_ms": []} for name in variants}
    names = list(variants)
    steps, warmup = int(cfg["steps"]), int(cfg["warmup"])
    info = {}
    for rep in range(int(cfg["reps"])):
        order = names[rep % len(names) :] + names[: rep % len(names)]
        for name in order:
            O.loadTmp("bed")
            model = variants[name]
            extra = []
            if model is None:
                model = plain
                extra = [PyRunner(command="_bench_noop()", iterPeriod=1)]
            engines, cb = yc.install(
                model,
                radius,
                facet_ids=facet_ids,
                rigid_groups=groups,
                gravity=g,
                extra_engines=extra,
            )
            O.engines = engines
            yc.set_friction_angles(model, particle_mats(), wall_mats())
            _measure(results[name], cb, steps, warmup)
            if name == "plain":
                n = len(radius)
                ss = sum(1 for i in O.interactions if i.id1 < n and i.id2 < n)
                info = {"interactions": O.interactions.countReal(), "sphere_sphere": ss}
    _summarise(results)
    out.write_text(
        json.dumps(
            {
                "psd": cfg["psd"],
                "spheres": len(radius),
                "facets": len(facet_ids),
                "dt": cfg["dt"],
                "steps": steps,
                "reps": int(cfg["reps"]),
                "settle_s": settle_s,
                "settle_steps": settle_steps,
                "unbalanced_force": unbalanced,
                **info,
                "variants": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    if "--inner" in sys.argv:
        i = sys.argv.index("--inner")
        inner(Path(sys.argv[i + 1]), Path(sys.argv[i + 2]))
        sys.exit(0)  # (yade's own end of script can fail after a long run: exit here)
    elif "--inner-compacted" in sys.argv:
        i = sys.argv.index("--inner-compacted")
        inner_compacted(Path(sys.argv[i + 1]), Path(sys.argv[i + 2]))
        sys.exit(0)
    else:
        sys.exit(outer(sys.argv[1:]))
