"""The callback's own sphere–facet contacts: YADE's facets, computed without YADE.

:class:`FacetPass` holds the facets of a scene (their constants, read once), a
Verlet list of candidate (sphere, facet) pairs and each pair's shear history, and
evaluates them each step with the compiled :func:`comparison.yade.facet_kernel.facet_forces`.
The facets' positions, velocities and spins come with the spheres' in the callback's
bulk read; nothing here calls YADE per step. No YADE import: the constants are given
as arrays (:meth:`FacetPass.from_scene` reads them from YADE's ``O``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from comparison import laws
from comparison.yade import facet_kernel as fk
from comparison.yade import kernel
from comparison.yade.bodies import FACET_REF_RADIUS_FACTOR, Bodies, mindlin_coefficients
from comparison.yade.model import ContactModel


def wall_law_constants(law: str, k: float, r: np.ndarray) -> tuple[int, np.ndarray]:
    """The facet pass's wall law code and per-sphere constant (``laws.cohesion_area``, r2 None).

    Areas linear in the overlap give k dA/dδ; SJKR's wall disc π (r² − (r − δ)²) gives k
    (checked against :func:`comparison.laws.cohesion_area` at two overlaps).
    """
    if k <= 0.0 or law == "none" or r.size == 0:
        return fk.WALL_LAW_NONE, np.zeros(r.size)
    slope = np.asarray(laws.cohesion_area(law, 1.0, r), dtype=float)
    ok = True
    for frac in (1e-6, 1e-2):
        delta = frac * r
        area = np.asarray(laws.cohesion_area(law, delta, r), dtype=float)
        ok = ok and bool(np.allclose(area, slope * delta, rtol=1e-12, atol=0.0))
    if ok:
        return fk.WALL_LAW_LINEAR, k * slope
    delta = 0.1 * r
    disc = np.pi * (r * r - (r - delta) ** 2)
    area = np.asarray(laws.cohesion_area(law, delta, r), dtype=float)
    if not np.allclose(area, disc, rtol=1e-12, atol=0.0):
        raise ValueError(f"law {law!r}: its wall area is neither linear nor SJKR's disc")
    return fk.WALL_LAW_DISC, np.full(r.size, float(k))


class FacetPass:
    """Every sphere–facet contact of a step, YADE's geometry and Hertz–Mindlin.

    ``facet_ids`` are the facets' body ids and ``vertices`` (F, 3, 3) their
    ``shape.vertices`` (relative to ``state.pos``, which is read each step: the facets
    translate but do not rotate). ``skin``: the Verlet skin; the list is
    rebuilt when a sphere or a facet may have moved half of it.
    """

    def __init__(
        self,
        bodies: Bodies,
        model: ContactModel,
        facet_ids: Sequence[int],
        vertices: np.ndarray,
        skin: float,
    ) -> None:
        if not skin > 0.0:
            raise ValueError(f"skin must be > 0 (got {skin!r})")
        self.bodies = bodies
        self.model = model
        self.skin = float(skin)
        self.half_skin_component = 0.5 * self.skin / np.sqrt(3.0)
        self.ids = np.asarray(facet_ids, dtype=np.int64)
        self.local = np.asarray(vertices, dtype=float).reshape(-1, 3, 3)
        if self.local.shape[0] != self.ids.size:
            raise ValueError("one (3, 3) vertex block per facet id")
        self.normal, self.ne, self.icr, self.vl, self.vu = (
            np.ascontiguousarray(a) for a in fk.facet_constants(self.local)
        )
        self.cap_kind = fk.CAP_REDUCED if model.caps_walls_in_callback else fk.CAP_HERTZ
        self.law, self.coh_sphere = wall_law_constants(model.law, model.k_wall, bodies.radius)
        self.rebuilds = 0
        self.xref: np.ndarray | None = None
        self.fref: np.ndarray | None = None
        self.ps = self.pk = self.fid = np.zeros(0, dtype=np.int64)
        self.key = np.zeros(0, dtype=np.int64)
        self._alloc(0)
        self.touching = 0

    @classmethod
    def from_scene(
        cls, omega: Any, bodies: Bodies, model: ContactModel, facet_ids: Sequence[int],
        skin: float,
    ) -> FacetPass:  # fmt: skip
        """Read the facets' vertices from YADE's ``O`` (they must not rotate)."""
        verts = []
        for f in facet_ids:
            b = omega.bodies[f]
            axis_angle = b.state.ori.toAxisAngle()
            if axis_angle[1] != 0.0:
                raise ValueError(f"facet {f} is rotated: the facet pass needs unrotated facets")
            verts.append([(u[0], u[1], u[2]) for u in b.shape.vertices])
        return cls(bodies, model, facet_ids, np.array(verts).reshape(-1, 3, 3), skin)

    def _alloc(self, m: int) -> None:
        self.shear = np.zeros((m, 3))
        self.hnormal = np.zeros((m, 3))
        self.live = np.zeros(m, dtype=np.bool_)
        self.out = np.zeros((m, 6))

    # ---------------------------------------------------------- the Verlet list

    def rebuild(self, x: np.ndarray, fx: np.ndarray) -> None:
        """Candidate pairs from the spheres ``x`` (n, 3) and facet centres ``fx`` (F, 3)."""
        world = fx[:, None, :] + self.local
        lo = np.ascontiguousarray(world.min(axis=1))
        hi = np.ascontiguousarray(world.max(axis=1))
        ps, pk = fk.facet_candidates(np.ascontiguousarray(x), self.bodies.radius, lo, hi,
                                     self.skin)  # fmt: skip
        key = ps * self.bodies.size + self.ids[pk]
        old = (self.key, self.shear, self.hnormal, self.live)
        self._alloc(key.size)
        order = np.argsort(old[0], kind="stable")
        old_key = old[0][order]
        if old_key.size and key.size:
            idx = np.minimum(np.searchsorted(old_key, key), old_key.size - 1)
            same = old_key[idx] == key
            src = order[idx[same]]
            self.shear[same] = old[1][src]
            self.hnormal[same] = old[2][src]
            self.live[same] = old[3][src]
        self.ps, self.pk, self.key = ps, pk, key
        self.fid = self.ids[pk]
        b = self.bodies
        r = b.radius[ps]
        fid = self.ids[pk]
        # the facet is body 1 (R1 = 1e8 r), the sphere body 2
        rstar = laws.equivalent_radius(FACET_REF_RADIUS_FACTOR * r, r)
        kno, kso = mindlin_coefficients(
            b.young_by_id[fid], b.poisson_by_id[fid], b.young[ps], b.poisson[ps], rstar
        )
        self.kno = np.ascontiguousarray(kno, dtype=float)
        self.kso = np.ascontiguousarray(kso, dtype=float)
        self.coh = np.ascontiguousarray(self.coh_sphere[ps], dtype=float)
        self.xref = np.array(x, dtype=float)
        self.fref = np.array(fx, dtype=float)
        self.rebuilds += 1

    def update(self, x: np.ndarray, fx: np.ndarray) -> None:
        """Rebuild when a sphere or a facet may have moved half the skin."""
        h = self.half_skin_component
        if (
            self.xref is None
            or self.fref is None
            or self.fref.shape != fx.shape
            or kernel.max_step(x, self.xref) > h
            or (fx.size and kernel.max_step(fx, self.fref) > h)
        ):
            self.rebuild(x, fx)

    def remove(self, facet_ids: Sequence[int]) -> None:
        """Forget facets (erased from the scene); the list is rebuilt at the next step."""
        keep = ~np.isin(self.ids, np.asarray(list(facet_ids), dtype=np.int64))
        self.ids = self.ids[keep]
        self.local = self.local[keep]
        consts = (self.normal, self.ne, self.icr, self.vl, self.vu)
        self.normal, self.ne, self.icr, self.vl, self.vu = (
            np.ascontiguousarray(a[keep]) for a in consts
        )
        self.live[~np.isin(self.fid, self.ids)] = False
        self.xref = self.fref = None

    # ---------------------------------------------------------- one step

    def forces(
        self,
        x: np.ndarray,
        v: np.ndarray,
        w: np.ndarray,
        fx: np.ndarray,
        fv: np.ndarray,
        fw: np.ndarray,
        dt: float,
        fresh: bool,
        f: np.ndarray,
        t: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Add the sphere forces and torques to ``f``, ``t`` (n, 3); the facets' (F, 3) back."""
        nf = self.ids.size
        ff = np.zeros((nf, 3))
        ft = np.zeros((nf, 3))
        if nf == 0:
            self.touching = 0
            return ff, ft
        self.update(x, fx)
        if self.ps.size == 0:
            self.touching = 0
            return ff, ft
        model = self.model
        self.touching = fk.facet_forces(
            x, v, w, self.bodies.radius, self.bodies.mass, fx, fv, fw, self.normal, self.ne,
            self.icr, self.vl, self.vu, self.ps, self.pk, self.kno, self.kso, self.coh,
            self.law, model.beta, model.beta, model.mu_wall, self.cap_kind,
            not model.unclip_normal, dt, fresh, self.shear, self.hnormal, self.live,
            f, t, ff, ft, self.out,
        )  # fmt: skip
        return ff, ft

    # ---------------------------------------------------------- history hand-over

    def adopt(self, rows: Sequence[tuple[int, int, float, Sequence[float], Sequence[float]]],
              x: np.ndarray, fx: np.ndarray) -> int:  # fmt: skip
        """YADE's sphere–facet contacts (sphere, facet id, overlap, shearElastic, normal) as
        the pairs' history (the facet is body 1 in YADE's interaction, as here)."""
        self.rebuild(x, fx)
        count = 0
        order = np.argsort(self.key, kind="stable")
        skey = self.key[order]
        for s, fid, pd, se, nv in rows:
            if not pd > 0.0 or skey.size == 0:
                continue
            key = s * self.bodies.size + fid
            i = int(np.searchsorted(skey, key))
            if i < skey.size and skey[i] == key:
                p = order[i]
                self.shear[p] = se
                self.hnormal[p] = nv
                self.live[p] = True
                count += 1
        return count

    # ---------------------------------------------------------- what it measures

    def state_of(self, sphere: int) -> list[float]:
        """Count, Σ|normalForce| (clipped), Σ|elastic shear|, Σ|shear force|, sliding."""
        rows = np.flatnonzero(self.live & (self.ps == sphere))
        out = self.out[rows]
        return [int(rows.size), float(out[:, 5].sum()), float(out[:, 2].sum()),
                float(out[:, 3].sum()), int(out[:, 4].max()) if rows.size else 0]  # fmt: skip

    def contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(sphere, facet id) of the pairs in contact at the last step."""
        live = self.live
        return self.ps[live], self.fid[live]
