"""One die-compaction job in YADE 2023.02a, from a prepared job directory.

Run directly (what :mod:`comparison.backends.yade` does)::

    yade -n -x yade_scripts/compaction.py JOBDIR [--mode full|settle|from_settled]
         [--initial-state FILE] [--vtk] [--punch-surface plane|stl] [--verlet-radii X]

or as one line of a ``yade-batch`` table (:mod:`comparison.campaigns.batch`), whose columns
``jobdir``, ``mode``, ``initial_state``, ``vtk`` (and optionally ``surfaces``)
this script reads with ``readParamsFromTable`` when ``YADE_BATCH`` is set.

The scene (all numbers from ``JOBDIR/setup.json``; nothing is decided here):

* spheres from ``particles.txt`` (mode full/settle) or from a settled state
  (``comparison.formats.SETTLED_COLUMNS``; mode from_settled), bodies ``0 .. n-1``,
  mass and inertia from each particle's density, one ``FrictMat`` per material;
* facets of ``matrix.stl``, ``lower_punch.stl``, ``upper_punch.stl`` through
  ``ymport.stl(fixed=True)`` with the wall material (see "Punch faces" below);
* engines from :func:`comparison.yade.engines.install`::

      ForceResetter
      InsertionSortCollider([Bo1_Sphere_Aabb, Bo1_Facet_Aabb], verletDist=0.2 r_min,
                            avoidSelfInteractionMask=0b10)
      InteractionLoop([Ig2_Sphere_Sphere_ScGeom(avoidGranularRatcheting=False),
                       Ig2_Facet_Sphere_ScGeom(hertzian=True)],
                      [Ip2_FrictMat_FrictMat_MindlinPhys(betan=b, betas=b)],
                      [Law2_ScGeom_MindlinPhys_Mindlin])
      PyRunner(iterPeriod=1, initRun=True)   # cohesion callback and the mesh walls
      TranslationEngine(upper punch facets, axis +z, velocity of the stage)
      NewtonIntegrator(damping=0, gravity)

  with b = ``laws.yade_beta(e)`` and friction angles ``atan(mu)`` (or YADE's cap
  switched off where the callback applies the ``hertz_minus_cohesion`` cap). Spheres
  have mask 0b01, facets 0b11: facets never pair with facets (without this the
  collider keeps every pair of facets with overlapping bounds, e.g. all n(n-1)/2 pairs
  of a punch's fan triangles);
* the stages of ``derived.schedule``: settling (punch at rest), compaction (upper
  punch at -v), retraction (+v), rest (the matrix facets are erased at its start).
  Stage boundaries are the steps of the job's step plan (``derived.step_plan``,
  :mod:`comparison.inputs.stepplan`, the steps LIGGGHTS's deck runs); t = step * dt from the
  start of settling, also in mode from_settled (which starts at the step where settling ended
  and first runs one step with a vanishing dt so that its first row
  holds the settled bed's contact forces), so times match the full schedule. The
  steps are run with ``O.step()`` in a loop: ``O.run(n, True)`` polls for its end
  every 40 ms, which cost more than the simulation of a small job.
* settling until rest (``derived.settling.until == "rest"``, modes full and settle): the
  kinetic energy of the spheres (translational + rotational) is computed at every check
  step (``derived.settling``: every ``check_every`` steps from ``first_check`` to
  ``max_step``, the steps LIGGGHTS's deck checks at); settling ends at the first check
  where it is at most ``kinetic_energy_threshold``, else at ``max_step``, and every later
  stage starts that many steps earlier (:func:`plan` with the settled step). A
  from_settled run starts at the step recorded in the ``settling.json`` beside its
  initial state. ``raw/settling.json`` (and ``yade_run.json``'s ``settling``) records the
  step, the row time, the kinetic energy, the threshold and whether the bed was at rest.

Walls (``--surfaces``). ``mesh`` (default): the matrix and both punches meet the
particles as LIGGGHTS's meshes do, computed by the cohesion callback from the same STL
files (:mod:`comparison.yade.walls`: one contact per coplanar surface, edge and corner
contacts only where LIGGGHTS's mesh topology makes them active, LIGGGHTS's Hertz +
shear-history force); their YADE facets stay in the scene without interacting (they
move with the punch and go to the VTK files). ``stl``: YADE's own facet contacts on the
STL triangles, which give a sphere one contact per triangle within reach, edges and
vertices included (a sphere near a punch's fan centre gets up to one per fan
triangle, a sphere pressed into the die wall 3-5): kept to show that difference.

Output (``comparison.measure.results``, columns from ``comparison.formats``):
``raw/timeseries.csv`` at every save interval, ``raw/snapshot_<name>.csv`` at the
exact steps of the snapshots, ``raw/settled.csv`` in mode settle, ``raw/yade_run.json``
(steps, loop wall time, engine timings, interaction counts at the snapshots, callback
statistics), ``vtk/`` with ``--vtk`` (spheres and facets at every save interval).
``punch_force`` is the z force on the upper punch facets (``O.forces.f``: what the
particles exert, positive pushing the punch up); ``lower_punch_force`` is minus that
sum on the lower punch (positive pushing it down). Row times are k * save_interval,
equal to step * dt within an ulp (the numbers the LIGGGHTS backend writes).

Particles that leave the domain box (the LIGGGHTS backend's: die and particles plus
four largest diameters on every side) are taken out of the simulation and no longer
counted in ``n_particles``. The cohesion callback needs the spheres to stay bodies
``0 .. n-1``, so they are *parked*, not erased: made non-dynamic, stopped and moved
to separate places far away where they touch nothing.

Exit codes: 0 ok; 3 non-finite state (NaN); 2 bad input; 1 any other error.

YADE 2023.02a starts a Python prompt server (port 9000+) and an XML-RPC info server
(21000+) before running a script, both bound to *all* interfaces although they print
"localhost" (and the prompt's "non-127.0.0.* rejected" check does not stop the login).
The first thing this script does is close them.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import socketserver
import sys
import time
from pathlib import Path
from typing import Any


def _close_remote_servers() -> list[str]:
    """Shut down the servers yade.remote.runServers() bound to 0.0.0.0."""
    closed = []
    for obj in gc.get_objects():
        if isinstance(obj, socketserver.BaseServer):
            try:
                addr = obj.server_address
                obj.shutdown()
                obj.server_close()
                closed.append(f"{type(obj).__name__}{tuple(addr)}")
            except Exception as err:  # keep running: this is hardening, not physics
                print(f"[compaction] could not close {obj!r}: {err}", flush=True)
    return closed


_CLOSED_SERVERS = _close_remote_servers()

# the package (comparison.laws, comparison.yade) lives next to yade_scripts/
_REPO = Path(sys.argv[0]).resolve().parent.parent if sys.argv and sys.argv[0] else None
if _REPO is not None and (_REPO / "comparison").is_dir() and str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

import numpy as np  # noqa: E402
from yade import O, utils, ymport  # noqa: E402
from yade.wrapper import TranslationEngine  # noqa: E402

from comparison.domain import domain_box  # noqa: E402  (the LIGGGHTS backend's box)
from comparison.formats import (  # noqa: E402  (the raw formats, defined once)
    MODES,
    SETTLED_COLUMNS,
    SETTLING_FILE,
    SNAPSHOT_COLUMNS,
    SNAPSHOTS,
    TIMESERIES_COLUMNS,
)
from comparison.inputs.schedule import (  # noqa: E402  (the settling criterion, defined once)
    settled_row_time,
    settling_end,
    settling_record,
)
from comparison.inputs.schedule import start_record as schedule_start_record  # noqa: E402
from comparison.inputs.stepplan import StepPlanError, step_plan_of  # noqa: E402  (the step plan)
from comparison.yade import engines as yade_engines  # noqa: E402
from comparison.yade import mesh as yade_mesh  # noqa: E402
from comparison.yade import model as yade_model  # noqa: E402
from comparison.yade import walls as yade_walls  # noqa: E402

#: Collider Verlet distance in units of the smallest radius. Measured on the demo bed
#: (556 spheres, compaction): 0.02-0.2 cost the same, YADE's default 0.5 costs 50 % more.
VERLET_RADII = 0.2
EXIT_INPUT, EXIT_NAN = 2, 3
#: Body masks: spheres meet spheres and facets; facets (same mask, in the collider's
#: avoidSelfInteractionMask) never pair with facets.
SPHERE_MASK, FACET_MASK, SELF_AVOID_MASK, DISABLED_MASK = 0b01, 0b11, 0b10, 0
#: How the walls meet the particles (module doc, "Walls").
SURFACES = ("mesh", "stl")


class InputProblem(Exception):
    """A problem with the job directory or the options (exit 2)."""


class NonFinite(Exception):
    """The state became NaN/inf (exit 3)."""


# ------------------------------------------------------------------ options


def parse_options(argv: list[str]) -> argparse.Namespace:
    """Options from the command line, or from the yade-batch table line."""
    if os.environ.get("YADE_BATCH"):
        utils.readParamsFromTable(
            jobdir="",
            mode="full",
            initial_state=None,
            vtk=False,
            surfaces=SURFACES[0],
            noTableOk=False,
        )
        from yade.params import table

        opts = argparse.Namespace(
            jobdir=table.jobdir,
            mode=table.mode,
            initial_state=table.initial_state,
            vtk=bool(table.vtk),
            verlet_radii=VERLET_RADII,
            surfaces=table.surfaces,
        )
    else:
        p = argparse.ArgumentParser(prog="compaction.py", description=__doc__.split("\n")[0])
        p.add_argument("jobdir")
        p.add_argument("--mode", default="full", choices=MODES)
        p.add_argument("--initial-state", dest="initial_state", default=None)
        p.add_argument("--vtk", action="store_true")
        p.add_argument(
            "--surfaces",
            dest="surfaces",
            default=SURFACES[0],
            choices=SURFACES,
            help="mesh: LIGGGHTS's mesh contacts; stl: YADE's facet contacts (module doc)",
        )
        p.add_argument(
            "--verlet-radii",
            dest="verlet_radii",
            type=float,
            default=VERLET_RADII,
            help="collider verletDist in smallest radii (performance only)",
        )
        opts = p.parse_args(argv)
    if not opts.jobdir:
        raise InputProblem("no job directory given")
    if opts.mode not in MODES:
        raise InputProblem(f"mode {opts.mode!r}; allowed: {', '.join(MODES)}")
    if opts.surfaces not in SURFACES:
        raise InputProblem(f"surfaces {opts.surfaces!r}; allowed: {', '.join(SURFACES)}")
    opts.jobdir = Path(opts.jobdir).resolve()
    if opts.mode == "from_settled":
        opts.initial_state = Path(opts.initial_state or opts.jobdir / "raw" / "settled.csv")
    elif opts.initial_state:
        raise InputProblem("--initial-state needs --mode from_settled")
    return opts


# ------------------------------------------------------------------ the plan


def plan(setup: dict[str, Any], mode: str, settled_step: int | None = None) -> dict[str, Any]:
    """Steps of every event: stage boundaries, saves, snapshots; pure arithmetic.

    Every step number is the job's step plan (``derived.step_plan``,
    :func:`comparison.inputs.stepplan.step_plan_of`), the one LIGGGHTS's deck runs too.
    ``settled_step``: where settling ended (a from_settled run's start, or what a run
    that settles until rest found); every later stage moves with it. None: the
    planned end of settling (``settling.max_step``).
    """
    try:
        sp = step_plan_of(setup)
        start, end = sp.span(mode, settled_step)
    except StepPlanError as err:
        raise InputProblem(str(err)) from None
    bounds = sp.stage_steps(settled_step)
    stages = [
        dict(name=s["name"], punch_velocity=s["punch_velocity"],
             first=bounds[s["name"]][0], last=bounds[s["name"]][1])
        for s in setup["derived"]["schedule"]
    ]
    assert tuple(sp.snapshot_steps()) == SNAPSHOTS, (
        "snapshot names out of step with comparison.formats"
    )
    snapshots = sp.run_snapshots(mode, settled_step)
    saves = sp.save_steps(start, end)
    events = sorted(
        {
            start,
            end,
            *saves,
            *snapshots.values(),
            *(s["first"] for s in stages if start <= s["first"] <= end),
        }
    )
    return {
        "dt": sp.dt,
        "save_interval": sp.save_interval,
        "start": start,
        "end": end,
        "save_every": sp.save_every,
        "saves": set(saves),
        "snapshots": snapshots,
        "stages": stages,
        "removal": bounds["rest"][0],
        "events": events,
        "settling": sp.settling,
        # settle until rest first (Compaction.settle_until_rest), then replan
        "settle_loop": sp.settling.until == "rest" and mode != "from_settled"
        and settled_step is None,
    }


def start_record(setup: dict[str, Any], initial_state: Path) -> dict[str, Any]:
    """A from_settled run's settling record (:func:`comparison.inputs.schedule.start_record`)."""
    try:
        return schedule_start_record(setup, initial_state)
    except ValueError as err:
        raise InputProblem(str(err)) from None


