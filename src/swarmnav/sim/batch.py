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

import numba
import numpy as np

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.control.abstraction_kernels import GroupArrays, GroupGains, gains_rows
from swarmnav.control.obstacles import NO_WALLS
from swarmnav.control.robot_kernels import CHUNK_COLUMNS, GoalTerms
from swarmnav.control.safety import MAX_CONSTRAINTS
from swarmnav.geometry.cells import CHUNK
from swarmnav.sim.engine import Simulator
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

#: The per-group arrays of a batch, in the order of ``Batch``'s group vectors; the groups'
#: gains and limits go as a ``GroupGains`` of the controller's arrays of its fields' names.
_GROUP_VECTORS = ("hold_left", "hold", "k3", "goal_gain", "coherence")
#: Every per-group float array a run is packed with.
GROUP_FLOATS = (*_GROUP_VECTORS, *GroupGains._fields)
#: A run's settings (floats, then integers), in the order of ``Batch``'s run vectors.
_RUN_FLOATS = ("dt", "max_speed", "max_accel", "r_max", "cut2", "half_skin", "slow", "c_speed",
               "c_cohesion", "reach")  # fmt: skip
_RUN_INTS = ("sweeps", "stride", "stop", "congestion_on", "seeking", "kind", "max_steps")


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
def _run_one(
    r, ro, go, so, r2, rad, ri, g2, wp, g1, gg, gi, arrived, rf, rn, fstate, istate, congestion,
    samples, taken, cancel, off,
):  # fmt: skip  # pragma: no cover - compiled
    # Run r of the batch to its completion or max_steps, on views of its rows (see Batch.run);
    # CANCELLED as soon as cancel[0] is set (looked at every stretch of steps).
    a, b = ro[r], ro[r + 1]
    g0, g1_ = go[r], go[r + 1]
    n = b - a
    pos, vel = r2[0][a:b], r2[1][a:b]
    grp, ids = ri[0][a:b], ri[1][a:b]
    outside, longest = ri[2][a:b], ri[3][a:b]
    rad_ = rad[a:b]
    robots = (pos, vel, grp, rad_, ids)
    table, params, rates, goals = g2[0][g0:g1_], g2[1][g0:g1_], g2[2][g0:g1_], g2[3][g0:g1_]
    seek_goals = g2[4][g0:g1_]  # where the uncoordinated attraction stops
    v = [x[g0:g1_] for x in g1]
    gains = gains_rows(gg, g0, g1_)
    n_wp, idx, group_done = gi[0][g0:g1_], gi[1][g0:g1_], gi[2][g0:g1_]
    ng = g1_ - g0
    hook = np.zeros((ng, 2))
    # Flags made at run time, not written as constants: typed bool, not Literal[bool], so
    # run_steps has the engine's signature. With two signatures, one compiled in a process
    # that had the other's callees from numba's cache, numba cached a library that crashed
    # when loaded (a sweep, then two runs of different scenarios).
    yes = ro.shape[0] > 0
    no = not yes
    arrays = GroupArrays(
        params=params,
        rates=rates,
        waypoints=wp[g0:g1_],
        n_waypoints=n_wp,
        waypoint_index=idx,
        hold_left=v[0],
        hold=v[1],
        arrived=arrived[g0:g1_],
        hook=hook,
        has_hook=no,
        k3=v[2],
        congestion_on=rn[3, r] != 0,
        dev=np.zeros((ng, 2)),
        gains=gains,
        coherence=v[4],
    )
    groups = GroupStep(table=table, arrays=arrays, params_out=np.empty((ng, 5)),
                       rates_out=np.empty((ng, 5)))  # fmt: skip
    seeking = rn[4, r] != 0
    goal_terms = GoalTerms(on=seeking, goals=seek_goals, gain=v[3])
    observer = Observed(
        goals=goals, slow=rf[6, r], missing=np.zeros(ng, dtype=np.int64), group_done=group_done,
        congestion=congestion[r : r + 1], kind=rn[5, r], speed=rf[7, r], cohesion=rf[8, r],
        outside=outside, longest=longest,
    )  # fmt: skip
    stride = rn[1, r]
    stop = rn[2, r] != 0
    # (rf's and rn's rows are _RUN_FLOATS' and _RUN_INTS' names.)
    limits = StepLimits(
        dt=rf[0, r], max_speed=rf[1, r], max_accel=rf[2, r], r_max=rf[3, r], cut2=rf[4, r],
        half_skin=rf[5, r], sweeps=rn[0, r], stride=stride, stop=stop, chunk=np.int64(CHUNK),
        yes=yes, no=no,
    )  # fmt: skip
    max_steps = rn[6, r]
    reach = rf[9, r]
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
    scratch = (pos_built, np.zeros((n, 2)), best2, np.zeros(n, dtype=np.uint8),
               np.zeros((nc, CHUNK_COLUMNS)), np.zeros(1), lst2, np.zeros((n, 2)), dvel,
               np.zeros(n, dtype=np.bool_), extra,
               np.zeros((n, MAX_CONSTRAINTS, 3), dtype=np.float32), np.zeros(n, dtype=np.uint8),
               np.full(n, np.inf, dtype=np.float32), np.zeros((nc, ng), dtype=np.int64),
               group_size)  # fmt: skip
    verlet = (np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int32),
              np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64),
              np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 4.0)  # fmt: skip
    start = np.zeros(2, dtype=np.int64)
    row_gap = scratch[5]
    size, nx, ny = 1.0, np.int64(1), np.int64(1)
    speed = np.zeros(n)
    fs, ist = fstate[r], istate[r]
    while ist[0] < max_steps:
        if cancel[0]:
            return CANCELLED
        lists = (start, cell, order, nx, ny, size, verlet[0], verlet[3], verlet[1])
        scratch = scratch[:5] + (row_gap,) + scratch[6:]  # noqa: RUF005 (numba)
        _, why = run_steps(max_steps - ist[0], robots, lists, scratch, limits, fs, ist, groups,
                           goal_terms, observer, off[0], off[1])  # fmt: skip
        if why == REBUILD:
            start, row_gap, grid, verlet, _ = rebuild_lists(
                robots, (pos_built, dvel, lst2, best2), cell, order, start, row_gap, verlet,
                reach,
            )  # fmt: skip
            size, nx, ny = grid[2], grid[3], grid[4]
            fs[0] = 0.0
            ist[3] = 1
            continue
        if why == UNDECIDED_COMPLETION or why == INVALID:
            return why
        if why == STRIDE:
            q = so[r] + taken[r]
            if q < so[r + 1]:
                _sample(pos, vel, grp, ids, goals, rf[6, r], params, speed, samples[q])
                taken[r] += 1
        if why == RAN or why == COMPLETED or (stop and ist[4] >= 0):
            break
    return DONE


