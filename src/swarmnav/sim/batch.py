"""Many small swarms run together: every run of a batch to its end in one compiled call.

A sweep's swarms are small (tens of robots): a step costs microseconds, and a run made step by
step from Python (``World.step``: a compiled stretch of steps, then Python to rebuild the lists,
record and sample) spends a good share of its time between the stretches. A ``Batch`` holds
many runs, each the fused engine of one scenario (its own seed, size, scenario variant and
method) with its observers, and ``Batch.run`` makes every step of every run in one compiled
call: the steps (``kernels.run_steps``), the rebuilds of the lists (``kernels.rebuild_lists``,
which ``Simulator`` runs too) and the series' samples, each run stopping at its own completion
or ``max_steps``.

The batch is a structure of arrays: the robots of every run in one set of arrays, the groups
of every run in another, the runs' settings in a third, with each run's offsets into them
(its run index). The compiled loop goes through the runs one after the other, each to its end,
on views of its own rows, with the cell and Verlet lists of the run being made: every
floating-point operation of a run is the one its engine would make alone, in the same order
(the same kernels on the same values, the same rebuilds at the same steps), so a run gives the
same bits batched or alone (tested). (Making the runs in turns instead, a step of each, round
after round, would give the same results, with every run's arrays out of the caches at each
turn.)

What the compiled loop cannot decide, a completion too close to tell in slot order
(``observers.UNDECIDED``) or an ellipse gone invalid, ends the run there with that status: the
caller runs it again alone (it is deterministic), where Python decides or raises.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.control.abstraction_kernels import GroupArrays, GroupGains, gains_rows
from swarmnav.control.obstacles import NO_WALLS
from swarmnav.control.robot_kernels import CHUNK_COLUMNS, GoalTerms, RobotArrays, StepScratch
from swarmnav.control.safety import MAX_CONSTRAINTS
from swarmnav.geometry.cells import CHUNK
from swarmnav.sim.engine import Simulator, StepCounts
from swarmnav.sim.kernels import (
    COMPLETED,
    INVALID,
    RAN,
    REBUILD,
    STRIDE,
    UNDECIDED_COMPLETION,
    GroupStep,
    StepLimits,
    rebuild_lists,
    run_steps,
)
from swarmnav.sim.observers import Observed, nearest_in_own_group, series_counts
from swarmnav.sim.physics import ContactScratch
from swarmnav.sim.watch import no_watch

#: A run's status after ``Batch.run``: made to its end, or left for the caller (see module);
#: or stopped half-way because the caller asked (``Batch.run``'s ``cancel``).
DONE, BROKEN = RAN, INVALID
CANCELLED = max(RAN, REBUILD, STRIDE, COMPLETED, UNDECIDED_COMPLETION, INVALID) + 1
#: Columns of a run's samples: robots inside their own ellipse, whose nearest neighbour is of
#: their own group (-1 for a single robot), in their goal region, congested; the mean speed.
SAMPLE_COLUMNS = ("inside", "nearest_own", "at_goal", "congested", "mean_speed")
#: A batch takes swarms below this size (the engine runs larger ones on threads).
MAX_ROBOTS = 1024

#: Every per-group float array a run is packed with: the groups' vectors, then their gains and
#: limits (a ``GroupGains`` of the controller's arrays of its fields' names).
GROUP_FLOATS = ("hold_left", "hold", "k3", "goal_gain", "coherence", *GroupGains._fields)


class RunOffsets(NamedTuple):
    """Where each run's rows are in a batch's packed arrays, ``(R + 1,)`` int64 each: run
    ``r``'s robots are the rows ``robots[r]:robots[r + 1]``, its groups and samples alike."""

    robots: NDArray[np.int64]
    groups: NDArray[np.int64]
    samples: NDArray[np.int64]


