"""Many small worlds stepped together, a few steps at a time: a batch that stays packed.

``sim.batch.Batch`` packs its runs, makes each to its end in one compiled call and hands them
back. A learning environment needs the same compiled call made again and again, ``k`` steps of
every world at a time, with the groups' targets changed between calls and a world started
afresh when its episode ends. A ``SteppedBatch`` packs the worlds once (the batch's structure
of arrays: every world's robots in one set of arrays, every world's groups in another), and
``advance`` makes up to ``k`` more steps of each world in one call of the batch's compiled loop
(``sim.batch``), each world stopping at its own completion or ``max_steps``; ``restart`` puts a
new engine into a world's rows.

Each call starts every world with a rebuild of its cell and Verlet lists (the batch's loop
keeps no lists between calls): a world's robots are summed in the order of its own lists, so a
world stepped ``k`` at a time gives the same run, to rounding, as the world alone (and the same
bits as the world alone with its lists rebuilt at the same steps). The same worlds, targets and
``k`` give the same bits on every machine and every call.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarmnav.geometry.ellipse import contains
from swarmnav.sim import batch
from swarmnav.sim.engine import Simulator
from swarmnav.sim.observers import SETTLED

#: The packed arrays with one row per robot, per group and per world.
ROBOT_KEYS = ("pos", "vel", "grp", "rad", "ids", "outside", "longest")
GROUP_KEYS = ("table", "params", "rates", "goals", "seek_goals", "n_wp", "idx", "group_done",
              "arrived", *batch.GROUP_FLOATS)  # fmt: skip
#: What ``advance`` leaves a world in: stepping, completed, or at its ``max_steps``.
RUNNING, COMPLETED, AT_MAX_STEPS = 0, 1, 2


class SteppedBatch:
    """Worlds of the fused engine, packed once and stepped ``k`` steps at a time (see module).

    ``engines``: new engines (``Batch.accepts``), each with its observer (``World._observer``:
    ``observers.observe_step``'s arguments), whether it stops on completion, and its
    ``max_steps``. The worlds' robots and groups are read from (and may be written to) the
    packed arrays: ``pos``, ``vel``, ``grp``, ``rad`` (robots, slot order), ``params``,
    ``rates``, ``waypoints``, ``n_wp``, ``idx``, ``arrived``, ``group_done``, ``goals``
    (groups); world ``r``'s robots are the rows ``robot_offsets[r]:robot_offsets[r + 1]``, its
    groups ``group_offsets[r]:group_offsets[r + 1]``.
    """

    def __init__(self, engines: list[tuple[Simulator, tuple, bool, int]]) -> None:
        if not engines:
            raise ValueError("a stepped batch needs at least one world")
        packed = batch.pack_runs([self._pack(*e) for e in engines])
        self._packed = packed
        self.robot_offsets, self.group_offsets = packed.offsets.robots, packed.offsets.groups
        self._cat = packed.arrays
        self.waypoints = packed.groups.waypoints
        self.n_worlds = len(engines)
        self._settings, self._state = packed.settings, packed.state
        #: Each world's max_steps (``advance`` steps no world beyond it).
        self.max_steps = self._settings.max_steps.copy()
        self._cancel = np.zeros(1, dtype=np.int64)

    @staticmethod
    def _pack(sim: Simulator, observer: tuple, stop: bool, max_steps: int) -> dict[str, Any]:
        if not batch.Batch.accepts(sim):
            raise ValueError("a stepped batch needs new engines on one thread, without hooks, "
                             f"below {batch.MAX_ROBOTS} robots")  # fmt: skip
        # A stride past max_steps: no samples, no stops for them.
        return batch.Batch._pack(sim, observer, max_steps + 1, stop, max_steps)

    def __getattr__(self, name: str) -> Any:
        cat = self.__dict__.get("_cat")
        if cat is not None and name in cat and name in (*ROBOT_KEYS, *GROUP_KEYS):
            return cat[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    # -- reading -------------------------------------------------------------------------------
    @property
    def steps(self) -> NDArray[np.int64]:
        """Steps each world has made, ``(B,)``."""
        return self._state.istate[:, 0]

    @property
    def completion_steps(self) -> NDArray[np.int64]:
        """Each world's completion step, -1 while it has none, ``(B,)``."""
        return self._state.istate[:, 4]

    @property
    def congestion(self) -> NDArray[np.int64]:
        """Each world's congested robot-steps so far, ``(B,)``."""
        return self._cat["congestion"]

    @property
    def contacts(self) -> NDArray[np.int64]:
        """Each world's robot contacts so far, ``(B,)``."""
        return self._state.istate[:, 1]

    def world_status(self) -> NDArray[np.int64]:
        """Each world's ``RUNNING``, ``COMPLETED`` (and it stops on completion) or
        ``AT_MAX_STEPS``."""
        done = (self.completion_steps >= 0) & self._settings.stop
        out = np.full(self.n_worlds, RUNNING, dtype=np.int64)
        out[self.steps >= self.max_steps] = AT_MAX_STEPS
        out[done] = COMPLETED
        return out

    def world_of_robot(self) -> NDArray[np.int64]:
        """The world of each robot row, ``(sum N,)``."""
        return np.repeat(np.arange(self.n_worlds), np.diff(self.robot_offsets))

    def global_group(self) -> NDArray[np.int64]:
        """Each robot row's group as a row of the packed groups, ``(sum N,)``."""
        return self._cat["grp"] + self.group_offsets[self.world_of_robot()]

    # -- writing -------------------------------------------------------------------------------
    def set_target(self, rows: NDArray[np.int64], targets: NDArray[np.float64]) -> None:
        """Give the packed groups ``rows`` one waypoint each, ``targets`` ``(R, 5)``, to follow
        from now on, as ``Controller.set_path`` does (its hold and arrival start again)."""
        wp = self.waypoints
        wp[rows] = 0.0
        wp[rows, 0] = targets
        c = self._cat
        c["n_wp"][rows] = 1
        c["idx"][rows] = 0
        c["hold_left"][rows] = c["hold"][rows]
        c["arrived"][rows] = False

    def restart(self, r: int, sim: Simulator, observer: tuple, stop: bool, max_steps: int) -> None:
        """Put a new engine (of a world of the same size) into world ``r``'s rows."""
        p = self._pack(sim, observer, stop, max_steps)
        a, b = self.robot_offsets[r], self.robot_offsets[r + 1]
        g0, g1 = self.group_offsets[r], self.group_offsets[r + 1]
        if len(p["pos"]) != b - a or len(p["table"]) != g1 - g0:
            raise ValueError("a restarted world needs as many robots and groups as before")
        if p["wp"].shape[1] > self.waypoints.shape[1]:
            raise ValueError("a restarted world has more waypoints than the batch holds")
        c = self._cat
        for k in ROBOT_KEYS:
            c[k][a:b] = p[k]
        for k in GROUP_KEYS:
            c[k][g0:g1] = p[k]
        self.waypoints[g0:g1] = 0.0
        self.waypoints[g0:g1, : p["wp"].shape[1]] = p["wp"]
        c["congestion"][r] = p["congestion"][0]
        for column, value in zip(self._settings, p["settings"], strict=True):
            column[r] = value
        self.max_steps[r] = p["settings"].max_steps
        self._state.fstate[r], self._state.istate[r] = batch.fresh_counters()

    # -- stepping ------------------------------------------------------------------------------
    def advance(self, k: int, worlds: NDArray[np.bool_] | None = None) -> NDArray[np.int64]:
        """Up to ``k`` more steps of every world (of those marked in ``worlds``), in one
        compiled call; a world stops at its completion (if it stops on completion) or its
        ``max_steps``. Returns the steps each world made."""
        before = self.steps.copy()
        status = self.world_status()
        go = status == RUNNING
        if worlds is not None:
            go &= worlds
        last = self._settings.max_steps  # (each world's, for this call)
        last[:] = np.where(go, np.minimum(before + int(k), self.max_steps), before)
        state = self._state
        while True:
            state.istate[:, 3] = 0  # the compiled loop makes its lists afresh
            batch.run_packed(self._packed, self._cancel)
            undecided = state.status == batch.UNDECIDED_COMPLETION
            broken = np.flatnonzero(state.status == batch.BROKEN)
            if len(broken):
                raise ValueError(f"world {int(broken[0])}: ellipse parameters must be finite "
                                 "with positive semi-axes")  # fmt: skip
            if not undecided.any():
                break
            for r in np.flatnonzero(undecided):
                self._decide_completion(int(r))
            left = (self.world_status() == RUNNING) & (self.steps < last)
            last[:] = np.where(left, last, self.steps)
        last[:] = self.max_steps
        return self.steps - before

    def _decide_completion(self, r: int) -> None:
        """World ``r``'s completion at its last step, in NumPy in robot order (when the compiled
        test could not tell: ``World._complete``)."""
        c = self._cat
        a, b = self.robot_offsets[r], self.robot_offsets[r + 1]
        g0, g1 = self.group_offsets[r], self.group_offsets[r + 1]
        order = np.argsort(c["ids"][a:b])
        pos, vel, grp = c["pos"][a:b][order], c["vel"][a:b][order], c["grp"][a:b][order]
        goals = c["goals"][g0:g1][grp]
        at_goal = contains(pos, goals[:, 0], goals[:, 1], goals[:, 2], goals[:, 3], goals[:, 4])
        settings = self._settings
        if settings.kind[r] != SETTLED:
            complete = bool(at_goal.all())
        else:
            e = c["params"][g0:g1][grp]
            inside = contains(pos, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])
            speed = np.hypot(vel[:, 0], vel[:, 1])
            mean = float(speed.mean()) if len(speed) else 0.0
            cohesion = float(inside.mean()) if len(inside) else 1.0
            complete = bool(c["arrived"][g0:g1].all() and mean < settings.settled_speed[r]
                            and cohesion >= settings.settled_cohesion[r])  # fmt: skip
        ist = self._state.istate
        if complete and ist[r, 4] < 0:
            ist[r, 4] = ist[r, 0]


__all__ = ["AT_MAX_STEPS", "COMPLETED", "GROUP_KEYS", "ROBOT_KEYS", "RUNNING", "SteppedBatch"]
