"""The YADE scene of one die-compaction job, built from its job directory.

All numbers come from ``JOBDIR/setup.json``; nothing is decided here.

* spheres from ``particles.txt`` (mode full/settle) or from a settled state
  (``comparison.formats.SETTLED_COLUMNS``; mode from_settled), bodies ``0 .. n-1``,
  mass and inertia from each particle's density, one ``FrictMat`` per material;
* facets of ``matrix.stl``, ``lower_punch.stl``, ``upper_punch.stl`` through
  ``ymport.stl(fixed=True)`` with the wall material (see "Walls" below);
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
  of a punch's fan triangles).

Walls (``--surfaces``). ``mesh`` (default): the matrix and both punches meet the
particles as LIGGGHTS's meshes do, computed by the cohesion callback from the same STL
files (:mod:`comparison.yade.walls`: one contact per coplanar surface, edge and corner
contacts only where LIGGGHTS's mesh topology makes them active, LIGGGHTS's Hertz +
shear-history force); their YADE facets stay in the scene without interacting (they
move with the punch and go to the VTK files). ``stl``: YADE's own facet contacts on the
STL triangles, which give a sphere one contact per triangle within reach, edges and
vertices included (a sphere near a punch's fan centre gets up to one per fan
triangle, a sphere pressed into the die wall 3-5): kept to show that difference.

Particles that leave the domain box (:func:`comparison.domain.domain_box`, the
LIGGGHTS backend's simulation box) are taken out of the simulation
(:meth:`Scene.check_and_park`). The cohesion callback needs the spheres to stay bodies
``0 .. n-1``, so they are *parked*, not erased: made non-dynamic, stopped and moved
to separate places far away where they touch nothing.

:class:`Scene` also answers what the stage loop (:mod:`comparison.yade.stages`) and
the frozen-state run (:mod:`comparison.yade.frozen`) measure: the punch position,
the wall forces, kinetic energies, contact and interaction counts.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from comparison.domain import domain_box
from comparison.inputs.process import moving_meshes, process_stages
from comparison.inputs.strength import PLATENS, StrengthPlan
from comparison.layout import PLATEN_FILES, RAW_DIR, SETUP_FILE, STL_FILES
from comparison.yade import engines as yade_engines
from comparison.yade import mesh as yade_mesh
from comparison.yade import model as yade_model
from comparison.yade import walls as yade_walls
from comparison.yade.exits import InputProblem, NonFinite
from comparison.yade.io import Particle, read_particles, read_settled
from comparison.yade.plan import plan, start_record

#: Body masks: spheres meet spheres and facets; facets (same mask, in the collider's
#: avoidSelfInteractionMask) never pair with facets.
SPHERE_MASK, FACET_MASK, SELF_AVOID_MASK, DISABLED_MASK = 0b01, 0b11, 0b10, 0


class Scene:
    """The bodies and engines of one job (:meth:`build`) and what they measure."""

    def __init__(self, opts: argparse.Namespace) -> None:
        self.opts = opts
        self.jobdir = opts.jobdir
        try:
            self.setup = json.loads((self.jobdir / SETUP_FILE).read_text())
        except FileNotFoundError:
            raise InputProblem(f"{self.jobdir} is not a prepared job (no setup.json)") from None
        self.spec = spec = self.setup["spec"]
        #: how settling ended (raw/settling.json): known at the start of a from_settled run
        self.settling: dict[str, Any] | None = (
            start_record(self.setup, opts.initial_state) if opts.mode == "from_settled" else None
        )
        self.plan = plan(
            self.setup, opts.mode, None if self.settling is None else int(self.settling["step"])
        )
        self.raw = self.jobdir / RAW_DIR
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
        #: particles taken out of the run: how many, and where and when each left
        self.parked = 0
        self.escaped: list[dict[str, Any]] = []

    # ---------------------------------------------------------- building

    def build(self) -> None:
        """Reset YADE and build the scene: materials, spheres, facets, engines."""
        from yade import O
        from yade.wrapper import TranslationEngine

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
        #: the diametral test (derived.strength): its platens' material
        self.strength: StrengthPlan | None = None
        platen = wall
        if "strength" in self.setup["derived"]:
            self.strength = StrengthPlan.from_dict(self.setup["derived"]["strength"])
            pm = mats[self.strength.platen_material]
            self.platen_young_poisson = (pm["young"], pm["poisson"])
            platen = O.materials.append(
                yade_engines.frict_mat(self.model, pm["young"], pm["poisson"], pm["density"],
                                       wall=True, label="platen")
            )
        self.add_spheres(particles)
        self.add_facets(wall, platen)
        upper_stl = self.stl["upper_punch"]
        self.upper_ref = O.bodies[upper_stl[0]].state.pos[2]
        self.upper_z0 = float(spec["geometry"]["initial_gap"])
        #: the process as data (comparison.inputs.process): its stages, and one
        #: TranslationEngine per mesh a stage moves, along its motions' line, at rest
        self.stages = {s.name: s for s in process_stages(self.setup)}
        self.motions = {
            mesh: TranslationEngine(ids=self.stl[mesh], translationAxis=axis, velocity=0.0,
                                    label="punch" if mesh == "upper_punch" else mesh)
            for mesh, axis in moving_meshes(list(self.stages.values())).items()
        }
        self.motion_axes = moving_meshes(list(self.stages.values()))
        self.punch = self.motions.get("upper_punch") or TranslationEngine(
            ids=upper_stl, translationAxis=(0, 0, 1), velocity=0.0, label="punch")
        self.motions.setdefault("upper_punch", self.punch)
        self.motion_axes.setdefault("upper_punch", (0.0, 0.0, 1.0))
        self.platens = {name: self.motions[name] for name in PLATENS if name in self.motions}
        self.platen_ref = {name: O.bodies[self.stl[name][0]].state.pos[0]
                           for name in self.platens}
        self.verlet = opts.verlet_radii * float(self.radius.min())
        self.wall_young_poisson = (w["young"], w["poisson"])
        self.install()

    def add_spheres(self, particles: list[Particle]) -> None:
        """The spheres, bodies ``0 .. n-1``, with their mass, inertia and velocities."""
        from yade import O, utils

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

    def add_facets(self, wall: int, platen: int | None = None) -> None:
        """The facets of each STL file (``ymport.stl``, material ``wall``; the diametral
        test's platens material ``platen``): ``self.stl``."""
        from yade import O, ymport

        files = self.setup["derived"]["files"]
        self.stl: dict[str, list[int]] = {}
        names = [*STL_FILES, *(PLATEN_FILES if self.strength is not None else ())]
        for name in names:  # matrix, lower punch, upper punch (, platens)
            path = self.jobdir / files[name]
            try:
                fs = ymport.stl(str(path), fixed=True,
                                material=platen if name in PLATEN_FILES else wall)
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

    def install(self) -> None:
        """The engines of ``self.model`` with ``opts.surfaces`` (also to switch models)."""
        from yade import O

        files = self.setup["derived"]["files"]
        young, poisson = self.wall_young_poisson
        mesh_walls = []
        if self.opts.surfaces == "mesh":  # LIGGGHTS's mesh contacts, computed by the callback
            material = self.model.wall_material(young, poisson)
            platen_material = material
            if self.strength is not None:
                platen_material = self.model.wall_material(*self.platen_young_poisson)
            skin = yade_model.DEFAULT_SKIN_RADII * float(self.radius.min())
            for name, ids in self.stl.items():
                for i in ids:
                    O.bodies[i].mask = DISABLED_MASK
                tri = yade_mesh.read_ascii_stl(self.jobdir / files[name])
                wall = yade_walls.MeshWall(name, yade_mesh.topology(tri),
                                           platen_material if name in PLATENS else material,
                                           skin)
                anchor = None
                if name == "upper_punch":  # it moves with its facets: where they are now
                    anchor = ids[0]
                    wall.offset = np.array([0.0, 0.0, self.punch_z() - self.upper_z0])
                elif name in PLATENS:  # the platens move with their facets too
                    anchor = ids[0]
                    wall.offset = np.array([self.platen_x(name) - self.platen_x0(name), 0.0,
                                            0.0])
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
            extra_engines=list(self.motions.values()),
            verlet_dist=self.verlet,
            mesh_walls=mesh_walls,
            # facets never interact with each other: without this the collider keeps every
            # pair of facets with overlapping bounds (all pairs of a punch's fan triangles)
            avoid_mask=SELF_AVOID_MASK,
        )
        collider = [e for e in engines if type(e).__name__ == "InsertionSortCollider"]
        if len(collider) != 1:
            raise RuntimeError(f"expected one InsertionSortCollider, got {len(collider)}")
        self.collider = collider[0]
        O.engines = engines

    def remove_matrix(self) -> None:
        """Erase the die: its facets and, with mesh walls, the callback's matrix wall."""
        self.remove_mesh("matrix")

    def remove_mesh(self, name: str) -> None:
        """Erase mesh ``name``: its facets and, with mesh walls, the callback's wall."""
        from yade import O

        if self.callback is not None:
            self.callback.remove_facets(self.stl[name])
        for i in self.stl[name]:
            O.bodies.erase(i)
        if self.callback is not None:
            self.callback.remove_wall(name)

    # ---------------------------------------------------------- measurements

    def positions(self) -> np.ndarray:
        """Sphere centres (3, n) [m]."""
        from yade import utils

        cad = utils.coordsAndDisplacements
        n = len(self.sphere_ids)
        return np.array([cad(0)[0][:n], cad(1)[0][:n], cad(2)[0][:n]])

    def punch_z(self) -> float:
        """Height of the upper punch face [m]: the initial gap plus its facets' travel."""
        from yade import O

        return self.upper_z0 + (O.bodies[self.stl["upper_punch"][0]].state.pos[2] - self.upper_ref)

    def wall_force_z(self, name: str) -> float:
        """z force the particles exert on wall ``name`` (last step)."""
        return self.wall_force(name, 2)

    def wall_force(self, name: str, axis: int) -> float:
        """The force the particles exert on wall ``name`` along ``axis`` (last step)."""
        from yade import O

        if self.opts.surfaces == "mesh":
            if name not in self.callback.mesh_walls:
                return 0.0
            return float(self.callback.wall(name).force[axis])
        f = O.forces.f
        return math.fsum(f(i)[axis] for i in self.stl[name] if O.bodies[i] is not None)

    def platen_x0(self, name: str) -> float:
        """x of platen ``name`` before the test [m] (its STL position)."""
        assert self.strength is not None
        return self.strength.platen_x()[PLATENS.index(name)]

    def platen_x(self, name: str) -> float:
        """x of platen ``name`` now [m]: where it stood plus its facets' travel."""
        from yade import O

        return self.platen_x0(name) + (O.bodies[self.stl[name][0]].state.pos[0]
                                       - self.platen_ref[name])

    def check_and_park(self, step: int) -> None:
        """Fail on a non-finite state; take particles out that left the box."""
        from yade import O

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
        if out.any() and self.callback is not None:
            self.callback.invalidate()  # states changed here: read them at the next step

    def kinetic_energies(self) -> tuple[float, float]:
        """Translational and rotational kinetic energy of the active spheres [J] at the
        last full step, as LIGGGHTS reports them (:func:`full_step_energies`)."""
        from yade import O

        ids = np.flatnonzero(self.active).tolist()
        bodies, forces = O.bodies, O.forces
        rows = []
        for i in ids:
            st = bodies[i].state
            v, w, f, t = st.vel, st.angVel, forces.f(i), forces.t(i)
            rows.append((v[0], v[1], v[2], w[0], w[1], w[2], f[0], f[1], f[2], t[0], t[1], t[2]))
        a = np.array(rows, dtype=float).reshape(-1, 12)
        return full_step_energies(self.mass[ids], self.inertia[ids], a[:, 0:3], a[:, 3:6],
                                  a[:, 6:9], a[:, 9:12], self.spec["process"]["gravity"], O.dt)

    def contact_count(self) -> int:
        """Sphere–sphere contacts (positive overlap) between active spheres."""
        from yade import O

        n, act = len(self.sphere_ids), self.active
        if self.callback is not None:  # the sphere pairs are the callback's
            i, j, delta = self.callback.contacts()
            return int(np.count_nonzero(act[i] & act[j] & (delta > 0.0)))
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

    def interaction_counts(self) -> dict[str, dict[str, int]]:
        """Interactions by kind (potential = overlapping bounds only, real = in contact)."""
        from yade import O

        n = len(self.sphere_ids)
        group = {i: name for name, ids in self.stl.items() for i in ids}
        out: dict[str, list[int]] = {}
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
        if self.callback is not None:  # the sphere pairs, facets, mesh walls are the callback's
            out["sphere-sphere"] = [self.callback.touching, 0]
            _, fids = self.callback.facet_contacts()
            for fid in fids.tolist():
                c = out.setdefault("sphere-" + group.get(fid, "?"), [0, 0])
                c[0] += 1
            for name, (wall, _, _) in self.callback.mesh_walls.items():
                out[f"sphere-{name}"] = [wall.n_contacts, 0]
        return {k: {"real": v[0], "potential": v[1]} for k, v in sorted(out.items())}


