"""One die-compaction job in YADE 2023.02a, from a prepared job directory.

Run directly (what :mod:`comparison.backends.yade` does)::

    yade -n -x yade_scripts/compaction.py JOBDIR [--mode full|settle|from_settled]
         [--initial-state FILE] [--vtk] [--punch-surface plane|stl] [--verlet-radii X]

or as one line of a ``yade-batch`` table (:mod:`comparison.batch`), whose columns
``jobdir``, ``mode``, ``initial_state``, ``vtk`` (and optionally ``surfaces``)
this script reads with ``readParamsFromTable`` when ``YADE_BATCH`` is set.

The scene (all numbers from ``JOBDIR/setup.json``; nothing is decided here):

* spheres from ``particles.txt`` (mode full/settle) or from a settled state
  (``comparison.formats.SETTLED_COLUMNS``; mode from_settled), bodies ``0 .. n-1``,
  mass and inertia from each particle's density, one ``FrictMat`` per material;
* facets of ``matrix.stl``, ``lower_punch.stl``, ``upper_punch.stl`` through
  ``ymport.stl(fixed=True)`` with the wall material (see "Punch faces" below);
* engines from :func:`comparison.yade_cohesion.install`::

      ForceResetter
      InsertionSortCollider([Bo1_Sphere_Aabb, Bo1_Facet_Aabb], verletDist=0.2 r_min,
                            avoidSelfInteractionMask=0b10)
      InteractionLoop([Ig2_Sphere_Sphere_ScGeom, Ig2_Facet_Sphere_ScGeom(hertzian=True)],
                      [Ip2_FrictMat_FrictMat_MindlinPhys(betan=b, betas=b)],
                      [Law2_ScGeom_MindlinPhys_Mindlin])
      PyRunner(iterPeriod=1, initRun=True)   # cohesion callback (not for law none)
      TranslationEngine(upper punch facets, axis +z, velocity of the stage)
      NewtonIntegrator(damping=0, gravity)

  with b = ``laws.yade_beta(e)`` and friction angles ``atan(mu)`` (or YADE's cap
  switched off where the callback applies the ``hertz_minus_cohesion`` cap). Spheres
  have mask 0b01, facets 0b11: facets never pair with facets (without this the
  collider keeps every pair of facets with overlapping bounds, e.g. all n(n-1)/2 pairs
  of a punch's fan triangles);
* the stages of ``derived.schedule``: settling (punch at rest), compaction (upper
  punch at -v), retraction (+v), rest (the matrix facets are erased at its start).
  Stage boundaries are steps ``round(t/dt)``; t = step * dt from the start of
  settling, also in mode from_settled (which starts at the step of
  ``settling_time`` and first runs one step with a vanishing dt so that its first row
  holds the settled bed's contact forces), so times match the full schedule. The
  steps are run with ``O.step()`` in a loop: ``O.run(n, True)`` polls for its end
  every 40 ms, which cost more than the simulation of a small job.

Punch faces (``--punch-surface``). YADE's ``Ig2_Facet_Sphere_ScGeom`` gives a sphere
one contact per facet within reach, edges and vertices included. The punch STL files
are fans: all n triangles share the centre vertex, so a sphere near the centre gets
up to n (74 at 0.01 mm tolerance) contacts, whose tangential springs together with
its rotation make it spin up (1e4-1e5 rad/s) once the bed is compressed; the kinetic
energy of the bed then grows 1000-fold (LIGGGHTS, which merges a mesh's contacts,
stays quiet). ``plane`` (default): while the matrix is there each punch touches the
particles through one facet in the plane of its STL face that covers the whole die
footprint (inside the die the same flat face); the STL facets move along, and take
over at matrix removal (the disc and its rim matter once particles can leave the
die). ``stl``: the STL fans throughout. The matrix facets are the STL's; a sphere
pressed into the wall touches 3-5 of its narrow triangles (diagonals and edges), which
makes the wall stiffer than LIGGGHTS's and lets wall spheres spin up too in the last
millimetre of the study's (89 % solid) compaction.

Output (``comparison.results``, columns from ``comparison.formats``):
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

# the package (comparison.laws, comparison.yade_cohesion) lives next to yade_scripts/
_REPO = Path(sys.argv[0]).resolve().parent.parent if sys.argv and sys.argv[0] else None
if _REPO is not None and (_REPO / "comparison").is_dir() and str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

import numpy as np  # noqa: E402
from yade import O, utils, ymport  # noqa: E402
from yade.wrapper import TranslationEngine  # noqa: E402

from comparison import yade_cohesion  # noqa: E402
from comparison.formats import (  # noqa: E402  (the raw formats, defined once)
    MODES,
    SETTLED_COLUMNS,
    SNAPSHOT_COLUMNS,
    SNAPSHOTS,
    TIMESERIES_COLUMNS,
)

#: Collider Verlet distance in units of the smallest radius. Measured on the demo bed
#: (556 spheres, compaction): 0.02-0.2 cost the same, YADE's default 0.5 costs 50 % more.
VERLET_RADII = 0.2
EXIT_INPUT, EXIT_NAN = 2, 3
#: Body masks: spheres meet spheres and facets; facets (same mask, in the collider's
#: avoidSelfInteractionMask) never pair with facets.
SPHERE_MASK, FACET_MASK, SELF_AVOID_MASK, DISABLED_MASK = 0b01, 0b11, 0b10, 0
#: How the punch faces meet the particles while the matrix is there (module doc).
SURFACES = ("plane", "stl")
#: Margin of the domain box in largest particle diameters (= the LIGGGHTS backend's).
BOX_MARGIN_DIAMETERS = 4.0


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
            help="facets particles touch while the matrix is there (see the module doc)",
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


def plan(setup: dict[str, Any], mode: str) -> dict[str, Any]:
    """Steps of every event: stage boundaries, saves, snapshots; pure arithmetic."""
    spec, derived = setup["spec"], setup["derived"]
    dt = float(spec["timestep"])
    proc = spec["process"]
    ratio = proc["save_interval"] / dt
    save_every = round(ratio)
    if save_every < 1 or abs(ratio - save_every) > 1e-6 * ratio:
        raise InputProblem(
            f"save_interval {proc['save_interval']!r} s is not a whole number of timesteps {dt!r} s"
        )
    stages = [
        dict(s, first=round(s["start"] / dt), last=round(s["end"] / dt))
        for s in derived["schedule"]
    ]
    by = {s["name"]: s for s in stages}
    removal = by["rest"]["first"]
    c1, c2 = proc["contact_times"]
    snapshots = {
        "compaction_start": by["compaction"]["first"],
        "max_compaction": by["compaction"]["last"],
        "removal_t1": removal + round(c1 / dt),
        "removal_t2": removal + round(c2 / dt),
        "final": stages[-1]["last"],
    }
    end = stages[-1]["last"]
    if max(snapshots.values()) > end:
        raise InputProblem("contact_times reach beyond the end of the rest stage")
    start = by["compaction"]["first"] if mode == "from_settled" else 0
    if mode == "settle":
        end = by["settling"]["last"]
    assert tuple(snapshots) == SNAPSHOTS, "snapshot names out of step with comparison.formats"
    snapshots = {k: v for k, v in snapshots.items() if start <= v <= end}
    first_save = -(-start // save_every) * save_every
    saves = list(range(first_save, end + 1, save_every))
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
        "dt": dt,
        "save_interval": float(proc["save_interval"]),
        "start": start,
        "end": end,
        "save_every": save_every,
        "saves": set(saves),
        "snapshots": snapshots,
        "stages": stages,
        "removal": removal,
        "events": events,
    }


def stage_at(stages: list[dict[str, Any]], step: int) -> dict[str, Any]:
    """The stage a step starting at ``step`` belongs to."""
    for s in stages:
        if s["first"] <= step < s["last"]:
            return s
    return stages[-1]


def domain_box(spec: dict[str, Any], particles: list[dict[str, Any]]) -> tuple[Any, Any]:
    """The box outside which particles are taken out of the run.

    As the LIGGGHTS backend's simulation box: the die (both diameters, up to the
    highest of die wall, initial gap, retraction gap and factory top) and the
    particles, enlarged by BOX_MARGIN_DIAMETERS largest diameters on every side.
    """
    g, f, p = spec["geometry"], spec["factory"], spec["process"]
    r_die = max(g["die_diameter"], g["punch_diameter"]) / 2.0
    top = max(g["die_height"], g["initial_gap"], p["retraction_gap"], f["top"])
    pos = np.array([q["pos"] for q in particles], dtype=float)
    rad = np.array([q["radius"] for q in particles], dtype=float)[:, None]
    lo = np.minimum([-r_die, -r_die, 0.0], (pos - rad).min(axis=0))
    hi = np.maximum([r_die, r_die, top], (pos + rad).max(axis=0))
    margin = BOX_MARGIN_DIAMETERS * 2.0 * float(rad.max())
    return tuple((lo - margin).tolist()), tuple((hi + margin).tolist())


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
        self.plan = plan(self.setup, opts.mode)
        self.raw = self.jobdir / "raw"
        self.raw.mkdir(exist_ok=True)
        inter = spec["interactions"]
        self.model = yade_cohesion.ContactModel(
            law=spec["law"],
            cohesion_energy_density=inter["cohesion_energy_density"],
            friction=inter["friction"],
            restitution=inter["restitution"],
            friction_cap=spec["friction_cap"],
            wall_cohesion=bool(inter["wall_cohesion"]),
        )
        self.iter_offset = 0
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
        self.box = domain_box(spec, particles)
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
                yade_cohesion.frict_mat(
                    self.model, m["young"], m["poisson"], m["density"], wall=False, label=name
                )
            )
        w = mats[spec["wall_material"]]
        wall = O.materials.append(
            yade_cohesion.frict_mat(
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
        #: the facets particles touch now, per part (see "Contact surfaces")
        self.facets = dict(self.stl)
        self.planes: dict[str, list[int]] = {}
        if opts.surfaces == "plane":
            self.planes["lower_punch"] = [self.punch_plane("lower_punch", wall)]
            self.planes["upper_punch"] = [self.punch_plane("upper_punch", wall)]
            self.planes["matrix"] = self.wall_planes(wall)
            for name, ids in self.planes.items():
                for i in self.stl[name]:
                    O.bodies[i].mask = DISABLED_MASK
                self.facets[name] = ids
        upper_stl = self.stl["upper_punch"]
        self.upper_ref = O.bodies[upper_stl[0]].state.pos[2]
        self.upper_z0 = float(spec["geometry"]["initial_gap"])
        self.punch = TranslationEngine(
            ids=upper_stl + self.planes.get("upper_punch", []),
            translationAxis=(0, 0, 1),
            velocity=0.0,
            label="punch",
        )
        facet_ids = [i for v in [*self.stl.values(), *self.planes.values()] for i in v]
        self.verlet = opts.verlet_radii * float(self.radius.min())
        engines, self.callback = yade_cohesion.install(
            self.model,
            self.radius.tolist(),
            facet_ids=facet_ids,
            rigid_groups=[self.stl[k] + self.planes.get(k, []) for k in self.stl],
            gravity=tuple(spec["process"]["gravity"]),
            extra_engines=[self.punch],
            verlet_dist=self.verlet,
        )
        collider = [e for e in engines if type(e).__name__ == "InsertionSortCollider"]
        if len(collider) != 1:
            raise RuntimeError(f"expected one InsertionSortCollider, got {len(collider)}")
        self.collider = collider[0]
        # facets never interact with each other: without this the collider keeps every
        # pair of facets with overlapping bounds (all pairs of a punch's fan triangles)
        self.collider.avoidSelfInteractionMask = SELF_AVOID_MASK
        O.engines = engines
        self.matrix_removed = False
        if opts.vtk:
            from yade import export

            (self.jobdir / "vtk").mkdir(exist_ok=True)
            self.vtk = export.VTKExporter(str(self.jobdir / "vtk" / "compaction"))
        else:
            self.vtk = None

    def stl_points(self, ids: list[int]) -> list[tuple[float, float, float]]:
        """Global vertex coordinates of facets ``ids``."""
        out = []
        for i in ids:
            b = O.bodies[i]
            p, q = b.state.pos, b.state.ori
            for v in b.shape.vertices:
                w = q * v
                out.append((p[0] + w[0], p[1] + w[1], p[2] + w[2]))
        return out

    def facing(self, fid: int) -> Any:
        """Global unit normal of facet ``fid``."""
        b = O.bodies[fid]
        return b.state.ori * b.shape.normal

    def add_facet(
        self, corners: list[tuple[float, float, float]], normal: Any, material: Any
    ) -> int:
        """A fixed facet through ``corners``, turned to face along ``normal``."""
        a, b, c = (np.asarray(x) for x in corners)
        if np.dot(np.cross(b - a, c - a), [normal[0], normal[1], normal[2]]) < 0:
            corners = corners[::-1]
        return O.bodies.append(utils.facet(corners, fixed=True, material=material, mask=FACET_MASK))

    def punch_plane(self, name: str, material: Any) -> int:
        """One facet in the plane of punch ``name`` covering the die's footprint."""
        pts = self.stl_points(self.stl[name])
        z = [q[2] for q in pts]
        if max(z) - min(z) > 1e-9:
            raise InputProblem(f"{name}: the punch face is not flat ({min(z)!r}..{max(z)!r})")
        reach = max(
            max(math.hypot(q[0], q[1]) for q in pts), 0.5 * self.spec["geometry"]["die_diameter"]
        )
        rc = 2.0 * 1.01 * reach  # equilateral, inscribed radius 1.01 * reach
        zc = float(sum(z) / len(z))
        corners = [
            (rc * math.cos(a), rc * math.sin(a), zc)
            for a in (math.pi / 2, math.pi / 2 + 2 * math.pi / 3, math.pi / 2 + 4 * math.pi / 3)
        ]
        return self.add_facet(corners, self.facing(self.stl[name][0]), material)

    def wall_planes(self, material: Any) -> list[int]:
        """One facet per side of the matrix polygon, covering that side's rectangle.

        The STL triangles are grouped by their plane; each group's rectangle (width w
        along the side, height h) lies inside a triangle with a base of 2w at the
        rectangle's bottom and its apex 2h above it. Its parts beyond the side lie
        behind the neighbouring sides, outside the cavity.
        """
        groups: list[tuple[Any, float, list[int]]] = []  # (normal, offset, facets)
        for i in self.stl["matrix"]:
            nv = np.array(list(self.facing(i)))
            d = float(nv @ np.array(self.stl_points([i])[0]))
            for gn, gd, members in groups:
                if float(gn @ nv) > 1.0 - 1e-6 and abs(gd - d) < 1e-7:
                    members.append(i)
                    break
            else:
                groups.append((nv, d, [i]))
        sides = self.setup["derived"].get("n_segments")
        if sides is not None and len(groups) != sides:
            raise InputProblem(f"matrix.stl: {len(groups)} planes, expected {sides} sides")
        ids = []
        for _, _, members in groups:
            n = self.facing(members[0])
            nv = np.array([n[0], n[1], n[2]])
            if abs(nv[2]) > 1e-9:
                raise InputProblem("matrix.stl: a wall facet is not vertical")
            t = np.cross([0.0, 0.0, 1.0], nv)
            t /= np.linalg.norm(t)
            pts = np.array(self.stl_points(members))
            u = pts @ t
            zmin, zmax = float(pts[:, 2].min()), float(pts[:, 2].max())
            u0, u1 = float(u.min()), float(u.max())
            w, h = u1 - u0, zmax - zmin
            origin = pts[0] - (pts[0] @ t) * t
            origin[2] = 0.0

            def at(uu: float, zz: float, origin: Any = origin, t: Any = t) -> tuple:
                q = origin + uu * t
                return (float(q[0]), float(q[1]), zz)

            corners = [
                at(u0 - 0.5 * w, zmin),
                at(u1 + 0.5 * w, zmin),
                at(0.5 * (u0 + u1), zmin + 2.0 * h),
            ]
            ids.append(self.add_facet(corners, n, material))
        return ids

    def swap_punch_planes(self) -> None:
        """At matrix removal: the punches become their STL facets (the disc and its rim)."""
        for name in ("lower_punch", "upper_punch"):
            for pid in self.planes.pop(name, []):
                O.bodies.erase(pid)
            for i in self.stl[name]:
                O.bodies[i].mask = FACET_MASK
            self.facets[name] = self.stl[name]
        self.punch.ids = self.stl["upper_punch"]
        self.renew_collider()

    def renew_collider(self) -> None:
        """A fresh collider: it pairs bounds that overlap already (the re-enabled facets).

        (``doSort`` does not: an insertion sort only pairs bounds that cross.)
        """
        old = self.collider
        new = type(old)(
            old.boundDispatcher.functors,
            verletDist=old.verletDist,
            avoidSelfInteractionMask=old.avoidSelfInteractionMask,
        )
        O.engines = [new if e is old else e for e in O.engines]
        self.collider = new

    # ---------------------------------------------------------- measurements

    def positions(self) -> np.ndarray:
        cad = utils.coordsAndDisplacements
        n = len(self.sphere_ids)
        return np.array([cad(0)[0][:n], cad(1)[0][:n], cad(2)[0][:n]])

    def punch_z(self) -> float:
        return self.upper_z0 + (
            O.bodies[self.facets["upper_punch"][0]].state.pos[2] - self.upper_ref
        )

    def facet_force_z(self, name: str) -> float:
        f = O.forces.f
        return math.fsum(f(i)[2] for i in self.facets[name] if O.bodies[i] is not None)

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
            self.facet_force_z("upper_punch"),
            0.0 - self.facet_force_z("lower_punch"),
            ke,
            ke_trans,
            ke_rot,
            int(self.active.sum()),
        ]
        if not all(math.isfinite(v) for v in row):
            raise NonFinite(f"non-finite measurement {row} at step {step}")
        self.rows.append(row)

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
        # the STL geometry (not the contact planes standing in for it)
        facets = [i for v in self.stl.values() for i in v if O.bodies[i] is not None]
        self.vtk.exportFacets(ids=facets, numLabel=step)

    def interaction_counts(self) -> dict[str, dict[str, int]]:
        """Interactions by kind (potential = overlapping bounds only, real = in contact)."""
        n = len(self.sphere_ids)
        group = {i: name for name, ids in self.facets.items() for i in ids}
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
            for i in {*self.stl["matrix"], *self.planes.pop("matrix", [])}:
                O.bodies.erase(i)
            self.facets["matrix"] = []
            self.swap_punch_planes()
            self.matrix_removed = True

    def at_event(self, step: int) -> None:
        p = self.plan
        self.check_and_park(step)
        if step in p["saves"]:
            self.record(step)
            if self.vtk is not None:
                self.export_vtk(step)
        for name, s in p["snapshots"].items():
            if s == step:
                self.snapshot(name)
                self.counts[name] = self.interaction_counts()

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
        for event in p["events"]:
            if event <= step:
                continue
            self.prepare_chunk(step)
            # O.step() in a loop: O.run(n, True) polls for the end every 40 ms
            run_step = O.step
            for _ in range(event - step):
                run_step()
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
            "closed_servers": _CLOSED_SERVERS,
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