class BatchRobots(NamedTuple):
    """Every run's robots, one row each, in slot order (``(sum N, ...)``, run after run)."""

    pos: NDArray[np.float64]  # (N, 2)
    vel: NDArray[np.float64]  # (N, 2)
    rad: NDArray[np.float64]  # (N,)
    grp: NDArray[np.int64]  # (N,): each robot's group, within its run
    ids: NDArray[np.int64]  # (N,): each slot's robot
    outside: NDArray[np.int64]  # (N,): the observer's steps outside, without a break
    longest: NDArray[np.int64]  # (N,): and its longest such spell


class BatchGroups(NamedTuple):
    """Every run's groups, one row each (``(sum G, ...)``, run after run): the controller's
    state and settings and the observer's, as a run's ``GroupArrays``, ``GoalTerms`` and
    ``Observed`` take them."""

    table: NDArray[np.float64]  # (G, TABLE_COLUMNS): robot_kernels.group_table
    params: NDArray[np.float64]  # (G, 5): the ellipses
    rates: NDArray[np.float64]  # (G, 5): their rates
    goals: NDArray[np.float64]  # (G, 5): the goal regions (the observer's)
    seek_goals: NDArray[np.float64]  # (G, 5): where the uncoordinated attraction stops
    waypoints: NDArray[np.float64]  # (G, W, 5): padded to the batch's widest
    n_waypoints: NDArray[np.int64]  # (G,)
    waypoint_index: NDArray[np.int64]  # (G,)
    group_done: NDArray[np.int64]  # (G,): each group's completion step, -1 until it has one
    arrived: NDArray[np.bool_]  # (G,)
    hold_left: NDArray[np.float64]  # (G,)
    hold: NDArray[np.float64]  # (G,)
    k3: NDArray[np.float64]  # (G,): eq. 7's gain (zeros when the congestion term is off)
    goal_gain: NDArray[np.float64]  # (G,): the uncoordinated attraction's gain
    coherence: NDArray[np.float64]  # (G,)
    gains: GroupGains


class RunSettings(NamedTuple):
    """Each run's settings by name, ``(R,)`` arrays of a batch (a run's own, from
    ``Batch._pack``: NumPy scalars of these types, which ``pack_runs`` stacks)."""

    dt: NDArray[np.float64]  # StepLimits' (the engine's)
    max_speed: NDArray[np.float64]
    max_accel: NDArray[np.float64]
    r_max: NDArray[np.float64]
    cut2: NDArray[np.float64]
    half_skin: NDArray[np.float64]
    sweeps: NDArray[np.int64]
    stride: NDArray[np.int64]  # stop (and sample) after a step that is a multiple of it
    stop: NDArray[np.bool_]  # stop on completion
    slow: NDArray[np.float64]  # Observed's: the congestion speed
    kind: NDArray[np.int64]  # GOAL_REGION or SETTLED
    settled_speed: NDArray[np.float64]  # a settled completion's mean speed threshold
    settled_cohesion: NDArray[np.float64]  # and its fraction of robots inside
    congestion_on: NDArray[np.bool_]  # eqs. 5-7 on
    seeking: NDArray[np.bool_]  # the uncoordinated attraction on
    reach: NDArray[np.float64]  # the lists' reach (Simulator.list_reach)
    max_steps: NDArray[np.int64]  # the run's last step


class RunState(NamedTuple):
    """What each run keeps from step to step and hands back: ``run_steps``' counters (a row
    per run, ``Simulator.counters``), the congested robot-steps, the samples (rows
    ``RunOffsets.samples``, of ``SAMPLE_COLUMNS``) and how many were taken, and the status."""

    fstate: NDArray[np.float64]  # (R, 3)
    istate: NDArray[np.int64]  # (R, 9)
    congestion: NDArray[np.int64]  # (R,)
    samples: NDArray[np.float64]  # (S, 5)
    taken: NDArray[np.int64]  # (R,)
    status: NDArray[np.int64]  # (R,)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _block_sum(a, lo, hi):  # pragma: no cover - compiled
    # NumPy's sum of at most 128 values: eight lanes, then the rest in order.
    n = hi - lo
    if n < 8:
        res = -0.0
        for i in range(lo, hi):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = lo + 8
    end = hi - n % 8
    while i < end:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < hi:
        res += a[i]
        i += 1
    return res