def stage_at(stages: list[dict[str, Any]], step: int) -> dict[str, Any]:
    """The stage a step starting at ``step`` belongs to."""
    for s in stages:
        if s["first"] <= step < s["last"]:
            return s
    return stages[-1]


# ------------------------------------------------------------------ input files


def read_particles(path: Path) -> list[dict[str, Any]]:
    """particles.txt: id radius density material x y z (velocities zero)."""
    rows = []
    for line in Path(path).read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        f = line.split()
        if len(f) != 7:
            raise InputProblem(f"{path}: expected 7 columns, got {len(f)}: {line!r}")
        rows.append(
            {
                "id": int(f[0]),
                "radius": float(f[1]),
                "density": float(f[2]),
                "material": f[3],
                "pos": [float(v) for v in f[4:7]],
                "vel": [0.0, 0.0, 0.0],
                "angvel": [0.0, 0.0, 0.0],
            }
        )
    return rows


def read_settled(path: Path) -> list[dict[str, Any]]:
    """A settled state (SETTLED_COLUMNS, CSV with a header)."""
    path = Path(path)
    if not path.is_file():
        raise InputProblem(f"initial state {path} does not exist (run mode settle first)")
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    head = lines[0].split(",")
    missing = [c for c in SETTLED_COLUMNS if c not in head]
    if missing:
        raise InputProblem(f"{path}: missing columns {missing}")
    col = {c: head.index(c) for c in SETTLED_COLUMNS}
    rows = []
    for ln in lines[1:]:
        f = ln.split(",")
        rows.append(
            {
                "id": int(float(f[col["id"]])),
                "radius": float(f[col["radius"]]),
                "density": float(f[col["density"]]),
                "material": f[col["material"]],
                "pos": [float(f[col[c]]) for c in ("x", "y", "z")],
                "vel": [float(f[col[c]]) for c in ("vx", "vy", "vz")],
                "angvel": [float(f[col[c]]) for c in ("wx", "wy", "wz")],
            }
        )
    return rows


