"""The fused engine: a controller and double-integrator robots in one compiled step.

A step, at fixed ``dt``:
1. every robot's control (eq. 4) against its own group's current ellipse, plus the
   controller's own terms (the uncoordinated attraction) and an optional ``robot_hook``;
2. the robots' double-integrator physics (semi-implicit Euler) and rigid-body contacts;
3. the controller's ``advance``: every group's abstraction towards its current waypoint, with
   eq. 7's congestion forces, and the waypoint bookkeeping.

This is ``Controller.commands``, a double integrator and ``Controller.advance`` (what
``swarmnav.sim.loop.ControlLoop`` runs for any robots), with eq. 4 fused into the integration
pass and the robots kept in cell order: the form that runs a million robots.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

from swarmnav.control.controller import Controller
from swarmnav.control.obstacles import NO_WALLS as _NO_WALLS
from swarmnav.control.obstacles import WallTerms, wall_contacts, wall_forces
from swarmnav.control.robot_kernels import (
    CHUNK_COLUMNS,
    GoalTerms,
    RobotArrays,
    StepScratch,
    control_step,
    control_step_serial,
    ellipse_columns,
    goal_seeking_into,
    listed_pair_forces,
    listed_pair_forces_serial,
)
from swarmnav.control.safety import MAX_CONSTRAINTS
from swarmnav.geometry.cells import (
    CHUNK,
    VerletList,
    assign_cells,
    assign_cells_serial,
    bounds_of,
    bounds_of_serial,
    counting_sort,
    grid_for,
    n_chunks,
)
from swarmnav.geometry.ellipse import contains
from swarmnav.scenario import Implementation, Simulation
from swarmnav.sim import kernels, physics
from swarmnav.sim.state import ROBOT_FIELDS, SLOT, StateView, SwarmState
from swarmnav.sim.watch import TrafficWatch, no_watch

FloatArray = NDArray[np.float64]

_MOVED = ("positions", "velocities")  # the robot arrays a step changes

#: The Verlet list's skin, as a fraction of the cutoff: the list holds the pairs closer than
#: (1 + VERLET_SKIN) x cutoff and is rebuilt once a robot has moved half the skin.
VERLET_SKIN = 0.5
#: From this many robots on, the engine may run its kernels on threads (``ThreadChooser``);
#: below, a step is too short for threads to pay (waking them costs more than they save, and
#: on a busy machine a thread that is not scheduled at once stalls the step), and whole runs
#: go through the compiled loop (``run_compiled``).
PARALLEL_FROM = 1024

_PARALLEL = SimpleNamespace(
    bounds=bounds_of, assign=assign_cells, permute=kernels.permute_robots,
    gather=kernels.gather, gather_changes=kernels.gather_changes, scatter=kernels.scatter,
    max_distance=kernels.max_distance, pairs=listed_pair_forces, control=control_step,
)  # fmt: skip
_SERIAL = SimpleNamespace(
    bounds=bounds_of_serial, assign=assign_cells_serial, permute=kernels.permute_robots_serial,
    gather=kernels.gather_serial, gather_changes=kernels.gather_changes_serial,
    scatter=kernels.scatter_serial, max_distance=kernels.max_distance_serial,
    pairs=listed_pair_forces_serial, control=control_step_serial,
)  # fmt: skip


def uses_threads(n_robots: int) -> bool:
    """Whether the engine may run its kernels on threads for ``n_robots`` (``PARALLEL_FROM``)."""
    return n_robots >= PARALLEL_FROM


class ThreadChooser:
    """Keeps a run on threads only while threads pay, by timing both ways now and then.

    Threads start on. After ``first`` steps, and every ``every`` steps after that, the next
    ``probe`` steps run on one thread; the faster way (by mean step time over the last
    ``window`` steps of each, the other by ``margin`` or more) runs until the next probe. On a
    machine whose other core is busy, a step on two threads can take ten times a step on one:
    this keeps such a run no slower than on one thread. Results do not depend on the choice
    (the kernels and their serial twins give the same bits).
    """

    def __init__(
        self, first: int = 256, every: int = 1024, probe: int = 16, window: int = 64,
        margin: float = 0.9,
    ) -> None:  # fmt: skip
        self.parallel = True
        self.first, self.every, self.probe, self.margin = first, every, probe, margin
        self._times: dict[bool, deque[float]] = {True: deque(maxlen=window),
                                                 False: deque(maxlen=window)}  # fmt: skip
        self._steps = 0
        self._next_probe = first
        self._probe_left = 0
        #: How many times the choice changed.
        self.switches = 0

    def choose(self) -> bool:
        """Whether the next step runs on threads."""
        if self._probe_left == 0 and self._steps >= self._next_probe:
            self._probe_left = self.probe
        return self.parallel if self._probe_left == 0 else not self.parallel

    def steps_before_change(self) -> int:
        """Steps the current choice holds for at least (a probe's steps, or until one)."""
        if self._probe_left:
            return self._probe_left
        return max(1, self._next_probe - self._steps)

    def record(self, parallel: bool, seconds: float, steps: int = 1) -> None:
        """``steps`` steps took ``seconds``, on threads or not."""
        if steps <= 0:
            return
        self._steps += steps
        self._times[parallel].extend([seconds / steps] * min(steps, self._times[parallel].maxlen))
        if parallel == self.parallel or self._probe_left == 0:
            return
        self._probe_left = max(0, self._probe_left - steps)
        if self._probe_left:
            return
        mine, other = self._times[self.parallel], self._times[not self.parallel]
        if mine and other and sum(other) / len(other) < self.margin * sum(mine) / len(mine):
            self.parallel = not self.parallel
            self.switches += 1
        self._next_probe = self._steps + self.every


class _Robots:
    """The compiled engine's robot arrays, in slot order (sorted by cell at each rebuild)."""

    __slots__ = ("_record", "grp", "ids", "pos", "rad", "vel")

    def __init__(self, n: int) -> None:
        self.pos = np.empty((n, 2))
        self.vel = np.empty((n, 2))
        self.grp = np.empty(n, dtype=np.int64)
        self.rad = np.empty(n)
        self.ids = np.empty(n, dtype=np.int64)
        # The arrays are written and permuted in place, never replaced: one record serves
        # every step (made per call, it was half a microsecond of the step's Python).
        self._record = RobotArrays(pos=self.pos, vel=self.vel, grp=self.grp, rad=self.rad,
                                   ids=self.ids)  # fmt: skip

    def arrays(self) -> RobotArrays:
        """These arrays as the compiled kernels take them."""
        return self._record


class _StepArrays:
    """What a step works in beside the robots' arrays and the lists, kept from step to step
    (a step allocates nothing per robot): per slot, the pair passes' forces and nearest
    distances, the contact pass's flags and scratch, the safety layer's constraints; per chunk
    of slots, the reductions and the robots inside their ellipse per group; the groups' sizes.
    """

    __slots__ = ("acc", "best2", "chunks", "cons", "dpos", "dvel", "flag", "group_size", "hit",
                 "inside", "loose", "lst2", "ncons", "no_extra")  # fmt: skip

    def __init__(self, grp: NDArray[np.int64], n_groups: int, safety: bool) -> None:
        n = len(grp)
        # F_r summed per slot by the pair passes (reset as they are read); scratch.
        self.acc = np.zeros((n, 2))
        self.best2 = np.full(n, np.inf)
        self.flag = np.zeros(n, dtype=np.uint8)
        self.hit = np.zeros(n, dtype=np.bool_)
        self.lst2 = np.zeros(n, dtype=np.int64)
        self.dpos = np.zeros((n, 2))
        self.dvel = np.zeros((n, 2))
        self.no_extra = np.zeros((0, 2))  # eq. 4's extra terms when there are none
        self.chunks = np.zeros((n_chunks(n), CHUNK_COLUMNS))
        # The safety layer's constraints per slot (filled by the pair passes, read and reset
        # by the integration pass), and each chunk's robots inside their ellipse per group.
        self.cons = np.zeros((n if safety else 1, MAX_CONSTRAINTS, 3), dtype=np.float32)
        self.ncons = np.zeros(n, dtype=np.uint8)
        # Each slot's smallest loose slack (control.safety.stored_slack).
        self.loose = np.full(n, np.inf, dtype=np.float32)
        self.inside = np.zeros((n_chunks(n), n_groups), dtype=np.int64)
        self.group_size = np.bincount(grp, minlength=n_groups)

    def step_scratch(self, pos_built: FloatArray, extra: FloatArray) -> StepScratch:
        """The integration pass's scratch (``robot_kernels.control_step``), over these arrays,
        the rebuild's positions and eq. 4's extra terms (robot order)."""
        return StepScratch(
            acc=self.acc, best2=self.best2, extra=extra, pos_built=pos_built, flag=self.flag,
            chunks=self.chunks, cons=self.cons, ncons=self.ncons, loose=self.loose,
            inside=self.inside,
        )  # fmt: skip

    def contact_scratch(self, lst: NDArray[np.int64]) -> physics.ContactScratch:
        """The contact pass's scratch (``physics.resolve_listed``) over these arrays and
        ``lst`` (the lists' ``cell``, which a list in cell order does not need)."""
        return physics.ContactScratch(lst=lst, lst2=self.lst2, dpos=self.dpos, dvel=self.dvel,
                                      hit=self.hit)  # fmt: skip


class _NeighbourLists:
    """The cell list and the Verlet list of the last rebuild (``Simulator``, step 1): the
    robots' positions then, the grid, and whether the lists still hold every pair they must."""

    def __init__(self, n: int) -> None:
        self.pos_built = np.zeros((n, 2))  # each robot slot's position at the last rebuild
        self.cell = np.zeros(n, dtype=np.int64)
        self.order = np.zeros(n, dtype=np.int64)
        self.start = np.zeros(2, dtype=np.int64)
        self.verlet = VerletList(n)
        self.grid: tuple[float, float, float, int, int] = (0.0, 0.0, 1.0, 1, 1)
        self.far = 0.0  # largest distance of a robot from where it was at the last rebuild
        self.valid = False  # False: the next step rebuilds
        self.row_gap = np.zeros(1)  # scratch of the pair passes, one per row of cells
        #: The cell side before the skin (the largest delta, or a robot diameter if more),
        #: and the skin: a robot may move half of it before the lists are rebuilt.
        self.cutoff: float | None = None
        self.skin = 0.0

    def fit(self, cutoff: float) -> None:
        """Build the lists on ``cutoff`` from now on (the skin its ``VERLET_SKIN``): a new
        cutoff spends them."""
        if cutoff != self.cutoff:
            self.cutoff = cutoff
            self.skin = VERLET_SKIN * cutoff
            self.valid = False

    def spent(self) -> bool:
        """Whether the next step must rebuild: the lists are marked invalid, or a robot has
        moved half the skin (a pair now within delta was then within delta + skin while no
        robot had moved more than that)."""
        return not self.valid or self.far > 0.5 * self.skin

    @property
    def reach(self) -> float:
        """The side of the cells the lists are built on: the cutoff and the skin."""
        return self.cutoff + self.skin

    def compiled(self) -> tuple:
        """``kernels.run_steps``'s ``lists``: the grid and the Verlet list."""
        _, _, size, nx, ny = self.grid
        v = self.verlet
        return (self.start, self.cell, self.order, nx, ny, size, v.offsets, v.row_end,
                v.partners)  # fmt: skip

    def listed_cells(self) -> physics.ListedCells:
        """The contact pass's cell list (``physics.resolve_listed``): the rebuild's, the
        robots' arrays in its order."""
        _, _, size, nx, ny = self.grid
        return physics.ListedCells(order=self.order, identity=True,
                                   start=self.start[: nx * ny + 1], cellof=self.cell, nx=nx,
                                   ny=ny, size=size)  # fmt: skip

    def rebuild(self, robots: _Robots, scratch: tuple[np.ndarray, ...], k: SimpleNamespace) -> None:
        """Sort ``robots`` by cell (in place: their arrays, the rebuild positions and
        ``scratch``, a ``(N, 2)``, an int and a float array, are permuted) and build the
        Verlet list on their positions, with the kernels ``k`` (on threads or not)."""
        if k is _PARALLEL:
            self._rebuild_on_threads(robots, scratch, k)
            return
        v = self.verlet
        lists = (v.offsets, v.partners, v.row_base, v.row_end, v.need, v.room, v.rate)
        self.start, self.row_gap, grid, lists, scans = kernels.rebuild_lists(
            robots.arrays(), (self.pos_built, *scratch), self.cell, self.order, self.start,
            self.row_gap, lists, self.reach,
        )  # fmt: skip
        v.partners, v.row_base, v.row_end, v.need, v.room, v.rate = lists[1:]
        v.scans += scans
        self._rebuilt(*grid)

    def _rebuild_on_threads(
        self, robots: _Robots, scratch: tuple[np.ndarray, ...], k: SimpleNamespace
    ) -> None:
        # kernels.rebuild_lists' steps, with the parallel kernels.
        reach = self.reach
        nx, ny, x0, y0, size = grid_for(*k.bounds(robots.pos, CHUNK), len(robots.pos), reach, 4)
        if len(self.start) < nx * ny + 1:
            self.start = np.zeros(max(nx * ny + 1, int(1.25 * len(self.start))), np.int64)
        start = self.start[: nx * ny + 1]  # (the kernels bisect it: no stale tail)
        k.assign(robots.pos, x0, y0, size, nx, ny, self.cell)
        counting_sort(self.cell, nx * ny, start, self.order)
        k.permute(self.order, *robots.arrays(), self.pos_built, *scratch)
        self.verlet.build(robots.pos, start, nx, ny, reach, parallel=True)
        if len(self.row_gap) < ny:
            self.row_gap = np.zeros(max(ny, int(1.25 * len(self.row_gap))))
        self._rebuilt(x0, y0, size, nx, ny)

    def _rebuilt(self, x0: float, y0: float, size: float, nx: int, ny: int) -> None:
        self.grid = (float(x0), float(y0), float(size), int(nx), int(ny))
        self.far = 0.0
        self.valid = True


class _UserView:
    """The swarm in the users' robot order (``Simulator.state``, a ``StateView`` whose owner
    this is), while the engine keeps its robots in slot order (``_Robots``: robot ``ids[k]``
    at slot ``k``). An array read after the engine changed its own is scattered into the
    users' order first; an array read may have been written, so ``take_back`` gathers it back
    before the next step. ``params`` and ``rates`` are the controller's own."""

    def __init__(self, controller: Controller, kernels: Callable[[], SimpleNamespace]) -> None:
        self._controller = controller
        self._kernels = kernels  # the engine's kernels now (on threads or not)

    def adopt(self, state: SwarmState, robots: _Robots) -> None:
        """Hand out ``state``'s robot arrays (laid out for the kernels) over ``robots``."""
        self._robots = robots
        self.view = StateView(self)
        for name in ROBOT_FIELDS:
            SLOT[name].__set__(self.view, _layout(name, getattr(state, name)))
        self._fresh = set(ROBOT_FIELDS)  # user-order arrays up to date
        self._handed: set[str] = set()  # user-order arrays read since the last step

    @property
    def n_robots(self) -> int:
        return len(self._robots.ids)

    def _view_get(self, name: str) -> np.ndarray:
        if name == "params":
            return self._controller.params
        if name == "rates":
            return self._controller.rates
        arr = SLOT[name].__get__(self.view)
        if name not in self._fresh:
            self._kernels().scatter(self._internal(name), self._robots.ids, arr)
            self._fresh.add(name)
        self._handed.add(name)
        return arr

    def _view_set(self, name: str, value: np.ndarray) -> None:
        if name in ("params", "rates"):
            setattr(self._controller, name, np.asarray(value, dtype=float))
            return
        SLOT[name].__set__(self.view, value)
        self._handed.add(name)
        self._fresh.add(name)

    def _internal(self, name: str) -> np.ndarray:
        c = self._robots
        return {"positions": c.pos, "velocities": c.vel, "group": c.grp, "radius": c.rad}[name]

    def take_back(self, lists: _NeighbourLists) -> bool:
        """Before a step: robot arrays handed out may have been modified; take them back into
        the engine's. Moved robots update ``lists.far``; returns whether the radii were taken
        back (the engine's cutoff follows them)."""
        k = self._kernels()
        radius = False
        for name in self._handed:
            user = SLOT[name].__get__(self.view)
            mine = self._internal(name)
            if np.shape(user) != mine.shape:
                raise ValueError(f"state.{name} changed shape; build a new Simulator")
            user = np.ascontiguousarray(user, dtype=mine.dtype)
            if name == "positions":
                # Reading is not writing: only robots moved away from their rebuild positions
                # can spend the lists (the usual half-skin rule then decides).
                if k.gather_changes(user, self._robots.ids, mine) and lists.valid:
                    lists.far = k.max_distance(mine, lists.pos_built)
                continue
            k.gather(user, self._robots.ids, mine)
            radius = radius or name == "radius"
        self._handed.clear()
        return radius

    def moved(self) -> None:
        """The engine moved its robots: the handed-out positions and velocities are out of
        date, gathered again when read, and not taken back (what they held is superseded)."""
        self._fresh.difference_update(_MOVED)
        self._handed.difference_update(_MOVED)

    @property
    def nbytes(self) -> int:
        """Bytes of the robot arrays handed out."""
        return sum(SLOT[f].__get__(self.view).nbytes for f in ROBOT_FIELDS)


@dataclass(slots=True)
class StepCounts:
    """What the engine counts and measures over a run, summed (or the smallest) over its steps.

    ``compiled`` and ``take`` move it to and from the compiled loops' ``fstate`` and ``istate``
    (``kernels.run_steps``), with the step count and the neighbour lists' state beside it
    (``Simulator.counters`` and ``take_counters``).
    """

    #: Overlapping pairs the contact pass found, and the overlaps it left.
    contacts: int = 0
    unresolved_overlaps: int = 0
    #: Steps in which the contact pass had to push robots apart (the last resort).
    contact_corrections: int = 0
    #: Robot-steps whose velocity the safety layer changed, and those whose constraints it
    #: could not all meet.
    safety_changes: int = 0
    safety_unmet: int = 0
    #: Robot-steps a robot's disc had to be moved out of an obstacle.
    obstacle_contacts: int = 0
    #: Rebuilds of the cell and Verlet lists.
    rebuilds: int = 0
    #: The smallest distance between two robots within delta of each other, and between
    #: robots of different groups.
    min_pair_distance: float = math.inf
    min_intergroup_gap: float = math.inf

    def compiled(
        self, step: int, far: float, valid: bool, done: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """``kernels.run_steps``' ``fstate`` and ``istate``: these counts, with the step
        count, the lists' ``far`` and ``valid`` and the completion step ``done`` (or -1)."""
        fstate = np.array([far, self.min_pair_distance, self.min_intergroup_gap])
        istate = np.array([step, self.contacts, self.unresolved_overlaps, int(valid), done,
                           self.contact_corrections, self.safety_changes, self.safety_unmet,
                           self.obstacle_contacts], dtype=np.int64)  # fmt: skip
        return fstate, istate

    def take(self, fstate: np.ndarray, istate: np.ndarray) -> tuple[int, float, bool, int]:
        """Take back the counts of ``compiled``'s arrays after the compiled loops; returns the
        rest: ``(step count, far, valid, done)``."""
        step, self.contacts, self.unresolved_overlaps = (int(x) for x in istate[:3])
        (self.contact_corrections, self.safety_changes, self.safety_unmet,
         self.obstacle_contacts) = (int(x) for x in istate[5:9])  # fmt: skip
        self.min_pair_distance, self.min_intergroup_gap = float(fstate[1]), float(fstate[2])
        return step, float(fstate[0]), bool(istate[3]), int(istate[4])


class Simulator:
    """Steps a swarm: ``controller``'s hierarchy fused with double-integrator robots.

    ``state`` gives the robots (and the groups' ellipses and rates, which the controller takes
    over); ``simulation`` the time step and the robots' speed and acceleration limits.
    ``robot_hook(sim) -> (N, 2)`` adds to every robot's control before integration (it sees the
    state at the start of the step, like the control law). ``parallel`` forces the kernels on
    threads (True) or not (False); by default a swarm of ``PARALLEL_FROM`` robots or more runs
    on threads while they pay (``ThreadChooser``, in ``threads``), a smaller one on one thread.
    Results are the same bits either way.

    The compiled step, with no Python loop over robots, pairs or groups:

    1. when needed, a rebuild: a stable counting sort of the robots by cell (side
       ``(1 + VERLET_SKIN) * max(delta, 2 r_max)``), the robots' arrays permuted into that
       order (memory locality), and a Verlet list of the pairs closer than that side
       (``geometry.cells.VerletList``). It is needed on the first step, after positions
       were changed from outside, and once a robot has moved half the skin from where it was
       at the last rebuild (every pair now within delta was then within delta + skin);
    2. the repulsion (``robot_kernels.listed_pair_forces``): every listed pair within delta
       once, its force added to both robots (two passes over alternate rows of cells);
    3. one pass (``robot_kernels.control_step``): the rest of eq. 4, the integration in
       place, the contact flags, each robot's distance from its rebuild position;
    4. the contact pass (``physics.resolve_listed``) on the rebuild's cell list, visiting
       only the flagged robots (usually none or few). That list holds every overlapping pair
       as long as ``2 (r_max + largest distance from the rebuild positions) <= cell side``:
       with the defaults (side 0.9 m, r = 0.2 m) while that distance is <= 0.25 m, and it is
       rebuilt by 0.15 m. It is checked every sweep; the pass bins the robots afresh when it
       fails, and the lists are rebuilt on the next step;
    5. the controller's ``advance``, in one compiled call over groups.

    Every robot's forces are summed in an order fixed by the lists: the same seed gives the
    same trajectory bit for bit, whatever the number of threads; it matches the NumPy
    reference (``ControlLoop`` with the reference engine) to rounding.

    Since the robots are stored in cell order, ``sim.state`` hands out their arrays in the
    original order, gathered when read; what is read may be modified in place (or replaced) and
    is taken back before the next step. ``sim.state.params`` is the controller's.
    """

    #: A ``swarmnav.sim.protocol.FusedEngine``: compiled stretches of steps and observers.
    fused = True

    def __init__(
        self,
        state: SwarmState,
        controller: Controller,
        simulation: Simulation | None = None,
        robot_hook: Callable[[Simulator], FloatArray] | None = None,
        parallel: bool | None = None,
        walls: WallTerms | None = None,
    ) -> None:
        if controller.n_groups != state.n_groups:
            raise ValueError(
                f"the controller has {controller.n_groups} groups, the state {state.n_groups}"
            )
        if controller.implementation != Implementation.numba:
            raise ValueError("the fused engine runs compiled kernels: use a numba controller "
                             "(or ControlLoop for the reference engine)")  # fmt: skip
        self.controller = controller
        self.simulation = simulation or Simulation()
        cfg = self.simulation
        self.dt = float(cfg.dt)
        self.max_speed = float(cfg.max_speed)
        self.max_accel = float(cfg.max_accel)
        self.contact_sweeps = physics.CONTACT_SWEEPS
        self.robot_hook = robot_hook
        #: The map's obstacles (``control.obstacles.WallTerms``): their repulsion is added to
        #: eq. 4 and their contact pass follows the robots' own, both compiled.
        self.walls = walls
        self.step_count = 0
        #: The run's counts and smallest distances so far (``StepCounts``).
        self.counts = StepCounts()
        #: Set to a dict to accumulate seconds per phase of the step (profiling; off by default).
        self.phase_times: dict[str, float] | None = None
        self._forced_parallel = parallel
        self._extra_goal = np.zeros((0, 2))
        #: The robots in the users' order (``state``).
        self._user = _UserView(controller, lambda: self._k)
        controller.params = np.array(state.params, dtype=float)
        controller.rates = np.array(state.rates, dtype=float)
        self._adopt(state)

    # -- the robots' arrays ------------------------------------------------------------------
    @property
    def n_robots(self) -> int:
        return self._n

    @property
    def parallel(self) -> bool:
        """Whether the kernels run on threads now."""
        return self._k is _PARALLEL

    def slots(self) -> tuple[FloatArray, FloatArray, NDArray[np.int64], NDArray[np.int64]]:
        """The engine's own robot arrays, in its (cell) order: ``(positions, velocities,
        group, ids)``, robot ``ids[k]`` at slot ``k``. For compiled observers: read, do not
        write (and ``sync`` first if ``state`` was written to)."""
        c = self._cur
        return c.pos, c.vel, c.grp, c.ids

    def sync(self) -> None:
        """Take back what was written into ``state``'s robot arrays since the last step (as the
        next step would), so that the engine's own arrays are current."""
        self._take_back()

    def _adopt(self, state: SwarmState) -> None:
        """Take ``state`` as the swarm; set up the engine's arrays and scratch."""
        n = len(state.positions)
        self._n = n
        par = uses_threads(n) if self._forced_parallel is None else self._forced_parallel
        self._k = _PARALLEL if par else _SERIAL
        #: Chooses threads or not while the run goes (None: fixed).
        self.threads = ThreadChooser() if par and self._forced_parallel is None else None
        # The robots' arrays, in the order of the cell list of the last rebuild (see the class
        # docstring), and the positions they had then.
        self._cur = _Robots(n)
        c = self._cur
        self._user.adopt(state, c)
        c.pos[:] = state.positions
        c.vel[:] = state.velocities
        c.grp[:] = state.group
        c.rad[:] = state.radius
        c.ids[:] = np.arange(n)
        self._lists = _NeighbourLists(n)
        self._set_radius(c.rad)
        on = bool(np.any(self.controller.robot_gains.safety_rate > 0))
        self._work = _StepArrays(c.grp, self.controller.n_groups, safety=on)

    def _set_radius(self, radius: FloatArray) -> None:
        self._r_max = float(np.max(radius, initial=0))
        # The pair passes look at pairs closer than the largest delta; the Verlet list holds
        # the pairs closer than that plus the skin, and so does the cell list it is built on
        # (which the contact pass needs >= 2 r_max + twice the robots' displacement).
        delta = self.controller.robot_gains.delta
        self._cut2 = float(delta.max(initial=0)) ** 2
        self._lists.fit(max(float(delta.max(initial=0)), 2.0 * self._r_max) or 1.0)

    @property
    def state(self) -> SwarmState:
        """The swarm, robots in their original order (see the class docstring)."""
        return self._user.view

    @state.setter
    def state(self, value: SwarmState) -> None:
        if value.n_groups != self.controller.n_groups:
            raise ValueError("a new state must have the controller's number of groups")
        self.controller.params = np.array(value.params, dtype=float)
        self.controller.rates = np.array(value.rates, dtype=float)
        self._adopt(value)

    def _take_back(self) -> None:
        """Before a step: take back what was written into ``state``'s robot arrays."""
        if self._user.take_back(self._lists):
            self._set_radius(self._cur.rad)

    def _rebuild(self) -> None:
        """Rebuild the neighbour lists (first step, after the positions were changed from
        outside, or once a robot has moved half the skin since the last rebuild)."""
        # Every robot array permuted by the scratch of its type (acc and best2 are at rest).
        w = self._work
        self._lists.rebuild(self._cur, (w.dvel, w.lst2, w.best2), self._k)
        self.counts.rebuilds += 1

    def memory_bytes(self) -> dict[str, int | float]:
        """Bytes held, per part: the state handed out, the engine's robot arrays (and the
        positions of the last rebuild), the cell and Verlet lists, and the scratch of a step
        (group-level arrays, O(G), included); ``bytes_per_robot`` is their sum over the number
        of robots. Nothing else is allocated per step except O(G) arrays."""
        ctl, nl, w = self.controller, self._lists, self._work
        out: dict[str, int | float] = {
            "state": self._user.nbytes + ctl.params.nbytes + ctl.rates.nbytes,
            "engine": sum(a.nbytes for a in self._cur.arrays()) + nl.pos_built.nbytes,
            "cells": sum(a.nbytes for a in (nl.cell, nl.order, nl.start)) + nl.verlet.nbytes,
        }
        scratch = [w.acc, w.best2, w.flag, w.hit, w.lst2, w.dpos, w.dvel, w.no_extra,
                   self._extra_goal, w.chunks, nl.row_gap, w.cons, w.ncons, w.loose,
                   w.inside]  # fmt: skip
        out["scratch"] = sum(a.nbytes for a in scratch)
        p = ctl.paths
        out["groups"] = sum(
            a.nbytes for a in (p.waypoints, p.waypoint_index, p.hold_left, p.arrived, ctl.table)
        )
        total = int(sum(out.values()))
        out["total"] = total
        out["bytes_per_robot"] = total / max(self._n, 1)
        return out

    def _lap(self, phase: str, t0: float) -> float:
        t = time.perf_counter()
        if self.phase_times is not None:
            self.phase_times[phase] = self.phase_times.get(phase, 0.0) + t - t0
        return t

    # -- the step ----------------------------------------------------------------------------
    def step(self) -> None:
        """One step of every robot and every group."""
        chooser = self.threads
        if chooser is not None:
            par = chooser.choose()
            self._k = _PARALLEL if par else _SERIAL
            start = time.perf_counter()
        self._step_robots()
        t0 = time.perf_counter()
        ctl = self.controller
        ctl.advance_compiled(self.dt, ctl.hook_forces())
        self.step_count += 1
        self._lap("groups", t0)
        if chooser is not None:
            chooser.record(par, time.perf_counter() - start)

    def _robot_extra(self) -> tuple[FloatArray, bool]:
        """The terms added to eq. 4 (in robot order): the controller's own, then the hook's."""
        ctl = self.controller
        extra = None
        if ctl.goal_seeking:
            if self._extra_goal.shape != (self._n, 2):
                self._extra_goal = np.zeros((self._n, 2))
            c = self._cur
            goal_seeking_into(c.pos, c.grp, c.ids, ctl.seek_goals, ctl.goal_gain, self._extra_goal)
            extra = self._extra_goal
        if self.robot_hook is not None:
            hook = np.broadcast_to(self.robot_hook(self), (self._n, 2))
            # Summed from 0, as the terms are summed in the controller's commands.
            extra = (0 + hook) if extra is None else extra + hook
        if extra is None:
            return self._work.no_extra, False
        return np.ascontiguousarray(extra, dtype=np.float64), True

    def _step_robots(self) -> None:
        nl, w = self._lists, self._work
        t0 = time.perf_counter()
        self._take_back()
        extra, has_extra = self._robot_extra()
        ellipse_columns(np.ascontiguousarray(self.controller.params, dtype=float),
                        self.controller.table)  # fmt: skip
        t0 = self._lap("hook", t0)
        if nl.spent():
            self._rebuild()
        t0 = self._lap("rebuild", t0)
        c = self._cur
        k = self._k
        table = self.controller.table
        _, _, size, nx, ny = nl.grid
        start = nl.start[: nx * ny + 1]
        row_gap = nl.row_gap[:ny]
        v = nl.verlet
        for parity in (0, 1):
            k.pairs(
                c.pos, c.grp, c.rad, start, nx, ny, v.offsets, v.row_end, v.partners, table,
                self._cut2, w.acc, w.best2, row_gap, parity, c.vel, w.cons, w.ncons, w.loose,
                self.dt, self.max_speed, self.max_accel,
            )  # fmt: skip
        if self.walls is not None:
            wall_forces(c.pos, c.rad, self.walls.walls, self.walls.delta, self.walls.k_rep,
                        w.acc)  # fmt: skip
        # No robot moves more than max_speed * dt: the contact flags assume it.
        d_bound = self.max_speed * self.dt * (1.0 + 1e-9) if self.max_speed > 0 else math.inf
        k.control(c.arrays(), table, self.step_limits(), d_bound,
                  w.step_scratch(nl.pos_built, extra), has_extra)  # fmt: skip
        kernels.coherence_into(w.inside, w.group_size, self.controller.coherence)
        t0 = self._lap("control", t0)
        # The handed-out positions and velocities are out of date now (a hook may have read
        # them during the step): they are gathered again when read, and not taken back.
        self._user.moved()
        if not self._n:
            return
        min_d, gap, moved, nflag, nl.far, changed, unmet = kernels.reduce_chunks(w.chunks, row_gap)
        counts = self.counts
        counts.safety_changes += changed
        counts.safety_unmet += unmet
        counts.min_pair_distance = min(counts.min_pair_distance, min_d)
        counts.min_intergroup_gap = min(counts.min_intergroup_gap, gap)
        # The contact pass runs on the rebuild's cell list (robots still in its order). That
        # list holds every overlapping pair as long as 2 (r_max + far) <= cell side (with the
        # defaults 0.5 <= 0.72 while far <= half the skin); the pass checks it every sweep
        # and bins the robots afresh when it fails, which spends the list: rebuild then.
        flagged = moved <= d_bound
        stale = 2.0 * (self._r_max + nl.far) > size * (1.0 - 1e-9)
        if stale or not flagged or nflag > 0:
            settings = physics.ContactPass(r_max=self._r_max, moved=nl.far,
                                           sweeps=self.contact_sweeps, flagged=flagged,
                                           parallel=self.parallel)  # fmt: skip
            contacts, left, rebinned = physics.resolve_listed(
                c.arrays(), nl.listed_cells(), w.flag, settings, w.contact_scratch(nl.cell)
            )
            counts.contacts += contacts
            counts.unresolved_overlaps += left
            counts.contact_corrections += contacts > 0
            if rebinned:
                nl.valid = False
            elif contacts:
                nl.far = k.max_distance(c.pos, nl.pos_built)
        if self.walls is not None:
            hits = wall_contacts(c.pos, c.vel, c.rad, self.walls.walls)
            counts.obstacle_contacts += hits
            if hits and nl.valid:
                nl.far = k.max_distance(c.pos, nl.pos_built)
        self._lap("contacts", t0)

    # -- many steps at once ------------------------------------------------------------------
    def can_run_compiled(self) -> bool:
        """Whether ``run_compiled`` applies: no Python hook."""
        return self.robot_hook is None and self.controller.group_hook is None

    def wants_compiled(self) -> bool:
        """Whether the next steps are best made by ``run_compiled`` (one thread) rather than by
        ``step`` (threads)."""
        if not self.can_run_compiled():
            return False
        return not self.parallel if self.threads is None else not self.threads.choose()

    def run_compiled(
        self,
        n: int,
        observer: tuple,
        stride: int,
        stop: bool,
        completion_step: int | None,
        watch: TrafficWatch | None = None,
    ) -> tuple[int, int, int | None]:
        """Up to ``n`` steps in compiled loops (``sim.kernels.run_steps``), the lists rebuilt
        between them as needed; returns ``(steps made, why it stopped, completion step)``.
        ``watch``: the traffic rules' quiet steps (``sim.watch``), if there are any rules.

        ``observer``: ``sim.observers.observe_step``'s arguments (goal regions, congestion
        speed, scratch, each group's completion step, the congestion count, the completion
        test's kind and thresholds), updated in place; ``stride``: stop after a step that is a
        multiple of it (its observers are the caller's); ``stop``: stop on completion.
        """
        if not self.can_run_compiled():
            raise ValueError("run_compiled needs an engine without Python hooks")
        if self.threads is not None:
            n = min(n, self.threads.steps_before_change())
        begin = time.perf_counter()
        kept = self._k
        self._k = _SERIAL  # a rebuild between the loops runs on one thread too
        robots, scratch, limits, groups, goal_terms = self.compiled_args(stride, stop)
        params, rates = groups.arrays.params, groups.arrays.rates
        walls = (True, self.walls) if self.walls is not None else (False, _NO_WALLS)
        if watch is None:
            watch = no_watch(self.controller.n_groups)
        done = -1 if completion_step is None else int(completion_step)
        made, status = 0, kernels.RAN
        while made < n:
            fstate, istate = self.counters(done)
            got, status = kernels.run_steps(n - made, robots, self._lists.compiled(),
                                            (scratch[0], self._lists.row_gap, *scratch[2:]),
                                            limits, fstate, istate, groups, goal_terms,
                                            observer, walls, watch)  # fmt: skip
            made += got
            done = self.take_counters(fstate, istate)
            if status != kernels.REBUILD:
                break
            self._rebuild()
        self._k = kept
        self.controller.params, self.controller.rates = params, rates
        if self.threads is not None:
            self.threads.record(False, time.perf_counter() - begin, made)
        if status == kernels.INVALID:
            raise ValueError("ellipse parameters must be finite with positive semi-axes")
        return made, status, None if done < 0 else done

    def compiled_args(self, stride: int, stop: bool) -> tuple[tuple, ...]:
        """``kernels.run_steps``'s arguments that stay for a stretch of steps: ``(robots,
        scratch, limits, groups, goal_terms)`` (the lists, the counters and the observer are
        the caller's). ``groups`` holds copies of the controller's ellipses and rates (at 1
        and 2), which the steps advance in place: the caller hands them back to the
        controller. (``scratch[1]``, the rows' gaps, is replaced when a rebuild grows it.)"""
        self._take_back()
        ctl, w = self.controller, self._work
        params = np.array(ctl.params, dtype=float)
        rates = np.array(ctl.rates, dtype=float)
        groups = kernels.GroupStep(table=ctl.table, arrays=ctl.group_arrays(params, rates, None),
                                   params_out=np.empty_like(params),
                                   rates_out=np.empty_like(rates))  # fmt: skip
        if ctl.goal_seeking and self._extra_goal.shape != (self._n, 2):
            self._extra_goal = np.zeros((self._n, 2))
        extra = self._extra_goal if ctl.goal_seeking else w.no_extra
        goal_terms = GoalTerms(on=ctl.goal_seeking, goals=ctl.seek_goals, gain=ctl.goal_gain)
        c = self._cur
        nl = self._lists
        limits = self.step_limits(stride, stop)
        scratch = (w.step_scratch(nl.pos_built, extra), nl.row_gap, w.contact_scratch(nl.cell),
                   w.group_size)  # fmt: skip
        # The handed-out positions and velocities will be out of date.
        self._user.moved()
        return c.arrays(), scratch, limits, groups, goal_terms

    def step_limits(self, stride: int = 1, stop: bool = False) -> kernels.StepLimits:
        """The compiled step's scalars now (``kernels.StepLimits``), for ``run_steps`` (which
        stops after a step that is a multiple of ``stride``, and on completion if ``stop``) and
        for the integration pass (``robot_kernels.control_step``), which reads the time step,
        the robots' limits, the largest radius and ``CHUNK``."""
        return kernels.StepLimits(
            dt=self.dt, max_speed=self.max_speed, max_accel=self.max_accel, r_max=self._r_max,
            cut2=self._cut2, half_skin=0.5 * self._lists.skin, sweeps=self.contact_sweeps,
            stride=int(stride), stop=bool(stop), chunk=CHUNK, yes=True, no=False,
        )  # fmt: skip

    def adopt_slots(
        self, pos: FloatArray, vel: FloatArray, grp: NDArray[np.int64], rad: FloatArray,
        ids: NDArray[np.int64],
    ) -> None:  # fmt: skip
        """Take the robots in slot order (robot ``ids[k]`` at slot ``k``), as a batch of runs
        leaves them (``sim.batch``); the lists are spent (the next step rebuilds them)."""
        c = self._cur
        c.pos[:], c.vel[:], c.grp[:], c.rad[:], c.ids[:] = pos, vel, grp, rad, ids
        self._user.moved()
        self._lists.valid = False

    @property
    def list_reach(self) -> float:
        """The side of the cells the neighbour lists are built on (a batch's runs rebuild
        theirs with it)."""
        return self._lists.reach

    def counters(self, done: int) -> tuple[np.ndarray, np.ndarray]:
        """``kernels.run_steps``' ``fstate`` and ``istate`` now (``done``: the completion
        step, or -1): ``StepCounts.compiled``."""
        nl = self._lists
        return self.counts.compiled(self.step_count, nl.far, nl.valid, done)

    def take_counters(self, fstate: np.ndarray, istate: np.ndarray) -> int:
        """Take back ``kernels.run_steps``' counters; returns the completion step (or -1)."""
        nl = self._lists
        self.step_count, nl.far, nl.valid, done = self.counts.take(fstate, istate)
        return done

    # -- what every engine reports (``protocol.Engine``), kept in ``counts`` -------------------
    @property
    def contacts(self) -> int:
        """Overlapping pairs the contact pass found, summed over steps."""
        return self.counts.contacts

    @property
    def contact_corrections(self) -> int:
        """Steps in which the contact pass had to push robots apart."""
        return self.counts.contact_corrections

    @property
    def unresolved_overlaps(self) -> int:
        """Overlaps the contact pass left, summed over steps."""
        return self.counts.unresolved_overlaps

    @property
    def safety_changes(self) -> int:
        """Robot-steps whose velocity the safety layer changed."""
        return self.counts.safety_changes

    @property
    def safety_unmet(self) -> int:
        """Robot-steps whose safety constraints could not all be met."""
        return self.counts.safety_unmet

    @property
    def min_pair_distance(self) -> float:
        """The smallest distance seen between two robots within delta of each other."""
        return self.counts.min_pair_distance

    @property
    def min_intergroup_gap(self) -> float:
        """The smallest distance seen between robots of different groups, within delta."""
        return self.counts.min_intergroup_gap

    # -- measurements ------------------------------------------------------------------------
    @property
    def arrived(self) -> NDArray[np.bool_]:
        """Which groups have arrived at their last waypoint (the controller's)."""
        return self.controller.paths.arrived

    def cohesion(self) -> float:
        """Fraction of robots inside their own group's ellipse now."""
        return cohesion(self.state)

    def final_min_pair_distance(self) -> float:
        """Exact smallest distance between any two robots now (cKDTree, any range)."""
        return min_pair_distance(self.state.positions)


def _layout(name: str, a: np.ndarray) -> np.ndarray:
    # The kernels want C-contiguous float64 / int64 arrays; same values either way.
    dtype = np.int64 if name == "group" else np.float64
    if isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=dtype)


def cohesion(state: SwarmState) -> float:
    """Fraction of robots inside their own group's ellipse."""
    e = state.params[state.group]
    inside = contains(state.positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])
    return float(inside.mean()) if len(inside) else 1.0


def min_pair_distance(positions: FloatArray) -> float:
    """Exact smallest distance between any two of ``positions`` (cKDTree, any range)."""
    from scipy.spatial import cKDTree

    if len(positions) < 2:
        return math.inf
    d, _ = cKDTree(positions).query(positions, k=2)
    return float(d[:, 1].min())