@numba.njit(cache=True, error_model="numpy")
def pairwise_sum(a, lo, hi):  # pragma: no cover - compiled
    """``a[lo:hi].sum()`` as NumPy sums a contiguous float64 array: halves (cut at a multiple
    of 8) down to blocks of at most 128, each summed in eight lanes; the same bits (tested
    against NumPy). The halving runs on a stack of its own (numba cannot cache recursion)."""
    seg = np.empty((192, 3), dtype=np.int64)  # (lo, hi, 0: to sum | 1: to add up)
    vals = np.empty(64)
    top = 0
    nv = 0
    seg[0, 0], seg[0, 1], seg[0, 2] = lo, hi, 0
    top = 1
    while top:
        top -= 1
        s0, s1, kind = seg[top, 0], seg[top, 1], seg[top, 2]
        if kind == 1:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
            continue
        n = s1 - s0
        if n <= 128:
            vals[nv] = _block_sum(a, s0, s1)
            nv += 1
            continue
        n2 = n // 2
        n2 -= n2 % 8
        # Left half first, then the right, then their sum.
        seg[top, 0], seg[top, 1], seg[top, 2] = s0, s1, 1
        seg[top + 1, 0], seg[top + 1, 1], seg[top + 1, 2] = s0 + n2, s1, 0
        seg[top + 2, 0], seg[top + 2, 1], seg[top + 2, 2] = s0, s0 + n2, 0
        top += 3
    return vals[0]


@numba.njit(cache=True, error_model="numpy")
def _sample(pos, vel, grp, ids, goals, slow, params, speed, out):  # pragma: no cover - compiled
    # World's sample of the series (World._sample_compiled), as counts and the mean speed.
    n = pos.shape[0]
    inside, at_goal, congested = series_counts(pos, vel, grp, ids, goals, slow, params, speed)
    out[0] = inside
    out[1] = nearest_in_own_group(pos, grp) if n > 1 else -1
    out[2] = at_goal
    out[3] = congested
    out[4] = pairwise_sum(speed, np.int64(0), n) / n if n else 0.0