def write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    """CSV with exact floats (repr), written through a temporary file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as fh:
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join(v if isinstance(v, str) else repr(v) for v in r) + "\n")
    os.replace(tmp, path)


def write_json(path: Path, obj: Any) -> None:
    tmp = Path(path).with_name(f".{Path(path).name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


# ------------------------------------------------------------------ the run


class Compaction:
    """The scene of one job and its stage loop."""

    def __init__(self, opts: argparse.Namespace) -> None:
        self.opts = opts
        self.jobdir = opts.jobdir
        try:
            self.setup = json.loads((self.jobdir / "setup.json").read_text())
        except FileNotFoundError:
            raise InputProblem(f"{self.jobdir} is not a prepared job (no setup.json)") from None
        self.spec = spec = self.setup["spec"]
        #: how settling ended (raw/settling.json): known at the start of a from_settled run
        self.settling = (
            start_record(self.setup, opts.initial_state) if opts.mode == "from_settled" else None
        )
        self.plan = plan(
            self.setup, opts.mode, None if self.settling is None else int(self.settling["step"])
        )
        self.raw = self.jobdir / "raw"
        self.raw.mkdir(exist_ok=True)
        inter = spec["interactions"]
        self.model = yade_model.ContactModel(
            law=spec["law"],
            cohesion_energy_density=inter["cohesion_energy_density"],
            friction=inter["friction"],
            restitution=inter["restitution"],
            friction_cap=spec["friction_cap"],
            wall_cohesion=bool(inter["wall_cohesion"]),
            unclip_normal=not bool(inter["clip_normal_force"]),
            secant_shear=bool(inter["yade_secant_shear"]),
        )
        self.iter_offset = 0
        #: wall time and steps of each stage (settling, compaction, ...)
        self.stage_times: dict[str, dict[str, float]] = {}
        self.rows = []
        self.parked = 0
        self.escaped = []
        self.counts = {}

    # ---------------------------------------------------------- scene

    def build(self) -> None:
        spec, opts = self.spec, self.opts
        O.reset()
        O.dt = self.plan["dt"]
        if opts.mode == "from_settled":
            particles = read_settled(opts.initial_state)
        else:
            particles = read_particles(self.jobdir / self.setup["derived"]["files"]["particles"])
        if not particles:
            raise InputProblem("no particles")
        self.box = domain_box(spec, [p["pos"] for p in particles],
                              [p["radius"] for p in particles])
        mats = spec["materials"]
        self.materials = {}
        for name in sorted({p["material"] for p in particles}):
            if name not in mats or name == spec["wall_material"]:
                raise InputProblem(
                    f"particle material {name!r} is not a particle material "
                    f"of the spec ({', '.join(sorted(mats))})"
                )
            m = mats[name]
            self.materials[name] = O.materials.append(
                yade_engines.frict_mat(
                    self.model, m["young"], m["poisson"], m["density"], wall=False, label=name
                )
            )
        w = mats[spec["wall_material"]]
        wall = O.materials.append(
            yade_engines.frict_mat(
                self.model, w["young"], w["poisson"], w["density"], wall=True, label="wall"
            )
        )
        spheres = []
        for p in particles:
            b = utils.sphere(
                p["pos"], p["radius"], material=self.materials[p["material"]], mask=SPHERE_MASK
            )
            mass = p["density"] * 4.0 / 3.0 * math.pi * p["radius"] ** 3
            b.state.mass = mass
            b.state.inertia = (0.4 * mass * p["radius"] ** 2,) * 3
            b.state.vel = p["vel"]
            b.state.angVel = p["angvel"]
            spheres.append(b)
        self.sphere_ids = list(O.bodies.append(spheres))
        assert self.sphere_ids == list(range(len(spheres)))
        self.particle_ids = [p["id"] for p in particles]
        self.radius = np.array([p["radius"] for p in particles])
        self.mass = np.array([b.state.mass for b in spheres])
        self.inertia = np.array([b.state.inertia[0] for b in spheres])
        self.density = [p["density"] for p in particles]
        self.material = [p["material"] for p in particles]
        self.active = np.ones(len(spheres), dtype=bool)
        files = self.setup["derived"]["files"]
        #: facets of each STL file (ymport.stl, the wall material)
        self.stl = {}
        for name in ("matrix", "lower_punch", "upper_punch"):
            path = self.jobdir / files[name]
            try:
                fs = ymport.stl(str(path), fixed=True, material=wall)
            except Exception as err:
                raise InputProblem(f"cannot read {path}: {err}") from None
            if not fs:
                raise InputProblem(f"{path}: no facets")
            for b in fs:
                b.mask = FACET_MASK
            self.stl[name] = list(O.bodies.append(fs))
        expected = self.setup["derived"]["facets"]
        got = {k: len(v) for k, v in self.stl.items()}
        if got != expected:
            raise InputProblem(f"facet counts {got} differ from setup.json {expected}")
        upper_stl = self.stl["upper_punch"]
        self.upper_ref = O.bodies[upper_stl[0]].state.pos[2]
        self.upper_z0 = float(spec["geometry"]["initial_gap"])
        self.punch = TranslationEngine(
            ids=upper_stl, translationAxis=(0, 0, 1), velocity=0.0, label="punch"
        )
        self.verlet = opts.verlet_radii * float(self.radius.min())
        self.wall_young_poisson = (w["young"], w["poisson"])
        self.install()
        self.matrix_removed = False
        if opts.vtk:
            from yade import export

            (self.jobdir / "vtk").mkdir(exist_ok=True)
            self.vtk = export.VTKExporter(str(self.jobdir / "vtk" / "compaction"))
        else:
            self.vtk = None

    def install(self) -> None:
        """The engines of ``self.model`` with ``opts.surfaces`` (also to switch models)."""
        files = self.setup["derived"]["files"]
        young, poisson = self.wall_young_poisson
        mesh_walls = []
        if self.opts.surfaces == "mesh":  # LIGGGHTS's mesh contacts, computed by the callback
            material = self.model.wall_material(young, poisson)
            skin = yade_model.DEFAULT_SKIN_RADII * float(self.radius.min())
            for name, ids in self.stl.items():
                for i in ids:
                    O.bodies[i].mask = DISABLED_MASK
                tri = yade_mesh.read_ascii_stl(self.jobdir / files[name])
                wall = yade_walls.MeshWall(name, yade_mesh.topology(tri), material, skin)
                anchor = None
                if name == "upper_punch":  # it moves with its facets: where they are now
                    anchor = ids[0]
                    wall.offset = np.array([0.0, 0.0, self.punch_z() - self.upper_z0])
                mesh_walls.append((wall, anchor))
            facet_ids, groups = [], []
        else:
            for ids in self.stl.values():
                for i in ids:
                    O.bodies[i].mask = FACET_MASK
            facet_ids = [i for v in self.stl.values() for i in v]
            groups = list(self.stl.values())
        engines, self.callback = yade_engines.install(
            self.model,
            self.radius.tolist(),
            facet_ids=facet_ids,
            rigid_groups=groups,
            gravity=tuple(self.spec["process"]["gravity"]),
            extra_engines=[self.punch],
            verlet_dist=self.verlet,
            mesh_walls=mesh_walls,
        )
        collider = [e for e in engines if type(e).__name__ == "InsertionSortCollider"]
        if len(collider) != 1:
            raise RuntimeError(f"expected one InsertionSortCollider, got {len(collider)}")
        self.collider = collider[0]
        # facets never interact with each other: without this the collider keeps every
        # pair of facets with overlapping bounds (all pairs of a punch's fan triangles)
        self.collider.avoidSelfInteractionMask = SELF_AVOID_MASK
        O.engines = engines

    # ---------------------------------------------------------- measurements

    def positions(self) -> np.ndarray:
        cad = utils.coordsAndDisplacements
        n = len(self.sphere_ids)
        return np.array([cad(0)[0][:n], cad(1)[0][:n], cad(2)[0][:n]])

    def punch_z(self) -> float:
        return self.upper_z0 + (O.bodies[self.stl["upper_punch"][0]].state.pos[2] - self.upper_ref)

    def wall_force_z(self, name: str) -> float:
        """z force the particles exert on wall ``name`` (last step)."""
        if self.opts.surfaces == "mesh":
            if name not in self.callback.mesh_walls:
                return 0.0
            return float(self.callback.wall(name).force[2])
        f = O.forces.f
        return math.fsum(f(i)[2] for i in self.stl[name] if O.bodies[i] is not None)

    def check_and_park(self, step: int) -> None:
        """Fail on a non-finite state; take particles out that left the box."""
        x = self.positions()
        act = self.active
        if not np.isfinite(x[:, act]).all():
            bad = np.flatnonzero(act & ~np.isfinite(x).all(axis=0))
            raise NonFinite(
                f"non-finite position of particle(s) "
                f"{[self.particle_ids[i] for i in bad[:5]]} at t = "
                f"{step * self.plan['dt']:.6g} s (step {step})"
            )
        lo, hi = self.box
        out = act & (
            (x[0] < lo[0])
            | (x[0] > hi[0])
            | (x[1] < lo[1])
            | (x[1] > hi[1])
            | (x[2] < lo[2])
            | (x[2] > hi[2])
        )
        for i in np.flatnonzero(out).tolist():
            b = O.bodies[i]
            self.escaped.append(
                {
                    "id": self.particle_ids[i],
                    "time": step * self.plan["dt"],
                    "pos": [float(v) for v in x[:, i]],
                }
            )
            b.dynamic = False
            b.state.vel = (0.0, 0.0, 0.0)
            b.state.angVel = (0.0, 0.0, 0.0)
            spacing = 4.0 * float(self.radius.max()) + 1e-3
            b.state.pos = (hi[0] + 1.0 + spacing * self.parked, 0.0, lo[2] - 1.0)
            self.parked += 1
            act[i] = False

    def kinetic_energies(self) -> tuple[float, float]:
        """Translational and rotational kinetic energy of the active spheres [J]."""
        ids = np.flatnonzero(self.active).tolist()
        bodies = O.bodies
        v = np.array([tuple(bodies[i].state.vel) for i in ids]).reshape(-1, 3)
        w = np.array([tuple(bodies[i].state.angVel) for i in ids]).reshape(-1, 3)
        trans = 0.5 * float(self.mass[ids] @ (v * v).sum(axis=1))
        rot = 0.5 * float(self.inertia[ids] @ (w * w).sum(axis=1))
        return trans, rot

    def record(self, step: int) -> None:
        ke = utils.kineticEnergy()  # YADE's total, = trans + rot (a test checks)
        ke_trans, ke_rot = self.kinetic_energies()
        p = self.plan
        row = [
            step // p["save_every"] * p["save_interval"],  # = step * dt within an ulp
            self.punch_z(),
            self.wall_force_z("upper_punch"),
            0.0 - self.wall_force_z("lower_punch"),
            ke,
            ke_trans,
            ke_rot,
            int(self.active.sum()),
            self.contact_count(),
            self.bed_top(),
        ]
        if not all(math.isfinite(v) for v in row):
            raise NonFinite(f"non-finite measurement {row} at step {step}")
        self.rows.append(row)

    def contact_count(self) -> int:
        """Sphere–sphere contacts (positive overlap) between active spheres."""
        n, act = len(self.sphere_ids), self.active
        return sum(
            1
            for i in O.interactions
            if i.isReal
            and i.id1 < n
            and i.id2 < n
            and act[i.id1]
            and act[i.id2]
            and i.geom.penetrationDepth > 0.0
        )

    def bed_top(self) -> float:
        """Highest sphere top of the active spheres [m] (0 when none is left)."""
        act = self.active
        if not act.any():
            return 0.0
        return float((self.positions()[2][act] + self.radius[act]).max())

    def snapshot(self, name: str) -> None:
        rows = []
        for i in np.flatnonzero(self.active).tolist():
            s = O.bodies[i].state
            p, v = s.pos, s.vel
            rows.append(
                [self.particle_ids[i], float(self.radius[i]), p[0], p[1], p[2], v[0], v[1], v[2]]
            )
        write_csv(self.raw / f"snapshot_{name}.csv", SNAPSHOT_COLUMNS, rows)

    def settled(self) -> None:
        rows = []
        for i in np.flatnonzero(self.active).tolist():
            s = O.bodies[i].state
            p, v, w = s.pos, s.vel, s.angVel
            rows.append(
                [
                    self.particle_ids[i],
                    float(self.radius[i]),
                    self.density[i],
                    self.material[i],
                    p[0],
                    p[1],
                    p[2],
                    v[0],
                    v[1],
                    v[2],
                    w[0],
                    w[1],
                    w[2],
                ]
            )
        write_csv(self.raw / "settled.csv", SETTLED_COLUMNS, rows)

    def export_vtk(self, step: int) -> None:
        ids = np.flatnonzero(self.active).tolist()
        self.vtk.exportSpheres(
            ids=ids,
            numLabel=step,
            what={"velocity": "b.state.vel", "angular_velocity": "b.state.angVel"},
        )
        facets = [i for v in self.stl.values() for i in v if O.bodies[i] is not None]
        self.vtk.exportFacets(ids=facets, numLabel=step)

    def interaction_counts(self) -> dict[str, dict[str, int]]:
        """Interactions by kind (potential = overlapping bounds only, real = in contact)."""
        n = len(self.sphere_ids)
        group = {i: name for name, ids in self.stl.items() for i in ids}
        out = {}
        for inter in O.interactions.all(onlyReal=False):
            a, b = inter.id1, inter.id2
            if a < n and b < n:
                kind = "sphere-sphere"
            elif a < n or b < n:
                kind = "sphere-" + group.get(max(a, b), "?")
            else:
                kind = "facet-facet"
            c = out.setdefault(kind, [0, 0])
            c[0 if inter.isReal else 1] += 1
        if self.callback is not None:  # the mesh walls' contacts (the callback's)
            for name, (wall, _, _) in self.callback.mesh_walls.items():
                out[f"sphere-{name}"] = [wall.n_contacts, 0]
        return {k: {"real": v[0], "potential": v[1]} for k, v in sorted(out.items())}

    # ---------------------------------------------------------- stage loop

    def prepare_chunk(self, step: int) -> None:
        """Engine settings for the steps starting at ``step``."""
        s = stage_at(self.plan["stages"], step)
        if s["first"] == step or step == self.plan["start"]:
            done = step - self.plan["start"]
            rate = done / (time.perf_counter() - self.t_start) if done else 0.0
            print(
                f"[compaction] t = {step * self.plan['dt']:.6g} s (step {step}): {s['name']}, "
                f"punch velocity {s['punch_velocity']:g} m/s; {rate:.0f} steps/s so far",
                flush=True,
            )
        self.punch.velocity = float(s["punch_velocity"])
        if step >= self.plan["removal"] and not self.matrix_removed:
            self.remove_matrix()
            self.matrix_removed = True

    def remove_matrix(self) -> None:
        """Erase the die: its facets and, with mesh walls, the callback's matrix wall."""
        for i in self.stl["matrix"]:
            O.bodies.erase(i)
        if self.callback is not None:
            self.callback.remove_wall("matrix")

    def at_event(self, step: int, snapshots: bool = True) -> None:
        p = self.plan
        self.check_and_park(step)
        if step in p["saves"]:
            self.record(step)
            if self.vtk is not None:
                self.export_vtk(step)
        if snapshots:
            self.snapshots_at(step)
        if self.settling is None and not p["settle_loop"] and step == p["stages"][0]["last"]:
            # the fixed protocol: settling ends here
            trans, rot = self.kinetic_energies()
            self.settled_at(step, None, trans + rot)

    def snapshots_at(self, step: int) -> None:
        for name, s in self.plan["snapshots"].items():
            if s == step:
                self.snapshot(name)
                self.counts[name] = self.interaction_counts()

    def settled_at(self, step: int, at_rest: bool | None, kinetic_energy: float) -> None:
        """Record how settling ended (raw/settling.json)."""
        p, sp = self.plan, self.plan["settling"]
        nominal_end = float(self.setup["derived"]["schedule"][0]["end"])
        time = settled_row_time(step, p["save_every"], p["save_interval"], sp.max_step,
                                nominal_end)
        self.settling = settling_record(sp, step, at_rest, kinetic_energy, time=time,
                                        simulator="yade", dt=p["dt"])

    def settle_until_rest(self, step: int) -> int:
        """Settle until the bed is at rest: the kinetic energy (translational +
        rotational) at every check step against the threshold, at the latest to the
        last check; then the plan from the settled step on. Returns that step."""
        p = self.plan
        sp = p["settling"]
        checks = sp.check_steps()
        events = sorted({*(s for s in p["saves"] if s <= sp.max_step), *checks})
        ke: dict[int, float] = {}
        self.prepare_chunk(step)
        for event in events:
            if event <= step:
                continue
            run_step = O.step
            for _ in range(event - step):
                run_step()
            step = event
            if O.iter - self.iter_offset != step - p["start"]:
                raise RuntimeError(f"YADE ran {O.iter} steps, expected {step - p['start']}")
            self.at_event(step, snapshots=False)
            if step in checks:
                trans, rot = self.kinetic_energies()
                ke[step] = trans + rot
                print(
                    f"[compaction] settling check t = {step * p['dt']:.6g} s (step {step}): "
                    f"kinetic energy {ke[step]:.6g} J (threshold "
                    f"{sp.kinetic_energy_threshold:.6g} J)",
                    flush=True,
                )
                if ke[step] <= sp.kinetic_energy_threshold or step >= sp.max_step:
                    break
        settled, at_rest = settling_end(sp, ke)
        if settled != step:
            raise RuntimeError(f"settling stopped at step {step}, the criterion says {settled}")
        self.settled_at(step, at_rest, ke[step])
        print(
            f"[compaction] settled at t = {self.settling['time']:.6g} s (step {step}): kinetic "
            f"energy {ke[step]:.6g} J, threshold {sp.kinetic_energy_threshold:.6g} J, "
            f"{'at rest' if at_rest else 'NOT at rest (max_time reached)'}",
            flush=True,
        )
        self.plan = plan(self.setup, self.opts.mode, step)
        self.snapshots_at(step)
        return step

    def run(self) -> float:
        p = self.plan
        t0 = self.t_start = time.perf_counter()
        step = p["start"]
        if self.opts.mode == "from_settled":
            # one step with a vanishing dt (nothing moves; dt = 0 gives NaN in YADE) so that
            # the first row holds the settled bed's contact forces, as a full run's row at
            # that time does (and LIGGGHTS's, which runs one step with dt = 0)
            O.dt = 1e-9 * p["dt"]
            O.step()
            O.dt = p["dt"]
            self.iter_offset = 1
        self.at_event(step)
        if p["settle_loop"]:
            step = self.settle_until_rest(step)
            p = self.plan
        for event in p["events"]:
            if event <= step:
                continue
            self.prepare_chunk(step)
            # O.step() in a loop: O.run(n, True) polls for the end every 40 ms
            run_step = O.step
            t_chunk = time.perf_counter()
            for _ in range(event - step):
                run_step()
            stage = self.stage_times.setdefault(
                stage_at(p["stages"], step)["name"], {"seconds": 0.0, "steps": 0}
            )
            stage["seconds"] += time.perf_counter() - t_chunk
            stage["steps"] += event - step
            step = event
            if O.iter - self.iter_offset != step - p["start"]:
                raise RuntimeError(f"YADE ran {O.iter} steps, expected {step - p['start']}")
            self.at_event(step)
        if self.opts.mode == "settle":
            self.settled()
        return time.perf_counter() - t0

    def write_timeseries(self) -> None:
        write_csv(self.raw / "timeseries.csv", TIMESERIES_COLUMNS, self.rows)

    def engine_timings(self) -> dict[str, dict[str, float]]:
        out = {}
        for e in O.engines:
            name = e.label or type(e).__name__
            out[name] = {"seconds": e.execTime * 1e-9, "count": e.execCount}
        return out

    def info(self, loop_seconds: float, status: str, reason: str | None = None) -> dict[str, Any]:
        p = self.plan
        steps = O.iter - self.iter_offset
        inter = O.interactions
        return {
            "status": status,
            "failure_reason": reason,
            "mode": self.opts.mode,
            "n_steps": int(steps),
            "loop_wall_time": loop_seconds,
            "steps_per_second": steps / loop_seconds if loop_seconds else None,
            "start_step": p["start"],
            "end_step": p["end"],
            "timestep": p["dt"],
            "verlet_dist": self.verlet,
            "n_interactions_last": len(inter),
            "n_real_interactions_last": inter.countReal(),
            "particles_out_of_box": self.escaped,
            "interaction_counts": self.counts,
            "snapshot_steps": p["snapshots"],
            "callback": self.callback.stats() if self.callback is not None else None,
            "engines": self.engine_timings(),
            "stages": self.stage_times,
            "closed_servers": _CLOSED_SERVERS,
            "settling": self.settling,
            "surfaces": self.opts.surfaces,
            "contact_model": self.model.describe(),
            "threads": O.numThreads,
        }


