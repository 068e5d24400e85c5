"""Several groups' paths ordered in time: prioritised planning on their footprints.

Each group follows its own planned path. Where two paths share a narrow place (a corridor, a
door), eqs. 5-7 cannot make room, and the reactive rules (``planning.traffic``) find out only
once the groups are stuck. Here the groups are planned together, as multi-agent path finding
does in warehouses, but in time only: each group keeps its path, and a *schedule* says when it
may move along it.

* **States and footprints.** A group whose controller heads for waypoint ``w`` is in state
  ``w``: its ellipse is on its path before ``w``, and no further behind than the controller's
  distance for passing a waypoint (``behind`` waypoints). The state's footprint is those
  waypoints' bounding discs, each grown by the robots' radius (they stand out of the
  ellipse). Two states conflict when their footprints meet.
* **Prioritised search.** In priority order, each group gets the earliest schedule (one state
  a tick; a tick is the time to cover ``spacing`` at the group's top speed) that never
  conflicts with the schedules of the groups before it, where they are at each tick, and at
  their goal for good once they are there (``earliest_schedule``: a search over state and
  tick, moving on or waiting). A group whose search fails is moved to the front and the
  search starts again (``prioritised_schedules``). Where no order works on the paths as they
  are (two groups swapping ends of a corridor, each parking on the other's way), a group
  whose search fails may take a detour: a path by way of a refuge off the paths of the groups
  before it, where it can wait for them to pass (the caller plans it).
* **Executed as an order, not a clock.** The schedules' times are not kept: groups move as
  fast as their controllers do. What is kept is their order (``precedences``): for each
  state of a group, how far each other group must have gone (its state index) before it may
  enter it: past every state of it that conflicts and came earlier. A group holds at the last
  state it may enter. The order is the schedules', so no group ever waits for one that is
  waiting for it; conflicting states are never held at once, whatever the speeds.

This departs from the paper, which plans each group alone and leaves the rest to eqs. 5-7.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def state_conflicts(discs_a: FloatArray, discs_b: FloatArray, behind: int = 1) -> BoolArray:
    """``(Na, Nb)``: which states of path ``a`` conflict with which of path ``b``.

    ``discs_*`` are ``(N, 3)``: each waypoint's centre and footprint radius. State ``w`` covers
    the discs of waypoints ``w - behind`` to ``w`` (fewer near the start)."""
    d = np.hypot(discs_a[:, None, 0] - discs_b[None, :, 0],
                 discs_a[:, None, 1] - discs_b[None, :, 1])  # fmt: skip
    out = d < discs_a[:, None, 2] + discs_b[None, :, 2]
    for axis in (0, 1):
        # A running OR over the last ``behind + 1`` waypoints, along each path in turn.
        acc = out.copy()
        for k in range(1, behind + 1):
            if axis == 0:
                acc[k:] |= out[:-k]
            else:
                acc[:, k:] |= out[:, :-k]
        out = acc
    return out


def earliest_schedule(blocked: BoolArray) -> IntArray | None:
    """The earliest way along a path of ``N`` states, given ``blocked`` ``(T, N)``: the states
    each tick forbids. Starting in state 0 at tick 0, each tick the group waits or moves on by
    one; it arrives at the last state at the first tick from which that state stays free to
    the horizon ``T`` (the rows after ``T`` are taken to be row ``T - 1``).

    Returns the state at each tick up to its arrival, ``(t_arrive + 1,)``, or None."""
    t_n, n = blocked.shape
    if blocked[0, 0]:
        return None
    free_after = np.logical_not(np.logical_or.accumulate(blocked[::-1, n - 1])[::-1])
    reach = np.zeros((t_n, n), dtype=bool)
    reach[0, 0] = True
    arrive = 0 if (n == 1 and free_after[0]) else -1
    for t in range(1, t_n if arrive < 0 else 0):
        r = reach[t - 1].copy()
        r[1:] |= reach[t - 1, :-1]
        r &= ~blocked[t]
        if not r.any():
            return None
        reach[t] = r
        if r[n - 1] and free_after[t]:
            arrive = t
            break
    if arrive < 0:
        return None
    states = np.empty(arrive + 1, dtype=np.int64)
    w = n - 1
    for t in range(arrive, -1, -1):
        states[t] = w
        # Moved on as late as it could: waits where it can, early on.
        if t and not reach[t - 1, w]:
            w -= 1
    return states


@dataclass(frozen=True)
class Schedules:
    """Prioritised schedules of several groups (module docstring).

    ``order``: the priority order found; ``states[g]``: group ``g``'s state at each tick until
    it arrives; ``needs[g]``: ``(N_g, G)``, the state index each other group must have passed
    (be beyond) before ``g`` may enter each of its states (-1: none); ``restarts``: how many
    orders were tried before; ``detoured``: the groups whose path a detour replaced, each
    with the path taken: which of ``Detour``'s calls for that group (0 for its first), and
    which of the paths that call gave."""

    order: list[int]
    states: list[IntArray]
    needs: list[IntArray]
    restarts: int
    detoured: dict[int, tuple[int, int]]


#: ``detour(g, before)``: the footprint discs of other paths for group ``g``, best first, that
#: keep out of the way of the groups ``before`` it (a wait somewhere off their paths); taken
#: one at a time, up to the first that works (an iterator may plan each as it is asked for).
Detour = Callable[[int, list[int]], Iterable[FloatArray]]


def prioritised_schedules(discs: Sequence[FloatArray], behind: Sequence[int] | None = None,
                          max_restarts: int | None = None, order: Sequence[int] | None = None,
                          detour: Detour | None = None,
                          max_detours: int | None = None) -> Schedules | None:  # fmt: skip
    """Schedules for the groups whose paths' footprints are ``discs[g]`` ``(N_g, 3)`` (each
    state covering ``behind[g]`` waypoints back, default 1: ``state_conflicts``), in priority
    ``order`` (default: as given); a group whose search fails goes to the front, at most
    ``max_restarts`` times (default: twice the number of groups). If every order fails, they
    are tried again with ``detour``: a group whose search fails asks it for other paths (at
    most ``max_detours`` times in all, default one a group) and takes the first on which its
    search succeeds, before it goes to the front. None if no schedule is found."""
    paths = list(discs)
    g_n = len(paths)
    back = [1] * g_n if behind is None else list(behind)

    def pair(a: int, b: int) -> BoolArray:
        return state_conflicts(paths[a], paths[b], max(back[a], back[b]))

    conflicts: list[list[BoolArray | None]] = [
        [pair(a, b) if a != b else None for b in range(g_n)] for a in range(g_n)
    ]
    limit = 2 * g_n if max_restarts is None else max_restarts
    detours_left = g_n if max_detours is None else max_detours
    detoured: dict[int, tuple[int, int]] = {}
    calls = [0] * g_n
    for with_detours in (False, True) if detour is not None else (False,):
        prio = list(range(g_n)) if order is None else list(order)
        for restart in range(limit + 1):
            states: dict[int, IntArray] = {}
            failed = None
            for g in prio:
                got = _search(g, states, conflicts, paths)
                if got is None and with_detours and detours_left > 0:
                    assert detour is not None
                    detours_left -= 1
                    kept = paths[g], [row[g] for row in conflicts], list(conflicts[g])
                    call, calls[g] = calls[g], calls[g] + 1
                    for k, other in enumerate(detour(g, list(states))):
                        paths[g] = other
                        for h in range(g_n):
                            if h != g:
                                conflicts[g][h], conflicts[h][g] = pair(g, h), pair(h, g)
                        got = _search(g, states, conflicts, paths)
                        if got is not None:
                            detoured[g] = (call, k)
                            break
                    if got is None:  # every detour failed: the path as it was
                        paths[g], column, conflicts[g] = kept[0], kept[1], kept[2]
                        for h in range(g_n):
                            conflicts[h][g] = column[h]
                if got is None:
                    failed = g
                    break
                states[g] = got
            if failed is None:
                ordered = [states[g] for g in range(g_n)]
                return Schedules(prio, ordered, precedences(ordered, conflicts), restart,
                                 dict(detoured))  # fmt: skip
            prio.remove(failed)
            prio.insert(0, failed)
    return None


def _search(g: int, states: dict[int, IntArray], conflicts: list[list[BoolArray | None]],
            paths: Sequence[FloatArray]) -> IntArray | None:  # fmt: skip
    # Group g's earliest schedule around those already ``states``: where each is at each
    # tick, then at its goal for good. The horizon is long enough for g to wait for them all.
    lengths = [len(p) for p in paths]
    horizon = sum(lengths) + max(lengths) + 1
    blocked = np.zeros((horizon, lengths[g]), dtype=bool)
    for h, sh in states.items():
        at = np.full(horizon, sh[-1])
        at[: len(sh)] = sh
        c = conflicts[g][h]
        assert c is not None
        blocked |= c[:, at].T
    return earliest_schedule(blocked)


def precedences(states: Sequence[IntArray], conflicts: Sequence[Sequence[BoolArray | None]]
                ) -> list[IntArray]:  # fmt: skip
    """``needs[g]`` of ``Schedules`` from the schedules' ``states`` and the paths' state
    ``conflicts[g][h]``: for each state ``w`` of ``g`` and group ``h``, the last state of ``h``
    that conflicts with ``w`` and that ``h`` leaves before ``g`` enters ``w``."""
    g_n = len(states)
    first, last = [], []
    for s in states:
        n = int(s[-1]) + 1
        t = np.arange(len(s))
        a = np.full(n, np.iinfo(np.int64).max)
        np.minimum.at(a, s, t)
        d = np.full(n, -1)
        np.maximum.at(d, s, t)
        d[n - 1] = np.iinfo(np.int64).max  # at its goal for good
        first.append(a)
        last.append(d)
    needs = []
    for g in range(g_n):
        need = np.full((len(first[g]), g_n), -1, dtype=np.int64)
        for h in range(g_n):
            if h == g:
                continue
            before = conflicts[g][h] & (last[h][None, :] < first[g][:, None])
            idx = np.where(before, np.arange(before.shape[1])[None, :], -1)
            need[:, h] = idx.max(axis=1, initial=-1)
        needs.append(need)
    return needs


def allowed_states(needs: Sequence[IntArray], index: IntArray) -> IntArray:
    """Each group's last state it may enter now, given every group's state ``index``: the
    states up to it need no more of the others than they have passed."""
    out = np.empty(len(needs), dtype=np.int64)
    for g, need in enumerate(needs):
        ok = (need < index[None, :]).all(axis=1)
        ok[: index[g] + 1] = True  # where it is, and behind, it already was
        bad = np.flatnonzero(~ok)
        out[g] = (bad[0] - 1) if len(bad) else len(need) - 1
    return out


def wake_states(needs: Sequence[IntArray], allowed: IntArray, index: IntArray) -> IntArray:
    """For each group, the state index at which it lets a held group go on, given the states
    ``allowed`` now and every group's state ``index`` (a very large number: none)."""
    g_n = len(needs)
    wake = np.full(g_n, np.iinfo(np.int64).max // 2, dtype=np.int64)
    for g, need in enumerate(needs):
        nxt = int(allowed[g]) + 1
        if nxt < len(need):
            row = need[nxt]
            for h in np.flatnonzero(row >= index).tolist():  # (the needs not yet met)
                wake[h] = min(wake[h], int(row[h]) + 1)
    return wake


__all__ = ["Detour", "Schedules", "allowed_states", "earliest_schedule", "precedences",
           "prioritised_schedules", "state_conflicts", "wake_states"]  # fmt: skip
