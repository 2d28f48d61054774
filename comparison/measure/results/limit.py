"""The largest stable timestep of a packed bed: the linearised contact network (pure).

Both codes integrate with the same explicit scheme (velocity Verlet in LIGGGHTS, the
leapfrog in YADE: forces at x(n) from velocities at n − 1/2), and their contact forces
agree term by term, so one linear model predicts where both go unstable. Around a
state every contact is a normal spring ``dF_n/dδ`` (Hertz ``S_n = 2 Y* sqrt(R* δ)``
less the cohesion law's ``k dA/dδ``), a tangential spring ``S_t = 8 G* sqrt(R* δ)``
acting at the levers ``r − δ/2`` on both spins, and their dashpots
``2 sqrt(5/6) |β| sqrt(S m*)`` (:func:`comparison.laws.damping_beta`). The step map
of the scheme,

    v ← v + dt M⁻¹ (−K q − C v),   q ← q + dt v,

is linear in (q, v); the bed is stable at ``dt`` when no perturbation grows.
:func:`growth_rate` measures the growth per step by iterating the map;
:func:`timestep_limit` bisects it. :func:`modes` gives the stiffest undamped modes
with their damping ratios ζ and the single-mode limit ``2 (sqrt(1 + ζ²) − ζ)/ω``.

Why the Rayleigh criterion misses the limit: the dashpots are sized with the
translational mass ``m*``, but a spin mode moves the small rotational inertia
``2/5 m r²`` through the lever, so its damping ratio is ζ ≈ 0.42·sqrt(1 + r²/(2/5 r²))
per contact and > 1 on a compacted bed's ~10 contacts per sphere. An explicit scheme
with such damping is stable only below ``2 (sqrt(1 + ζ²) − ζ)/ω``, a third of the
undamped limit ``2/ω``. Measured on the compacted MP bed (``docs/stability.md``):
predicted 1.80–1.85e-6 s, and both codes, held at 8 mm, come to rest at 1.8e-6 s and
keep spinning at 1.9e-6 s.

What the model leaves out: sliding contacts (all contacts stick: the stiffest
case), the geometric stiffness of the contact forces' directions, clipping.
Walls: the punch faces (planes z = 0 and the gap) and the die's side planes (the
regular polygon of :mod:`comparison.inputs.geometry`, the plane a sphere crosses most).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

from comparison import laws
from comparison.measure.results.spheres import contact_pairs, die_side_planes

#: Steps of the linear map per growth measurement; the rate is fitted on the second half.
GROWTH_STEPS = 2000
#: Steps between renormalisations of the iterated perturbation.
RENORMALISE = 50
#: Growth per step above which a perturbation counts as growing (a rattler or rigid
#: mode's linear drift stays below it; unstable beds grow 0.02–0.2 per step).
GROWING = 1e-3
#: Relative width the bisection stops at.
PRECISION = 0.005
#: The results.json keys (:func:`comparison.measure.results.raw.limit_of`): the limit of
#: the state at maximum compaction and the job's timestep over it (> 1: beyond it).
RESULT_KEYS = ("timestep_limit", "timestep_limit_ratio", "timestep_limit_modal",
               "timestep_limit_rotational_share", "timestep_limit_damping_ratio")


@dataclass(frozen=True)
class Network:
    """The linearised contact network of one state (SI units)."""

    stiffness: sp.csr_matrix  # K (6N x 6N): per sphere x, y, z, then the three spins
    damping: sp.csr_matrix  # C (6N x 6N)
    mass: np.ndarray  # diagonal of M (6N): m m m I I I per sphere
    n_spheres: int
    n_sphere_contacts: int
    n_wall_contacts: int
    #: K = Bᵀ D_K B and C = Bᵀ D_C B: B (3 per contact x 6N) the relative contact
    #: velocities, D_K and D_C the contacts' 3 x 3 blocks. :func:`growth_rate` applies
    #: the factors (a third of K's and C's non-zeros); None: it applies K and C.
    factors: tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, sp.csr_matrix] | None = None


@dataclass(frozen=True)
class Mode:
    """One undamped mode of the network and its single-mode stability limit."""

    omega: float  # angular frequency [rad/s]
    damping_ratio: float  # ζ = φᵀCφ / (2 ω φᵀMφ)
    timestep_limit: float  # 2 (sqrt(1 + ζ²) − ζ) / ω [s]
    rotational_share: float  # share of the mode's kinetic energy in spin


@dataclass(frozen=True)
class Limit:
    """The stability limit of one state (the ``results.json`` keys ``timestep_limit*``)."""

    timestep_limit: float  # largest stable timestep of the linear map [s]
    timestep_limit_modal: float  # smallest single-mode limit of the stiffest modes [s]
    timestep_limit_rotational_share: float  # of the mode that sets the modal limit
    timestep_limit_damping_ratio: float

    def as_dict(self) -> dict[str, Any]:
        """The fields, for results.json."""
        return asdict(self)


def _skew(n: np.ndarray) -> np.ndarray:
    """[n]x for each row of ``n`` (k, 3) -> (k, 3, 3): [n]x w = n x w."""
    z = np.zeros(len(n))
    return np.stack([
        np.stack([z, -n[:, 2], n[:, 1]], axis=1),
        np.stack([n[:, 2], z, -n[:, 0]], axis=1),
        np.stack([-n[:, 1], n[:, 0], z], axis=1),
    ], axis=1)


def wall_contacts(pos: np.ndarray, radius: np.ndarray, gap: float,
                  die: tuple[float, int] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sphere index, outward normal, overlap) of every sphere–wall contact.

    Walls: the lower punch face z = 0, the upper punch face z = ``gap`` and, with
    ``die`` (radius, sides), the side plane of the die polygon each sphere crosses most
    (a regular polygon inscribed in the radius, a vertex at angle 0).
    """
    pos = np.asarray(pos, float).reshape(-1, 3)
    radius = np.asarray(radius, float)
    idx, normals, overlaps = [], [], []
    for normal, overlap in (((0.0, 0.0, -1.0), radius - pos[:, 2]),
                            ((0.0, 0.0, 1.0), pos[:, 2] + radius - gap)):
        hit = np.flatnonzero(overlap > 0.0)
        idx.append(hit)
        normals.append(np.tile(normal, (len(hit), 1)))
        overlaps.append(overlap[hit])
    if die is not None and len(radius):
        side_normal, beyond = die_side_planes(pos, *die)
        overlap = radius + beyond
        hit = np.flatnonzero(overlap > 0.0)
        idx.append(hit)
        normals.append(np.column_stack([side_normal[hit], np.zeros(len(hit))]))
        overlaps.append(overlap[hit])
    return np.concatenate(idx), np.concatenate(normals), np.concatenate(overlaps)