def main(argv: list[str]) -> None:
    opts = parse_options(argv)
    print(
        f"[compaction] job {opts.jobdir} mode {opts.mode}; closed servers: "
        f"{', '.join(_CLOSED_SERVERS) or 'none'}",
        flush=True,
    )
    job = Compaction(opts)
    job.build()
    O.timingEnabled = True
    seconds = 0.0
    t0 = time.perf_counter()
    try:
        seconds = job.run()
    except NonFinite as err:
        job.write_timeseries()
        write_json(
            job.raw / "yade_run.json", job.info(time.perf_counter() - t0, "failed", str(err))
        )
        raise
    job.write_timeseries()
    if job.settling is not None:
        write_json(job.raw / SETTLING_FILE, job.settling)
    write_json(job.raw / "yade_run.json", job.info(seconds, "ok"))
    steps = O.iter - job.iter_offset
    print(
        f"[compaction] done: {steps} steps in {seconds:.2f} s "
        f"({steps / max(seconds, 1e-9):.0f} steps/s); {len(job.escaped)} particles "
        f"out of the box",
        flush=True,
    )


def _remove_yade_tmpdir() -> None:
    """YADE 2023.02a leaves its (empty) /tmp/yade-XXXXXX directory behind: remove it."""
    try:
        os.rmdir(os.path.dirname(O.tmpFilename()))
    except OSError:
        pass


if __name__ == "__main__":  # yade runs scripts in its __main__; importing does not run
    try:
        main(sys.argv[1:])
    except InputProblem as err:
        print(f"[compaction] ERROR (input): {err}", flush=True)
        sys.exit(EXIT_INPUT)
    except NonFinite as err:
        print(f"[compaction] ERROR (NaN): {err}", flush=True)
        sys.exit(EXIT_NAN)
    finally:
        _remove_yade_tmpdir()
