"""Per-step cost of the LIGGGHTS mesh walls: numpy vs the numba kernels, side by side.

Usage (the project's virtualenv, or YADE's interpreter: no trimesh, no yade needed)::

    .venv/bin/python bench/wall_kernels.py [--spheres 556] [--tolerance 1e-5]
        [--steps 200] [--reps 5] [--gap 0.008]
    /usr/bin/python3 bench/wall_kernels.py

A die bed-like configuration: the 22 mm die of the study (the matrix tube and both
punch fans, built as ``comparison.inputs.geometry.die_meshes`` builds them, setup 17's
0.01 mm tolerance: 74 sides) and ``--spheres`` spheres of 1.05 mm radius between the
punches ``--gap`` apart, about two thirds of them pressed into a wall (overlaps up to
5 % of the radius, a few just off it), the rest inside. It is not a packing (spheres
may overlap each other; that does not matter to the walls); it has about as many wall
contacts as a compacted 556-sphere bed (~370). Every step the spheres move by their
velocities and the upper punch by 0.5 m/s × dt, as in a compaction step, so that
histories carry over and the candidate lists are rebuilt now and then.

Each rep runs ``--steps`` steps with each method from the same state, the methods
interleaved (the machine is shared and noisy), and the per-step time of
``MeshGroup.contacts`` + ``MeshGroup.forces`` (the callback's wall work) is the median
step of each rep, then the median over reps; "with rebuilds" spreads the median rebuild
step over the steps. The kernels are compiled (or loaded from
numba's cache) before timing; that time is printed separately. Steps with a candidate
rebuild (its pair search numpy or a kernel, its geometry numpy) are timed apart; the
mean is not reported, as on a shared machine it is dominated by the ~10 ms the
scheduler now and then takes from a step. Both methods' last-step forces are compared.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from comparison.yade import mesh as ym
from comparison.yade import wall_kernels as wk
from comparison.yade import walls as yw

DIE = 0.022
R = 1.05e-3
DT = 2e-6
PUNCH_SPEED = 0.5


def sides(radius: float, tolerance: float) -> int:
    """The fewest sides of an inscribed polygon within the chordal tolerance."""
    n = 3
    while radius * (1.0 - math.cos(math.pi / n)) > tolerance:
        n += 1
    return n


def die_triangles(tolerance: float, gap: float) -> dict[str, np.ndarray]:
    """The matrix (open tube, inward normals) and the punch fans, as ``die_meshes``."""
    n = sides(DIE / 2, tolerance)
    xy = np.array([(DIE / 2 * math.cos(2 * math.pi * k / n),
                    DIE / 2 * math.sin(2 * math.pi * k / n)) for k in range(n)])  # fmt: skip
    k = np.arange(n)
    k1 = (k + 1) % n
    lo = np.column_stack([xy, np.zeros(n)])
    hi = np.column_stack([xy, np.full(n, 0.030)])
    tube = np.stack([np.stack([lo[k], hi[k], lo[k1]], 1), np.stack([lo[k1], hi[k], hi[k1]], 1)],
                    1).reshape(-1, 3, 3)  # fmt: skip

    def fan(z: float, up: bool) -> np.ndarray:
        c = np.zeros((n, 3))
        c[:, 2] = z
        rim = np.column_stack([xy, np.full(n, z)])
        return np.stack([c, rim[k], rim[k1]] if up else [c, rim[k1], rim[k]], 1)

    return {"matrix": tube, "lower_punch": fan(0.0, True), "upper_punch": fan(gap, False)}


def bed(n: int, gap: float, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    radius = np.full(n, R)
    part = rng.choice(4, size=n, p=[0.32, 0.17, 0.17, 0.34])  # die, lower, upper, inside
    off = rng.uniform(-0.05, 0.01, n) * radius  # < 0: overlap
    phi = rng.uniform(0.0, 2 * math.pi, n)
    rho = np.sqrt(rng.uniform(0.0, 1.0, n)) * (DIE / 2 - 1.5 * R)
    z = rng.uniform(1.5 * R, gap - 1.5 * R, n)
    rho = np.where(part == 0, DIE / 2 - radius - off, rho)
    z = np.where(part == 1, radius + off, z)
    z = np.where(part == 2, gap - radius - off, z)
    x = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
    return {
        "x": x,
        "v": rng.normal(scale=0.02, size=(n, 3)),
        "w": rng.normal(scale=20.0, size=(n, 3)),
        "radius": radius,
        "mass": 3500.0 * 4.0 / 3.0 * math.pi * radius**3,
        "young": np.full(n, 2.5e8),
        "poisson": np.full(n, 0.25),
    }


def make_group(tri: dict[str, np.ndarray], method: str) -> yw.MeshGroup:
    mat = yw.WallMaterial(2.0e8, 0.25, 0.3, 0.2, cohesion_energy_density=1e6, law="linear",
                          cap="hertz")  # fmt: skip
    walls = [yw.MeshWall(name, ym.topology(t), mat, skin=0.25 * R, method=method)
             for name, t in tri.items()]  # fmt: skip
    return yw.MeshGroup(walls, method=method)


def run(group: yw.MeshGroup, b: dict[str, np.ndarray], steps: int
        ) -> tuple[list[float], list[float], int, np.ndarray]:  # fmt: skip
    """Seconds of contacts + forces of each of ``steps`` steps (after one untimed step, the
    first candidate lists) without and with a candidate rebuild, contacts per step, last
    forces."""
    x = np.ascontiguousarray(b["x"])
    upper = next(w for w in group.walls if w.name == "upper_punch")
    upper.velocity = np.array([0.0, 0.0, -PUNCH_SPEED])
    spent: list[float] = []
    rebuilt: list[float] = []
    total = 0
    f = np.zeros((0, 3))
    for step in range(steps + 1):
        upper.offset = np.array([0.0, 0.0, -PUNCH_SPEED * DT * step])
        before = sum(w.rebuilds for w in group.walls)
        t0 = time.perf_counter()
        c = group.contacts(x, b["radius"])
        f, _ = group.forces(c, b["v"], b["w"][c.sphere], b["radius"], b["mass"], b["young"],
                            b["poisson"], DT)  # fmt: skip
        took = time.perf_counter() - t0
        if step:
            (rebuilt if sum(w.rebuilds for w in group.walls) > before else spent).append(took)
            total += c.sphere.size
        x = x + b["v"] * DT
    return spent, rebuilt, total // steps, f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spheres", type=int, default=556)
    ap.add_argument("--tolerance", type=float, default=1e-5)
    ap.add_argument("--gap", type=float, default=0.008)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    tri = die_triangles(args.tolerance, args.gap)
    b = bed(args.spheres, args.gap, args.seed)
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, numba "
          f"{__import__('numba').__version__ if wk.NUMBA else 'missing'}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")  # fmt: skip
    print(f"{args.spheres} spheres, {len(tri['matrix']) // 2}-sided die, gap {args.gap} m, "
          f"{args.steps} steps x {args.reps} reps")  # fmt: skip
    t0 = time.perf_counter()
    run(make_group(tri, "kernels"), b, 2)
    print(f"kernels compiled or loaded from the cache: {time.perf_counter() - t0:.2f} s")
    methods = ("numpy", "kernels")
    median: dict[str, list[float]] = {m: [] for m in methods}
    rebuild: dict[str, list[float]] = {m: [] for m in methods}
    contacts: dict[str, int] = {}
    forces: dict[str, np.ndarray] = {}
    for rep in range(args.reps):
        for m in methods if rep % 2 == 0 else methods[::-1]:
            spent, rebuilt, contacts[m], forces[m] = run(make_group(tri, m), b, args.steps)
            median[m].append(statistics.median(spent))
            rebuild[m] += rebuilt
    diff = np.abs(forces["numpy"] - forces["kernels"]).max() / np.abs(forces["numpy"]).max()
    print(f"wall contacts per step: {contacts['numpy']} (numpy) {contacts['kernels']} (kernels); "
          f"steps with a candidate rebuild: {len(rebuild['numpy']) // args.reps} per rep; "
          f"last step's forces differ by {diff:.1e} relative")  # fmt: skip
    print("us per step of MeshGroup.contacts + forces: the median step of each rep (median "
          "and range over the reps), and the median step with a candidate rebuild")
    print(f"{'method':<8} {'step':>8} {'(reps range)':>16} {'rebuild step':>13} "
          f"{'with rebuilds':>14}")  # fmt: skip
    spread = {}
    for m in methods:
        md = 1e6 * statistics.median(median[m])
        lo, hi = 1e6 * min(median[m]), 1e6 * max(median[m])
        rb = 1e6 * statistics.median(rebuild[m]) if rebuild[m] else 0.0
        share = len(rebuild[m]) / (args.reps * args.steps)  # of the steps
        spread[m] = (1.0 - share) * md + share * rb
        print(f"{m:<8} {md:8.1f} ({lo:6.1f}-{hi:6.1f}) {rb:13.1f} {spread[m]:14.1f}")
    sm = statistics.median(median["numpy"]) / statistics.median(median["kernels"])
    print(f"speed-up: {sm:.1f}x a step, {spread['numpy'] / spread['kernels']:.1f}x with the "
          "rebuilds spread over the steps")


if __name__ == "__main__":
    main()
