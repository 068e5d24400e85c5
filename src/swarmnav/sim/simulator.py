"""The simulator: robots as structure-of-arrays, one step function, a recorder off the hot path.

A step, at fixed ``dt``:
1. every robot's control (eq. 4) against its own group's current ellipse;
2. optional extra accelerations (e.g. a method's own terms), from a hook;
3. the robots' double-integrator physics (semi-implicit Euler) and rigid-body contacts;
4. every group's abstraction controller (towards its current waypoint), plus optional
   group-level accelerations (the congestion forces of eq. 7), from a hook;
5. waypoint bookkeeping: a group moves to its next waypoint once within tolerance and after
   the hold time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav.control.abstraction import (
    MIN_SEMI_AXIS,
    AbstractionGains,
    clip_norm,
    config_error,
    integrate_abstraction,
    pd_accel,
)
from swarmnav.control.group import deviation_forces, deviation_forces_into
from swarmnav.control.robot import (
    control_step,
    ellipse_columns,
    group_table,
    listed_pair_forces,
    robot_control_reference,
)
from swarmnav.geometry.cells import (
    CHUNK,
    VerletList,
    _assign,
    _bounds,
    _counting_sort,
    _grid,
    n_chunks,
)
from swarmnav.geometry.ellipse import contains
from swarmnav.sim import physics

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RobotGains:
    """Gains of eq. 4 for the robots of one group."""

    k1: float = 3.0
    k2: float = 1.0
    gamma: float = 4.0
    delta: float = 0.6
    k_rep: float = 0.01


@dataclass(slots=True)
class GroupSpec:
    """One group at run time: its initial ellipse, its waypoints and its gains."""

    name: str
    ellipse: FloatArray
    waypoints: FloatArray  # (W, 5); the last is the group's final target
    robot_gains: RobotGains = field(default_factory=RobotGains)
    abstraction_gains: AbstractionGains = field(default_factory=AbstractionGains)
    hold: float = 0.0  # seconds to dwell at each waypoint before moving on
    position_tol: float = 0.1
    angle_tol: float = 0.05
    shape_tol: float = 0.05
    pass_factor: float = 5.0  # intermediate waypoints are passed within pass_factor x tolerance


@dataclass(frozen=True, slots=True)
class SimConfig:
    dt: float = 0.02
    max_speed: float = 1.0  # robots' speed limit (<= 0: none)
    max_accel: float = 10.0  # robots' acceleration limit (<= 0: none)
    contact_sweeps: int = 16
    engine: str = "numba"  # "numba" (cell lists, parallel) or "reference" (NumPy + cKDTree)


@dataclass(slots=True)
class SwarmState:
    """All robots, structure-of-arrays, and all groups' abstractions."""

    positions: FloatArray  # (N, 2)
    velocities: FloatArray  # (N, 2)
    group: NDArray[np.int64]  # (N,)
    radius: FloatArray  # (N,)
    params: FloatArray  # (G, 5) ellipses
    rates: FloatArray  # (G, 5) their time derivatives

    @property
    def n_robots(self) -> int:
        return len(self.positions)

    @property
    def n_groups(self) -> int:
        return len(self.params)


_ROBOT_FIELDS = ("positions", "velocities", "group", "radius")
#: The Verlet list's skin, as a fraction of the cutoff: the list holds the pairs closer than
#: (1 + VERLET_SKIN) x cutoff and is rebuilt once a robot has moved half the skin.
VERLET_SKIN = 0.5
_SLOT = {name: SwarmState.__dict__[name] for name in _ROBOT_FIELDS}


class _SyncedState(SwarmState):
    """The state the compiled engine hands out: robot arrays in the original robot order.

    Each robot array is gathered from the simulator's (cell-ordered) arrays when it is read and
    is out of date; whatever is read may be modified in place (or replaced) and is taken back
    before the next step.
    """

    __slots__ = ("_sim",)

    def __init__(self, sim: Simulator, base: SwarmState) -> None:
        self._sim = sim
        for name in _ROBOT_FIELDS:
            _SLOT[name].__set__(self, getattr(base, name))
        self.params = base.params
        self.rates = base.rates

    @property
    def n_robots(self) -> int:
        return self._sim._n


def _robot_property(name: str) -> property:
    def get(self: _SyncedState) -> np.ndarray:
        return self._sim._user_array(name)

    def put(self: _SyncedState, value: np.ndarray) -> None:
        _SLOT[name].__set__(self, value)
        self._sim._handed.add(name)
        self._sim._fresh.add(name)

    return property(get, put)


