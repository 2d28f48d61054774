"""The contact network of a set of spheres: which are connected, and the fragments.

numpy and scipy only (no pandas): it also runs inside yade
(:meth:`comparison.yade.script.CohesionEngine.fragments`).
"""

from __future__ import annotations

import numpy as np


def components(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """The connected component of each of ``n`` nodes over the edges (i, j): labels 0..c-1."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if n == 0:
        return np.zeros(0, dtype=np.int64)
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    graph = coo_matrix((np.ones(i.size), (i, j)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    return np.asarray(label, dtype=np.int64)


def fragment_sizes(n: int, i: np.ndarray, j: np.ndarray) -> list[int]:
    """The sizes of the components of :func:`components`, largest first (a lone node: 1)."""
    label = components(n, i, j)
    return sorted((int(c) for c in np.bincount(label)), reverse=True) if n else []