def network(state: pd.DataFrame, materials: dict[str, dict[str, float]], wall: str,
            interactions: dict[str, Any], law: str, gap: float,
            die: tuple[float, int] | None) -> Network:
    """The linearised network of ``state`` (id, radius, density, material, x, y, z).

    ``materials`` and ``wall`` as setup.json's spec (``materials``, ``wall_material``),
    ``interactions`` its restitution and cohesion energy density; cohesion acts
    between spheres only (as the study's ``wall_cohesion: false``).
    """
    pos = state[["x", "y", "z"]].to_numpy(float)
    r = state["radius"].to_numpy(float)
    n = len(r)
    mass = state["density"].to_numpy(float) * 4.0 / 3.0 * math.pi * r**3
    young = np.array([materials[m]["young"] for m in state["material"]], float)
    poisson = np.array([materials[m]["poisson"] for m in state["material"]], float)
    pairs, _ = contact_pairs(pos, r)
    i, j = pairs[:, 0], pairs[:, 1]
    d = pos[j] - pos[i]
    dist = np.linalg.norm(d, axis=1)
    normal = d / dist[:, None] if len(dist) else np.zeros((0, 3))
    delta = r[i] + r[j] - dist
    w_i, w_normal, w_delta = wall_contacts(pos, r, gap, die)
    wy, wp = float(materials[wall]["young"]), float(materials[wall]["poisson"])

    def effective(fn: Any, a: np.ndarray, b: np.ndarray | None) -> np.ndarray:
        # laws' formulas are elementwise: arrays in, arrays out
        if b is None:
            return np.asarray(fn(young[a], poisson[a], wy, wp), float)
        return np.asarray(fn(young[a], poisson[a], young[b], poisson[b]), float)

    rstar = np.concatenate([laws.equivalent_radius(r[i], r[j]), r[w_i]])
    mstar = np.concatenate([laws.equivalent_mass(mass[i], mass[j]), mass[w_i]])
    ystar = np.concatenate([effective(laws.effective_young, i, j),
                            effective(laws.effective_young, w_i, None)])
    gstar = np.concatenate([effective(laws.effective_shear, i, j),
                            effective(laws.effective_shear, w_i, None)])
    overlap = np.concatenate([delta, w_delta])
    sq = np.sqrt(rstar * overlap)
    s_n, s_t = 2.0 * ystar * sq, 8.0 * gstar * sq
    k_n = s_n.copy()
    if law != "none" and len(i):
        h = 1e-6 * delta
        k_coh = float(interactions["cohesion_energy_density"])
        slope = (np.asarray(laws.cohesion_area(law, delta + h, r[i], r[j]))
                 - np.asarray(laws.cohesion_area(law, delta - h, r[i], r[j]))) / (2.0 * h)
        k_n[: len(i)] -= k_coh * slope
    z = math.sqrt(5.0 / 6.0) * abs(laws.damping_beta(float(interactions["restitution"])))
    c_n, c_t = 2.0 * z * np.sqrt(s_n * mstar), 2.0 * z * np.sqrt(s_t * mstar)

    # B: generalised velocities -> relative contact velocity (second body minus first)
    first = np.concatenate([i, w_i])
    normals = np.concatenate([normal, w_normal])
    nc = len(first)
    rows, cols, vals = [], [], []

    def block(body: np.ndarray, offset: int, mats: np.ndarray, contacts: np.ndarray) -> None:
        a, b = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        rows.append((3 * contacts[:, None, None] + a).ravel())
        cols.append((6 * body[:, None, None] + offset + b).ravel())
        vals.append(mats.ravel())

    eye = np.broadcast_to(np.eye(3), (nc, 3, 3))
    lever_first = np.concatenate([r[i], r[w_i]]) - overlap / 2.0
    skew = _skew(normals)
    block(first, 0, -eye, np.arange(nc))
    block(first, 3, lever_first[:, None, None] * skew, np.arange(nc))
    pairs = np.arange(len(i))
    block(j, 0, eye[: len(i)], pairs)
    block(j, 3, (r[j] - delta / 2.0)[:, None, None] * skew[: len(i)], pairs)
    shape = (3 * nc, 6 * n)
    bmat = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=shape) if nc else sp.csr_matrix(shape)
    nn = normals[:, :, None] * normals[:, None, :]
    tangent = np.eye(3) - nn

    def contact_matrix(normal_part: np.ndarray, tangential: np.ndarray) -> sp.csr_matrix:
        blocks = normal_part[:, None, None] * nn + tangential[:, None, None] * tangent
        return sp.block_diag(list(blocks), format="csr") if nc else sp.csr_matrix((0, 0))

    d_k, d_c = contact_matrix(k_n, s_t), contact_matrix(c_n, c_t)
    stiffness = (bmat.T @ d_k @ bmat).tocsr()
    damping = (bmat.T @ d_c @ bmat).tocsr()
    inertia = 0.4 * mass * r * r
    diag = np.repeat(np.stack([mass, inertia], axis=1), 3, axis=1).ravel()
    coupling = bmat.copy()
    coupling.eliminate_zeros()  # the identity and skew blocks' zeros: half of B's entries
    factors = (coupling, coupling.T.tocsr(), d_k, d_c) if nc else None
    return Network(stiffness, damping, diag, n, len(i), len(w_i), factors)