# nogil: a sweep makes its batches on threads of one process (``experiments.sweep``), each
# thread in here at once; the loop touches only its own batch's arrays.
@numba.njit(cache=True, error_model="numpy", nogil=True)
def _run_all(
    ro, go, so, r2, rad, ri, g2, wp, g1, gg, gi, arrived, rf, rn, fstate, istate, congestion,
    samples, taken, status, cancel, off,
):  # fmt: skip  # pragma: no cover - compiled
    # off: (walls, watch) for runs without obstacles or traffic rules (a batch has none).
    for r in range(ro.shape[0] - 1):
        status[r] = CANCELLED if cancel[0] else _run_one(
            r, ro, go, so, r2, rad, ri, g2, wp, g1, gg, gi, arrived, rf, rn, fstate, istate,
            congestion, samples, taken, cancel, off,
        )  # fmt: skip


def group_vectors(cat: dict[str, np.ndarray]) -> tuple[tuple, GroupGains]:
    """The packed groups' vectors (``_GROUP_VECTORS``) and their ``GroupGains``, as
    ``_run_all`` takes them."""
    return tuple(cat[k] for k in _GROUP_VECTORS), GroupGains(*(cat[k] for k in GroupGains._fields))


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
        packed = [self._pack(*run) for run in self._runs]
        sizes = np.array([[len(p["pos"]), len(p["table"]), len(p["samples"])] for p in packed])
        ro, go, so = (np.concatenate(([0], np.cumsum(sizes[:, k]))).astype(np.int64)
                      for k in range(3))  # fmt: skip
        cat = {k: np.concatenate([p[k] for p in packed]) for k in packed[0] if k != "wp"}
        w = max(p["wp"].shape[1] for p in packed)
        wp = np.concatenate([np.pad(p["wp"], ((0, 0), (0, w - p["wp"].shape[1]), (0, 0)))
                             for p in packed])  # fmt: skip
        nr = len(packed)
        fstate = np.tile([0.0, np.inf, np.inf], (nr, 1))
        istate = np.tile(np.array([0, 0, 0, 0, -1, 0, 0, 0, 0], dtype=np.int64), (nr, 1))
        taken = np.zeros(nr, dtype=np.int64)
        status = np.zeros(nr, dtype=np.int64)
        args = (
            ro, go, so, (cat["pos"], cat["vel"]), cat["rad"],
            (cat["grp"], cat["ids"], cat["outside"], cat["longest"]),
            (cat["table"], cat["params"], cat["rates"], cat["goals"], cat["seek_goals"]),
            wp, *group_vectors(cat), (cat["n_wp"], cat["idx"], cat["group_done"]),
            cat["arrived"], cat["run_floats"].reshape(nr, -1).T.copy(),
            cat["run_ints"].reshape(nr, -1).T.copy(), fstate, istate, cat["congestion"],
            cat["samples"], taken, status, cancel, ((False, NO_WALLS), no_watch(1)),
        )  # fmt: skip
        _run_all(*args)
        self._result = (ro, go, so, cat, fstate, istate, taken)
        self._status = [int(x) for x in status]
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
        settings = {"dt": limits.dt, "max_speed": limits.max_speed,
                    "max_accel": limits.max_accel, "r_max": limits.r_max, "cut2": limits.cut2,
                    "half_skin": limits.half_skin, "slow": o.slow, "c_speed": o.speed,
                    "c_cohesion": o.cohesion, "reach": sim.list_reach,
                    "sweeps": limits.sweeps, "stride": stride, "stop": stop,
                    "congestion_on": groups.arrays.congestion_on, "seeking": goal_terms.on,
                    "kind": o.kind, "max_steps": max_steps}  # fmt: skip
        out["run_floats"] = np.array([settings[k] for k in _RUN_FLOATS], dtype=float)
        out["run_ints"] = np.array([settings[k] for k in _RUN_INTS], dtype=np.int64)
        if not np.array_equal(robots[4], np.arange(len(robots[4]))):
            raise ValueError("a batched run starts from a new engine")
        return out

    def outcome(self, k: int) -> tuple[int | None, np.ndarray]:
        """Hand run ``k`` back to its engine and observer (robots, counters, ellipses and the
        waypoint bookkeeping, goal and congestion counts; the engine's lists are spent: a
        further step rebuilds them); returns its completion step (None if none) and its
        samples (``SAMPLE_COLUMNS``, one row per sample)."""
        sim, observer = self._runs[k][:2]
        ro, go, so, cat, fstate, istate, taken = self._result
        a, b, g0, g1 = ro[k], ro[k + 1], go[k], go[k + 1]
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
        ist = istate[k].copy()
        ist[3] = 0  # the batch's lists were its own
        done = sim.take_counters(fstate[k], ist)
        return (None if done < 0 else done), cat["samples"][so[k] : so[k] + taken[k]]


__all__ = ["BROKEN", "CANCELLED", "DONE", "MAX_ROBOTS", "SAMPLE_COLUMNS", "UNDECIDED_COMPLETION",
           "Batch", "pairwise_sum"]  # fmt: skip
