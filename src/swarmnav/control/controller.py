"""The paper's hierarchy as one object: a controller separate from the robots it drives.

A ``Controller`` holds every group's abstraction (its ellipse, the ellipse's rates, its
waypoints and their bookkeeping) and the gains of both levels. It advances the abstractions
itself (``advance``: eq. 7's congestion forces, the PD laws towards the waypoints, their limits),
and, given measured robot positions and velocities, returns each robot's command
(``commands``: eq. 4's acceleration against its own group's ellipse, and the method's own
terms). It never integrates a robot: whatever moves the robots (swarmnav's double integrator,
a differential-drive model, a fleet of real robots) takes the commands and reports back.

Loop, for any robots::

    u = controller.commands(positions, velocities, group, radius)
    robots.apply(u, dt)                # the robots' own business
    controller.advance(dt)

The engine for large swarms (``swarmnav.sim.engine.Simulator``) runs the same controller fused
with a double integrator: the same ``advance``, and eq. 4 computed inside the integration pass.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav.control.abstraction import (
    advance_waypoints,
    clip_norm,
    integrate_abstraction,
    pd_accel,
)
from swarmnav.control.abstraction_kernels import (
    GroupArrays,
    GroupGains,
    advance_groups,
    wait_factor,
)
from swarmnav.control.group_kernels import deviation_forces
from swarmnav.control.robot import (
    RobotLawGains,
    SensedPairs,
    goal_seeking,
    robot_control_reference,
)
from swarmnav.control.robot_kernels import group_table, robot_control
from swarmnav.control.safety import safe_velocities
from swarmnav.geometry.ellipse import contains
from swarmnav.scenario import METHODS, Group, Implementation, Method, RobotKind

if TYPE_CHECKING:
    from swarmnav.scenario import Safety, Scenario

FloatArray = NDArray[np.float64]

#: Below this many robots, ``commands`` runs its compiled kernels on one thread.
SERIAL_COMMANDS_BELOW = 4096

GroupHook = Callable[["Controller"], ArrayLike]


class GroupPaths:
    """Every group's waypoints and its progress along them: the bookkeeping of the groups'
    paths that ``Controller.advance`` keeps (the waypoint rule, ``abstraction.advance_waypoints``
    or its compiled form), all ``(G, ...)`` arrays.

    ``waypoints`` ``(G, W, 5)`` holds each group's path padded to the longest, of which the
    first ``n_waypoints`` are its own; ``waypoint_index`` is the waypoint each group heads for,
    ``hold`` the seconds it stays at each waypoint and ``hold_left`` what is left of the current
    stay; ``arrived`` whether it has arrived at its last waypoint. They are updated in place
    (the compiled loops write into them), except ``waypoints``, which ``set_path`` replaces
    when a longer path does not fit.
    """

    def __init__(self, paths: Sequence[ArrayLike], hold: ArrayLike) -> None:
        # Padded into one (G, W, 5) array: the bookkeeping is vectorised over groups.
        self.n_waypoints = np.array([len(p) for p in paths], dtype=np.int64)
        self.waypoints = np.zeros((len(paths), int(self.n_waypoints.max()), 5))
        for gi, p in enumerate(paths):
            self.waypoints[gi, : len(p)] = p
        self.hold = np.array(hold, dtype=float)
        self.waypoint_index = np.zeros(len(paths), dtype=np.int64)
        self.hold_left = self.hold.copy()
        self.arrived = np.zeros(len(paths), dtype=bool)

    def set_path(self, group: int, waypoints: ArrayLike) -> None:
        """Give ``group`` new waypoints ``(W, 5)`` to follow from the first (a replanned path),
        its hold and arrival started again. The padded waypoint table grows if needed."""
        wps = np.asarray(waypoints, dtype=float).reshape(-1, 5)
        if not len(wps) or not np.all(np.isfinite(wps)):
            raise ValueError("a path needs at least one finite waypoint")
        if len(wps) > self.waypoints.shape[1]:
            grown = np.zeros((len(self.waypoints), len(wps), 5))
            grown[:, : self.waypoints.shape[1]] = self.waypoints
            self.waypoints = grown
        self.waypoints[group] = 0.0
        self.waypoints[group, : len(wps)] = wps
        self.n_waypoints[group] = len(wps)
        self.waypoint_index[group] = 0
        self.hold_left[group] = self.hold[group]
        self.arrived[group] = False

    def current_targets(self) -> FloatArray:
        """Each group's current waypoint, ``(G, 5)``."""
        rows = np.arange(len(self.waypoints))
        return self.waypoints[rows, np.minimum(self.waypoint_index, self.n_waypoints - 1)]


