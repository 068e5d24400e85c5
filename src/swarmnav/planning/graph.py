"""Graph search over a CSR adjacency: A* with a binary heap."""

from __future__ import annotations

import heapq
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def csr_from_edges(
    n: int, edges: ArrayLike, weights: ArrayLike
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Undirected edge list ``(E, 2)`` to a symmetric CSR ``(indptr, indices, weights)``."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    src = np.concatenate((e[:, 0], e[:, 1]))
    dst = np.concatenate((e[:, 1], e[:, 0]))
    ww = np.concatenate((w, w))
    order = np.argsort(src, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
    return indptr, dst[order], ww[order]


def astar(
    indptr: ArrayLike,
    indices: ArrayLike,
    weights: ArrayLike,
    heuristic: ArrayLike,
    source: int,
    target: int,
) -> tuple[list[int], float]:
    """Shortest path from ``source`` to ``target``; ``([], inf)`` when unreachable.

    ``heuristic[v]`` must not overestimate the distance from v to the target and must be
    consistent (``h(u) <= w(u, v) + h(v)``), as a metric distance to the target is when edge
    weights are that metric's lengths; then each vertex is expanded at most once.
    """
    # Python lists: indexing numpy arrays element by element is several times slower.
    ptr = np.asarray(indptr).tolist()
    nbr = np.asarray(indices).tolist()
    wts = np.asarray(weights, dtype=float).tolist()
    h = np.asarray(heuristic, dtype=float).tolist()
    n = len(ptr) - 1
    g = [math.inf] * n
    parent = [-1] * n
    closed = [False] * n
    g[source] = 0.0
    heap: list[tuple[float, float, int]] = [(h[source], 0.0, source)]
    while heap:
        _, gu, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == target:
            path = [u]
            while path[-1] != source:
                path.append(parent[path[-1]])
            path.reverse()
            return path, gu
        closed[u] = True
        for e in range(ptr[u], ptr[u + 1]):
            v = nbr[e]
            if closed[v]:
                continue
            nd = gu + wts[e]
            if nd < g[v]:
                g[v] = nd
                parent[v] = u
                heapq.heappush(heap, (nd + h[v], nd, v))
    return [], math.inf
