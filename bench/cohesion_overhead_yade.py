"""The YADE side of ``bench/cohesion_overhead.py``: the timed variants, run inside yade.

``bench/cohesion_overhead.py`` writes an input file and runs this script under yade
(:func:`comparison.simulators.run_yade`) with ``--inner INPUT OUT`` (settled beds: build
the bed, settle it without cohesion, time every variant from the saved bed) or
``--inner-compacted INPUT OUT`` (the compaction job's bed at each gap); it writes the
measured times to ``OUT`` as JSON, which the outer script prints. Variants are
interleaved, the order rotated each round; each runs warm-up steps first.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

LAWS = ("sjkr", "sjkr2", "sjkr2_paper", "linear")
#: The mesh-wall variant with the walls' numpy code (the others: the numba kernels).
NUMPY_WALLS = "none + mesh walls, numpy walls"
CAPS = ("hertz", "hertz_minus_cohesion")
#: The variant whose callback predicts the sphere states (as a compaction job's does:
#: ``CohesionCallback.predict_states``); the others read them every step.
PREDICTED = "sjkr2 / hertz_minus_cohesion, predicted states"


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
        r.setdefault("slides", []).append(s1["sliding_last"])
        r["contacts"] = s1["contacts_last"]
        r["cohesive_contacts"] = s1["cohesive_contacts_last"]


def _summarise(results: dict) -> None:
    """Medians over the rounds of the callback's numbers."""
    for r in results.values():
        if "cb_us" in r:
            r["callback_us"] = statistics.median(r.pop("cb_us"))
            splits = r.pop("split")
            r["split_us"] = {k: statistics.median(x[k] for x in splits) for k in splits[0]}
            r["rebuilds"] = max(r.pop("rebuild_list"))
            r["slides_per_step"] = round(statistics.median(r.pop("slides")), 1)


class Floor:
    """The YADE calls of the callback alone: positions in bulk, one v and ω read, one addF
    and one addT per sphere; no contact work. YADE computes no sphere–sphere contact."""

    def __init__(self, n: int) -> None:
        from yade import O, utils

        self.n = n
        self.states = [O.bodies[i].state for i in range(n)]
        self.forces = O.forces
        self.cad = utils.coordsAndDisplacements
        self.calls, self.seconds = 0, 0.0

    def __call__(self) -> None:
        t0 = time.perf_counter()
        for axis in range(3):
            self.cad(axis)
        flat: list[float] = []
        for s in self.states:
            u, a = s.vel, s.angVel
            flat.extend((u[0], u[1], u[2], a[0], a[1], a[2]))
        zeros = [(0.0, 0.0, 1e-30)] * self.n
        list(map(self.forces.addF, range(self.n), zeros))
        list(map(self.forces.addT, range(self.n), zeros))
        self.calls += 1
        self.seconds += time.perf_counter() - t0


def _floor(job: object) -> None:
    """Replace the job's engines by YADE's walls + the floor runner (:class:`Floor`)."""
    from yade import O, PyRunner

    import __main__
    from comparison.yade.engines import CALLBACK_PAIRS_BIT

    n = len(job.radius)
    for i in range(n):
        O.bodies[i].mask |= CALLBACK_PAIRS_BIT
    job.collider.avoidSelfInteractionMask |= CALLBACK_PAIRS_BIT
    for inter in O.interactions.all(onlyReal=False):
        if inter.id1 < n and inter.id2 < n:
            O.interactions.erase(inter.id1, inter.id2)
    __main__._bench_floor = Floor(n)
    engines = list(O.engines)
    engines.insert(len(engines) - 1, PyRunner(command="_bench_floor()", iterPeriod=1))
    O.engines = engines


