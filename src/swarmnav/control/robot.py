"""Robot-level control law (eq. 4) and the local repulsion between robots.

    u_i = -k1 grad U(q_i, a_group(i)) - k2 v_i + sum_{k: ||q_i - q_k|| < delta} F_r(q_i, q_k)

``F_r`` (not specified by the paper, which cites Choset et al. 2005) is the gradient of the
classical repulsive potential ``1/2 k_rep (1/g - 1/g0)^2`` on the gap ``g = d - r_i - r_k``
between the two discs, with ``g0 = delta - r_i - r_k`` the gap at which it vanishes:

    F_r = k_rep (1/g - 1/g0) / g^2 * (q_i - q_k) / d        for g < g0, else 0

It grows without bound as the discs close (the gap is floored at ``GAP_FLOOR * r_i`` so the
force stays finite) and vanishes with its derivative's first factor at ``delta``.

Implementations: ``robot_control_reference`` (NumPy and a ``scipy.spatial.cKDTree``, easy to
read), ``robot_control`` (numba over cell lists, parallel over robots) and ``control_step``
(the same law fused with the integration and the reorder by cell: the simulator's hot loop).
The compiled ones agree with the reference to rounding (``sqrt`` for ``hypot``, reciprocals
for divisions, exact shortcuts where a term is exactly zero). Group parameters are given per
group and gathered per robot, so each robot is only ever evaluated against its own group's
ellipse.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from swarmnav.geometry.cells import CHUNK, build_cell_list, cell_index, n_chunks, neighbourhood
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


#: Beyond this squared distance ``phi`` from the boundary, ``gamma phi^2 >= 750``: U's exp
#: underflows to exactly 0 (below -745.2) and so does the gradient.
ZERO_ARG = 750.0


@numba.njit(cache=True, inline="always")
def _grad_u(px, py, ex, ey, c, sn, s, t, gamma, r_in2, r_out2):  # pragma: no cover - compiled
    """grad U at one point: geometry.ellipse.potential_grad's formula, arranged for speed.

    ``sqrt(x*x + y*y)`` instead of ``hypot`` (4x cheaper; no overflow at robot scales) and
    multiplications by two reciprocals instead of nine divisions: the same values to a few
    ulps, which the tests against the NumPy reference bound.

    Since ``min(s, t) <= s t / D <= max(s, t)``, ``|phi| >= sqrt(ZERO_ARG / gamma)`` wherever
    ``rho`` is below ``r_in = min(s, t) - sqrt(ZERO_ARG / gamma)`` or above ``r_out``: there U
    underflows to 0 and the gradient is exactly 0 (to the sign of zero), so it is returned
    at once. Most robots of a large group sit that deep inside.
    """
    dx = px - ex
    dy = py - ey
    lx = c * dx + sn * dy
    ly = -sn * dx + c * dy
    r2 = lx * lx + ly * ly
    if r2 < r_in2 or r2 > r_out2:
        return 0.0, 0.0
    rho = math.sqrt(r2)
    if rho == 0.0:
        return 0.0, 0.0
    inv_rho = 1.0 / rho
    ux = lx * inv_rho
    uy = ly * inv_rho
    wx = ux * t
    wy = uy * s
    dh = math.sqrt(wx * wx + wy * wy)
    inv_dh = 1.0 / dh
    st = s * t
    ph = rho - st * inv_dh
    # exp underflows to exactly 0 below -745.2, where libm takes a slow path (errno): skip it.
    arg = -gamma * ph * ph
    u = math.exp(arg) if arg > -746.0 else 0.0
    inv_dh3 = inv_dh * inv_dh * inv_dh
    ax = ux * inv_dh - ux * t * t * inv_dh3
    ay = uy * inv_dh - uy * s * s * inv_dh3
    cutoff = CENTRE_CUTOFF * min(s, t)
    scale = -2.0 * gamma * ph * u
    if rho < cutoff:
        # The linear scale-down near the centre, with 1/rho frozen at the cutoff.
        scale *= rho / cutoff
        inv = 1.0 / cutoff
    else:
        inv = inv_rho
    gx = scale * (ux - st * ax * inv)
    gy = scale * (uy - st * ay * inv)
    return c * gx - sn * gy, sn * gx + c * gy


#: Capacity of the per-thread buffer of a robot's neighbours within delta (flushed when full,
#: so any number of neighbours is handled, in the same order).
NEIGHBOUR_BUFFER = 64


@numba.njit(cache=True, inline="always")
def _pair_forces(m, buf, px, py, g, ri, delta, k_rep, positions, group, radius, acc):
    # F_r of the buffered neighbours, in buffer order, added to acc = (fx, fy, nearest d^2,
    # smallest gap to another group); returns the new acc.
    fx, fy, best2, best_other = acc
    floor = GAP_FLOOR * ri
    for q in range(m):
        j = buf[q]
        dx = px - positions[j, 0]
        dy = py - positions[j, 1]
        d2 = dx * dx + dy * dy
        best2 = min(best2, d2)
        d = math.sqrt(d2)
        rj = radius[j]
        gap = d - ri - rj
        if group[j] != g:
            best_other = min(best_other, gap)
        # d < delta, hence gap <= gap0 = delta - ri - rj: F_r is on (0 at equality).
        gap0 = delta - ri - rj
        gg = max(gap, floor)
        if d > 0.0:
            # |F_r| / d = k_rep (1/gg - 1/gap0) / gg^2 / d, with one division instead of four.
            w = k_rep * (gap0 - gg) / (gg * gg * gg * gap0 * d)
            fx += dx * w
            fy += dy * w
    return fx, fy, best2, best_other


@numba.njit(cache=True, inline="always")
def _own_terms(i, positions, velocities, group, table):  # pragma: no cover - compiled
    # Eq. 4's terms of robot i alone: -k1 grad U (its own group's ellipse) - k2 v.
    # table columns: x, y, cos, sin, s, t, gamma, k1, k2, delta, k_rep
    g = group[i]
    k1 = table[g, 7]
    ux = 0.0
    uy = 0.0
    if k1 != 0.0:
        gx, gy = _grad_u(
            positions[i, 0], positions[i, 1], table[g, 0], table[g, 1], table[g, 2],
            table[g, 3], table[g, 4], table[g, 5], table[g, 6], table[g, 11], table[g, 12],
        )  # fmt: skip
        ux = -k1 * gx
        uy = -k1 * gy
    k2 = table[g, 8]
    ux -= k2 * velocities[i, 0]
    uy -= k2 * velocities[i, 1]
    return ux, uy


@numba.njit(cache=True, inline="always")
def _neighbour_terms(
    i, ci, positions, group, radius, table, order, start, nx, ny, buf
):  # pragma: no cover - compiled
    # Sum of F_r on robot i, in cell ci: (fx, fy, squared distance to the nearest neighbour
    # within delta, smallest gap to another group within delta). Neighbours are visited row of
    # cells by row, in cell-list order: a fixed summation order. The candidates within delta
    # are first gathered without a branch (which of a robot's ~9 candidates are that close is
    # unpredictable), then their forces summed in that order.
    g = group[i]
    px = positions[i, 0]
    py = positions[i, 1]
    delta = table[g, 9]
    delta2 = delta * delta
    k_rep = table[g, 10]
    ri = radius[i]
    acc = (0.0, 0.0, np.inf, np.inf)
    cap = buf.shape[0]
    m = 0
    y0, y1, x0, x1 = neighbourhood(ci, nx, ny)
    for oy in range(y0, y1):
        for k in range(start[oy * nx + x0], start[oy * nx + x1]):
            j = order[k]
            dx = px - positions[j, 0]
            dy = py - positions[j, 1]
            d2 = dx * dx + dy * dy
            buf[m] = j
            m += 1 if (d2 < delta2) & (j != i) else 0
            if m == cap:
                acc = _pair_forces(m, buf, px, py, g, ri, delta, k_rep, positions, group,
                                   radius, acc)  # fmt: skip
                m = 0
    acc = _pair_forces(m, buf, px, py, g, ri, delta, k_rep, positions, group, radius, acc)
    return acc[0], acc[1], acc[2], acc[3]


@numba.njit(cache=True, parallel=True)
def _control_cells(
    positions, velocities, group, radius, table, order, start, cell, nx, ny, u, cmin_d,
    cgap_other, chunk,
):  # fmt: skip  # pragma: no cover - compiled
    # Chunked so that the minima are reduced per chunk: no (N,) scratch for them.
    n = positions.shape[0]
    for c in numba.prange(cmin_d.shape[0]):
        best = np.inf
        best_other = np.inf
        buf = np.empty(NEIGHBOUR_BUFFER, dtype=np.int64)
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            ox, oy = _own_terms(i, positions, velocities, group, table)
            fx, fy, b2, bo = _neighbour_terms(
                i, cell[i], positions, group, radius, table, order, start, nx, ny, buf
            )
            u[i, 0] = ox + fx
            u[i, 1] = oy + fy
            best = min(best, b2)
            best_other = min(best_other, bo)
        cmin_d[c] = math.sqrt(best)  # sqrt is monotone and correctly rounded: min commutes
        cgap_other[c] = best_other


@numba.njit(cache=True, inline="always")
def limited_velocity(vx, vy, ux, uy, dt, max_speed, max_accel):  # pragma: no cover - compiled
    """Semi-implicit Euler's new velocity: ``|u|`` limited to ``max_accel``, then ``v + u dt``
    limited to ``max_speed`` (a limit <= 0 means none). The squared tests, a little below the
    limits, only spare the slow exact test (hypot) far from them."""
    if max_accel > 0.0 and ux * ux + uy * uy > max_accel * max_accel * (1.0 - 1e-12):
        a = math.hypot(ux, uy)
        if a > max_accel:
            ux *= max_accel / a
            uy *= max_accel / a
    vx = vx + ux * dt
    vy = vy + uy * dt
    if max_speed > 0.0 and vx * vx + vy * vy > max_speed * max_speed * (1.0 - 1e-12):
        v = math.hypot(vx, vy)
        if v > max_speed:
            vx *= max_speed / v
            vy *= max_speed / v
    return vx, vy


@numba.njit(cache=True, parallel=True)
def control_step(
    pos, vel, grp, rad, ids, order, start, nx, ny, table, extra, has_extra, dt, max_speed,
    max_accel, r_max, d_bound, gx, gy, gsize, gnx, gny, pos_o, vel_o, grp_o, rad_o, ids_o,
    cell_o, flag, cmin_d, cgap_other, cmax_disp, cflag, cbox, chunk,
):  # fmt: skip  # pragma: no cover - compiled
    """The simulator's one parallel pass: eq. 4, the integration, and the reorder by cell.

    Output slot ``k`` holds the ``k``-th robot of the cell list (``order[k]``), so every step
    leaves the arrays sorted by cell (neighbours close in memory) at no extra pass; ``ids``
    follows the robots. The arithmetic is that of ``robot_control`` then ``limited_velocity``
    (``extra`` ``(N, 2)``, indexed by robot id, is added to the control when ``has_extra``).
    Also, per output slot: its cell on the next step's grid (``gx, gy, gsize, gnx, gny``) in
    ``cell_o``; ``flag`` = 1 where the robot may overlap another after the move, assuming no
    robot moves more than ``d_bound`` (its nearest candidate is closer than
    ``r + r_max + 2 d_bound``, or than ``+ own displacement + d_bound`` without a speed limit;
    an overlapping pair has both its robots flagged).
    Per chunk ``c``: minima as in ``robot_control``, the largest displacement, the number
    flagged and the box ``(xmin, ymin, xmax, ymax)`` of the new positions.
    """
    n = pos.shape[0]
    ginv = 1.0 / gsize
    for c in numba.prange(cmin_d.shape[0]):
        best = np.inf
        best_other = np.inf
        dmax = 0.0
        nflag = 0
        x0 = np.inf
        y0 = np.inf
        x1 = -np.inf
        y1 = -np.inf
        buf = np.empty(NEIGHBOUR_BUFFER, dtype=np.int64)
        lo = c * chunk
        hi = min(n, lo + chunk)
        cc = np.searchsorted(start, lo, side="right") - 1  # the cell of sorted position lo
        for k in range(lo, hi):
            while start[cc + 1] <= k:
                cc += 1
            j = order[k]
            ox, oy = _own_terms(j, pos, vel, grp, table)
            fx, fy, b2, bo = _neighbour_terms(
                j, cc, pos, grp, rad, table, order, start, nx, ny, buf
            )
            ux = ox + fx
            uy = oy + fy
            best = min(best, b2)
            best_other = min(best_other, bo)
            if has_extra:
                ux += extra[ids[j], 0]
                uy += extra[ids[j], 1]
            vx, vy = limited_velocity(vel[j, 0], vel[j, 1], ux, uy, dt, max_speed, max_accel)
            px = pos[j, 0] + vx * dt
            py = pos[j, 1] + vy * dt
            vel_o[k, 0] = vx
            vel_o[k, 1] = vy
            pos_o[k, 0] = px
            pos_o[k, 1] = py
            ri = rad[j]
            grp_o[k] = grp[j]
            rad_o[k] = ri
            ids_o[k] = ids[j]
            cell_o[k] = cell_index(px, py, gx, gy, ginv, gnx, gny)
            # Displacement: bounded by d_bound under a speed limit, else measured.
            disp = d_bound if max_speed > 0.0 else math.hypot(vx, vy) * dt
            dmax = max(dmax, disp)
            reach = (ri + r_max + disp + d_bound) * (1.0 + 1e-9)
            # The nearest neighbour within delta stands for the nearest candidate as long as
            # reach <= delta; otherwise the robot is flagged anyway.
            if reach > table[grp[j], 9] or b2 < reach * reach:
                flag[k] = 1
                nflag += 1
            else:
                flag[k] = 0
            x0 = min(x0, px)
            x1 = max(x1, px)
            y0 = min(y0, py)
            y1 = max(y1, py)
        cmin_d[c] = math.sqrt(best)
        cgap_other[c] = best_other
        cmax_disp[c] = dmax
        cflag[c] = nflag
        cbox[c, 0] = x0
        cbox[c, 1] = y0
        cbox[c, 2] = x1
        cbox[c, 3] = y1


def group_table(
    ellipses: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
    gamma: FloatArray,
    delta: FloatArray,
    k_rep: FloatArray,
    out: FloatArray | None = None,
) -> FloatArray:
    """Pack per-group parameters into the ``(G, 13)`` table the compiled kernels read.

    Columns: x, y, cos theta, sin theta, s, t, gamma, k1, k2, delta, k_rep, and the squared
    radii inside / outside which grad U is exactly 0 (see ``_grad_u``). With ``out`` (a table
    made earlier with the same gains) only the ellipse's columns are rewritten, in place.
    """
    e = np.asarray(ellipses, dtype=float)
    if out is None:
        out = np.empty((len(e), 13))
        out[:, 6] = gamma
        out[:, 7] = k1
        out[:, 8] = k2
        out[:, 9] = delta
        out[:, 10] = k_rep
    out[:, 0] = e[:, 0]
    out[:, 1] = e[:, 1]
    np.cos(e[:, 2], out=out[:, 2])
    np.sin(e[:, 2], out=out[:, 3])
    out[:, 4] = e[:, 3]
    out[:, 5] = e[:, 4]
    g = out[:, 6]
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.where(g > 0, np.sqrt(ZERO_ARG / np.where(g > 0, g, 1.0)), np.inf)
    inner = np.minimum(e[:, 3], e[:, 4]) - m
    out[:, 11] = np.where(inner > 0, inner * inner, -1.0)
    out[:, 12] = (np.maximum(e[:, 3], e[:, 4]) + m) ** 2
    return out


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
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    cl = build_cell_list(positions, float(np.max(delta)))
    u = np.empty_like(positions) if out is None else out
    nc = n_chunks(len(positions))
    cmin_d = np.full(nc, np.inf)
    cgap = np.full(nc, np.inf)
    _control_cells(
        positions, np.ascontiguousarray(velocities, dtype=np.float64), group, radius, table,
        cl.order, cl.start, cl.cell, cl.nx, cl.ny, u, cmin_d, cgap, CHUNK,
    )  # fmt: skip
    if len(positions) == 0:
        return u, math.inf, math.inf
    return u, float(cmin_d.min()), float(cgap.min())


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