class Controller:
    """Eq. 4 for the robots and eqs. 5-7 with the PD laws for the groups' abstractions.

    ``groups`` are scenario groups (``swarmnav.scenario.Group``: initial ellipse, waypoints or
    target, gains); ``method`` one of ``METHODS``:

    * ``coordinated``: the paper's hierarchy, eq. 7's congestion term on (``k3`` per group);
    * ``uncoordinated``: no abstraction (``k1 = 0``, the ellipses stay where they start); each
      robot is attracted on its own towards its group's goal region (``goal_seeking``);
    * ``abstraction-only``: the ellipses move to their goals with no congestion term.

    ``goals`` are the groups' goal regions (the last waypoint, its semi-axes times
    ``goal_scale``). ``engine``: ``"numba"`` (compiled kernels) or ``"reference"`` (the
    straightforward NumPy forms, for tests and comparisons).

    State, all ``(G, ...)`` arrays: ``params`` (the ellipses ``[x, y, theta, s, t]``),
    ``rates``, and in ``paths`` (``GroupPaths``) the waypoints and the progress along them
    (``waypoint_index`` and ``arrived`` are also read here). ``params`` and ``rates`` are new
    arrays after each ``advance`` (one kept from before does not change under its holder).
    ``group_hook(controller) -> (G, 2)`` adds a force of your own to every group's centre (with
    eq. 7's term, before the ``max_group_accel`` limit).

    ``safety`` (``swarmnav.scenario.Safety``; None: off): the safety layer's settings, for
    ``safe_velocities`` and the engines; ``max_accel`` is the robots' acceleration limit,
    the safety layer's deceleration when ``safety.brake`` is not given. ``coherence`` ``(G,)``
    holds each group's fraction of robots inside its ellipse as last measured (by
    ``commands`` or an engine); a group below its ``cohesion_wait`` slows down (see
    ``abstraction_kernels.wait_factor``).
    """

    def __init__(
        self,
        groups: Sequence[Group],
        method: Method | str = Method.coordinated,
        goal_scale: float = 1.0,
        engine: Implementation | str = Implementation.numba,
        group_hook: GroupHook | None = None,
        safety: Safety | None = None,
        max_accel: float = 0.0,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r} (one of {', '.join(METHODS)})")
        if engine not in tuple(Implementation):
            raise ValueError(f"unknown engine {engine!r} (numba or reference)")
        if not groups:
            raise ValueError("a controller needs at least one group")
        self.groups = list(groups)
        self.method = Method(method)
        #: Which form of the laws runs: the compiled kernels (``Implementation.numba``) or
        #: the NumPy reference.
        self.implementation = Implementation(engine)
        self.group_hook = group_hook
        g = self.groups
        uncoordinated = method == Method.uncoordinated
        gains = [x.gains for x in g]
        ab = [x.controller for x in g]
        self.safety = safety
        on = safety is not None and safety.enabled
        brake = 0.0 if not on else (max_accel if safety.brake is None else safety.brake)
        #: Eq. 4's gains per group: the robot level. The return term's gain is ``k2`` times
        #: the speed at which a robot outside its ellipse comes back (``gains.return_speed``,
        #: by default twice its abstraction's ``max_speed``; 0: off).
        self.robot_gains = RobotLawGains(
            k1=np.array([0.0 if uncoordinated else x.k1 for x in gains], dtype=float),
            k2=np.array([x.k2 for x in gains], dtype=float),
            gamma=np.array([x.gamma for x in gains], dtype=float),
            delta=np.array([x.delta for x in gains], dtype=float),
            k_rep=np.array([x.k_rep for x in gains], dtype=float),
            k_return=np.array(
                [x.k2 * (2.0 * a.max_speed if x.return_speed is None else x.return_speed)
                 for x, a in zip(gains, ab, strict=True)], dtype=float,
            ),
            safety_rate=np.full(len(g), safety.rate if on else 0.0),
            safety_brake=np.full(len(g), brake),
            safety_margin=np.full(len(g), safety.margin if on else 0.0),
        )  # fmt: skip
        rg = self.robot_gains
        top = np.array([a.max_speed for a in ab], dtype=float)
        #: The abstraction's gains and limits per group: the group level, beside eq. 4's
        #: ``robot_gains``; the compiled loops read these arrays themselves.
        self.group_gains = GroupGains(
            kp=np.array([a.kp for a in ab], dtype=float),
            kd=np.array([a.kd for a in ab], dtype=float),
            max_accel=np.array([a.max_accel for a in ab], dtype=float),
            max_group_accel=np.array([a.max_group_accel for a in ab], dtype=float),
            max_speed=top,
            max_angular_speed=np.array([a.max_angular_speed for a in ab], dtype=float),
            max_shape_rate=np.array([a.max_shape_rate for a in ab], dtype=float),
            position_tol=np.array([a.position_tol for a in ab], dtype=float),
            angle_tol=np.array([a.angle_tol for a in ab], dtype=float),
            shape_tol=np.array([a.shape_tol for a in ab], dtype=float),
            pass_factor=np.array([a.pass_factor for a in ab], dtype=float),
            speed_tol=top * 0.1,  # an arrival (and a hold) asks the centre to have slowed
            cohesion_wait=np.array([a.cohesion_wait for a in ab], dtype=float),
        )
        self.coherence = np.ones(len(g))
        #: Every group's waypoints and its progress along them (``GroupPaths``). Without an
        #: abstraction the ellipses stay where they start.
        self.paths = GroupPaths([[x.ellipse] if uncoordinated else x.path() for x in g],
                                [a.hold for a in ab])  # fmt: skip
        self.goals = np.array([x.path()[-1] for x in g], dtype=float)
        self.goals[:, 3:] *= goal_scale
        # A differential drive's steered point is its offset ahead of the centre: its
        # attraction holds on until the point is that far inside the goal region, so the body
        # ends inside too (stopped at the edge, the point in and the centre out, a robot neither
        # moves on nor counts as arrived).
        inset = np.array([x.robots.offset if x.robots.model == RobotKind.differential_drive else 0.0
                          for x in g])  # fmt: skip
        #: Where the uncoordinated baseline's attraction stops: ``goals``, each semi-axis less
        #: the group's robots' offset for differential drives (at most halved).
        self.seek_goals = self.goals.copy()
        self.seek_goals[:, 3:] = np.maximum(self.goals[:, 3:] - inset[:, None],
                                            0.5 * self.goals[:, 3:])  # fmt: skip
        #: The uncoordinated baseline's attraction: on, with each group's k2 * max_speed.
        self.goal_seeking = uncoordinated
        self.goal_gain = rg.k2 * self.group_gains.max_speed
        self.congestion_gain = (
            np.array([a.k3 for a in ab], dtype=float) if method == Method.coordinated else None
        )
        self.params = np.array([x.ellipse for x in g], dtype=float)
        self.rates = np.zeros_like(self.params)
        #: Of the last ``commands`` call: the smallest distance between two robots within
        #: ``delta`` of each other, and the smallest gap between robots of different groups.
        self.last_min_pair_distance = math.inf
        self.last_min_intergroup_gap = math.inf
        #: The ``(G, TABLE_COLUMNS)`` table of the ellipses and eq. 4's gains the compiled
        #: kernels read (``robot_kernels.group_table``); an engine refreshes its ellipse columns
        #: each step.
        self.table = group_table(self.params, rg.k1, rg.k2, rg.gamma, rg.delta, rg.k_rep,
                                 k_return=rg.k_return, safety_rate=rg.safety_rate,
                                 safety_brake=rg.safety_brake,
                                 safety_margin=rg.safety_margin)  # fmt: skip
        self._dev = np.zeros((len(g), 2))
        self._no_hook = np.zeros((len(g), 2))
        self._no_k3 = np.zeros(len(g))  # stands for k3 when the term is off (one compiled form)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Controller:
        """The controller of a scenario: its groups, method, goal scale and engine."""
        return cls(
            scenario.groups,
            scenario.method,
            goal_scale=scenario.completion.goal_scale,
            engine=scenario.simulation.engine,
            safety=scenario.safety,
            max_accel=scenario.simulation.max_accel,
        )

    # -- parameters ----------------------------------------------------------------------------
    @property
    def n_groups(self) -> int:
        """How many groups."""
        return len(self.groups)

    @property
    def congestion_gain(self) -> FloatArray | None:
        """Eq. 7's ``k3`` per group, ``(G,)``, or None: no congestion term."""
        return self._k3

    @congestion_gain.setter
    def congestion_gain(self, value: ArrayLike | None) -> None:
        if value is None:
            self._k3 = None
            return
        k3 = np.asarray(value, dtype=float)
        if k3.ndim > 1 or (k3.ndim == 1 and len(k3) != self.n_groups):
            raise ValueError(f"congestion_gain: expected one k3 per group ({self.n_groups})")
        if not np.all(np.isfinite(k3)):
            raise ValueError("congestion_gain must be finite")
        # A writable copy: the kernels then see one array type whatever was given (each
        # type is a compilation of its own, and numba's cache is shared between processes).
        self._k3 = np.array(np.broadcast_to(k3, self.n_groups), dtype=np.float64)

    @property
    def waypoint_index(self) -> NDArray[np.int64]:
        """The waypoint each group heads for, ``(G,)`` (``paths.waypoint_index``)."""
        return self.paths.waypoint_index

    @property
    def arrived(self) -> NDArray[np.bool_]:
        """Whether each group has arrived at its last waypoint, ``(G,)`` (``paths.arrived``)."""
        return self.paths.arrived

    def set_path(self, group: int, waypoints: ArrayLike) -> None:
        """Give ``group`` new waypoints ``(W, 5)`` to follow from the first (a replanned path);
        its goal region, rates and gains stay (``GroupPaths.set_path``)."""
        self.paths.set_path(group, waypoints)

    def current_targets(self) -> FloatArray:
        """Each group's current waypoint, ``(G, 5)``."""
        return self.paths.current_targets()

    # -- the robots ----------------------------------------------------------------------------
    def commands(
        self,
        positions: ArrayLike,
        velocities: ArrayLike,
        group: ArrayLike,
        radius: ArrayLike,
        extra: ArrayLike | None = None,
        sensed: SensedPairs | None = None,
    ) -> FloatArray:
        """Each robot's command ``(N, 2)``: eq. 4's acceleration against its group's current
        ellipse, plus the method's own term (the uncoordinated attraction) and ``extra``.

        ``positions`` and ``velocities`` are the robots' measured states ``(N, 2)``, ``group``
        their groups ``(N,)``, ``radius`` their radii ``(N,)``. The smallest distances this
        call saw are kept in ``last_min_pair_distance`` and ``last_min_intergroup_gap``.

        ``sensed(i, j, d) -> (P,) bool``: which neighbours within ``delta`` each robot senses
        (``robot_control_reference``); only those repel it. Given, eq. 4 is computed in the
        reference form (whatever the engine); None (the default) leaves the call as it was.
        """
        pos = np.ascontiguousarray(positions, dtype=np.float64)
        vel = np.ascontiguousarray(velocities, dtype=np.float64)
        grp = np.ascontiguousarray(group, dtype=np.int64)
        rad = np.ascontiguousarray(radius, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1:] != (2,) or vel.shape != pos.shape:
            raise ValueError("positions and velocities must be (N, 2) arrays of the same shape")
        if grp.shape != (len(pos),) or rad.shape != (len(pos),):
            raise ValueError("group and radius need one value per robot")
        if len(grp) and (grp.min() < 0 or grp.max() >= self.n_groups):
            raise ValueError(f"group must be in 0 .. {self.n_groups - 1}")
        rg = self.robot_gains
        args = (pos, vel, grp, rad, self.params, rg.k1, rg.k2, rg.gamma, rg.delta, rg.k_rep)
        k_ret = rg.k_return
        if sensed is not None:
            u, min_d, gap = robot_control_reference(*args, sensed=sensed, k_return=k_ret)
        elif self.implementation == Implementation.reference:
            u, min_d, gap = robot_control_reference(*args, k_return=k_ret)
        else:
            u, min_d, gap = robot_control(*args, serial=len(pos) < SERIAL_COMMANDS_BELOW,
                                          k_return=k_ret)  # fmt: skip
        self.measure_coherence(pos, grp)
        self.last_min_pair_distance, self.last_min_intergroup_gap = min_d, gap
        # The terms are summed first, then added (the order the fused engine adds them in).
        terms = []
        if self.goal_seeking:
            top = self.group_gains.max_speed
            terms.append(goal_seeking(pos, grp, self.seek_goals, top, rg.k2))
        if extra is not None:
            terms.append(np.asarray(extra, dtype=float))
        if terms:
            u += sum(terms)
        return u

    def measure_coherence(self, positions: FloatArray, group: NDArray[np.int64]) -> None:
        """Set ``coherence`` from the robots at ``positions`` of groups ``group``: each group's
        fraction of robots with it, within the wall's thickness ``1 / sqrt(gamma)`` of its
        current ellipse (1.0 for a group with no robot given)."""
        e = self.params[group]
        wall = 1.0 / np.sqrt(self.robot_gains.gamma[group])
        inside = contains(positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3] + wall, e[:, 4] + wall)
        size = np.bincount(group, minlength=self.n_groups)
        count = np.bincount(group, weights=inside, minlength=self.n_groups)
        self.coherence = np.where(size > 0, count / np.maximum(size, 1), 1.0)

    def in_goal(self, positions: ArrayLike, group: ArrayLike) -> NDArray[np.bool_]:
        """For each robot at ``positions`` of groups ``group``, whether it is inside its group's
        goal region (``goals``: the group's last waypoint, scaled by ``completion.goal_scale``)."""
        g = self.goals[np.asarray(group, dtype=np.int64)]
        return contains(np.asarray(positions, dtype=float), g[:, 0], g[:, 1], g[:, 2], g[:, 3],
                        g[:, 4])  # fmt: skip

    def safe_velocities(
        self,
        positions: ArrayLike,
        velocities: ArrayLike,
        group: ArrayLike,
        radius: ArrayLike,
        preferred: ArrayLike,
        dt: float,
        *,
        latency: float = 0.0,
        max_speed: float = 0.0,
        max_accel: float = 0.0,
        extra_margin: float = 0.0,
    ) -> tuple[FloatArray, NDArray[np.bool_], int]:
        """The safety layer (``control.safety.safe_velocities``) with this controller's
        settings: the velocities nearest to ``preferred`` ``(N, 2)`` that keep every pair of
        robots within ``delta`` of each other apart over the next ``dt`` (``radius``: the
        discs to keep apart, e.g. a differential drive's body radius plus its offset;
        ``extra_margin`` is added to each robot's ``safety.margin``, e.g. for its pose's
        error). Returns ``(velocities, infeasible, changed)``; ``preferred`` unchanged when the
        layer is off."""
        pref = np.array(preferred, dtype=np.float64).reshape(-1, 2)
        grp = np.asarray(group, dtype=np.int64)
        rg = self.robot_gains
        if not np.any(rg.safety_rate[grp] > 0):
            return pref, np.zeros(len(pref), dtype=bool), 0
        rad = np.broadcast_to(np.asarray(radius, dtype=float), len(pref))
        # The pairs within delta, and farther where the robots can close more than the gap
        # in a step and its latency (a slow fleet's commands).
        closing = 2.0 * (max_speed if max_speed > 0 else float(np.abs(pref).max(initial=0)))
        margin = rg.safety_margin[grp] + float(extra_margin)
        reach = np.maximum(rg.delta[grp], 2.0 * rad.max(initial=0.0) + 2.0 * margin
                           + closing * (dt + latency))  # fmt: skip
        return safe_velocities(
            positions, velocities, rad, pref, dt, reach=reach,
            rate=rg.safety_rate[grp], brake=rg.safety_brake[grp],
            margin=margin, latency=latency, max_speed=max_speed,
            max_accel=max_accel,
        )  # fmt: skip

    # -- the groups ----------------------------------------------------------------------------
    def group_accel(self) -> FloatArray:
        """Every abstraction's acceleration, ``(G, 5)``, in the NumPy form.

        The PD law's centre acceleration is limited to ``max_accel`` first, so that the group
        forces (eq. 7's ``k3 sum D`` and the hook's, limited together to ``max_group_accel``)
        are not swamped by a far goal.
        """
        gg = self.group_gains
        a = pd_accel(self.params, self.rates, self.paths.current_targets(), gg.kp, gg.kd)
        a[:, :2] = clip_norm(a[:, :2], gg.max_accel)
        if self._k3 is not None or self.group_hook is not None:
            extra = (np.zeros((self.n_groups, 2)) if self._k3 is None
                     else deviation_forces(self.params, self._k3))  # fmt: skip
            if self.group_hook is not None:
                extra = extra + self.group_hook(self)
            a[:, :2] += clip_norm(extra, gg.max_group_accel)
        return a

    def advance(self, dt: float) -> None:
        """Advance every abstraction by ``dt``: the group forces, the PD laws and their limits,
        semi-implicit Euler, then the waypoint rule."""
        if self.implementation == Implementation.reference:
            self._advance_numpy(dt)
        else:
            self.advance_compiled(dt, self.hook_forces())

    def hook_forces(self) -> FloatArray | None:
        """``group_hook``'s forces now, ``(G, 2)`` (None without a hook)."""
        if self.group_hook is None:
            return None
        return np.array(np.broadcast_to(self.group_hook(self), (self.n_groups, 2)), dtype=float)

    def _advance_numpy(self, dt: float) -> None:
        a = self.group_accel()
        gg = self.group_gains
        wait = np.array([wait_factor(c, w) for c, w in zip(self.coherence, gg.cohesion_wait,
                                                           strict=True)])  # fmt: skip
        self.params, self.rates = integrate_abstraction(
            self.params, self.rates, a, dt, gg.max_speed * wait,
            gg.max_accel + gg.max_group_accel, gg.max_angular_speed, gg.max_shape_rate,
        )  # fmt: skip
        p = self.paths
        last = p.waypoint_index >= p.n_waypoints - 1
        advance_waypoints(
            self.params, self.rates, p.current_targets(), last, p.waypoint_index, p.hold_left,
            p.arrived, p.hold, gg.position_tol, gg.angle_tol, gg.shape_tol, gg.pass_factor,
            gg.speed_tol, dt,
        )  # fmt: skip

    def advance_compiled(self, dt: float, hook: FloatArray | None = None) -> None:
        """``advance`` in one compiled call (``abstraction_kernels.advance_groups``), with
        ``hook`` ``(G, 2)`` as the extra group force (None: none)."""
        params = np.ascontiguousarray(self.params, dtype=float)
        rates = np.ascontiguousarray(self.rates, dtype=float)
        p_out, r_out = np.empty_like(params), np.empty_like(rates)
        if not advance_groups(self.group_arrays(params, rates, hook), dt, p_out, r_out):
            raise ValueError("ellipse parameters must be finite with positive semi-axes")
        self.params, self.rates = p_out, r_out

    def group_arrays(
        self, params: FloatArray, rates: FloatArray, hook: FloatArray | None
    ) -> GroupArrays:
        """``advance_groups``' record of the groups, with the ellipses ``params`` and their
        ``rates`` given (and the group hook's accelerations, if any)."""
        p = self.paths
        return GroupArrays(
            params=params, rates=rates, waypoints=p.waypoints, n_waypoints=p.n_waypoints,
            waypoint_index=p.waypoint_index, hold_left=p.hold_left, hold=p.hold,
            arrived=p.arrived, hook=self._no_hook if hook is None else hook,
            has_hook=hook is not None, k3=self._no_k3 if self._k3 is None else self._k3,
            congestion_on=self._k3 is not None, dev=self._dev, gains=self.group_gains,
            coherence=self.coherence,
        )  # fmt: skip

    def step(
        self,
        positions: ArrayLike,
        velocities: ArrayLike,
        group: ArrayLike,
        radius: ArrayLike,
        dt: float,
        extra: ArrayLike | None = None,
    ) -> FloatArray:
        """``commands`` for the robots as measured now, then ``advance(dt)``; returns the
        commands (the robots are to apply them for ``dt``)."""
        u = self.commands(positions, velocities, group, radius, extra)
        self.advance(dt)
        return u