def inner_compacted(inp: Path, out: Path) -> None:
    """Variants on the compaction job's bed at each gap (see the module doc)."""
    from yade import O

    import comparison
    from comparison.inputs.process import speed_along
    from comparison.yade import engines as yc
    from comparison.yade.model import ContactModel
    from comparison.yade.options import parse_options
    from comparison.yade.scene import Scene  # the job's own scene
    from comparison.yade.walls import MeshGroup

    # (inside yade, __file__ is yade's own: find the scripts from the package)
    sys.path.insert(0, str(Path(comparison.__file__).resolve().parent.parent / "yade_scripts"))
    import compaction  # noqa: F401  (closes YADE's servers, as the job's script does)

    cfg = json.loads(inp.read_text())
    opts = parse_options([cfg["jobdir"], "--mode", "from_settled", "--initial-state", cfg["state"]])
    job = Scene(opts)
    job.build()
    default_model = job.model
    mu, e, k = cfg["friction"], cfg["restitution"], cfg["cohesion_energy_density"]
    # compact once with the job's own model, keeping the state at each gap (the punch's
    # engine moves along its motion's axis, (0, 0, -1) for a compaction)
    down = (0.0, 0.0, -float(cfg["punch_speed"]))
    job.punch.velocity = speed_along(down, job.motion_axes["upper_punch"])
    states = {}
    for gap in sorted(cfg["gaps"], reverse=True):
        # cached per job (its id is the content hash of everything the bed depends on)
        path = Path(cfg["cache"]) / f"gap-{Path(cfg['jobdir']).name}-{gap * 1e3:.1f}mm.yade.gz"
        if not path.exists():
            start = job.punch_z()
            while job.punch_z() > gap:
                O.step()
                if job.punch_z() > start:
                    raise RuntimeError("the punch moves up: it would never reach the gap")
            O.save(str(path))
        states[gap] = path
    plain = ContactModel("none", 0.0, mu, e)

    def model(law: str, cap: str | None, **kw: bool) -> ContactModel:
        base = {"unclip_normal": default_model.unclip_normal,
                "secant_shear": default_model.secant_shear}  # fmt: skip
        return ContactModel(law, k, mu, e, friction_cap=cap, **{**base, **kw})

    variants: dict[str, tuple[ContactModel | None, str]] = {
        "plain (YADE facets, no callback)": (plain, "stl"),
        "floor (the per-body YADE calls alone)": (None, "stl"),
        "none + mesh walls": (plain, "mesh"),
        NUMPY_WALLS: (plain, "mesh"),  # the walls' numpy code instead of the kernels
    }
    for law in LAWS:
        for cap in CAPS:
            variants[f"{law} / {cap}"] = (model(law, cap), "mesh")
    for law in LAWS:  # YADE-native: YADE's incremental history, clipped normal force
        for cap in CAPS:
            variants[f"{law} / {cap}, native"] = (
                model(law, cap, secant_shear=False, unclip_normal=False), "mesh",
            )  # fmt: skip
    variants["sjkr2 / hertz_minus_cohesion, YADE facets"] = (
        model("sjkr2", "hertz_minus_cohesion"), "stl",
    )  # fmt: skip
    variants[PREDICTED] = (model("sjkr2", "hertz_minus_cohesion"), "mesh")
    steps, warmup, reps = int(cfg["steps"]), int(cfg["warmup"]), int(cfg["reps"])
    only = cfg.get("variants") or []
    names = [n for n in variants if not only or any(n.startswith(o) for o in only)]
    pmats = [m for m in O.materials if m.label != "wall"]
    wmats = [m for m in O.materials if m.label == "wall"]
    report_rows = []
    for gap, path in states.items():
        results: dict[str, dict] = {name: {"ms": [], "cpu_ms": []} for name in names}
        info = {}
        for rep in range(reps):
            for name in names[rep % len(names) :] + names[: rep % len(names)]:
                O.load(str(path))
                chosen, job.opts.surfaces = variants[name]
                job.model = plain if chosen is None else chosen
                job.punch.velocity = 0.0
                job.install()
                if name == NUMPY_WALLS:
                    group = job.callback._wall_group
                    job.callback._wall_group = MeshGroup(group.walls, method="numpy")
                yc.set_friction_angles(job.model, pmats, wmats)
                if name == PREDICTED:
                    job.callback.predict_states()
                if chosen is None:  # the floor: YADE's walls only, the per-body calls
                    _floor(job)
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

    variants: dict[str, ContactModel | None] = {"plain": plain, "plain+PyRunner": None,
                                                "floor": None}  # fmt: skip
    for law in LAWS:  # the study's defaults: unclipped normal force, LIGGGHTS's history
        for cap in CAPS:
            variants[f"{law} / {cap}"] = ContactModel(
                law, k, mu, e, friction_cap=cap, unclip_normal=True, secant_shear=True
            )
    for law in LAWS:  # YADE-native: incremental history, clipped normal force
        for cap in CAPS:
            variants[f"{law} / {cap}, native"] = ContactModel(law, k, mu, e, friction_cap=cap)
    variants[PREDICTED] = variants["sjkr2 / hertz_minus_cohesion"]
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
                if name == "floor":
                    __main__._bench_floor = Floor(len(radius))
                    extra = [PyRunner(command="_bench_floor()", iterPeriod=1)]
                else:
                    extra = [PyRunner(command="_bench_noop()", iterPeriod=1)]
            engines, cb = yc.install(
                model,
                radius,
                facet_ids=facet_ids,
                rigid_groups=groups,
                gravity=g,
                extra_engines=extra,
            )
            if name == "floor":  # YADE computes no sphere-sphere contact, as with a callback
                n = len(radius)
                for i in range(n):
                    O.bodies[i].mask |= yc.CALLBACK_PAIRS_BIT
                engines[1].avoidSelfInteractionMask |= yc.CALLBACK_PAIRS_BIT
                for inter in O.interactions.all(onlyReal=False):
                    if inter.id1 < n and inter.id2 < n:
                        O.interactions.erase(inter.id1, inter.id2)
            O.engines = engines
            yc.set_friction_angles(model, particle_mats(), wall_mats())
            if name == PREDICTED:
                cb.predict_states()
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
        sys.exit("run by bench/cohesion_overhead.py (--inner or --inner-compacted INPUT OUT)")
