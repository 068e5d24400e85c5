"""The robots' physics: double-integrator dynamics and rigid, non-overlapping bodies.

Integration is semi-implicit Euler: ``v += u dt`` (after limiting ``|u|``), limit ``|v|``, then
``q += v dt``. Robots are rigid discs: after each step, pairs that interpenetrate are pushed
apart along their line of centres (each by half the overlap) and their approach speed along it
is cancelled, a few Jacobi sweeps until no overlap is left. Each such pair is a *contact*: the
control law failed to keep the bodies apart and the bodies had to. ``contacts`` counts them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from swarmnav._jit import kernel, parallel_kernel, serial_kernel
from swarmnav.control.robot_kernels import RobotArrays, limited_velocity
from swarmnav.geometry.cells import CellList, cell_index, counting_sort, grid_for, neighbourhood

#: Two discs touch when closer than ``(r_i + r_j) * (1 - CONTACT_RTOL)``: the tolerance absorbs
#: the rounding of a pair just separated by the contact pass.
CONTACT_RTOL = 1e-9
#: The contact pass separates a pair to ``(r_i + r_j) * (1 + CONTACT_SKIN)``: a little more than
#: touching, so that sweeps converge instead of creeping towards contact from below.
CONTACT_SKIN = 1e-6
#: Jacobi sweeps of the contact pass, at most.
CONTACT_SWEEPS = 16


def integrate(positions, velocities, u, dt, max_speed, max_accel):  # pragma: no cover
    """Semi-implicit Euler of double integrators under commands ``u``, in place.
    ``max_speed`` / ``max_accel`` <= 0 mean unlimited."""
    n = positions.shape[0]
    for i in numba.prange(n):
        vx, vy = limited_velocity(
            velocities[i, 0], velocities[i, 1], u[i, 0], u[i, 1], dt, max_speed, max_accel
        )
        velocities[i, 0] = vx
        velocities[i, 1] = vy
        positions[i, 0] += vx * dt
        positions[i, 1] += vy * dt


integrate_serial = serial_kernel(integrate)
integrate = parallel_kernel(integrate)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _slot_cell(i, identity, start, cellof):  # pragma: no cover - compiled
    # The cell of slot i: from the cell list's own array, or, for a list whose order is the
    # identity (the simulator's arrays sorted by cell), by bisection of its start array.
    if identity:
        return np.searchsorted(start, i, side="right") - 1
    return cellof[i]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _contact_terms(
    i, positions, velocities, radius, ids, order, identity, start, cellof, nx, ny, fix_velocity
):  # pragma: no cover - compiled
    # Robot i's Jacobi correction: (dx, dy, dvx, dvy, overlapping pairs (i, j > i), any overlap).
    px = positions[i, 0]
    py = positions[i, 1]
    ri = radius[i]
    cxp = 0.0
    cyp = 0.0
    cvx = 0.0
    cvy = 0.0
    m = 0
    hit = False
    y0, y1, x0, x1 = neighbourhood(_slot_cell(i, identity, start, cellof), nx, ny)
    for oy in range(y0, y1):
        for k in range(start[oy * nx + x0], start[oy * nx + x1]):
            j = k if identity else order[k]
            if j == i:
                continue
            dx = px - positions[j, 0]
            dy = py - positions[j, 1]
            reach = (ri + radius[j]) * (1.0 - CONTACT_RTOL)
            d2 = dx * dx + dy * dy
            if d2 >= reach * reach:
                continue
            hit = True
            d = math.sqrt(d2)
            if d > 0.0:
                nxv = dx / d
                nyv = dy / d
            else:
                # Coincident centres: separate along a fixed axis, by robot id.
                nxv = 1.0 if ids[i] > ids[j] else -1.0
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
    return cxp, cyp, cvx, cvy, m, hit


@numba.njit(cache=True, error_model="numpy", inline="always")
def _sweep_slot(
    q, lst, positions, velocities, radius, ids, order, identity, start, cellof, nx, ny, fix,
    dpos, dvel, hit,
):  # fmt: skip  # pragma: no cover - compiled
    # One listed robot's Jacobi correction into slot q; returns its overlapping pairs (j > i).
    cxp, cyp, cvx, cvy, m, h = _contact_terms(
        lst[q], positions, velocities, radius, ids, order, identity, start, cellof, nx, ny, fix
    )
    dpos[q, 0] = cxp
    dpos[q, 1] = cyp
    dvel[q, 0] = cvx
    dvel[q, 1] = cvy
    hit[q] = h
    return m


def _sweep_parallel(
    lst, nl, positions, velocities, radius, ids, order, identity, start, cellof, nx, ny, fix,
    dpos, dvel, hit, ccount, chunk,
):  # fmt: skip  # pragma: no cover - compiled
    for c in numba.prange((nl + chunk - 1) // chunk):
        m = 0
        for q in range(c * chunk, min(nl, (c + 1) * chunk)):
            m += _sweep_slot(
                q, lst, positions, velocities, radius, ids, order, identity, start, cellof, nx,
                ny, fix, dpos, dvel, hit,
            )  # fmt: skip
        ccount[c] = m


_sweep_parallel_serial = serial_kernel(_sweep_parallel)
_sweep_parallel = parallel_kernel(_sweep_parallel)

#: Below this many robots to visit, a sweep runs on one thread (no parallel region to pay).
PARALLEL_SWEEP_MIN = 4096


class ListedCells(NamedTuple):
    """The cell list the contact pass starts from: the robots of cell ``c`` are
    ``order[start[c]:start[c + 1]]``, or the slots themselves when ``identity`` (the robots'
    arrays sorted by cell: a robot's cell is then found by bisection of ``start``, and
    ``cellof`` is not read); else ``cellof[i]`` is robot ``i``'s cell. ``nx`` x ``ny`` cells of
    side ``size``."""

    order: NDArray[np.int64]  # (N,)
    identity: bool
    start: NDArray[np.int64]  # (nx ny + 1,) or longer: a fresh list is built into it
    cellof: NDArray[np.int64]  # (N,)
    nx: int
    ny: int
    size: float


class ContactPass(NamedTuple):
    """The contact pass's settings (``resolve_listed``)."""

    r_max: float  # the largest robot radius
    moved: float  # no robot has moved more than this from where the cell list was built
    sweeps: int  # Jacobi sweeps at most
    flagged: bool  # visit the flagged robots first (else all)
    parallel: bool  # a sweep of many robots runs on threads