@numba.njit(cache=True, error_model="numpy")
def _run_one(r, offsets, robots, groups, settings, state, cancel, off):  # pragma: no cover
    # Run r of the batch to its completion or max_steps, on views of its rows (see Batch.run);
    # CANCELLED as soon as cancel[0] is set (looked at every stretch of steps).
    a, b = offsets.robots[r], offsets.robots[r + 1]
    g0, g1 = offsets.groups[r], offsets.groups[r + 1]
    n = b - a
    pos, vel = robots.pos[a:b], robots.vel[a:b]
    grp, ids = robots.grp[a:b], robots.ids[a:b]
    outside, longest = robots.outside[a:b], robots.longest[a:b]
    robot_rows = RobotArrays(pos=pos, vel=vel, grp=grp, rad=robots.rad[a:b], ids=ids)
    table, params, goals = groups.table[g0:g1], groups.params[g0:g1], groups.goals[g0:g1]
    gains = gains_rows(groups.gains, g0, g1)
    ng = g1 - g0
    hook = np.zeros((ng, 2))
    # Flags made at run time, not written as constants: typed bool, not Literal[bool], so
    # run_steps has the engine's signature. With two signatures, one compiled in a process
    # that had the other's callees from numba's cache, numba cached a library that crashed
    # when loaded (a sweep, then two runs of different scenarios).
    yes = offsets.robots.shape[0] > 0
    no = not yes
    s = settings
    arrays = GroupArrays(
        params=params,
        rates=groups.rates[g0:g1],
        waypoints=groups.waypoints[g0:g1],
        n_waypoints=groups.n_waypoints[g0:g1],
        waypoint_index=groups.waypoint_index[g0:g1],
        hold_left=groups.hold_left[g0:g1],
        hold=groups.hold[g0:g1],
        arrived=groups.arrived[g0:g1],
        hook=hook,
        has_hook=no,
        k3=groups.k3[g0:g1],
        congestion_on=s.congestion_on[r],
        dev=np.zeros((ng, 2)),
        gains=gains,
        coherence=groups.coherence[g0:g1],
    )
    steps_groups = GroupStep(table=table, arrays=arrays, params_out=np.empty((ng, 5)),
                             rates_out=np.empty((ng, 5)))  # fmt: skip
    seeking = s.seeking[r]
    goal_terms = GoalTerms(on=seeking, goals=groups.seek_goals[g0:g1],
                           gain=groups.goal_gain[g0:g1])  # fmt: skip
    observer = Observed(
        goals=goals, slow=s.slow[r], missing=np.zeros(ng, dtype=np.int64),
        group_done=groups.group_done[g0:g1], congestion=state.congestion[r : r + 1],
        kind=s.kind[r], speed=s.settled_speed[r], cohesion=s.settled_cohesion[r],
        outside=outside, longest=longest,
    )  # fmt: skip
    stop = s.stop[r]
    limits = StepLimits(
        dt=s.dt[r], max_speed=s.max_speed[r], max_accel=s.max_accel[r], r_max=s.r_max[r],
        cut2=s.cut2[r], half_skin=s.half_skin[r], sweeps=s.sweeps[r], stride=s.stride[r],
        stop=stop, chunk=np.int64(CHUNK), yes=yes, no=no,
    )  # fmt: skip
    max_steps = s.max_steps[r]
    reach = s.reach[r]
    # The engine's scratch as a new engine has it; the lists are made by the first rebuild.
    cell = np.zeros(n, dtype=np.int64)
    order = np.zeros(n, dtype=np.int64)
    pos_built = np.zeros((n, 2))
    best2 = np.full(n, np.inf)
    lst2 = np.zeros(n, dtype=np.int64)
    dvel = np.zeros((n, 2))
    extra = np.zeros((n if seeking else 0, 2))
    nc = max(1, (n + CHUNK - 1) // CHUNK)
    group_size = np.zeros(ng, dtype=np.int64)
    for k in range(n):
        group_size[grp[k]] += 1
    work = StepScratch(
        acc=np.zeros((n, 2)), best2=best2, extra=extra, pos_built=pos_built,
        flag=np.zeros(n, dtype=np.uint8), chunks=np.zeros((nc, CHUNK_COLUMNS)),
        cons=np.zeros((n, MAX_CONSTRAINTS, 3), dtype=np.float32),
        ncons=np.zeros(n, dtype=np.uint8), loose=np.full(n, np.inf, dtype=np.float32),
        inside=np.zeros((nc, ng), dtype=np.int64),
    )  # fmt: skip
    contact = ContactScratch(lst=cell, lst2=lst2, dpos=np.zeros((n, 2)), dvel=dvel,
                             hit=np.zeros(n, dtype=np.bool_))  # fmt: skip
    scratch = (work, np.zeros(1), contact, group_size)
    verlet = (np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int32),
              np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64),
              np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 4.0)  # fmt: skip
    start = np.zeros(2, dtype=np.int64)
    row_gap = scratch[1]
    size, nx, ny = 1.0, np.int64(1), np.int64(1)
    speed = np.zeros(n)
    fs, ist = state.fstate[r], state.istate[r]
    s0, s1 = offsets.samples[r], offsets.samples[r + 1]
    while ist[0] < max_steps:
        if cancel[0]:
            return CANCELLED
        lists = (start, cell, order, nx, ny, size, verlet[0], verlet[3], verlet[1])
        scratch = (scratch[0], row_gap) + scratch[2:]  # noqa: RUF005 (numba)
        _, why = run_steps(max_steps - ist[0], robot_rows, lists, scratch, limits, fs, ist,
                           steps_groups, goal_terms, observer, off[0], off[1])  # fmt: skip
        if why == REBUILD:
            start, row_gap, grid, verlet, _ = rebuild_lists(
                robot_rows, (pos_built, dvel, lst2, best2), cell, order, start, row_gap, verlet,
                reach,
            )  # fmt: skip
            size, nx, ny = grid[2], grid[3], grid[4]
            fs[0] = 0.0
            ist[3] = 1
            continue
        if why == UNDECIDED_COMPLETION or why == INVALID:
            return why
        if why == STRIDE:
            q = s0 + state.taken[r]
            if q < s1:
                _sample(pos, vel, grp, ids, goals, s.slow[r], params, speed, state.samples[q])
                state.taken[r] += 1
        if why == RAN or why == COMPLETED or (stop and ist[4] >= 0):
            break
    return DONE


