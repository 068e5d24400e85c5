"""The compiled forms of eq. 4 (numba): what the engine runs, tested equal to
``swarmnav.control.robot``'s straightforward ones to rounding.

``robot_control`` (one call over cell lists) has the reference's contract. The engine's hot
loop is ``listed_pair_forces`` (each pair of a Verlet list once, its force added to both robots)
then ``control_step`` (each robot's own terms fused with the integration). The compiled kernels
differ from the reference only in rounding: ``sqrt`` for ``hypot``, reciprocals for divisions,
exact shortcuts where a term is exactly zero (``NEGLIGIBLE_ARG``). Every parallel kernel has a
serial twin (``*_serial``, see ``swarmnav._jit``) for small swarms.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from swarmnav._jit import parallel_kernel, serial_kernel
from swarmnav.control.robot import GAP_FLOOR, NEGLIGIBLE_ARG
from swarmnav.control.safety import (
    MAX_CONSTRAINTS,
    VIOLATION_TOL,
    add_constraint,
    allowed_closing_speed,
    loosely_bound,
    safe_velocity,
    slack_bounds,
    stored_slack,
    velocity_domain,
)
from swarmnav.geometry.cells import CHUNK, CellList, VerletList, build_cell_list, n_chunks
from swarmnav.geometry.ellipse import CENTRE_CUTOFF
from swarmnav.geometry.ellipse_kernels import goal_frames, in_frame

FloatArray = NDArray[np.float64]

#: Robots whose grad U is computed together: their square roots and divisions in SIMD lanes.
GRAD_BATCH = 128
#: Rows of the scratch a batch needs (see _own_terms_batch).
_GRAD_ROWS = 17
#: Columns of ``group_table``'s table.
TABLE_COLUMNS = 18
#: ``group_table``'s columns, by name (the kernels read them so; a column is added here, and
#: the unpacking fails until ``TABLE_COLUMNS`` counts it): the ellipse (centre, cos and sin of
#: its angle, semi-axes), eq. 4's gains, the squared radii inside and outside which grad U is
#: negligible, the safety layer's rate, brake and margin, the return gain and the wall's
#: thickness.
(COL_X, COL_Y, COL_COS, COL_SIN, COL_S, COL_T, COL_GAMMA, COL_K1, COL_K2, COL_DELTA, COL_K_REP,
 COL_INNER2, COL_OUTER2, COL_SAFETY_RATE, COL_SAFETY_BRAKE, COL_SAFETY_MARGIN, COL_K_RETURN,
 COL_WALL) = range(TABLE_COLUMNS)  # fmt: skip
#: Columns of ``control_step``'s per-chunk results.
CHUNK_COLUMNS = 6


# exp in SIMD lanes (libm's is a call per value): 2^n exp(r), n = round(x / ln 2), with
# Cody and Waite's two-part ln 2 and a degree-13 Taylor polynomial on |r| <= ln(2) / 2
# (truncation below 1e-17 relative); within 2 ulps of libm over the range used (tested).
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
#: 1.5 * 2^52: added to a float below 2^51, rounds it to an integer held in the low bits.
_ROUND = 6755399441055744.0
_ROUND_BITS = 0x4338000000000000
#: Below this, 2^n would be subnormal: exp is taken as exp(-708) (< 4e-308) there.
_EXP_FLOOR = -708.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def exp_batch(m, x, bits):  # pragma: no cover - compiled
    """``x[:m] = exp(x[:m])`` in loops the compiler vectorises; ``bits`` (int64, >= m) is
    scratch. Arguments below -708 give exp(-708)."""
    two_n = bits.view(np.float64)
    for q in range(m):
        v = max(x[q], _EXP_FLOOR)
        t = v * _LOG2E + _ROUND
        n = t - _ROUND
        two_n[q] = t
        x[q] = (v - n * _LN2_HI) - n * _LN2_LO
    for q in range(m):
        bits[q] = (bits[q] - _ROUND_BITS + 1023) << 52
    for q in range(m):
        r = x[q]
        p = 1.0 / 6227020800.0
        p = p * r + 1.0 / 479001600.0
        p = p * r + 1.0 / 39916800.0
        p = p * r + 1.0 / 3628800.0
        p = p * r + 1.0 / 362880.0
        p = p * r + 1.0 / 40320.0
        p = p * r + 1.0 / 5040.0
        p = p * r + 1.0 / 720.0
        p = p * r + 1.0 / 120.0
        p = p * r + 1.0 / 24.0
        p = p * r + 1.0 / 6.0
        p = p * r + 0.5
        p = p * r + 1.0
        p = p * r + 1.0
        x[q] = p * two_n[q]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _grad_u_batch(m, sc, bits):  # pragma: no cover - compiled
    """grad U for the ``m`` points of a batch: geometry.ellipse.potential_grad's formula,
    arranged for speed, in loops without a branch but the exponential's (so that the compiler
    puts them in SIMD lanes).

    ``sc`` rows: 0-1 the points in their ellipse's frame (lx, ly), 2 s, 3 t, 4 gamma, 5 cos
    theta, 6 sin theta; results in rows 7-8 (gx, gy); 9-13 scratch. ``sqrt(x*x + y*y)`` instead
    of ``hypot`` (4x cheaper; no overflow at robot scales), and reciprocals (both from one
    division) instead of nine divisions: the same values to a few ulps, which the tests
    against the NumPy reference bound. Only points with ``0 < rho`` are given (see
    ``_own_terms_batch``).
    """
    lx, ly, s, t, gamma, c, sn = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6]
    gx, gy, rho_, ph_, u_, inv_rho_, inv_dh_ = sc[7], sc[8], sc[9], sc[10], sc[11], sc[12], sc[13]
    for q in range(m):
        r2 = lx[q] * lx[q] + ly[q] * ly[q]
        rho = math.sqrt(r2)
        # D = |(t cos u, s sin u)| = w / rho with w = |(t lx, s ly)|: 1 / rho and 1 / D from
        # one division.
        w = math.sqrt(lx[q] * lx[q] * t[q] * t[q] + ly[q] * ly[q] * s[q] * s[q])
        inv_rw = 1.0 / (rho * w)
        inv_dh = r2 * inv_rw
        ph = rho - s[q] * t[q] * inv_dh
        rho_[q] = rho
        ph_[q] = ph
        u_[q] = -gamma[q] * ph * ph
        inv_rho_[q] = w * inv_rw
        inv_dh_[q] = inv_dh
    exp_batch(m, u_, bits)
    for q in range(m):
        rho = rho_[q]
        ph = ph_[q]
        st = s[q] * t[q]
        inv_rho = inv_rho_[q]
        inv_dh = inv_dh_[q]
        ux = lx[q] * inv_rho
        uy = ly[q] * inv_rho
        inv_dh3 = inv_dh * inv_dh * inv_dh
        ax = ux * inv_dh - ux * t[q] * t[q] * inv_dh3
        ay = uy * inv_dh - uy * s[q] * s[q] * inv_dh3
        cutoff = CENTRE_CUTOFF * min(s[q], t[q])
        scale = -2.0 * gamma[q] * ph * u_[q]
        # Within the cutoff, the linear scale-down near the centre, 1/rho frozen there.
        near = rho < cutoff
        scale = scale * (rho / cutoff) if near else scale
        inv = (1.0 / cutoff) if near else inv_rho
        gxl = scale * (ux - st * ax * inv)
        gyl = scale * (uy - st * ay * inv)
        gx[q] = c[q] * gxl - sn[q] * gyl
        gy[q] = sn[q] * gxl + c[q] * gyl


@numba.njit(cache=True, error_model="numpy", inline="always")
def _batch_scratch():  # pragma: no cover - compiled
    # The scratch of _own_terms_batch, one per task: (idx, sc, ox, oy).
    return (np.empty((4, GRAD_BATCH), dtype=np.int64), np.empty((_GRAD_ROWS, GRAD_BATCH)),
            np.empty(GRAD_BATCH), np.empty(GRAD_BATCH))  # fmt: skip


@numba.njit(cache=True, error_model="numpy", inline="always")
def _own_terms_batch(b0, b1, pos, vel, grp, table, idx, sc, ox, oy):  # pragma: no cover
    # Eq. 4's terms of robots b0 .. b1 - 1 alone (b1 - b0 <= GRAD_BATCH), each against its own
    # group's ellipse: ox, oy[k - b0] = -k1 grad U - k2 v (+ the return term outside the
    # ellipse); sc[16, k - b0] = 1.0 where the robot is with its group (group_table's column
    # 17); idx (4, GRAD_BATCH) and sc are scratch. table columns: see group_table. Most robots
    # of a large group are inside or outside the band where U is not negligible
    # (NEGLIGIBLE_ARG) and skip grad U altogether; the few beyond the band are listed for the
    # return term (idx[3]), so that it costs nothing to the others.
    m = 0
    m_far = 0
    for k in range(b0, b1):
        g = grp[k]
        dx = pos[k, 0] - table[g, COL_X]
        dy = pos[k, 1] - table[g, COL_Y]
        c = table[g, COL_COS]
        sn = table[g, COL_SIN]
        lx = c * dx + sn * dy
        ly = -sn * dx + c * dy
        r2 = lx * lx + ly * ly
        # With its group: within the wall's thickness of the ellipse (the ellipse grown by it).
        s = table[g, COL_S] + table[g, COL_WALL]
        t = table[g, COL_T] + table[g, COL_WALL]
        st = s * t
        sc[16, k - b0] = 1.0 if lx * lx * t * t + ly * ly * s * s < st * st else 0.0
        # Gathered without a branch: which robots need grad U, or the return term beyond the
        # band (U negligible there), is unpredictable.
        idx[0, m] = k - b0
        idx[1, m] = g
        sc[0, m] = lx
        sc[1, m] = ly
        live = table[g, COL_K1] != 0.0
        need = live & (r2 > 0.0) & (r2 >= table[g, COL_INNER2]) & (r2 <= table[g, COL_OUTER2])
        m += 1 if need else 0
        idx[3, m_far] = k - b0
        m_far += 1 if live & (table[g, COL_K_RETURN] > 0.0) & (r2 > table[g, COL_OUTER2]) else 0
        ox[k - b0] = 0.0
        oy[k - b0] = 0.0
    for q in range(m):
        g = idx[1, q]
        sc[2, q] = table[g, COL_S]
        sc[3, q] = table[g, COL_T]
        sc[4, q] = table[g, COL_GAMMA]
        sc[5, q] = table[g, COL_COS]
        sc[6, q] = table[g, COL_SIN]
    _grad_u_batch(m, sc, idx[2])
    for q in range(m):
        i = idx[0, q]
        ox[i] = sc[7, q]
        oy[i] = sc[8, q]
        sc[14, q] = 0.0
        sc[15, q] = 0.0
        k_ret = table[idx[1, q], COL_K_RETURN]
        if sc[10, q] > 0.0 and k_ret > 0.0:
            # Outside its own ellipse a robot is drawn back (the return term, instead of eq.
            # 3's): the wall's peak force k1 sqrt(2 gamma / e) times U along grad U (inwards
            # there), plus k_return (1 - U) towards the centre.
            g = idx[1, q]
            u = sc[11, q]
            lx = sc[0, q]
            ly = sc[1, q]
            w = -k_ret * (1.0 - u) / sc[9, q]
            rx = w * (sc[5, q] * lx - sc[6, q] * ly)
            ry = w * (sc[6, q] * lx + sc[5, q] * ly)
            norm = math.sqrt(ox[i] * ox[i] + oy[i] * oy[i])
            if norm > 0.0:
                f = table[g, COL_K1] * math.sqrt(2.0 * table[g, COL_GAMMA] / math.e) * u / norm
                rx += f * ox[i]
                ry += f * oy[i]
            ox[i] = 0.0
            oy[i] = 0.0
            sc[14, q] = rx
            sc[15, q] = ry
    for k in range(b0, b1):
        g = grp[k]
        k1 = table[g, COL_K1]
        k2 = table[g, COL_K2]
        ox[k - b0] = -k1 * ox[k - b0] - k2 * vel[k, 0]
        oy[k - b0] = -k1 * oy[k - b0] - k2 * vel[k, 1]
    for q in range(m):
        i = idx[0, q]
        ox[i] += sc[14, q]
        oy[i] += sc[15, q]
    for q in range(m_far):
        # Beyond the band: k_return towards the centre.
        i = idx[3, q]
        k = b0 + i
        g = grp[k]
        dx = pos[k, 0] - table[g, COL_X]
        dy = pos[k, 1] - table[g, COL_Y]
        lx = table[g, COL_COS] * dx + table[g, COL_SIN] * dy
        ly = -table[g, COL_SIN] * dx + table[g, COL_COS] * dy
        w = -table[g, COL_K_RETURN] / math.sqrt(lx * lx + ly * ly)
        ox[i] += w * dx
        oy[i] += w * dy


@numba.njit(cache=True, error_model="numpy", inline="always")
def _repulsion_weight(d, gap, delta, ri, rj, k_rep, floor):  # pragma: no cover - compiled
    # |F_r| / d for a pair closer than delta (so gap <= gap0 and F_r is on, 0 at equality):
    # k_rep (1/gg - 1/gap0) / gg^2 / d, with one division instead of four.
    gap0 = delta - ri - rj
    gg = max(gap, floor)
    return k_rep * (gap0 - gg) / (gg * gg * gg * gap0 * d)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _one_side_weight(d2, d, gap, ri, rj, delta, k_rep, sign):  # pragma: no cover - compiled
    # F_r / d on a robot (radius ri, its group's delta and k_rep) from a robot at distance d
    # (d2 its square): (within its delta, the weight, 0.0 at d == 0).
    if d2 >= delta * delta:
        return False, 0.0
    if d > 0.0:
        return True, sign * _repulsion_weight(d, gap, delta, ri, rj, k_rep, GAP_FLOOR * ri)
    return True, 0.0


def pair_forces(
    positions: FloatArray,
    group: NDArray[np.int64],
    radius: FloatArray,
    cells: CellList,
    table: FloatArray,
    acc: FloatArray,
    best2: FloatArray,
    serial: bool = False,
) -> float:
    """Sum of F_r on every robot over the cell list, each pair computed once (numba; on
    threads unless ``serial``).

    Slot ``k`` of the cell list (robot ``cells.order[k]``) gets its sum added to ``acc[k]``
    ``(N, 2)`` and its squared distance to its nearest neighbour within its delta min-ed into
    ``best2[k]``; returns the smallest gap between robots of different groups within the delta
    of either (``inf`` if none). ``table`` is ``group_table``'s; cells of side >= every delta.
    The simulator's pass: the robots copied in cell order, a Verlet list of the pairs within
    the largest delta, ``listed_pair_forces``. Deterministic: the sums do not depend on the
    number of threads.
    """
    order = cells.order
    pos = np.ascontiguousarray(positions[order], dtype=np.float64)
    reach = float(table[:, COL_DELTA].max(initial=0.0))
    verlet = VerletList(len(pos))
    verlet.build(pos, cells.start, cells.nx, cells.ny, reach, parallel=not serial)
    row_gap = np.full(cells.ny, np.inf)
    pairs = listed_pair_forces_serial if serial else listed_pair_forces
    # No safety layer here (it filters velocities, and this gives forces): its columns off.
    table = np.ascontiguousarray(table)
    if np.any(table[:, COL_SAFETY_RATE] != 0.0):
        table = table.copy()
        table[:, COL_SAFETY_RATE] = 0.0
    no_vel = np.zeros((1, 2))
    no_cons = np.zeros((1, MAX_CONSTRAINTS, 3), dtype=np.float32)
    no_count = np.zeros(1, dtype=np.uint8)
    no_loose = np.zeros(1, dtype=np.float32)
    for parity in (0, 1):
        pairs(
            pos, np.ascontiguousarray(group[order]), np.ascontiguousarray(radius[order]),
            cells.start, cells.nx, cells.ny, verlet.offsets, verlet.row_end, verlet.partners,
            table, reach * reach, acc, best2, row_gap, parity, no_vel, no_cons, no_count,
            no_loose, 1.0, 0.0, 0.0,
        )  # fmt: skip
    return float(row_gap.min(initial=np.inf))


def listed_pair_forces(
    pos, grp, rad, start, nx, ny, offsets, row_end, partners, table, cut2, acc, best2, row_gap,
    parity, vel, cons, ncons, loose, dt, max_speed, max_accel,
):  # fmt: skip  # pragma: no cover - compiled
    """Sum of F_r over a Verlet list (``geometry.cells.VerletList``) of robots stored sorted
    by cell, each pair within the largest delta (``cut2`` its square) once, its force added to
    both robots (Newton's third law): slot ``k``'s candidates are
    ``partners[offsets[k]:offsets[k + 1]]`` (``row_end[cy]`` ends a row's last slot's), all in
    its own row of cells or the next.

    A call takes the rows of one ``parity``: a row writes only to its own slots and to the next
    row's, so rows of one parity never write to the same slots and run in parallel, each in
    order: every slot's sum is built in the same order whatever the number of threads.
    ``row_gap[row]`` gets the row's smallest gap between robots of different groups.

    With the safety layer on for both robots' groups (``table``'s ``COL_SAFETY_RATE``), each pair
    within delta also gives each robot its half of the pair's constraint (``control.safety``, (S2),
    from the velocities ``vel`` at the start of the step), added to ``cons[k, :ncons[k]]``
    if it is tight; a loose one only lowers ``loose[k]`` to its slack, and one that no
    velocity within ``max_accel dt`` of ``vel[k]`` (or of at most ``max_speed``) can violate
    is left out (``control.safety.LOOSE_FRACTION``).
    """
    never, loose_from = slack_bounds(dt, max_accel)
    # The gathered pairs of every row, each row in its own range of partners' indices (from
    # q0, the row's first; the rows' ranges do not overlap): one allocation serves them all.
    near = np.empty((2, partners.shape[0]), dtype=np.int32)
    for r in numba.prange((ny - parity + 1) // 2):
        cy = 2 * r + parity
        gap_other = np.inf
        k0 = start[cy * nx]
        k_end = start[(cy + 1) * nx]
        # First the row's listed pairs within cut2, gathered without a branch (which ones are
        # is unpredictable, and most listed pairs are not), then their forces: the same pairs
        # in the same order as one loop with a branch, so the same sums.
        q0 = offsets[k0] if k0 < k_end else 0
        m = q0
        for k in range(k0, k_end):
            q_end = offsets[k + 1] if k + 1 < k_end else row_end[cy]
            px = pos[k, 0]
            py = pos[k, 1]
            for q in range(offsets[k], q_end):
                kk = partners[q]
                dx = px - pos[kk, 0]
                dy = py - pos[kk, 1]
                near[0, m] = k
                near[1, m] = kk
                m += dx * dx + dy * dy < cut2
        # The helpers called here take and return scalars only: an array handed to an inlined
        # function costs an atomic reference count both ways, per pair.
        for t in range(q0, m):
            k = near[0, t]
            kk = near[1, t]
            dx = pos[k, 0] - pos[kk, 0]
            dy = pos[k, 1] - pos[kk, 1]
            d2 = dx * dx + dy * dy
            gi = grp[k]
            gj = grp[kk]
            ri = rad[k]
            rj = rad[kk]
            d = math.sqrt(d2)
            gap = d - ri - rj
            rate = min(table[gi, COL_SAFETY_RATE], table[gj, COL_SAFETY_RATE])
            if rate > 0.0 and d > 0.0:
                # control.safety.pair_bound for both robots (the same arithmetic; the pair's
                # two bounds share their terms: b_j = -b_i - w), written here because an
                # array handed to a function costs reference counts per pair.
                inv = 1.0 / d
                ux = dx * inv
                uy = dy * inv
                gap_s = d - (ri + rj + table[gi, COL_SAFETY_MARGIN] + table[gj, COL_SAFETY_MARGIN])
                w = allowed_closing_speed(
                    gap_s, rate, min(table[gi, COL_SAFETY_BRAKE], table[gj, COL_SAFETY_BRAKE]), dt
                )
                # The pair's slack n . v_i - b_i (the same for j): a pair that no reachable
                # velocity can bring to its bound is left out, a loose one is summed up by
                # its slack (control.safety: LOOSE_FRACTION), a tight one stored.
                slack = 0.5 * (ux * (vel[k, 0] - vel[kk, 0]) + uy * (vel[k, 1] - vel[kk, 1]) + w)
                if slack >= never:
                    pass
                elif slack >= loose_from:
                    kept = stored_slack(slack)
                    loose[k] = min(loose[k], kept)
                    loose[kk] = min(loose[kk], kept)
                else:
                    mean = 0.5 * (ux * (vel[k, 0] + vel[kk, 0]) + uy * (vel[k, 1] + vel[kk, 1]))
                    bi = mean - 0.5 * w
                    bj = -mean - 0.5 * w
                    # A bound that no velocity within max_speed violates is left out.
                    if max_speed <= 0.0 or bi > -max_speed:
                        c = ncons[k]
                        if c < MAX_CONSTRAINTS:
                            cons[k, c, 0] = ux
                            cons[k, c, 1] = uy
                            cons[k, c, 2] = bi
                            ncons[k] = c + 1
                        else:  # full (rare): the least binding one may go (add_constraint)
                            add_constraint(cons, ncons, k, ux, uy, bi, MAX_CONSTRAINTS)
                    if max_speed <= 0.0 or bj > -max_speed:
                        c = ncons[kk]
                        if c < MAX_CONSTRAINTS:
                            cons[kk, c, 0] = -ux
                            cons[kk, c, 1] = -uy
                            cons[kk, c, 2] = bj
                            ncons[kk] = c + 1
                        else:  # full (rare): the least binding one may go (add_constraint)
                            add_constraint(cons, ncons, kk, -ux, -uy, bj, MAX_CONSTRAINTS)
            if gj == gi and rj == ri:
                # The common case: the same gains and radii, so the same force both ways
                # (Newton's third law: each pair once).
                delta = table[gi, COL_DELTA]
                if d2 < delta * delta:
                    best2[k] = min(best2[k], d2)
                    best2[kk] = min(best2[kk], d2)
                    if d > 0.0:
                        w = _repulsion_weight(
                            d, gap, delta, ri, rj, table[gi, COL_K_REP], GAP_FLOOR * ri
                        )
                        fx = dx * w
                        fy = dy * w
                        acc[k, 0] += fx
                        acc[k, 1] += fy
                        acc[kk, 0] -= fx
                        acc[kk, 1] -= fy
            else:
                # Each robot feels the other within its own delta, with its own gains.
                in_i, wi = _one_side_weight(
                    d2, d, gap, ri, rj, table[gi, COL_DELTA], table[gi, COL_K_REP], 1.0
                )
                if in_i:
                    best2[k] = min(best2[k], d2)
                    if d > 0.0:
                        acc[k, 0] += dx * wi
                        acc[k, 1] += dy * wi
                in_j, wj = _one_side_weight(
                    d2, d, gap, rj, ri, table[gj, COL_DELTA], table[gj, COL_K_REP], -1.0
                )
                if in_j:
                    best2[kk] = min(best2[kk], d2)
                    if d > 0.0:
                        acc[kk, 0] += dx * wj
                        acc[kk, 1] += dy * wj
                if (in_i or in_j) and gj != gi:
                    gap_other = min(gap_other, gap)
        row_gap[cy] = gap_other


listed_pair_forces_serial = serial_kernel(listed_pair_forces)
listed_pair_forces = parallel_kernel(listed_pair_forces)


def _add_own_terms(
    positions, velocities, group, table, slot_of, acc, best2, u, cmin_d, chunk
):  # pragma: no cover - compiled
    # u[i] = own terms + acc[slot_of[i]]; per chunk the nearest neighbour distance.
    n = positions.shape[0]
    for c in numba.prange(cmin_d.shape[0]):
        best = np.inf
        idx, sc, ox, oy = _batch_scratch()
        hi = min(n, (c + 1) * chunk)
        for b0 in range(c * chunk, hi, GRAD_BATCH):
            b1 = min(hi, b0 + GRAD_BATCH)
            _own_terms_batch(b0, b1, positions, velocities, group, table, idx, sc, ox, oy)
            for i in range(b0, b1):
                k = slot_of[i]
                u[i, 0] = ox[i - b0] + acc[k, 0]
                u[i, 1] = oy[i - b0] + acc[k, 1]
                best = min(best, best2[k])
        cmin_d[c] = math.sqrt(best)  # sqrt is monotone and correctly rounded: min commutes


_add_own_terms_serial = serial_kernel(_add_own_terms)
_add_own_terms = parallel_kernel(_add_own_terms)


@numba.njit(cache=True, error_model="numpy", inline="always")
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


class RobotArrays(NamedTuple):
    """The robots as the compiled step reads and moves them, in slot order: slot ``k`` is robot
    ``ids[k]`` (the engine's arrays, sorted by cell at each rebuild; a batch's run's rows)."""

    pos: NDArray[np.float64]  # (N, 2)
    vel: NDArray[np.float64]  # (N, 2)
    grp: NDArray[np.int64]  # (N,): each robot's group
    rad: NDArray[np.float64]  # (N,): its radius
    ids: NDArray[np.int64]  # (N,): each slot's robot


class StepScratch(NamedTuple):
    """What ``control_step`` reads and writes beside the robots, kept from step to step (see
    ``control_step`` for each field's meaning)."""

    acc: NDArray[np.float64]  # (N, 2): F_r, summed by the pair passes
    best2: NDArray[np.float64]  # (N,): the squared nearest distance within delta
    extra: NDArray[np.float64]  # (N, 2) or (0, 2): terms added to eq. 4, in robot order
    pos_built: NDArray[np.float64]  # (N, 2): the positions at the last rebuild
    flag: NDArray[np.uint8]  # (N,): the contact flags
    chunks: NDArray[np.float64]  # (chunks, CHUNK_COLUMNS): per-chunk results
    cons: NDArray[np.float32]  # (N or 1, MAX_CONSTRAINTS, 3): the safety layer's constraints
    ncons: NDArray[np.uint8]  # (N,): how many of them
    loose: NDArray[np.float32]  # (N,): the loose pairs' smallest slack
    inside: NDArray[np.int64]  # (chunks, G): robots with their group, per chunk


def control_step(robots, table, limits, d_bound, work, has_extra):  # pragma: no cover - compiled
    """The simulator's pass after the pair passes: the rest of eq. 4 and the integration, in
    place, robot by robot. ``robots``: a ``RobotArrays`` (slot ``k`` is robot ``ids[k]``);
    ``table``: ``group_table``'s; ``limits``: a ``sim.kernels.StepLimits`` (``dt``,
    ``max_speed``, ``max_accel``, ``r_max`` and ``chunk`` are read); ``work``: a
    ``StepScratch``, whose fields are named below.

    The control is the robot's own terms plus ``acc[k]`` (F_r, summed by the pair passes;
    ``acc`` and ``best2`` are reset for the next step as they are read), plus ``extra[ids[k]]``
    when ``has_extra``, then ``limited_velocity``. ``flag[k]`` = 1 where the robot may overlap
    another after the move, assuming no robot moves more than ``d_bound`` this step (its
    nearest neighbour within delta, ``best2[k]``, is closer than ``r + r_max + 2 d_bound``, or
    than ``+ own displacement + d_bound`` without a speed limit; an overlapping pair has both
    its robots flagged). Per chunk ``c`` of ``chunk`` slots, ``chunks[c]``: the nearest
    neighbour distance, the largest displacement this step, the number flagged, the
    largest distance from ``pos_built`` (the positions the Verlet list was built on), the
    robots whose velocity the safety layer changed, and those whose constraints it could not
    all meet; ``inside[c, g]``: the chunk's robots of group ``g`` with their group (within the
    wall's thickness of its ellipse).

    The safety layer (``control.safety``): a robot with constraints (``ncons[k] > 0``, from the
    pair passes; reset as they are read) or whose velocity would change by more than
    ``loose[k]`` (its loose pairs' smallest slack) takes the velocity nearest to its limited one
    that meets them, within the velocities it can reach this step and within ``loose[k]`` of its
    velocity.
    """
    pos, vel, grp, rad, ids = robots.pos, robots.vel, robots.grp, robots.rad, robots.ids
    dt, max_speed, max_accel = limits.dt, limits.max_speed, limits.max_accel
    r_max, chunk = limits.r_max, limits.chunk
    acc, best2, extra, pos_built = work.acc, work.best2, work.extra, work.pos_built
    flag, chunks, inside = work.flag, work.chunks, work.inside
    cons, ncons, loose = work.cons, work.ncons, work.loose
    n = pos.shape[0]
    n_groups = inside.shape[1]
    for c in numba.prange(chunks.shape[0]):
        best = np.inf
        dmax = 0.0
        nflag = 0
        far2 = 0.0
        n_safe = 0
        n_unmet = 0
        for g in range(n_groups):
            inside[c, g] = 0
        idx, sc, ox, oy = _batch_scratch()
        hi = min(n, (c + 1) * chunk)
        for b0 in range(c * chunk, hi, GRAD_BATCH):
            b1 = min(hi, b0 + GRAD_BATCH)
            _own_terms_batch(b0, b1, pos, vel, grp, table, idx, sc, ox, oy)
            for k in range(b0, b1):
                inside[c, grp[k]] += sc[16, k - b0] != 0.0
                ux = ox[k - b0] + acc[k, 0]
                uy = oy[k - b0] + acc[k, 1]
                b2 = best2[k]
                acc[k, 0] = 0.0
                acc[k, 1] = 0.0
                best2[k] = np.inf
                best = min(best, b2)
                if has_extra:
                    ux += extra[ids[k], 0]
                    uy += extra[ids[k], 1]
                vx, vy = limited_velocity(vel[k, 0], vel[k, 1], ux, uy, dt, max_speed, max_accel)
                m = ncons[k]
                ncons[k] = 0
                lo = np.float64(loose[k])
                loose[k] = np.inf
                ex = vx - vel[k, 0]
                ey = vy - vel[k, 1]
                within = ex * ex + ey * ey <= lo * lo
                # Most robots' velocities meet their constraints: tested here, without a call.
                met = within and m <= MAX_CONSTRAINTS
                for q in range(min(m, MAX_CONSTRAINTS)):
                    if cons[k, q, 0] * vx + cons[k, q, 1] * vy < cons[k, q, 2] - VIOLATION_TOL:
                        met = False
                        break
                if not met:
                    cx, cy, radius = velocity_domain(vel[k, 0], vel[k, 1], vx, vy, dt,
                                                     max_speed, max_accel)  # fmt: skip
                    cx, cy, radius = loosely_bound(vel[k, 0], vel[k, 1], cx, cy, radius, lo)
                    sx, sy, met = safe_velocity(cons, k, min(m, MAX_CONSTRAINTS), cx, cy,
                                                radius, vx, vy)  # fmt: skip
                    met = met and m <= MAX_CONSTRAINTS
                    if max_speed > 0.0 and sx * sx + sy * sy > max_speed * max_speed:
                        f = max_speed / math.hypot(sx, sy)
                        sx *= f
                        sy *= f
                    n_safe += (sx != vx) | (sy != vy)
                    n_unmet += not met
                    vx = sx
                    vy = sy
                px = pos[k, 0] + vx * dt
                py = pos[k, 1] + vy * dt
                vel[k, 0] = vx
                vel[k, 1] = vy
                pos[k, 0] = px
                pos[k, 1] = py
                ex = px - pos_built[k, 0]
                ey = py - pos_built[k, 1]
                far2 = max(far2, ex * ex + ey * ey)
                # Displacement: bounded by d_bound under a speed limit, else measured.
                disp = d_bound if max_speed > 0.0 else math.hypot(vx, vy) * dt
                dmax = max(dmax, disp)
                reach = (rad[k] + r_max + disp + d_bound) * (1.0 + 1e-9)
                # The nearest neighbour within delta stands for the nearest candidate as long as
                # reach <= delta; otherwise the robot is flagged anyway.
                # (Without a branch: which robots are flagged is unpredictable.)
                f = (reach > table[grp[k], COL_DELTA]) | (b2 < reach * reach)
                flag[k] = f
                nflag += f
        chunks[c, 0] = math.sqrt(best)  # sqrt is monotone and correctly rounded: min commutes
        chunks[c, 1] = dmax
        chunks[c, 2] = nflag
        chunks[c, 3] = math.sqrt(far2)
        chunks[c, 4] = n_safe
        chunks[c, 5] = n_unmet


control_step_serial = serial_kernel(control_step)
control_step = parallel_kernel(control_step)


@numba.njit(cache=True, error_model="numpy")
def ellipse_columns(params, table):  # pragma: no cover - compiled
    """``group_table``'s ellipse-dependent columns from ``params`` ``(G, 5)``, in place."""
    for g in range(params.shape[0]):
        s = params[g, 3]
        t = params[g, 4]
        table[g, COL_X] = params[g, 0]
        table[g, COL_Y] = params[g, 1]
        table[g, COL_COS] = math.cos(params[g, 2])
        table[g, COL_SIN] = math.sin(params[g, 2])
        table[g, COL_S] = s
        table[g, COL_T] = t
        gamma = table[g, COL_GAMMA]
        m = math.sqrt(NEGLIGIBLE_ARG / gamma) if gamma > 0 else np.inf
        inner = min(s, t) - m
        table[g, COL_INNER2] = inner * inner if inner > 0 else -1.0
        outer = max(s, t) + m
        table[g, COL_OUTER2] = outer * outer


def group_table(
    ellipses: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
    gamma: FloatArray,
    delta: FloatArray,
    k_rep: FloatArray,
    out: FloatArray | None = None,
    *,
    k_return: FloatArray | float = 0.0,
    safety_rate: FloatArray | float = 0.0,
    safety_brake: FloatArray | float = 0.0,
    safety_margin: FloatArray | float = 0.0,
) -> FloatArray:
    """Pack per-group parameters into the ``(G, TABLE_COLUMNS)`` table the compiled kernels
    read.

    Columns (the ``COL_*`` names): ``COL_X`` to ``COL_T`` x, y, cos theta, sin theta, s, t;
    ``COL_GAMMA`` to ``COL_K_REP`` gamma, k1, k2, delta, k_rep; ``COL_INNER2`` and
    ``COL_OUTER2`` the squared radii inside / outside which grad U is negligible (see
    ``NEGLIGIBLE_ARG``); ``COL_SAFETY_RATE``, ``_BRAKE`` and ``_MARGIN`` the safety layer's
    rate (0: off), brake and margin (``control.safety``); ``COL_K_RETURN`` the return gain
    ``k_return`` (0: off; see ``control.robot.return_term``); ``COL_WALL`` the wall's thickness
    ``1 / sqrt(gamma)``: a robot within it of its ellipse counts as with its group for the
    group's wait. With ``out`` (a table made earlier with the same gains) only the
    ellipse's columns are rewritten, in place.
    """
    e = np.asarray(ellipses, dtype=float)
    if out is None:
        out = np.empty((len(e), TABLE_COLUMNS))
        out[:, COL_GAMMA] = gamma
        out[:, COL_K1] = k1
        out[:, COL_K2] = k2
        out[:, COL_DELTA] = delta
        out[:, COL_K_REP] = k_rep
        out[:, COL_SAFETY_RATE] = safety_rate
        out[:, COL_SAFETY_BRAKE] = safety_brake
        out[:, COL_SAFETY_MARGIN] = safety_margin
        out[:, COL_K_RETURN] = k_return
        out[:, COL_WALL] = 1.0 / np.sqrt(np.asarray(gamma, dtype=float))
    ellipse_columns(np.ascontiguousarray(e.reshape(-1, 5)), out)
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
    serial: bool = False,
    k_return: FloatArray | float = 0.0,
) -> tuple[FloatArray, float, float]:
    """Eq. 4 for every robot over cell lists (numba; on threads unless ``serial``). Same
    contract as ``control.robot.robot_control_reference``."""
    table = group_table(ellipses, k1, k2, gamma, delta, k_rep, k_return=k_return)
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    group = np.ascontiguousarray(group, dtype=np.int64)
    n = len(positions)
    cl = build_cell_list(positions, float(np.max(delta)), parallel=not serial)
    u = np.empty_like(positions) if out is None else out
    acc = np.zeros((n, 2))
    best2 = np.full(n, np.inf)
    gap_other = pair_forces(positions, group, radius, cl, table, acc, best2, serial)
    cmin_d = np.full(n_chunks(n), np.inf)
    slot_of = np.empty(n, dtype=np.int64)
    slot_of[cl.order] = np.arange(n)
    own = _add_own_terms_serial if serial else _add_own_terms
    own(
        positions, np.ascontiguousarray(velocities, dtype=np.float64), group, table, slot_of,
        acc, best2, u, cmin_d, CHUNK,
    )  # fmt: skip
    if n == 0:
        return u, math.inf, math.inf
    return u, float(cmin_d.min()), gap_other