def network_of(state: pd.DataFrame, setup: dict[str, Any], gap: float) -> Network:
    """:func:`network` of ``state`` with the job's materials, law and die (setup.json) and
    the upper punch at ``gap``."""
    spec, derived = setup["spec"], setup["derived"]
    die = (0.5 * float(spec["geometry"]["die_diameter"]), int(derived["n_segments"]))
    return network(state, spec["materials"], spec["wall_material"], spec["interactions"],
                   spec["law"], gap, die)


def growth_rate(net: Network, dt: float, *, steps: int = GROWTH_STEPS, seed: int = 0) -> float:
    """Mean growth of a perturbation's log-norm per step of the scheme at ``dt``.

    A random displacement, zero velocities; the norm is ‖q‖² + dt²‖v‖², renormalised
    every :data:`RENORMALISE` steps; the rate is the slope over the second half.
    """
    inv = 1.0 / net.mass
    q = np.random.default_rng(seed).standard_normal(len(inv))
    v = np.zeros_like(q)
    logs, total = [], 0.0
    if net.factors is not None:  # K q + C v = Bᵀ (D_K B q + D_C B v)
        b, bt, d_k, d_c = net.factors

        def force(q: np.ndarray, v: np.ndarray) -> np.ndarray:
            return -(bt @ (d_k @ (b @ q) + d_c @ (b @ v)))
    else:
        k, c = net.stiffness, net.damping

        def force(q: np.ndarray, v: np.ndarray) -> np.ndarray:
            return -(k @ q) - (c @ v)
    kick = dt * inv  # (dt inv) f: numpy's order of dt * inv * f
    for step in range(1, steps + 1):
        v += kick * force(q, v)
        q += dt * v
        if step % RENORMALISE == 0:
            norm = math.sqrt(float(q @ q) + dt * dt * float(v @ v))
            if not norm > 0.0:
                return -math.inf
            total += math.log(norm)
            q /= norm
            v /= norm
            logs.append(total)
    half = len(logs) // 2
    x = RENORMALISE * np.arange(half, len(logs))
    return float(np.polyfit(x, logs[half:], 1)[0])