class ContactScratch(NamedTuple):
    """The contact pass's scratch, per robot."""

    lst: NDArray[np.int64]  # (N,): the robots a sweep visits
    lst2: NDArray[np.int64]  # (N,): the next sweep's
    dpos: NDArray[np.float64]  # (N, 2): each visited robot's correction
    dvel: NDArray[np.float64]  # (N, 2)
    hit: NDArray[np.bool_]  # (N,): whether it overlaps another


def resolve_listed(robots, cells, flag, settings, scratch):  # pragma: no cover - compiled
    """The contact pass: Jacobi sweeps, visiting only the robots that can overlap.

    Each sweep pushes every overlapping pair apart by half the overlap (and, on the first,
    cancels its approach speed), exactly as ``resolve_contacts_reference``; but it visits a
    list of robots: first those flagged (``flag[i] == 1``, if ``settings.flagged``; else all),
    then those the last sweep moved and their new partners. A robot left out has no overlap,
    so its correction would have been zero: the result is that of visiting everyone.

    ``robots``: a ``control.robot_kernels.RobotArrays`` (positions and velocities corrected in
    place; the groups are not read). ``cells``: a ``ListedCells``, built on positions from
    which no robot has moved more than ``settings.moved``. Whenever ``2 (r_max + moved)``
    exceeds the cell side it may miss an overlapping pair, and a fresh one is built.
    ``settings``: a ``ContactPass``; a sweep of many robots runs on threads if its
    ``parallel``. ``scratch``: a ``ContactScratch``; ``flag`` is left all zero. Returns
    ``(contacts, unresolved, rebinned)``: ``rebinned`` when a fresh list was built (into
    ``cells.order``, ``cells.start``: the given list is gone).
    """
    positions, velocities, radius, ids = robots.pos, robots.vel, robots.rad, robots.ids
    order, identity, start, cellof = cells.order, cells.identity, cells.start, cells.cellof
    nx, ny, size = cells.nx, cells.ny, cells.size
    r_max, moved, max_sweeps = settings.r_max, settings.moved, settings.sweeps
    flagged, parallel = settings.flagged, settings.parallel
    lst, lst2, dpos, dvel, hit = scratch.lst, scratch.lst2, scratch.dpos, scratch.dvel, scratch.hit
    n = positions.shape[0]
    ccount = np.zeros((n + 1023) // 1024 + 1, dtype=np.int64)
    nl = 0
    fresh = 2.0 * (r_max + moved) > size * (1.0 - 1e-9)
    if flagged and not fresh:
        for i in range(n):
            if flag[i] != 0:
                lst[nl] = i
                nl += 1
                flag[i] = 0
    else:
        for i in range(n):
            lst[i] = i
            flag[i] = 0
        nl = n
    contacts = 0
    rebinned = False
    for sweep in range(max_sweeps + 1):
        if fresh or 2.0 * (r_max + moved) > size * (1.0 - 1e-9):
            rebinned = True
            # The list may miss a pair now: bin the current positions afresh.
            b = _box(positions)
            gnx, gny, gx, gy, gs = grid_for(
                b[0], b[1], b[2], b[3], n, max(size, 2.0 * r_max), np.int64(4)
            )  # as Python passes it: one compilation
            while gnx * gny + 1 > start.shape[0]:
                gs *= 1.5
                gnx = int((b[2] - gx) / gs) + 1
                gny = int((b[3] - gy) / gs) + 1
            cellof = np.empty(n, dtype=np.int64)
            ginv = 1.0 / gs
            for i in range(n):
                cellof[i] = cell_index(positions[i, 0], positions[i, 1], gx, gy, ginv, gnx, gny)
            counting_sort(cellof, gnx * gny, start, order)
            identity = False
            nx = gnx
            ny = gny
            size = gs
            moved = 0.0
            fresh = False
        if sweep > 0:
            # Next list: the robots just moved and whoever overlaps one of them now (a pair
            # neither of whose robots moved keeps its distance: it overlapped before, and was
            # listed).
            nl2 = 0
            for q in range(nl):
                if not hit[q]:
                    continue
                i = lst[q]
                if flag[i] == 0:
                    flag[i] = 1
                    lst2[nl2] = i
                    nl2 += 1
                px = positions[i, 0]
                py = positions[i, 1]
                y0, y1, x0, x1 = neighbourhood(_slot_cell(i, identity, start, cellof), nx, ny)
                for oy in range(y0, y1):
                    for k in range(start[oy * nx + x0], start[oy * nx + x1]):
                        j = k if identity else order[k]
                        dx = px - positions[j, 0]
                        dy = py - positions[j, 1]
                        reach = (radius[i] + radius[j]) * (1.0 - CONTACT_RTOL)
                        if dx * dx + dy * dy < reach * reach and flag[j] == 0:
                            flag[j] = 1
                            lst2[nl2] = j
                            nl2 += 1
            for q in range(nl2):
                flag[lst2[q]] = 0
            lst, lst2 = lst2, lst
            nl = nl2
        fix = sweep == 0
        found = 0
        if parallel and nl >= PARALLEL_SWEEP_MIN:
            _sweep_parallel(
                lst, nl, positions, velocities, radius, ids, order, identity, start, cellof, nx,
                ny, fix, dpos, dvel, hit, ccount, np.int64(1024),
            )  # fmt: skip
            for c in range((nl + 1023) // 1024):
                found += ccount[c]
        else:
            for q in range(nl):
                found += _sweep_slot(
                    q, lst, positions, velocities, radius, ids, order, identity, start, cellof,
                    nx, ny, fix, dpos, dvel, hit,
                )  # fmt: skip
        if sweep == 0:
            contacts = found
        if found == 0 or sweep == max_sweeps:
            return contacts, found, rebinned
        pmax = 0.0
        for q in range(nl):
            if not hit[q]:
                continue
            i = lst[q]
            positions[i, 0] += dpos[q, 0]
            positions[i, 1] += dpos[q, 1]
            if fix:
                velocities[i, 0] += dvel[q, 0]
                velocities[i, 1] += dvel[q, 1]
            pmax = max(pmax, math.sqrt(dpos[q, 0] ** 2 + dpos[q, 1] ** 2))
        moved += pmax * (1.0 + 1e-9)
    return contacts, 0, rebinned


@numba.njit(cache=True, error_model="numpy")
def _box(positions):  # pragma: no cover - compiled
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    for i in range(positions.shape[0]):
        x0 = min(x0, positions[i, 0])
        x1 = max(x1, positions[i, 0])
        y0 = min(y0, positions[i, 1])
        y1 = max(y1, positions[i, 1])
    return x0, y0, x1, y1


# Compiled callers (``sim.kernels.run_steps``) take the twin whose sweep of many robots is
# ``_sweep_parallel``'s serial twin: a cached kernel that calls a parallel one, compiled in a
# process that loaded its callees from the cache, crashes once loaded itself. Python callers
# take ``resolve_listed``, whose sweeps of many robots run on threads if ``parallel``.
resolve_listed_serial = serial_kernel(resolve_listed, {"_sweep_parallel": _sweep_parallel_serial})
resolve_listed = kernel(resolve_listed)


def resolve_contacts(
    positions: np.ndarray,
    velocities: np.ndarray,
    radius: np.ndarray,
    cells: CellList,
    max_sweeps: int = 8,
    parallel: bool = True,
) -> tuple[int, int]:
    """Separate interpenetrating discs in place. Returns ``(contacts, unresolved)``.

    ``contacts`` is the number of overlapping pairs found before the first sweep; ``unresolved``
    the number still overlapping after the last one. ``cells`` is a cell list of side at least
    twice the largest radius, built on these positions (the sweeps move robots far less than a
    cell, so it stays valid).
    """
    n = len(positions)
    robots = RobotArrays(pos=positions, vel=velocities, grp=np.zeros(n, dtype=np.int64),
                         rad=radius, ids=np.arange(n, dtype=np.int64))  # fmt: skip
    listed = ListedCells(
        order=np.array(cells.order, dtype=np.int64), identity=False,
        start=np.array(cells.start, dtype=np.int64),  # (copies: a fresh list overwrites them)
        cellof=cells.cell, nx=cells.nx, ny=cells.ny, size=cells.size,
    )  # fmt: skip
    settings = ContactPass(r_max=float(np.max(radius, initial=0.0)), moved=0.0,
                           sweeps=max_sweeps, flagged=False, parallel=parallel)  # fmt: skip
    scratch = ContactScratch(lst=np.empty(n, dtype=np.int64), lst2=np.empty(n, dtype=np.int64),
                             dpos=np.empty((n, 2)), dvel=np.empty((n, 2)),
                             hit=np.empty(n, dtype=np.bool_))  # fmt: skip
    contacts, unresolved, _ = resolve_listed(robots, listed, np.zeros(n, dtype=np.uint8),
                                             settings, scratch)  # fmt: skip
    return contacts, unresolved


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
