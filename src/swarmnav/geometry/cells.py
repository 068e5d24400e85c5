"""Cell lists: an O(N) spatial index for fixed-radius neighbour search.

Robots are binned into square cells of side ``>= cutoff`` with a counting sort, so every pair
closer than ``cutoff`` lies in the same or an adjacent cell. The sort is stable (robots in a cell
keep their index order), which keeps every sum over neighbours in a fixed order: the simulator is
bit-for-bit deterministic whatever the number of threads.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray


class CellList(NamedTuple):
    """Robots binned by cell: robots of cell ``c`` are ``order[start[c]:start[c + 1]]``."""

    order: NDArray[np.int64]
    start: NDArray[np.int64]
    cell: NDArray[np.int64]
    nx: int
    ny: int
    xmin: float
    ymin: float
    size: float


@numba.njit(cache=True)
def _build(positions, cutoff, max_cells_per_robot):  # pragma: no cover - compiled
    n = positions.shape[0]
    xmin = np.inf
    ymin = np.inf
    xmax = -np.inf
    ymax = -np.inf
    for i in range(n):
        x = positions[i, 0]
        y = positions[i, 1]
        xmin = min(xmin, x)
        xmax = max(xmax, x)
        ymin = min(ymin, y)
        ymax = max(ymax, y)
    if n == 0:
        xmin = ymin = 0.0
        xmax = ymax = 0.0
    size = cutoff
    # A sparse swarm spread over a huge area would need more cells than robots: grow the cells
    # (still correct, neighbours are only farther apart) so memory stays O(N).
    limit = max_cells_per_robot * n + 16
    while True:
        nx = int((xmax - xmin) / size) + 1
        ny = int((ymax - ymin) / size) + 1
        if nx * ny <= limit:
            break
        size *= 1.5
    ncell = nx * ny
    cell = np.empty(n, dtype=np.int64)
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((positions[i, 0] - xmin) / size), nx - 1)
        cy = min(int((positions[i, 1] - ymin) / size), ny - 1)
        c = cy * nx + cx
        cell[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, start, cell, nx, ny, xmin, ymin, size


def build_cell_list(
    positions: NDArray[np.float64], cutoff: float, max_cells_per_robot: int = 4
) -> CellList:
    """Bin ``positions (N, 2)`` into cells of side at least ``cutoff``."""
    if cutoff <= 0:
        raise ValueError("cutoff must be positive")
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    return CellList(*_build(pos, float(cutoff), int(max_cells_per_robot)))


@numba.njit(cache=True)
def _count_pairs(positions, cutoff, order, start, cell, nx, ny):  # pragma: no cover - compiled
    n = positions.shape[0]
    total = 0
    c2 = cutoff * cutoff
    for i in range(n):
        ci = cell[i]
        cx = ci % nx
        cy = ci // nx
        for oy in range(max(cy - 1, 0), min(cy + 2, ny)):
            for ox in range(max(cx - 1, 0), min(cx + 2, nx)):
                c = oy * nx + ox
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j <= i:
                        continue
                    dx = positions[i, 0] - positions[j, 0]
                    dy = positions[i, 1] - positions[j, 1]
                    if dx * dx + dy * dy < c2:
                        total += 1
    return total


@numba.njit(cache=True)
def _fill_pairs(positions, cutoff, order, start, cell, nx, ny, out):  # pragma: no cover
    n = positions.shape[0]
    m = 0
    c2 = cutoff * cutoff
    for i in range(n):
        ci = cell[i]
        cx = ci % nx
        cy = ci // nx
        for oy in range(max(cy - 1, 0), min(cy + 2, ny)):
            for ox in range(max(cx - 1, 0), min(cx + 2, nx)):
                c = oy * nx + ox
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j <= i:
                        continue
                    dx = positions[i, 0] - positions[j, 0]
                    dy = positions[i, 1] - positions[j, 1]
                    if dx * dx + dy * dy < c2:
                        out[m, 0] = i
                        out[m, 1] = j
                        m += 1


def neighbour_pairs(positions: NDArray[np.float64], cutoff: float) -> NDArray[np.int64]:
    """All pairs ``(i, j)``, ``i < j``, closer than ``cutoff``, sorted; shape ``(P, 2)``."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    cl = build_cell_list(pos, cutoff)
    args = (pos, float(cutoff), cl.order, cl.start, cl.cell, cl.nx, cl.ny)
    out = np.empty((_count_pairs(*args), 2), dtype=np.int64)
    _fill_pairs(*args, out)
    if len(out):
        out = out[np.lexsort((out[:, 1], out[:, 0]))]
    return out