def modes(net: Network, count: int = 8) -> list[Mode]:
    """The ``count`` stiffest undamped modes, most limiting first."""
    dof = len(net.mass)
    if dof == 0 or net.stiffness.nnz == 0:
        return []
    scale = sp.diags(1.0 / np.sqrt(net.mass))
    a = (scale @ net.stiffness @ scale).tocsc()
    c = scale @ net.damping @ scale
    count = min(count, dof - 1)
    if dof <= 200 or count < 1:
        w2, vecs = np.linalg.eigh(a.toarray())
        w2, vecs = w2[-max(count, 1):], vecs[:, -max(count, 1):]
    else:
        # a fixed start vector: ARPACK's own is random, and results.json must repeat
        start = np.random.default_rng(0).standard_normal(dof)
        w2, vecs = eigsh(a, k=count, which="LA", v0=start)
    out = []
    for lam, phi in zip(w2, vecs.T, strict=True):
        if not lam > 1e-12 * float(np.max(w2)):  # a rigid-body or rattler mode
            continue
        omega = math.sqrt(float(lam))
        zeta = float(phi @ (c @ phi)) / (2.0 * omega * float(phi @ phi))
        spin = float(np.sum(phi.reshape(-1, 6)[:, 3:] ** 2) / np.sum(phi**2))
        out.append(Mode(omega, zeta, 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega, spin))
    return sorted(out, key=lambda m: m.timestep_limit)


def timestep_limit(net: Network) -> Limit | None:
    """The largest stable timestep of ``net`` (None: no contact, nothing limits it).

    Bisection of :func:`growth_rate` on a bracket around the modal estimate, to
    :data:`PRECISION`.
    """
    found = modes(net)
    if not found:
        return None
    lo, hi = 0.7 * found[0].timestep_limit, 1.3 * found[0].timestep_limit
    while growth_rate(net, lo) > GROWING:
        lo, hi = 0.7 * lo, lo
    while growth_rate(net, hi) <= GROWING:
        lo, hi = hi, 1.3 * hi
    while hi - lo > PRECISION * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if growth_rate(net, mid) <= GROWING else (lo, mid)
    return Limit(lo, found[0].timestep_limit, found[0].rotational_share,
                 found[0].damping_ratio)