# nogil: a sweep makes its batches on threads of one process (``experiments.sweep``), each
# thread in here at once; the loop touches only its own batch's arrays.
@numba.njit(cache=True, error_model="numpy", nogil=True)
def _run_all(offsets, robots, groups, settings, state, cancel, off):  # pragma: no cover
    # off: (walls, watch) for runs without obstacles or traffic rules (a batch has none).
    for r in range(offsets.robots.shape[0] - 1):
        state.status[r] = CANCELLED if cancel[0] else _run_one(
            r, offsets, robots, groups, settings, state, cancel, off
        )  # fmt: skip


class Packed(NamedTuple):
    """Runs packed for the compiled loop (``pack_runs``): its records, and the same arrays by
    the names of ``Batch._pack``'s rows (a write to one is a write to the other)."""

    offsets: RunOffsets
    robots: BatchRobots
    groups: BatchGroups
    settings: RunSettings
    state: RunState
    arrays: dict[str, np.ndarray]
    off: tuple  # (walls, watch): none (a batch's runs have no obstacles or traffic rules)


def fresh_counters() -> tuple[np.ndarray, np.ndarray]:
    """``run_steps``' ``fstate`` and ``istate`` of a run not yet begun: a new engine's
    ``StepCounts``, at step 0, its lists not yet built, no completion."""
    return StepCounts().compiled(step=0, far=0.0, valid=False, done=-1)


def pack_runs(packed: list[dict[str, Any]]) -> Packed:
    """The runs ``packed`` (each ``Batch._pack``'s rows of a run), one after the other in one
    set of arrays, as the compiled loop takes them (``run_packed``)."""
    sizes = np.array([[len(p["pos"]), len(p["table"]), len(p["samples"])] for p in packed])
    ro, go, so = (np.concatenate(([0], np.cumsum(sizes[:, k]))).astype(np.int64)
                  for k in range(3))  # fmt: skip
    c = {k: np.concatenate([p[k] for p in packed]) for k in packed[0]
         if k not in ("wp", "settings")}  # fmt: skip
    w = max(p["wp"].shape[1] for p in packed)
    wp = np.concatenate([np.pad(p["wp"], ((0, 0), (0, w - p["wp"].shape[1]), (0, 0)))
                         for p in packed])  # fmt: skip
    nr = len(packed)
    robots = BatchRobots(pos=c["pos"], vel=c["vel"], rad=c["rad"], grp=c["grp"], ids=c["ids"],
                         outside=c["outside"], longest=c["longest"])  # fmt: skip
    groups = BatchGroups(
        table=c["table"], params=c["params"], rates=c["rates"], goals=c["goals"],
        seek_goals=c["seek_goals"], waypoints=wp, n_waypoints=c["n_wp"],
        waypoint_index=c["idx"], group_done=c["group_done"], arrived=c["arrived"],
        hold_left=c["hold_left"], hold=c["hold"], k3=c["k3"], goal_gain=c["goal_gain"],
        coherence=c["coherence"], gains=GroupGains(*(c[k] for k in GroupGains._fields)),
    )  # fmt: skip
    # Each setting's column, of the type of the runs' NumPy scalars.
    settings = RunSettings(*map(np.array, zip(*(p["settings"] for p in packed), strict=True)))
    f0, i0 = fresh_counters()
    state = RunState(
        fstate=np.tile(f0, (nr, 1)), istate=np.tile(i0, (nr, 1)),
        congestion=c["congestion"], samples=c["samples"], taken=np.zeros(nr, dtype=np.int64),
        status=np.zeros(nr, dtype=np.int64),
    )  # fmt: skip
    return Packed(RunOffsets(ro, go, so), robots, groups, settings, state, c,
                  ((False, NO_WALLS), no_watch(1)))  # fmt: skip


