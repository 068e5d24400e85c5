"""Robot-level control law (eq. 4) and the local repulsion between robots.

    u_i = -k1 grad U(q_i, a_group(i)) - k2 v_i + sum_{k: ||q_i - q_k|| < delta} F_r(q_i, q_k)

``F_r`` (not specified by the paper, which cites Choset et al. 2005) is the gradient of the
classical repulsive potential ``1/2 k_rep (1/g - 1/g0)^2`` on the gap ``g = d - r_i - r_k``
between the two discs, with ``g0 = delta - r_i - r_k`` the gap at which it vanishes:

    F_r = k_rep (1/g - 1/g0) / g^2 * (q_i - q_k) / d        for g < g0, else 0

It grows without bound as the discs close (the gap is floored at ``GAP_FLOOR * r_i`` so the
force stays finite) and vanishes with its derivative's first factor at ``delta``.

Two implementations with the same arithmetic: ``robot_control_reference`` (NumPy and a
``scipy.spatial.cKDTree``, easy to read) and ``robot_control`` (numba over cell lists, parallel
over robots, the one the simulator uses). Group parameters are given per group and gathered per
robot, so each robot is only ever evaluated against its own group's ellipse.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from swarmnav.geometry.cells import build_cell_list
from swarmnav.geometry.ellipse import CENTRE_CUTOFF, contains, potential_grad

FloatArray = NDArray[np.float64]

#: The gap used by F_r never goes below this fraction of the robot's radius.
GAP_FLOOR = 1e-3


def repulsion_magnitude(gap: FloatArray, gap0: FloatArray, k_rep: FloatArray, radius: FloatArray):
    """|F_r| for gaps ``gap`` (may be negative: overlapping discs) and vanishing gap ``gap0``."""
    g = np.maximum(gap, GAP_FLOOR * radius)
    return np.where(gap < gap0, k_rep * (1.0 / g - 1.0 / gap0) / (g * g), 0.0)


def robot_control_reference(
    positions: FloatArray,
    velocities: FloatArray,
    group: NDArray[np.int64],
    radius: FloatArray,
    ellipses: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
    gamma: FloatArray,
    delta: FloatArray,
    k_rep: FloatArray,
) -> tuple[FloatArray, float, float]:
    """Eq. 4 for every robot, the straightforward way.

    Returns ``(u (N, 2), min pair distance, min gap between robots of different groups)``.

    ``ellipses`` is ``(G, 5)``; ``k1 .. k_rep`` are per group, ``radius`` per robot. A group with
    ``k1 = 0`` contributes no aggregation term. The minimum distance is over pairs closer than
    each robot's ``delta`` (``inf`` if there is none), and so is the gap.
    """
    e = ellipses[group]
    grad = potential_grad(positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4], gamma[group])
    u = -k1[group][:, None] * grad - k2[group][:, None] * velocities
    n = len(positions)
    pairs = cKDTree(positions).query_pairs(float(delta.max()), output_type="ndarray")
    min_d = math.inf
    min_gap_other = math.inf
    if len(pairs):
        # Each robot applies its own gains: robot i feels k when d < delta_i.
        i = np.concatenate((pairs[:, 0], pairs[:, 1]))
        j = np.concatenate((pairs[:, 1], pairs[:, 0]))
        diff = positions[i] - positions[j]
        d = np.hypot(diff[:, 0], diff[:, 1])
        gi = group[i]
        near = d < delta[gi]
        min_d = float(d[near].min()) if near.any() else math.inf
        gap = d - radius[i] - radius[j]
        other = near & (group[i] != group[j])
        min_gap_other = float(gap[other].min()) if other.any() else math.inf
        gap0 = delta[gi] - radius[i] - radius[j]
        mag = np.where(near, repulsion_magnitude(gap, gap0, k_rep[gi], radius[i]), 0.0)
        f = diff * (mag / np.where(d > 0, d, 1.0))[:, None]
        u[:, 0] += np.bincount(i, weights=f[:, 0], minlength=n)
        u[:, 1] += np.bincount(i, weights=f[:, 1], minlength=n)
    return u, min_d, min_gap_other


@numba.njit(cache=True, fastmath=False)
def _grad_u(px, py, ex, ey, c, sn, s, t, gamma):  # pragma: no cover - compiled
    """grad U at one point; the same formula as geometry.ellipse.potential_grad."""
    dx = px - ex
    dy = py - ey
    lx = c * dx + sn * dy
    ly = -sn * dx + c * dy
    rho = math.hypot(lx, ly)
    if rho == 0.0:
        return 0.0, 0.0
    ux = lx / rho
    uy = ly / rho
    dh = math.hypot(ux * t, uy * s)
    st = s * t
    ph = rho - st / dh
    u = math.exp(-gamma * ph * ph)
    ax = ux / dh - ux * t * t / dh**3
    ay = uy / dh - uy * s * s / dh**3
    cutoff = CENTRE_CUTOFF * min(s, t)
    f = min(rho / cutoff, 1.0)
    inv = 1.0 / max(rho, cutoff)
    scale = -2.0 * gamma * ph * u
    gx = scale * f * (ux - st * ax * inv)
    gy = scale * f * (uy - st * ay * inv)
    return c * gx - sn * gy, sn * gx + c * gy


@numba.njit(cache=True, parallel=True)
def _control_cells(
    positions, velocities, group, radius, table, order, start, cell, nx, ny, u, min_d, gap_other
):  # pragma: no cover - compiled
    # table columns: x, y, cos, sin, s, t, gamma, k1, k2, delta, k_rep
    n = positions.shape[0]
    for i in numba.prange(n):
        g = group[i]
        px = positions[i, 0]
        py = positions[i, 1]
        k1 = table[g, 7]
        ux = 0.0
        uy = 0.0
        if k1 != 0.0:
            gx, gy = _grad_u(
                px,
                py,
                table[g, 0],
                table[g, 1],
                table[g, 2],
                table[g, 3],
                table[g, 4],
                table[g, 5],
                table[g, 6],
            )
            ux = -k1 * gx
            uy = -k1 * gy
        k2 = table[g, 8]
        ux -= k2 * velocities[i, 0]
        uy -= k2 * velocities[i, 1]
        delta = table[g, 9]
        k_rep = table[g, 10]
        ri = radius[i]
        fx = 0.0
        fy = 0.0
        best = np.inf
        best_other = np.inf
        ci = cell[i]
        cx = ci % nx
        cy = ci // nx
        for oy in range(max(cy - 1, 0), min(cy + 2, ny)):
            for ox in range(max(cx - 1, 0), min(cx + 2, nx)):
                c = oy * nx + ox
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j == i:
                        continue
                    dx = px - positions[j, 0]
                    dy = py - positions[j, 1]
                    d2 = dx * dx + dy * dy
                    if d2 >= delta * delta:
                        continue
                    d = math.sqrt(d2)
                    best = min(best, d)
                    rj = radius[j]
                    gap = d - ri - rj
                    if group[j] != g:
                        best_other = min(best_other, gap)
                    gap0 = delta - ri - rj
                    if gap >= gap0:
                        continue
                    gg = max(gap, GAP_FLOOR * ri)
                    mag = k_rep * (1.0 / gg - 1.0 / gap0) / (gg * gg)
                    if d > 0.0:
                        fx += dx * (mag / d)
                        fy += dy * (mag / d)
        u[i, 0] = ux + fx
        u[i, 1] = uy + fy
        min_d[i] = best
        gap_other[i] = best_other


def group_table(
    ellipses: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
    gamma: FloatArray,
    delta: FloatArray,
    k_rep: FloatArray,
) -> FloatArray:
    """Pack per-group parameters into the ``(G, 11)`` table the compiled kernel reads."""
    e = np.asarray(ellipses, dtype=float)
    return np.ascontiguousarray(
        np.column_stack(
            (
                e[:, 0],
                e[:, 1],
                np.cos(e[:, 2]),
                np.sin(e[:, 2]),
                e[:, 3],
                e[:, 4],
                gamma,
                k1,
                k2,
                delta,
                k_rep,
            )
        )
    )


def robot_control(
    positions: FloatArray,
    velocities: FloatArray,
    group: NDArray[np.int64],
    radius: FloatArray,
    ellipses: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
    gamma: FloatArray,
    delta: FloatArray,
    k_rep: FloatArray,
    out: FloatArray | None = None,
) -> tuple[FloatArray, float, float]:
    """Eq. 4 for every robot over cell lists (numba, parallel). Same contract as the reference."""
    table = group_table(ellipses, k1, k2, gamma, delta, k_rep)
    cl = build_cell_list(positions, float(np.max(delta)))
    u = np.empty_like(positions) if out is None else out
    min_d = np.empty(len(positions))
    gap_other = np.empty(len(positions))
    _control_cells(
        positions, velocities, group, radius, table, cl.order, cl.start, cl.cell, cl.nx, cl.ny,
        u, min_d, gap_other,
    )  # fmt: skip
    if len(min_d) == 0:
        return u, math.inf, math.inf
    return u, float(min_d.min()), float(gap_other.min())


def goal_seeking(
    positions: FloatArray,
    group: NDArray[np.int64],
    goals: FloatArray,
    speed: FloatArray,
    k2: FloatArray,
) -> FloatArray:
    """The uncoordinated baseline's attraction: each robot on its own towards its goal region.

    A robot outside its group's goal ellipse ``goals[g]`` is given ``k2 * v_des``, ``v_des`` of
    magnitude ``speed[g]`` towards the goal's centre; with eq. 4's damping ``-k2 v`` this tracks
    ``v_des``. Inside the goal region the attraction is off (METHOD.md §10: left on, it locks
    robots of other groups inside the goal cluster).
    """
    e = goals[group]
    inside = contains(positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])
    to_goal = e[:, :2] - positions
    dist = np.hypot(to_goal[:, 0], to_goal[:, 1])
    gain = np.where(inside | (dist == 0), 0.0, k2[group] * speed[group] / np.maximum(dist, 1e-12))
    return to_goal * gain[:, None]
