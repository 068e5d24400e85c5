"""The robots' physics: double-integrator dynamics and rigid, non-overlapping bodies.

Integration is semi-implicit Euler: ``v += u dt`` (after limiting ``|u|``), limit ``|v|``, then
``q += v dt``. Robots are rigid discs: after each step, pairs that interpenetrate are pushed
apart along their line of centres (each by half the overlap) and their approach speed along it
is cancelled, a few Jacobi sweeps until no overlap is left. Each such pair is a *contact*: the
control law failed to keep the bodies apart and the bodies had to. ``contacts`` counts them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Two discs touch when closer than ``(r_i + r_j) * (1 - CONTACT_RTOL)``: the tolerance absorbs
#: the rounding of a pair just separated by the contact pass.
CONTACT_RTOL = 1e-9
#: The contact pass separates a pair to ``(r_i + r_j) * (1 + CONTACT_SKIN)``: a little more than
#: touching, so that sweeps converge instead of creeping towards contact from below.
CONTACT_SKIN = 1e-6


@numba.njit(cache=True, parallel=True)
def integrate(positions, velocities, u, dt, max_speed, max_accel):  # pragma: no cover
    """In place. ``max_speed`` / ``max_accel`` <= 0 mean unlimited."""
    n = positions.shape[0]
    for i in numba.prange(n):
        ux = u[i, 0]
        uy = u[i, 1]
        if max_accel > 0.0:
            a = math.hypot(ux, uy)
            if a > max_accel:
                ux *= max_accel / a
                uy *= max_accel / a
        vx = velocities[i, 0] + ux * dt
        vy = velocities[i, 1] + uy * dt
        if max_speed > 0.0:
            v = math.hypot(vx, vy)
            if v > max_speed:
                vx *= max_speed / v
                vy *= max_speed / v
        velocities[i, 0] = vx
        velocities[i, 1] = vy
        positions[i, 0] += vx * dt
        positions[i, 1] += vy * dt


@numba.njit(cache=True, parallel=True)
def _contact_sweep(
    positions, velocities, radius, order, start, cell, nx, ny, dpos, dvel, count, fix_velocity
):  # pragma: no cover - compiled
    n = positions.shape[0]
    for i in numba.prange(n):
        px = positions[i, 0]
        py = positions[i, 1]
        ri = radius[i]
        cxp = 0.0
        cyp = 0.0
        cvx = 0.0
        cvy = 0.0
        m = 0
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
                    reach = (ri + radius[j]) * (1.0 - CONTACT_RTOL)
                    d2 = dx * dx + dy * dy
                    if d2 >= reach * reach:
                        continue
                    d = math.sqrt(d2)
                    if d > 0.0:
                        nxv = dx / d
                        nyv = dy / d
                    else:
                        # Coincident centres: separate along a fixed axis, by index order.
                        nxv = 1.0 if i > j else -1.0
                        nyv = 0.0
                    push = 0.5 * ((ri + radius[j]) * (1.0 + CONTACT_SKIN) - d)
                    cxp += push * nxv
                    cyp += push * nyv
                    if fix_velocity:
                        vn = (velocities[i, 0] - velocities[j, 0]) * nxv + (
                            velocities[i, 1] - velocities[j, 1]
                        ) * nyv
                        if vn < 0.0:
                            cvx -= 0.5 * vn * nxv
                            cvy -= 0.5 * vn * nyv
                    if j > i:
                        m += 1
        dpos[i, 0] = cxp
        dpos[i, 1] = cyp
        dvel[i, 0] = cvx
        dvel[i, 1] = cvy
        count[i] = m


def resolve_contacts(
    positions: np.ndarray,
    velocities: np.ndarray,
    radius: np.ndarray,
    cells,
    max_sweeps: int = 8,
) -> tuple[int, int]:
    """Separate interpenetrating discs in place. Returns ``(contacts, unresolved)``.

    ``contacts`` is the number of overlapping pairs found before the first sweep; ``unresolved``
    the number still overlapping after the last one. ``cells`` is a cell list of side at least
    twice the largest radius, built on these positions (the sweeps move robots far less than a
    cell, so it stays valid).
    """
    n = len(positions)
    dpos = np.empty((n, 2))
    dvel = np.empty((n, 2))
    count = np.empty(n, dtype=np.int64)
    contacts = 0
    for sweep in range(max_sweeps + 1):
        _contact_sweep(
            positions, velocities, radius, cells.order, cells.start, cells.cell, cells.nx,
            cells.ny, dpos, dvel, count, sweep == 0,
        )  # fmt: skip
        found = int(count.sum())
        if sweep == 0:
            contacts = found
        if found == 0 or sweep == max_sweeps:
            return contacts, found
        positions += dpos
        if sweep == 0:
            velocities += dvel
    return contacts, 0


# -- the straightforward NumPy versions, the reference the compiled ones are tested against ----


def integrate_reference(
    positions: np.ndarray,
    velocities: np.ndarray,
    u: np.ndarray,
    dt: float,
    max_speed: float,
    max_accel: float,
) -> None:
    """NumPy twin of ``integrate`` (in place)."""
    u = np.array(u, dtype=float)
    if max_accel > 0:
        a = np.hypot(u[:, 0], u[:, 1])
        big = a > max_accel
        u[big] *= (max_accel / a[big])[:, None]
    velocities += u * dt
    if max_speed > 0:
        v = np.hypot(velocities[:, 0], velocities[:, 1])
        big = v > max_speed
        velocities[big] *= (max_speed / v[big])[:, None]
    positions += velocities * dt


def resolve_contacts_reference(
    positions: np.ndarray, velocities: np.ndarray, radius: np.ndarray, max_sweeps: int = 8
) -> tuple[int, int]:
    """NumPy and cKDTree twin of ``resolve_contacts`` (in place)."""
    from scipy.spatial import cKDTree

    n = len(positions)
    reach_max = 2.0 * float(radius.max()) if n else 0.0
    contacts = 0
    for sweep in range(max_sweeps + 1):
        pairs = cKDTree(positions).query_pairs(reach_max, output_type="ndarray")
        if len(pairs) == 0:
            found = 0
        else:
            i, j = pairs[:, 0], pairs[:, 1]
            diff = positions[i] - positions[j]
            d = np.hypot(diff[:, 0], diff[:, 1])
            reach = radius[i] + radius[j]
            over = d < reach * (1.0 - CONTACT_RTOL)
            i, j, diff, d, reach = i[over], j[over], diff[over], d[over], reach[over]
            found = len(i)
        if sweep == 0:
            contacts = found
        if found == 0 or sweep == max_sweeps:
            return contacts, found
        safe = np.where(d > 0, d, 1.0)
        nrm = np.where((d > 0)[:, None], diff / safe[:, None], np.array([-1.0, 0.0]))
        push = 0.5 * (reach * (1.0 + CONTACT_SKIN) - d)
        dpos = np.zeros((n, 2))
        for k in range(2):
            dpos[:, k] += np.bincount(i, weights=push * nrm[:, k], minlength=n)
            dpos[:, k] -= np.bincount(j, weights=push * nrm[:, k], minlength=n)
        if sweep == 0:
            vn = np.einsum("ij,ij->i", velocities[i] - velocities[j], nrm)
            corr = np.where(vn < 0, -0.5 * vn, 0.0)
            dvel = np.zeros((n, 2))
            for k in range(2):
                dvel[:, k] += np.bincount(i, weights=corr * nrm[:, k], minlength=n)
                dvel[:, k] -= np.bincount(j, weights=corr * nrm[:, k], minlength=n)
            velocities += dvel
        positions += dpos
    return contacts, 0