def run_packed(p: Packed, cancel: NDArray[np.int64]) -> None:
    """Every run of ``p`` to its end (or ``cancel``), in one compiled call: each run's status
    in ``p.state.status``, its state in ``p``'s arrays."""
    _run_all(p.offsets, p.robots, p.groups, p.settings, p.state, cancel, p.off)


class Batch:
    """Runs of the fused engine to be made together (see the module).

    ``add`` each run (an engine that has made no step yet, its observer), ``run`` them all in
    one compiled call, then ``outcome`` hands each run back to its engine and observer.
    """

    def __init__(self) -> None:
        self._runs: list[tuple[Simulator, tuple, int, bool, int]] = []
        self._status: list[int] = []

    def __len__(self) -> int:
        return len(self._runs)

    @staticmethod
    def accepts(sim: Simulator) -> bool:
        """Whether ``sim`` can be batched: no step made yet, below ``MAX_ROBOTS`` robots, on
        one thread, without Python hooks."""
        return (sim.step_count == 0 and sim.n_robots < MAX_ROBOTS and sim.can_run_compiled()
                and sim.threads is None and not sim.parallel)  # fmt: skip

    def add(self, sim: Simulator, observer: Observed, stride: int, stop: bool,
            max_steps: int) -> int:  # fmt: skip
        """Add the run of ``sim`` with its observer (``observers.observe_step``'s arguments,
        updated by ``outcome``), sampled every ``stride`` steps, stopping on completion if
        ``stop``, at ``max_steps`` at the latest; returns its index."""
        if not self.accepts(sim):
            raise ValueError("a batched run needs a new engine on one thread, without hooks")
        self._runs.append((sim, observer, int(stride), bool(stop), int(max_steps)))
        return len(self._runs) - 1

    def run(self, cancel: np.ndarray | None = None) -> list[int]:
        """Make every step of every run in one compiled call; returns each run's status:
        ``DONE``, or ``UNDECIDED_COMPLETION`` / ``BROKEN`` for a run to make alone (see the module).
        ``cancel``: an int64 array of one element that another thread may set to stop the
        batch within a stretch of steps (the compiled call holds no GIL): the runs not made to
        their end are ``CANCELLED``, and hold nothing to hand back."""
        if cancel is None:
            cancel = np.zeros(1, dtype=np.int64)
        if not self._runs:
            return []
        packed = pack_runs([self._pack(*run) for run in self._runs])
        run_packed(packed, cancel)
        self._result = packed
        self._status = [int(x) for x in packed.state.status]
        return self._status

    @staticmethod
    def _pack(sim: Simulator, observer: Observed, stride: int, stop: bool, max_steps: int) -> dict:
        # One run's rows: the engine's robots and its controller's groups as they are now.
        ctl = sim.controller
        paths = ctl.paths
        robots, _, limits, groups, goal_terms = sim.compiled_args(stride, stop)
        o = observer
        k3 = groups.arrays.k3  # (zeros when the congestion term is off)
        out = {
            "pos": robots[0], "vel": robots[1], "grp": robots[2], "rad": robots[3],
            "ids": robots[4], "table": ctl.table, "params": groups.arrays.params,
            "rates": groups.arrays.rates,
            "goals": o.goals, "seek_goals": goal_terms.goals, "wp": paths.waypoints,
            "n_wp": paths.n_waypoints, "idx": paths.waypoint_index, "group_done": o.group_done,
            "arrived": paths.arrived, "outside": o.outside, "longest": o.longest,
            "congestion": o.congestion, "samples": np.zeros((max_steps // stride,
                                                             len(SAMPLE_COLUMNS))),
        }  # fmt: skip
        vectors = {"hold_left": paths.hold_left, "hold": paths.hold, "k3": k3,
                   "goal_gain": ctl.goal_gain, "coherence": ctl.coherence}  # fmt: skip
        vectors.update(ctl.group_gains._asdict())
        out.update({k: np.asarray(vectors[k], dtype=float) for k in GROUP_FLOATS})
        f, i, b = np.float64, np.int64, np.bool_  # (the types pack_runs stacks)
        out["settings"] = RunSettings(
            dt=f(limits.dt), max_speed=f(limits.max_speed), max_accel=f(limits.max_accel),
            r_max=f(limits.r_max), cut2=f(limits.cut2), half_skin=f(limits.half_skin),
            sweeps=i(limits.sweeps), stride=i(stride), stop=b(stop), slow=f(o.slow),
            kind=i(o.kind), settled_speed=f(o.speed), settled_cohesion=f(o.cohesion),
            congestion_on=b(groups.arrays.congestion_on), seeking=b(goal_terms.on),
            reach=f(sim.list_reach), max_steps=i(max_steps),
        )  # fmt: skip
        if not np.array_equal(robots[4], np.arange(len(robots[4]))):
            raise ValueError("a batched run starts from a new engine")
        return out

    def outcome(self, k: int) -> tuple[int | None, np.ndarray]:
        """Hand run ``k`` back to its engine and observer (robots, counters, ellipses and the
        waypoint bookkeeping, goal and congestion counts; the engine's lists are spent: a
        further step rebuilds them); returns its completion step (None if none) and its
        samples (``SAMPLE_COLUMNS``, one row per sample)."""
        sim, observer = self._runs[k][:2]
        packed = self._result
        cat, offsets, state = packed.arrays, packed.offsets, packed.state
        a, b = offsets.robots[k], offsets.robots[k + 1]
        g0, g1 = offsets.groups[k], offsets.groups[k + 1]
        sim.adopt_slots(*(cat[f][a:b] for f in ("pos", "vel", "grp", "rad", "ids")))
        ctl = sim.controller
        ctl.params, ctl.rates = cat["params"][g0:g1].copy(), cat["rates"][g0:g1].copy()
        paths = ctl.paths
        for mine, key in ((paths.waypoint_index, "idx"), (paths.arrived, "arrived"),
                          (paths.hold_left, "hold_left"),
                          (ctl.coherence, "coherence")):  # fmt: skip
            mine[:] = cat[key][g0:g1]
        observer.group_done[:] = cat["group_done"][g0:g1]
        observer.outside[:] = cat["outside"][a:b]
        observer.longest[:] = cat["longest"][a:b]
        observer.congestion[0] = cat["congestion"][k]
        ist = state.istate[k].copy()
        ist[3] = 0  # the batch's lists were its own
        done = sim.take_counters(state.fstate[k], ist)
        so = offsets.samples[k]
        return (None if done < 0 else done), state.samples[so : so + state.taken[k]]


__all__ = ["BROKEN", "CANCELLED", "DONE", "MAX_ROBOTS", "SAMPLE_COLUMNS", "UNDECIDED_COMPLETION",
           "Batch", "pairwise_sum"]  # fmt: skip