def full_step_energies(mass: np.ndarray, inertia: np.ndarray, vel: np.ndarray,
                       spin: np.ndarray, force: np.ndarray, torque: np.ndarray,
                       gravity: Any, dt: float) -> tuple[float, float]:
    """Translational and rotational kinetic energy at the full step n [J].

    After a YADE step the bodies hold the half-step velocities v(n + ½) and
    ω(n + ½) and the forces F(n), T(n) that made them (leapfrog); LIGGGHTS's velocity
    Verlet reports v(n) = v(n + ½) − ½ dt (F(n)/m + g), ω(n) = ω(n + ½) − ½ dt T(n)/I.
    The two differ by half a kick, negligible in a stable run but not in an unstable
    one: its growing mode flips sign every step, so v(n ± ½) are large and opposite
    while v(n) is small, and YADE's own energies (``utils.kineticEnergy``) would read
    many times LIGGGHTS's for the same motion. Arrays (k, 3) per sphere.
    """
    g = np.asarray(gravity, dtype=float).reshape(1, 3)
    m = np.asarray(mass, dtype=float)
    i = np.asarray(inertia, dtype=float)
    v = np.asarray(vel, dtype=float) - 0.5 * dt * (np.asarray(force, dtype=float) / m[:, None] + g)
    w = np.asarray(spin, dtype=float) - 0.5 * dt * np.asarray(torque, dtype=float) / i[:, None]
    return 0.5 * float(m @ (v * v).sum(axis=1)), 0.5 * float(i @ (w * w).sum(axis=1))