for _name in _ROBOT_FIELDS:
    setattr(_SyncedState, _name, _robot_property(_name))


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _gather(src, idx, out):  # pragma: no cover - compiled
    # out[k] = src[idx[k]], rows of 1-D or (N, 2) arrays.
    if src.ndim == 1:
        for k in numba.prange(idx.shape[0]):
            out[k] = src[idx[k]]
    else:
        for k in numba.prange(idx.shape[0]):
            j = idx[k]
            out[k, 0] = src[j, 0]
            out[k, 1] = src[j, 1]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _permute_robots(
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


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _gather_changes(src, idx, out):  # pragma: no cover - compiled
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


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _scatter(src, idx, out):  # pragma: no cover - compiled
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
def _reduce_chunks(chunks, row_gap):  # pragma: no cover - compiled
    # The per-chunk results of robot.control_step and the rows' gaps, reduced (exact: min,
    # max, integer sum).
    return (chunks[:, 0].min(), row_gap.min(), chunks[:, 1].max(), int(chunks[:, 2].sum()),
            chunks[:, 3].max())  # fmt: skip


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _max_distance(a, b):  # pragma: no cover - compiled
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


@numba.njit(cache=True, error_model="numpy", inline="always")
def _clip_norm(x, y, limit):  # pragma: no cover - compiled
    # abstraction.clip_norm for one row, the same arithmetic.
    n = math.hypot(x, y)
    scale = limit / (n if n > 0 else 1.0) if n > limit else 1.0
    return x * scale, y * scale


@numba.njit(cache=True, error_model="numpy")
def _group_step(
    params, rates, wp, n_wp, idx, hold_left, hold, arrived, hook, has_hook, k3, congestion,
    dev, kp, kd, max_accel, max_group_accel, max_speed, max_ang, max_shape, pos_tol, ang_tol,
    shape_tol, pass_factor, speed_tol, dt, p_out, r_out,
):  # fmt: skip  # pragma: no cover - compiled
    """Every group's abstraction step and waypoint bookkeeping, in one compiled loop.

    The arithmetic of ``Simulator.group_accel`` (eq. 7's congestion term, pd_accel, clip_norm),
    ``integrate_abstraction`` and the waypoint rule, group by group (tested equal to the NumPy
    version). False if the congestion term met an invalid ellipse.
    """
    if congestion:
        if not deviation_forces_into(params, k3, dev):
            return False
        if has_hook:
            for g in range(params.shape[0]):
                dev[g, 0] += hook[g, 0]
                dev[g, 1] += hook[g, 1]
        hook = dev
        has_hook = True
    half_pi = math.pi / 2
    for g in range(params.shape[0]):
        t = wp[g, min(idx[g], n_wp[g] - 1)]
        e0 = t[0] - params[g, 0]
        e1 = t[1] - params[g, 1]
        e2 = ((t[2] - params[g, 2]) + half_pi) % math.pi - half_pi
        e3 = t[3] - params[g, 3]
        e4 = t[4] - params[g, 4]
        a0 = kp[g] * e0 - kd[g] * rates[g, 0]
        a1 = kp[g] * e1 - kd[g] * rates[g, 1]
        a2 = kp[g] * e2 - kd[g] * rates[g, 2]
        a3 = kp[g] * e3 - kd[g] * rates[g, 3]
        a4 = kp[g] * e4 - kd[g] * rates[g, 4]
        a0, a1 = _clip_norm(a0, a1, max_accel[g])
        if has_hook:
            h0, h1 = _clip_norm(hook[g, 0], hook[g, 1], max_group_accel[g])
            a0 += h0
            a1 += h1
        # integrate_abstraction
        a0, a1 = _clip_norm(a0, a1, max_accel[g] + max_group_accel[g])
        v0 = rates[g, 0] + a0 * dt
        v1 = rates[g, 1] + a1 * dt
        v2 = rates[g, 2] + a2 * dt
        v3 = rates[g, 3] + a3 * dt
        v4 = rates[g, 4] + a4 * dt
        v0, v1 = _clip_norm(v0, v1, max_speed[g])
        v2 = min(max(v2, -max_ang[g]), max_ang[g])
        v3 = min(max(v3, -max_shape[g]), max_shape[g])
        v4 = min(max(v4, -max_shape[g]), max_shape[g])
        p0 = params[g, 0] + v0 * dt
        p1 = params[g, 1] + v1 * dt
        p2 = params[g, 2] + v2 * dt
        p3 = params[g, 3] + v3 * dt
        p4 = params[g, 4] + v4 * dt
        if p3 < MIN_SEMI_AXIS:
            p3 = MIN_SEMI_AXIS
            v3 = 0.0
        if p4 < MIN_SEMI_AXIS:
            p4 = MIN_SEMI_AXIS
            v4 = 0.0
        p_out[g, 0] = p0
        p_out[g, 1] = p1
        p_out[g, 2] = p2
        p_out[g, 3] = p3
        p_out[g, 4] = p4
        r_out[g, 0] = v0
        r_out[g, 1] = v1
        r_out[g, 2] = v2
        r_out[g, 3] = v3
        r_out[g, 4] = v4
        # Waypoints, on the new configuration (Simulator._advance_waypoints).
        last = idx[g] >= n_wp[g] - 1
        f = 1.0 if last else pass_factor[g]
        e0 = t[0] - p0
        e1 = t[1] - p1
        e2 = ((t[2] - p2) + half_pi) % math.pi - half_pi
        ok = (
            math.hypot(e0, e1) <= pos_tol[g] * f
            and abs(e2) <= ang_tol[g] * f
            and max(abs(t[3] - p3), abs(t[4] - p4)) <= shape_tol[g] * f
        )
        if ok and (last or hold[g] > 0):
            ok = math.hypot(v0, v1) <= speed_tol[g]
        if not ok:
            continue
        if hold_left[g] > 0:
            hold_left[g] -= dt
            continue
        if last:
            arrived[g] = True
        else:
            idx[g] += 1
            hold_left[g] = hold[g]
    return True


def assign_groups(positions: FloatArray, ellipses: FloatArray) -> tuple[NDArray[np.int64], int]:
    """Each robot's group: the first ellipse that contains it (METHOD.md §3).

    A robot inside no ellipse joins the one whose boundary is nearest in normalised distance;
    the number of such robots is returned so that it can be reported.
    """
    inside = np.stack([contains(positions, *e) for e in ellipses], axis=1)  # (N, G)
    group = np.argmax(inside, axis=1).astype(np.int64)
    outside = ~inside.any(axis=1)
    if outside.any():
        # Normalised radius r = sqrt((x/s)^2 + (y/t)^2): the ellipse whose r is smallest.
        norm = []
        for e in ellipses:
            c, sn = math.cos(e[2]), math.sin(e[2])
            dx, dy = positions[:, 0] - e[0], positions[:, 1] - e[1]
            lx, ly = c * dx + sn * dy, -sn * dx + c * dy
            norm.append(np.hypot(lx / e[3], ly / e[4]))
        group[outside] = np.argmin(np.stack(norm, axis=1)[outside], axis=1)
    return group, int(outside.sum())


class _Robots:
    """The compiled engine's robot arrays, in slot order (sorted by cell at each rebuild)."""

    __slots__ = ("grp", "ids", "pos", "rad", "vel")

    def __init__(self, n: int) -> None:
        self.pos = np.empty((n, 2))
        self.vel = np.empty((n, 2))
        self.grp = np.empty(n, dtype=np.int64)
        self.rad = np.empty(n)
        self.ids = np.empty(n, dtype=np.int64)

    def arrays(self) -> tuple[np.ndarray, ...]:
        return self.pos, self.vel, self.grp, self.rad, self.ids


class Simulator:
    """Steps a swarm. Hooks let higher layers add terms without touching the step itself.

    ``robot_hook(sim) -> (N, 2)`` adds to every robot's control before integration;
    ``group_hook(sim) -> (G, 2)`` adds to every group centre's acceleration. Eq. 7's
    congestion term is built in: ``congestion_gain`` (k3, one per group, or None for off) adds
    ``control.group.deviation_forces(params, k3)``, computed in the compiled group step; with a
    hook too, the two are summed before the ``max_group_accel`` limit.

    The compiled step (engine ``"numba"``), with no Python loop over robots, pairs or groups:

    1. when needed, a rebuild: a stable counting sort of the robots by cell (side
       ``(1 + VERLET_SKIN) * max(delta, 2 r_max)``), the robots' arrays permuted into that
       order (memory locality), and a Verlet list of the pairs closer than that side
       (``geometry.cells.VerletList``). It is needed on the first step, after positions
       were changed from outside, and once a robot has moved half the skin from where it was
       at the last rebuild (every pair now within delta was then within delta + skin);
    2. the repulsion (``robot.listed_pair_forces``): every listed pair within delta once, its
       force added to both robots (two parallel passes over alternate rows of cells);
    3. one parallel pass (``robot.control_step``): the rest of eq. 4, the integration in
       place, the contact flags, each robot's distance from its rebuild position;
    4. the contact pass (``physics.resolve_listed``) on the rebuild's cell list, visiting
       only the flagged robots (usually none or few). That list holds every overlapping pair
       as long as ``2 (r_max + largest distance from the rebuild positions) <= cell side``:
       with the defaults (side 0.9 m, r = 0.2 m) while that distance is <= 0.25 m, and it is
       rebuilt by 0.15 m. It is checked every sweep; the pass bins the robots afresh when it
       fails, and the lists are rebuilt on the next step;
    5. every group's abstraction and waypoints, in one compiled loop over groups.

    Every robot's forces are summed in an order fixed by the lists: the same seed gives the
    same trajectory bit for bit, whatever the number of threads; it matches the NumPy
    reference (engine ``"reference"``) to rounding.

    Since the robots are stored in cell order, ``sim.state`` hands out their arrays in the
    original order, gathered when read; what is read may be modified in place (or replaced) and
    is taken back before the next step. A ``SwarmState`` kept from before the run is not kept
    current: read ``sim.state``.
    """

    def __init__(
        self,
        state: SwarmState,
        groups: list[GroupSpec],
        config: SimConfig | None = None,
        robot_hook: Callable[[Simulator], FloatArray] | None = None,
        group_hook: Callable[[Simulator], FloatArray] | None = None,
        congestion_gain: ArrayLike | None = None,
    ) -> None:
        if len(groups) != state.n_groups:
            raise ValueError("one GroupSpec per group is needed")
        self.groups = groups
        self.config = config or SimConfig()
        if self.config.engine not in ("numba", "reference"):
            raise ValueError(f"unknown engine {self.config.engine!r}")
        self.robot_hook = robot_hook
        self.group_hook = group_hook
        self.congestion_gain = congestion_gain
        self.step_count = 0
        g = groups
        self._k1 = np.array([x.robot_gains.k1 for x in g], dtype=float)
        self._k2 = np.array([x.robot_gains.k2 for x in g], dtype=float)
        self._gamma = np.array([x.robot_gains.gamma for x in g], dtype=float)
        self._delta = np.array([x.robot_gains.delta for x in g], dtype=float)
        self._k_rep = np.array([x.robot_gains.k_rep for x in g], dtype=float)
        ag = [x.abstraction_gains for x in g]
        self._kp = np.array([a.kp for a in ag], dtype=float)
        self._kd = np.array([a.kd for a in ag], dtype=float)
        self._max_speed = np.array([a.max_speed for a in ag], dtype=float)
        self._max_accel = np.array([a.max_accel for a in ag], dtype=float)
        self._max_group_accel = np.array([a.max_group_accel for a in ag], dtype=float)
        self._max_ang = np.array([a.max_angular_speed for a in ag], dtype=float)
        self._max_shape = np.array([a.max_shape_rate for a in ag], dtype=float)
        # Waypoints padded into one (G, W, 5) array and the tolerances as (G,) arrays: the
        # waypoint bookkeeping is vectorised over groups.
        n_wp = np.array([len(x.waypoints) for x in g], dtype=np.int64)
        self._n_wp = n_wp
        self._wp = np.zeros((len(g), int(n_wp.max(initial=1)), 5))
        for gi, x in enumerate(g):
            self._wp[gi, : n_wp[gi]] = x.waypoints
        self._hold = np.array([x.hold for x in g], dtype=float)
        self._pos_tol = np.array([x.position_tol for x in g], dtype=float)
        self._ang_tol = np.array([x.angle_tol for x in g], dtype=float)
        self._shape_tol = np.array([x.shape_tol for x in g], dtype=float)
        self._pass = np.array([x.pass_factor for x in g], dtype=float)
        self._speed_tol = self._max_speed * 0.1
        self._rows = np.arange(len(g))
        self.waypoint_index = np.zeros(len(g), dtype=np.int64)
        self.hold_left = self._hold.copy()
        self.arrived = np.zeros(len(g), dtype=bool)
        self._p_out = np.empty((len(g), 5))
        self._r_out = np.empty((len(g), 5))
        self._no_hook = np.zeros((len(g), 2))
        self._dev = np.zeros((len(g), 2))
        self._no_k3 = np.zeros(len(g))  # stands for k3 when the term is off (one compiled form)
        # Accumulated measurements.
        self.rebuilds = 0  # of the compiled engine's cell and Verlet lists
        self.contacts = 0
        self.unresolved_overlaps = 0
        self.min_pair_distance = math.inf
        self.min_intergroup_gap = math.inf  # between robots of different groups, within delta
        self._table = group_table(
            state.params, self._k1, self._k2, self._gamma, self._delta, self._k_rep
        )
        #: Set to a dict to accumulate seconds per phase of the step (profiling; off by default).
        self.phase_times: dict[str, float] | None = None
        self._adopt(state)

    @property
    def congestion_gain(self) -> FloatArray | None:
        """Eq. 7's k3 per group, ``(G,)``, or None: no congestion term."""
        return self._k3

    @congestion_gain.setter
    def congestion_gain(self, value: ArrayLike | None) -> None:
        if value is None:
            self._k3 = None
            return
        k3 = np.asarray(value, dtype=float)
        if k3.ndim > 1 or (k3.ndim == 1 and len(k3) != len(self.groups)):
            raise ValueError(f"congestion_gain: expected one k3 per group ({len(self.groups)})")
        if not np.all(np.isfinite(k3)):
            raise ValueError("congestion_gain must be finite")
        self._k3 = np.ascontiguousarray(np.broadcast_to(k3, len(self.groups)))

    def _lap(self, phase: str, t0: float) -> float:
        t = time.perf_counter()
        if self.phase_times is not None:
            self.phase_times[phase] = self.phase_times.get(phase, 0.0) + t - t0
        return t

    # -- the robots' arrays ------------------------------------------------------------------
    def _adopt(self, state: SwarmState) -> None:
        """Take ``state`` as the swarm; set up the compiled engine's arrays and scratch."""
        self._state = state
        self._view: SwarmState = state
        n = len(state.positions)
        self._n = n
        self._set_radius(state.radius)
        if self.config.engine != "numba":
            return
        self._ensure_layout(state)
        # The robots' arrays, in the order of the cell list of the last rebuild (see the class
        # docstring), and the positions they had then.
        self._cur = _Robots(n)
        c = self._cur
        c.pos[:] = state.positions
        c.vel[:] = state.velocities
        c.grp[:] = state.group
        c.rad[:] = state.radius
        c.ids[:] = np.arange(n)
        self._pos_built = np.zeros((n, 2))
        # The cell list and the Verlet list of the last rebuild.
        self._cell = np.zeros(n, dtype=np.int64)
        self._order = np.zeros(n, dtype=np.int64)
        self._start = np.zeros(2, dtype=np.int64)
        self._verlet = VerletList(n)
        self._grid: tuple[float, float, float, int, int] = (0.0, 0.0, 1.0, 1, 1)
        self._far = 0.0  # largest distance of a robot from where it was at the last rebuild
        self._list_valid = False
        # F_r summed per slot by the pair passes (reset as they are read); scratch.
        self._acc = np.zeros((n, 2))
        self._best2 = np.full(n, np.inf)
        self._flag = np.zeros(n, dtype=np.uint8)
        self._hit = np.zeros(n, dtype=np.bool_)
        self._lst2 = np.zeros(n, dtype=np.int64)
        self._dpos = np.zeros((n, 2))
        self._dvel = np.zeros((n, 2))
        self._extra = np.zeros((0, 2))
        self._chunks = np.zeros((n_chunks(n), 4))
        self._row_gap = np.zeros(1)
        self._view = _SyncedState(self, state)
        self._fresh = set(_ROBOT_FIELDS)  # user-order arrays up to date
        self._handed: set[str] = set()  # user-order arrays read since the last step

    def _set_radius(self, radius: FloatArray) -> None:
        self._r_max = float(np.max(radius, initial=0))
        # The pair passes look at pairs closer than the largest delta; the Verlet list holds
        # the pairs closer than that plus the skin, and so does the cell list it is built on
        # (which the contact pass needs >= 2 r_max + twice the robots' displacement).
        self._cut2 = float(self._delta.max(initial=0)) ** 2
        cutoff = max(float(self._delta.max(initial=0)), 2.0 * self._r_max) or 1.0
        if cutoff != getattr(self, "_cell_cutoff", None):
            self._cell_cutoff = cutoff
            self._skin = VERLET_SKIN * cutoff
            self._list_valid = False

    @staticmethod
    def _ensure_layout(state: SwarmState) -> None:
        # The kernels want C-contiguous float64 / int64 arrays; same values either way.
        for name, dtype in (("positions", np.float64), ("velocities", np.float64),
                            ("group", np.int64), ("radius", np.float64)):  # fmt: skip
            a = getattr(state, name)
            if not (isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous):
                setattr(state, name, np.ascontiguousarray(a, dtype=dtype))

    @property
    def state(self) -> SwarmState:
        """The swarm, robots in their original order (see the class docstring)."""
        return self._view

    @state.setter
    def state(self, value: SwarmState) -> None:
        self._adopt(value)

    def _user_array(self, name: str) -> np.ndarray:
        arr = _SLOT[name].__get__(self._view)
        if name not in self._fresh:
            _scatter(self._internal(name), self._cur.ids, arr)
            self._fresh.add(name)
        self._handed.add(name)
        return arr

    def _internal(self, name: str) -> np.ndarray:
        c = self._cur
        return {"positions": c.pos, "velocities": c.vel, "group": c.grp, "radius": c.rad}[name]

    def _take_back(self) -> None:
        """Before a step: robot arrays handed out may have been modified; take them back."""
        for name in self._handed:
            user = _SLOT[name].__get__(self._view)
            mine = self._internal(name)
            if np.shape(user) != mine.shape:
                raise ValueError(f"state.{name} changed shape; build a new Simulator")
            user = np.ascontiguousarray(user, dtype=mine.dtype)
            if name == "positions":
                # Reading is not writing: only robots moved away from their rebuild positions
                # can spend the lists (the usual half-skin rule then decides).
                if _gather_changes(user, self._cur.ids, mine) and self._list_valid:
                    self._far = _max_distance(mine, self._pos_built)
                continue
            _gather(user, self._cur.ids, mine)
            if name == "radius":
                self._set_radius(self._cur.rad)
        self._handed.clear()

    def _rebuild(self) -> None:
        """Sort the robots by cell (in place: the arrays are permuted) and build the Verlet
        list on their positions (first step, after the positions were changed from outside,
        or once a robot has moved half the skin since the last rebuild)."""
        c = self._cur
        n = self._n
        reach = self._cell_cutoff + self._skin
        nx, ny, x0, y0, size = _grid(*_bounds(c.pos, CHUNK), n, reach, 4)
        if len(self._start) < nx * ny + 1:
            self._start = np.zeros(max(nx * ny + 1, int(1.25 * len(self._start))), np.int64)
        start = self._start[: nx * ny + 1]  # (the kernels bisect it: no stale tail)
        _assign(c.pos, x0, y0, size, nx, ny, self._cell)
        _counting_sort(self._cell, nx * ny, start, self._order)
        # Permute every robot array by the scratch of its type (acc and best2 are at rest).
        _permute_robots(self._order, c.pos, c.vel, c.grp, c.rad, c.ids, self._pos_built,
                        self._dvel, self._lst2, self._best2)  # fmt: skip
        self._verlet.build(c.pos, start, nx, ny, reach)
        self._grid = (float(x0), float(y0), float(size), int(nx), int(ny))
        if len(self._row_gap) < ny:
            self._row_gap = np.zeros(max(ny, int(1.25 * len(self._row_gap))))
        self._far = 0.0
        self._list_valid = True
        self.rebuilds += 1

    def memory_bytes(self) -> dict[str, int | float]:
        """Bytes held, per part: the state handed out, the engine's robot arrays (and the
        positions of the last rebuild), the cell and Verlet lists, and the scratch of a step
        (group-level arrays, O(G), included); ``bytes_per_robot`` is their sum over the number
        of robots. Nothing else is allocated per step except O(G) arrays."""
        st = self._view
        out: dict[str, int | float] = {
            "state": sum(_SLOT[f].__get__(st).nbytes for f in _ROBOT_FIELDS)
            + st.params.nbytes
            + st.rates.nbytes,
            "engine": 0,
            "cells": 0,
            "scratch": 0,
        }
        if self.config.engine == "numba":
            out["engine"] = sum(a.nbytes for a in self._cur.arrays()) + self._pos_built.nbytes
            out["cells"] = sum(a.nbytes for a in (self._cell, self._order, self._start))
            out["cells"] += self._verlet.nbytes
            scratch = [self._acc, self._best2, self._flag, self._hit, self._lst2, self._dpos,
                       self._dvel, self._extra, self._chunks, self._row_gap, self._table,
                       self._p_out, self._r_out]  # fmt: skip
            out["scratch"] = sum(a.nbytes for a in scratch)
        out["groups"] = sum(
            a.nbytes for a in (self._wp, self.waypoint_index, self.hold_left, self.arrived)
        )
        total = int(sum(out.values()))
        out["total"] = total
        out["bytes_per_robot"] = total / max(self._n, 1)
        return out

    # -- targets -----------------------------------------------------------------------------
    def current_targets(self) -> FloatArray:
        """Each group's current waypoint, ``(G, 5)``."""
        return self._wp[self._rows, np.minimum(self.waypoint_index, self._n_wp - 1)]

    def group_accel(self) -> FloatArray:
        """Every abstraction's acceleration, ``(G, 5)`` (the NumPy form of the group step).

        The PD law's centre acceleration is limited to ``max_accel`` first, so that the group
        forces of the hook (limited to ``max_group_accel``) are not swamped by a far goal.
        """
        s = self._view
        a = pd_accel(s.params, s.rates, self.current_targets(), self._kp, self._kd)
        a[:, :2] = clip_norm(a[:, :2], self._max_accel)
        if self._k3 is not None or self.group_hook is not None:
            extra = (np.zeros((len(self.groups), 2)) if self._k3 is None
                     else deviation_forces(s.params, self._k3))  # fmt: skip
            if self.group_hook is not None:
                extra = extra + self.group_hook(self)
            a[:, :2] += clip_norm(extra, self._max_group_accel)
        return a

    # -- the step ----------------------------------------------------------------------------
    def step(self) -> None:
        if self.config.engine == "numba":
            self._step_compiled()
        else:
            self._step_reference()
        t0 = time.perf_counter()
        if self.config.engine == "numba":
            self._group_step_compiled()
        else:
            self._group_step_numpy()
        self.step_count += 1
        self._lap("groups", t0)

    def _group_step_numpy(self) -> None:
        s = self._view
        cfg = self.config
        a = self.group_accel()
        s.params, s.rates = integrate_abstraction(
            s.params, s.rates, a, cfg.dt,
            self._max_speed, self._max_accel + self._max_group_accel, self._max_ang,
            self._max_shape,
        )  # fmt: skip
        self._advance_waypoints()

    def _group_step_compiled(self) -> None:
        s = self._view
        hook = self._no_hook
        if self.group_hook is not None:
            hook = np.ascontiguousarray(
                np.broadcast_to(self.group_hook(self), (len(self.groups), 2)), dtype=float
            )
        params = np.ascontiguousarray(s.params, dtype=float)
        rates = np.ascontiguousarray(s.rates, dtype=float)
        p_out, r_out = self._p_out, self._r_out
        k3 = self._no_k3 if self._k3 is None else self._k3
        if not _group_step(
            params, rates, self._wp, self._n_wp, self.waypoint_index, self.hold_left,
            self._hold, self.arrived, hook, self.group_hook is not None, k3,
            self._k3 is not None, self._dev, self._kp, self._kd, self._max_accel,
            self._max_group_accel, self._max_speed, self._max_ang, self._max_shape,
            self._pos_tol, self._ang_tol, self._shape_tol, self._pass, self._speed_tol,
            self.config.dt, p_out, r_out,
        ):  # fmt: skip
            raise ValueError("ellipse parameters must be finite with positive semi-axes")
        # The previous arrays become next step's outputs: a params array kept by a caller
        # would change under it, so hand out new ones (as integrate_abstraction does) instead.
        self._p_out, self._r_out = np.empty_like(p_out), np.empty_like(r_out)
        s.params, s.rates = p_out, r_out
        if s is not self._state:  # keep the SwarmState given at construction's groups current
            self._state.params, self._state.rates = p_out, r_out

    def _step_reference(self) -> None:
        s = self._state
        cfg = self.config
        u, min_d, gap_other = robot_control_reference(
            s.positions, s.velocities, s.group, s.radius, s.params,
            self._k1, self._k2, self._gamma, self._delta, self._k_rep,
        )  # fmt: skip
        self.min_pair_distance = min(self.min_pair_distance, min_d)
        self.min_intergroup_gap = min(self.min_intergroup_gap, gap_other)
        if self.robot_hook is not None:
            u += self.robot_hook(self)
        physics.integrate_reference(
            s.positions, s.velocities, u, cfg.dt, cfg.max_speed, cfg.max_accel
        )
        c, left = physics.resolve_contacts_reference(
            s.positions, s.velocities, s.radius, cfg.contact_sweeps
        )
        self.contacts += c
        self.unresolved_overlaps += left

    def _step_compiled(self) -> None:
        cfg = self.config
        t0 = time.perf_counter()
        self._take_back()
        extra, has_extra = self._extra, False
        if self.robot_hook is not None:
            # The hook sees the state at the start of the step, like the control law; its
            # rows are in robot order, which the kernel reads by robot id.
            extra = np.ascontiguousarray(
                np.broadcast_to(self.robot_hook(self), (self._n, 2)), dtype=np.float64
            )
            has_extra = True
        ellipse_columns(np.ascontiguousarray(self._view.params, dtype=float), self._table)
        t0 = self._lap("hook", t0)
        if not self._list_valid or self._far > 0.5 * self._skin:
            # A pair now within delta was within delta + skin at the rebuild while no robot
            # has moved more than half the skin since.
            self._rebuild()
        t0 = self._lap("rebuild", t0)
        c = self._cur
        _, _, size, nx, ny = self._grid
        start = self._start[: nx * ny + 1]
        row_gap = self._row_gap[:ny]
        v = self._verlet
        for parity in (0, 1):
            listed_pair_forces(
                c.pos, c.grp, c.rad, start, nx, ny, v.offsets, v.row_end, v.partners, self._table,
                self._cut2, self._acc, self._best2, row_gap, parity,
            )  # fmt: skip
        # No robot moves more than max_speed * dt: the contact flags assume it.
        d_bound = cfg.max_speed * cfg.dt * (1.0 + 1e-9) if cfg.max_speed > 0 else math.inf
        control_step(
            c.pos, c.vel, c.grp, c.rad, c.ids, self._acc, self._best2, self._table, extra,
            has_extra, cfg.dt, cfg.max_speed, cfg.max_accel, self._r_max, d_bound,
            self._pos_built, self._flag, self._chunks, CHUNK,
        )  # fmt: skip
        t0 = self._lap("control", t0)
        # The handed-out positions and velocities are out of date now (a hook may have read
        # them during the step): they are gathered again when read, and not taken back.
        self._fresh.difference_update(("positions", "velocities"))
        self._handed.difference_update(("positions", "velocities"))
        if not self._n:
            return
        min_d, gap, moved, nflag, self._far = _reduce_chunks(self._chunks, row_gap)
        self.min_pair_distance = min(self.min_pair_distance, min_d)
        self.min_intergroup_gap = min(self.min_intergroup_gap, gap)
        # The contact pass runs on the rebuild's cell list (robots still in its order). That
        # list holds every overlapping pair as long as 2 (r_max + far) <= cell side (with the
        # defaults 0.5 <= 0.72 while far <= half the skin); the pass checks it every sweep
        # and bins the robots afresh when it fails, which spends the list: rebuild then.
        flagged = moved <= d_bound
        stale = 2.0 * (self._r_max + self._far) > size * (1.0 - 1e-9)
        if stale or not flagged or nflag > 0:
            contacts, left, rebinned = physics.resolve_listed(
                c.pos, c.vel, c.rad, c.ids, self._order, True, start, self._cell, nx, ny, size,
                self._flag, flagged, self._r_max, self._far, cfg.contact_sweeps, self._cell,
                self._lst2, self._dpos, self._dvel, self._hit,
            )  # fmt: skip
            self.contacts += contacts
            self.unresolved_overlaps += left
            if rebinned:
                self._list_valid = False
            elif contacts:
                self._far = _max_distance(c.pos, self._pos_built)
        self._lap("contacts", t0)

    def _advance_waypoints(self) -> None:
        """Vectorised over groups: a group within tolerance of its waypoint (and slow enough
        where that is asked) first spends its hold time there, then moves on or has arrived."""
        s = self._view
        targets = self.current_targets()
        last = self.waypoint_index >= self._n_wp - 1
        f = np.where(last, 1.0, self._pass)
        e = config_error(s.params, targets)
        ok = (
            (np.hypot(e[:, 0], e[:, 1]) <= self._pos_tol * f)
            & (np.abs(e[:, 2]) <= self._ang_tol * f)
            & (np.abs(e[:, 3:]).max(axis=1, initial=0.0) <= self._shape_tol * f)
        )
        slow = np.hypot(s.rates[:, 0], s.rates[:, 1]) <= self._speed_tol
        ok &= slow | ~(last | (self._hold > 0))
        holding = ok & (self.hold_left > 0)
        self.hold_left[holding] -= self.config.dt
        go = ok & ~holding
        self.arrived |= go & last
        step = go & ~last
        self.waypoint_index[step] += 1
        self.hold_left[step] = self._hold[step]

    # -- measurements ------------------------------------------------------------------------
    def cohesion(self) -> float:
        """Fraction of robots inside their own group's ellipse now."""
        s = self.state
        e = s.params[s.group]
        inside = contains(s.positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])
        return float(inside.mean()) if len(inside) else 1.0

    def final_min_pair_distance(self) -> float:
        """Exact smallest distance between any two robots now (cKDTree, any range)."""
        from scipy.spatial import cKDTree

        if self.state.n_robots < 2:
            return math.inf
        d, _ = cKDTree(self.state.positions).query(self.state.positions, k=2)
        return float(d[:, 1].min())