class GoalTerms(NamedTuple):
    """The uncoordinated baseline's attraction (``robot.goal_seeking``) as compiled loops read
    it: whether it is on, each group's goal region where it stops (``(G, 5)``), and each
    group's gain (``(G,)``)."""

    on: bool
    goals: NDArray[np.float64]
    gain: NDArray[np.float64]


@numba.njit(cache=True, error_model="numpy")
def goal_seeking_into(pos, grp, ids, goals, gain, out):  # pragma: no cover - compiled
    """``robot.goal_seeking`` for robots stored in slots: robot ``ids[k]`` (at ``pos[k]``, of
    group ``grp[k]``) gets its attraction in ``out[ids[k]]``; ``goals (G, 5)`` the goal
    regions, ``gain (G,)`` each group's ``k2 * speed``. The reference's arithmetic, in its
    order (plus 0.0, as the sum of the terms starts from 0 there)."""
    frames = goal_frames(goals)
    for k in range(pos.shape[0]):
        g = grp[k]
        inside = in_frame(pos[k, 0], pos[k, 1], frames, g)
        tx = goals[g, 0] - pos[k, 0]
        ty = goals[g, 1] - pos[k, 1]
        w = 0.0
        if not inside:
            dist = math.hypot(tx, ty)
            w = 0.0 if dist == 0.0 else gain[g] / max(dist, 1e-12)
        out[ids[k], 0] = 0.0 + tx * w
        out[ids[k], 1] = 0.0 + ty * w
