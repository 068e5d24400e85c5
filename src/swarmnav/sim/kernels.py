"""The engine's own compiled helpers (numba): gathers and scatters between the engine's
cell-ordered arrays and the robot order, a rebuild's permutation, reductions, and
``run_steps``, which makes whole steps of a small swarm with no Python between them.

Each parallel helper has a serial twin (``*_serial``, see ``swarmnav._jit``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from swarmnav._jit import parallel_kernel, serial_kernel
from swarmnav.control.abstraction_kernels import GroupArrays, advance_groups
from swarmnav.control.obstacles import wall_contacts, wall_forces
from swarmnav.control.robot_kernels import (
    control_step_serial,
    ellipse_columns,
    goal_seeking_into,
    listed_pair_forces_serial,
)
from swarmnav.geometry.cells import (
    CHUNK,
    assign_cells_serial,
    bounds_of_serial,
    build_verlet,
    counting_sort,
    grid_for,
)
from swarmnav.sim.observers import COMPLETE, UNDECIDED, observe_step
from swarmnav.sim.physics import ContactPass, ListedCells, resolve_listed_serial
from swarmnav.sim.watch import quiet_step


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
            chunks[:, 3].max(), int(chunks[:, 4].sum()), int(chunks[:, 5].sum()))  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def coherence_into(inside, size, out):  # pragma: no cover - compiled
    # Each group's fraction of robots inside its ellipse (robot_kernels.control_step's
    # per-chunk counts), into out (G,); 1.0 for a group without robots.
    for g in range(out.shape[0]):
        total = 0
        for c in range(inside.shape[0]):
            total += inside[c, g]
        out[g] = total / size[g] if size[g] > 0 else 1.0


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


@numba.njit(cache=True, error_model="numpy")
def rebuild_lists(
    robots, scratch, cell, order, start, row_gap, verlet, reach
):  # pragma: no cover - compiled
    """``Simulator``'s rebuild on one thread: a stable counting sort of the robots by cell
    (cells of side ``reach``), every robot array permuted into that order, and the Verlet list
    of the pairs closer than ``reach`` on the new positions. (The engine on threads makes the
    same steps from Python, with the parallel kernels: a compiled function calls none.)

    ``robots``: ``(pos, vel, grp, rad, ids)``; ``scratch``: ``(pos_built, vel_tmp, int_tmp,
    best2)`` (``pos_built`` gets the new positions); ``verlet``: ``build_verlet``'s arrays and
    rate, ``(offsets, partners, row_base, row_end, need, room, rate)``. ``start`` and
    ``row_gap`` grow (by a quarter at least) when the grid outgrows them. Returns ``(start,
    row_gap, (x0, y0, size, nx, ny), verlet, scans)``, the arrays possibly new ones.
    """
    pos, vel, grp, rad, ids = robots
    pos_built, vel_tmp, int_tmp, best2 = scratch
    offsets, partners, row_base, row_end, need, room, rate = verlet
    n = pos.shape[0]
    bx0, by0, bx1, by1 = bounds_of_serial(pos, np.int64(CHUNK))
    nx, ny, x0, y0, size = grid_for(bx0, by0, bx1, by1, n, reach, np.int64(4))
    if start.shape[0] < nx * ny + 1:
        start = np.zeros(max(nx * ny + 1, int(1.25 * start.shape[0])), dtype=np.int64)
    cells = start[: nx * ny + 1]  # (the kernels bisect it: no stale tail)
    assign_cells_serial(pos, x0, y0, size, nx, ny, cell)
    counting_sort(cell, nx * ny, cells, order)
    permute_robots_serial(order, pos, vel, grp, rad, ids, pos_built, vel_tmp, int_tmp, best2)
    out = build_verlet(pos, cells, nx, ny, reach * reach, rate, offsets, partners, row_base,
                       row_end, need, room)  # fmt: skip
    if row_gap.shape[0] < ny:
        row_gap = np.zeros(max(ny, int(1.25 * row_gap.shape[0])))
    verlet = (offsets,) + out[:6]  # noqa: RUF005 (numba builds no starred tuple)
    return start, row_gap, (x0, y0, size, nx, ny), verlet, out[6]


class GroupStep(NamedTuple):
    """``run_steps``' groups: eq. 4's table of the ellipses and gains, the groups' record
    (``control.abstraction_kernels.GroupArrays``), and where each step's new ellipses and
    rates go before they are copied back."""

    table: np.ndarray  # (G, TABLE_COLUMNS): robot_kernels.group_table
    arrays: GroupArrays
    params_out: np.ndarray  # (G, 5)
    rates_out: np.ndarray  # (G, 5)


class StepLimits(NamedTuple):
    """The compiled step's scalars, by name: ``run_steps``' and ``robot_kernels.control_step``'s
    (built by ``Simulator.step_limits`` and in a batch's run)."""

    dt: float  # the time step
    max_speed: float  # the robots' speed and acceleration limits (0: none)
    max_accel: float
    r_max: float  # the largest robot radius
    cut2: float  # the largest repulsion range, squared
    half_skin: float  # how far a robot may move from its rebuild position before a rebuild
    sweeps: int  # the contact pass's sweeps at most
    stride: int  # stop after a step that is a multiple of it
    stop: bool  # stop on completion
    chunk: int  # robots per chunk of the integration pass
    # True and False, made in Python (or at run time in a batch): typed bool, not literals,
    # so that the kernels called here are compiled once for both callers.
    yes: bool
    no: bool


#: What ``run_steps`` stopped on.
RAN, REBUILD, STRIDE, COMPLETED, UNDECIDED_COMPLETION, INVALID, TRAFFIC = 0, 1, 2, 3, 4, 5, 6


@numba.njit(cache=True, error_model="numpy")
def run_steps(
    n_steps, robots, lists, scratch, limits, fstate, istate, groups, goal_terms, observer,
    walls, watch,
):  # fmt: skip  # pragma: no cover - compiled
    """Up to ``n_steps`` whole steps of the fused engine, serial, with no Python between them:
    the steps of ``Simulator.step`` and ``World``'s observers, in their order, on the serial
    kernels. Returns ``(steps made, why it stopped)``:

    * ``RAN``: all ``n_steps`` made;
    * ``REBUILD``: the next step needs a rebuild of the lists (nothing of it made yet);
    * ``STRIDE``: the last step made is a multiple of the stride (the caller records and
      samples it; it may also have completed the run);
    * ``COMPLETED``: the last step completed the run and the run stops on completion;
    * ``UNDECIDED_COMPLETION``: the last step's completion is too close to tell (the caller
      decides);
    * ``INVALID``: an ellipse is no longer valid (nothing of that step's groups was kept);
    * ``TRAFFIC``: the last step needs the traffic rules in Python (``sim.watch``): its
      observers have not run (the caller runs the rules, then them).

    ``robots``: the engine's robot arrays (``control.robot_kernels.RobotArrays``); ``lists``:
    the grid and the Verlet list; ``scratch``: the engine's scratch, ``(work, row_gap,
    contact, group_size)``: the integration pass's (``control.robot_kernels.StepScratch``), the
    pair passes' per row of cells, the contact pass's (``physics.ContactScratch``, its ``lst``
    the lists' ``cell``: the contact pass reads no cell of a list in cell order), the groups'
    sizes; ``limits``: a ``StepLimits`` (its last three, ``CHUNK``, True and False, come from
    Python so that the kernels called here are compiled for the argument types their Python
    callers give, not for literals: one compilation each);
    ``fstate`` (far, min pair distance, min intergroup gap) and ``istate`` (step, contacts,
    unresolved overlaps, lists valid, completion step or -1, contact corrections, safety
    changes, safety unmet, obstacle contacts) are read and written; ``groups``:
    a ``GroupStep``; ``goal_terms``: the uncoordinated attraction
    (``control.robot_kernels.GoalTerms``);
    ``observer``: ``observe_step``'s; ``walls``: ``(on, control.obstacles.WallTerms)``;
    ``watch``: a ``sim.watch.TrafficWatch``.
    """
    pos, vel, grp, rad, ids = robots
    start_all, cell, order, nx, ny, size, offsets, row_end, partners = lists
    work, row_gap_all, contact, group_size = scratch
    pos_built, acc, best2, flag = work.pos_built, work.acc, work.best2, work.flag
    chunks, extra, inside = work.chunks, work.extra, work.inside
    cons, ncons, loose = work.cons, work.ncons, work.loose
    dt, max_speed, max_accel, r_max = limits.dt, limits.max_speed, limits.max_accel, limits.r_max
    cut2, half_skin, sweeps = limits.cut2, limits.half_skin, limits.sweeps
    stride, stop, yes, no = limits.stride, limits.stop, limits.yes, limits.no
    table, arrays, p_out, r_out = groups.table, groups.arrays, groups.params_out, groups.rates_out
    params, rates, wp, n_wp = arrays.params, arrays.rates, arrays.waypoints, arrays.n_waypoints
    idx, arrived, coherence = arrays.waypoint_index, arrays.arrived, arrays.coherence
    seeking, goals, gain = goal_terms.on, goal_terms.goals, goal_terms.gain
    has_walls, wall_terms = walls
    start = start_all[: nx * ny + 1]
    row_gap = row_gap_all[:ny]
    cells = ListedCells(order=order, identity=yes, start=start, cellof=cell, nx=nx, ny=ny,
                        size=size)  # fmt: skip
    d_bound = max_speed * dt * (1.0 + 1e-9) if max_speed > 0 else np.inf
    n = pos.shape[0]
    for made in range(n_steps):
        ellipse_columns(params, table)
        if istate[3] == 0 or fstate[0] > half_skin:
            return made, REBUILD
        if seeking:
            goal_seeking_into(pos, grp, ids, goals, gain, extra)
        for parity in (0, 1):
            listed_pair_forces_serial(
                pos, grp, rad, start, nx, ny, offsets, row_end, partners, table, cut2, acc,
                best2, row_gap, parity, vel, cons, ncons, loose, dt, max_speed, max_accel,
            )  # fmt: skip
        if has_walls:
            wall_forces(pos, rad, wall_terms.walls, wall_terms.delta, wall_terms.k_rep, acc)
        control_step_serial(robots, table, limits, d_bound, work, seeking)
        coherence_into(inside, group_size, coherence)
        if n:
            min_d, gap, moved, nflag, far, changed, unmet = reduce_chunks(chunks, row_gap)
            istate[6] += changed
            istate[7] += unmet
            fstate[0] = far
            fstate[1] = min(fstate[1], min_d)
            fstate[2] = min(fstate[2], gap)
            flagged = moved <= d_bound
            stale = 2.0 * (r_max + far) > size * (1.0 - 1e-9)
            if stale or not flagged or nflag > 0:
                settings = ContactPass(r_max=r_max, moved=far, sweeps=sweeps, flagged=flagged,
                                       parallel=no)  # fmt: skip
                contacts, left, rebinned = resolve_listed_serial(robots, cells, flag, settings,
                                                                 contact)  # fmt: skip
                istate[1] += contacts
                istate[2] += left
                istate[5] += contacts > 0
                if rebinned:
                    istate[3] = 0
                elif contacts:
                    fstate[0] = max_distance_serial(pos, pos_built)
            if has_walls:
                hits = wall_contacts(pos, vel, rad, wall_terms.walls)
                istate[8] += hits
                if hits and istate[3] != 0:
                    fstate[0] = max_distance_serial(pos, pos_built)
        if watch.on:
            watch.before[:] = params
        if not advance_groups(arrays, dt, p_out, r_out):
            return made, INVALID
        params[:] = p_out
        rates[:] = r_out
        istate[0] += 1
        step = istate[0]
        if not quiet_step(watch, params, wp, n_wp, idx, arrived, step):
            return made + 1, TRAFFIC
        found = observe_step(
            pos, vel, grp, observer, step, istate[4] < 0, arrived, params, ids,
        )  # fmt: skip
        if found == UNDECIDED:
            return made + 1, UNDECIDED_COMPLETION
        if found == COMPLETE:
            istate[4] = step
        if step % stride == 0:
            return made + 1, STRIDE
        if found == COMPLETE and stop:
            return made + 1, COMPLETED
    return n_steps, RAN