class Recorder:
    """Keeps every ``stride``-th state: a copy, taken between steps (never inside one)."""

    def __init__(self, stride: int = 10) -> None:
        if stride < 1:
            raise ValueError("stride must be >= 1")
        self.stride = stride
        self.steps: list[int] = []
        self.positions: list[FloatArray] = []
        self.velocities: list[FloatArray] = []
        self.params: list[FloatArray] = []

    def maybe_record(self, sim: Simulator, force: bool = False) -> None:
        if force or sim.step_count % self.stride == 0:
            if self.steps and self.steps[-1] == sim.step_count:
                return
            self.steps.append(sim.step_count)
            self.positions.append(sim.state.positions.copy())
            self.velocities.append(sim.state.velocities.copy())
            self.params.append(sim.state.params.copy())

    def arrays(self, sim: Simulator) -> dict[str, np.ndarray]:
        """The recording as arrays, ready for ``numpy.savez``."""
        return {
            "steps": np.asarray(self.steps, dtype=np.int64),
            "time": np.asarray(self.steps, dtype=float) * sim.config.dt,
            "positions": np.asarray(self.positions),
            "velocities": np.asarray(self.velocities),
            "params": np.asarray(self.params),
            "group": sim.state.group.copy(),
            "radius": sim.state.radius.copy(),
        }
