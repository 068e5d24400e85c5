"""The engine's own compiled helpers (numba): gathers and scatters between the engine's
cell-ordered arrays and the robot order, a rebuild's permutation, reductions.

Each parallel helper has a serial twin (``*_serial``, see ``swarmnav._jit``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from swarmnav._jit import parallel_kernel, serial_kernel
from swarmnav.geometry.cells import CHUNK


def gather(src, idx, out):  # pragma: no cover - compiled
    # out[k] = src[idx[k]], rows of 1-D or (N, 2) arrays.
    if src.ndim == 1:
        for k in numba.prange(idx.shape[0]):
            out[k] = src[idx[k]]
    else:
        for k in numba.prange(idx.shape[0]):
            j = idx[k]
            out[k, 0] = src[j, 0]
            out[k, 1] = src[j, 1]


def permute_robots(
    order, pos, vel, grp, rad, ids, pos_built, vel_tmp, int_tmp, rad_tmp
):  # pragma: no cover - compiled
    # Every robot array a[k] = a[order[k]], in one call (a rebuild's permutation), through
    # scratch of each type; pos_built ends up holding the new positions, rad_tmp inf (it is
    # the step's best2, which must be at rest then).
    n = order.shape[0]
    for k in numba.prange(n):
        j = order[k]
        pos_built[k, 0] = pos[j, 0]
        pos_built[k, 1] = pos[j, 1]
        vel_tmp[k, 0] = vel[j, 0]
        vel_tmp[k, 1] = vel[j, 1]
        int_tmp[k] = grp[j]
        rad_tmp[k] = rad[j]
    for k in numba.prange(n):
        pos[k, 0] = pos_built[k, 0]
        pos[k, 1] = pos_built[k, 1]
        vel[k, 0] = vel_tmp[k, 0]
        vel[k, 1] = vel_tmp[k, 1]
        grp[k] = int_tmp[k]
        rad[k] = rad_tmp[k]
        int_tmp[k] = ids[order[k]]  # ids is not written before the last loop
    for k in numba.prange(n):
        ids[k] = int_tmp[k]
        rad_tmp[k] = np.inf


def gather_changes(src, idx, out):  # pragma: no cover - compiled
    # out[k] = src[idx[k]] for (N, 2) arrays; returns how many rows changed.
    changed = 0
    for k in numba.prange(idx.shape[0]):
        j = idx[k]
        x = src[j, 0]
        y = src[j, 1]
        changed += 1 if (x != out[k, 0]) | (y != out[k, 1]) else 0
        out[k, 0] = x
        out[k, 1] = y
    return changed


def scatter(src, idx, out):  # pragma: no cover - compiled
    # out[idx[k]] = src[k]
    if src.ndim == 1:
        for k in numba.prange(idx.shape[0]):
            out[idx[k]] = src[k]
    else:
        for k in numba.prange(idx.shape[0]):
            j = idx[k]
            out[j, 0] = src[k, 0]
            out[j, 1] = src[k, 1]


@numba.njit(cache=True, error_model="numpy")
def reduce_chunks(chunks, row_gap):  # pragma: no cover - compiled
    # The per-chunk results of robot.control_step and the rows' gaps, reduced (exact: min,
    # max, integer sum).
    return (chunks[:, 0].min(), row_gap.min(), chunks[:, 1].max(), int(chunks[:, 2].sum()),
            chunks[:, 3].max())  # fmt: skip


def max_distance(a, b):  # pragma: no cover - compiled
    # max_k |a[k] - b[k]| over (N, 2) arrays.
    n = a.shape[0]
    nc = (n + CHUNK - 1) // CHUNK
    out = np.zeros(max(nc, 1))
    for c in numba.prange(nc):
        m = 0.0
        for k in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
            dx = a[k, 0] - b[k, 0]
            dy = a[k, 1] - b[k, 1]
            m = max(m, dx * dx + dy * dy)
        out[c] = m
    return math.sqrt(out.max())


gather_serial = serial_kernel(gather)
gather = parallel_kernel(gather)
permute_robots_serial = serial_kernel(permute_robots)
permute_robots = parallel_kernel(permute_robots)
gather_changes_serial = serial_kernel(gather_changes)
gather_changes = parallel_kernel(gather_changes)
scatter_serial = serial_kernel(scatter)
scatter = parallel_kernel(scatter)
max_distance_serial = serial_kernel(max_distance)
max_distance = parallel_kernel(max_distance)
