"""Several groups' paths ordered in time: prioritised planning on their footprints.

Each group follows its own planned path. Where two paths share a narrow place (a corridor, a
door), eqs. 5-7 cannot make room, and the reactive rules (``planning.traffic``) find out only
once the groups are stuck. Here the groups are planned together, as multi-agent path finding
does in warehouses, but in time only: each group keeps its path, and a *schedule* says when it
may move along it.

* **States and footprints.** A group whose controller heads for waypoint ``w`` is in state
  ``w``: its ellipse is on its path before ``w``, and no further behind than the controller's
  distance for passing a waypoint (``behind`` waypoints). The state's footprint is those
  waypoints' ellipses, each grown to hold its robots (they stand out of the ellipse by up to
  their radius), or discs. Two states conflict when their footprints meet.
* **Prioritised search.** In priority order, each group gets the earliest schedule (one state
  a tick; a tick is the time to cover ``spacing`` at the group's top speed) that never
  conflicts with the schedules of the groups before it, where they are at each tick, and at
  their goal for good once they are there (``earliest_schedule``: a search over state and
  tick, moving on or waiting). A group whose search fails is moved to the front and the
  search starts again (``prioritised_schedules``).
* **A search over who gives way.** Where no such order is found, a priority-based search
  (Ma et al., AAAI 2019) orders pairs instead of the whole: each group is scheduled around
  the groups it gives way to and ignores the rest; where two groups not yet ordered
  conflict, one of them gives way to the other, trying the cheaper first, depth first. Where
  no order works on the paths as they are (two groups swapping ends of a corridor, each
  parking on the other's way), a group that cannot give way on its path may take a detour:
  another path, which the caller plans for the groups it gives way to (around their paths,
  or by way of a refuge where it waits for them to pass).
* **Executed as an order, not a clock.** The schedules' times are not kept: groups move as
  fast as their controllers do. What is kept is their order (``precedences``): for each
  state of a group, how far each other group must have gone (its state index) before it may
  enter it: past every state of it that conflicts and came earlier. A group holds at the last
  state it may enter. The order is the schedules', so no group ever waits for one that is
  waiting for it; conflicting states are never held at once, whatever the speeds.

This departs from the paper, which plans each group alone and leaves the rest to eqs. 5-7.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarmnav.geometry.intersection import ellipses_overlap

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def footprint_overlaps(a: FloatArray, b: FloatArray) -> BoolArray:
    """``(Na, Nb)``: which footprints of ``a`` meet which of ``b``. A footprint is a disc
    ``(x, y, r)`` or an ellipse ``(x, y, theta, s, t)`` (rows of width 3 or 5)."""
    if a.shape[1] == 3 and b.shape[1] == 3:
        d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
        return d < a[:, None, 2] + b[None, :, 2]
    ea, eb = _as_ellipses(a), _as_ellipses(b)
    # Only the pairs whose bounding circles meet can meet.
    d = np.hypot(ea[:, None, 0] - eb[None, :, 0], ea[:, None, 1] - eb[None, :, 1])
    near = d <= ea[:, None, 3:].max(axis=2) + eb[None, :, 3:].max(axis=2)
    i, j = np.nonzero(near)
    out = np.zeros(near.shape, dtype=bool)
    if len(i):
        out[i, j] = ellipses_overlap(ea[i], eb[j])
    return out


def _as_ellipses(f: FloatArray) -> FloatArray:
    if f.shape[1] == 5:
        return f
    return np.column_stack((f[:, :2], np.zeros(len(f)), f[:, 2], f[:, 2]))


def state_conflicts(discs_a: FloatArray, discs_b: FloatArray, behind: int = 1) -> BoolArray:
    """``(Na, Nb)``: which states of path ``a`` conflict with which of path ``b``.

    ``discs_*`` are ``(N, 3)`` or ``(N, 5)``: each waypoint's footprint (``footprint_overlaps``).
    State ``w`` covers the footprints of waypoints ``w - behind`` to ``w`` (fewer near the
    start)."""
    out = footprint_overlaps(discs_a, discs_b)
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
    orders were tried before (the fixed orders, then the nodes of the search over who gives
    way: more than ``max_restarts`` if that search found it); ``detoured``: the groups whose
    path a detour replaced, each with the path taken: which of ``Detour``'s calls for that
    group (0 for its first), and which of the paths that call gave."""

    order: list[int]
    states: list[IntArray]
    needs: list[IntArray]
    restarts: int
    detoured: dict[int, tuple[int, int]]


#: ``detour(g, before)``: the footprints of other paths for group ``g``, best first, that keep
#: out of the way of the groups ``before`` it, those it gives way to (another way, or a wait
#: somewhere off their paths); taken one at a time, up to the first that works (an iterator
#: may plan each as it is asked for).
Detour = Callable[[int, list[int]], Iterable[FloatArray]]


def prioritised_schedules(discs: Sequence[FloatArray], behind: Sequence[int] | None = None,
                          max_restarts: int | None = None, order: Sequence[int] | None = None,
                          detour: Detour | None = None, max_detours: int | None = None,
                          max_nodes: int | None = None) -> Schedules | None:  # fmt: skip
    """Schedules for the groups whose paths' footprints are ``discs[g]``, ``(N_g, 3)`` discs
    or ``(N_g, 5)`` ellipses (each state covering ``behind[g]`` waypoints back, default 1:
    ``state_conflicts``).

    First in a fixed priority ``order`` (default: as given): a group whose search fails goes
    to the front, at most ``max_restarts`` times (default: twice the number of groups). If
    no such order works, by the search over who gives way (the module docstring; at most
    ``max_nodes`` nodes, default 8 G^2 for G groups), and then by it again with ``detour``: a
    group with no schedule around the groups it gives way to asks it for other paths (at
    most ``max_detours`` times in all, default one a group). None if no schedule is found."""
    paths = [np.asarray(p, dtype=float) for p in discs]
    g_n = len(paths)
    back = [1] * g_n if behind is None else list(behind)
    prio = list(range(g_n)) if order is None else list(order)
    conflicts: list[list[BoolArray | None]] = [
        [state_conflicts(paths[a], paths[b], max(back[a], back[b])) if a != b else None
         for b in range(g_n)] for a in range(g_n)
    ]  # fmt: skip
    limit = 2 * g_n if max_restarts is None else max_restarts
    for restart in range(limit + 1):
        states: dict[int, IntArray] = {}
        failed = None
        for g in prio:
            got = _search(g, states, conflicts, paths)
            if got is None:
                failed = g
                break
            states[g] = got
        if failed is None:
            ordered = [states[g] for g in range(g_n)]
            return Schedules(prio, ordered, precedences(ordered, conflicts), restart, {})
        prio.remove(failed)
        prio.insert(0, failed)
    search = _PrioritySearch(paths, back, list(range(g_n)) if order is None else list(order))
    search.expanded = limit + 1  # (the fixed orders tried)
    nodes = 8 * g_n * g_n if max_nodes is None else max_nodes
    found = search.run(nodes)
    if found is None and detour is not None:
        search.detour = detour
        search.detours_left = g_n if max_detours is None else max_detours
        found = search.run(nodes)
    return found


def _earliest_around(n: int, around: Iterable[tuple[BoolArray, IntArray]],
                     horizon: int) -> IntArray | None:  # fmt: skip
    # The earliest schedule along ``n`` states around other groups: each given as its
    # states' conflicts ``(n, N_h)`` and its state at each tick (then at its goal for good).
    blocked = np.zeros((horizon, n), dtype=bool)
    for c, sh in around:
        at = np.full(horizon, sh[-1])
        at[: len(sh)] = sh[:horizon]
        blocked |= c[:, at].T
    return earliest_schedule(blocked)


def _search(g: int, states: dict[int, IntArray], conflicts: list[list[BoolArray | None]],
            paths: Sequence[FloatArray]) -> IntArray | None:  # fmt: skip
    # Group g's earliest schedule around those already ``states``. The horizon is long
    # enough for g to wait for them all.
    lengths = [len(p) for p in paths]
    around = []
    for h, sh in states.items():
        c = conflicts[g][h]
        assert c is not None
        around.append((c, sh))
    return _earliest_around(lengths[g], around, sum(lengths) + max(lengths) + 1)


@dataclass
class _Node:
    # A node of the priority search: ``higher[g]``, the groups g gives way to (closed: it
    # gives way to those they give way to); ``choice[g]``, which of g's candidate paths it
    # takes; ``states[g]``, its schedule.
    higher: list[frozenset[int]]
    choice: list[int]
    states: list[IntArray]

    @property
    def cost(self) -> int:
        return sum(len(s) for s in self.states)


class _PrioritySearch:
    """Priority-based search (Ma, Harabor, Stuckey, Li and Koenig, AAAI 2019) over which of
    two groups gives way to the other. Each group is scheduled along its path around the
    groups it gives way to (``_earliest_around``), ignoring the rest.

    A node holds a partial order of the groups and their schedules. The first tick at which
    two groups not yet ordered conflict makes two children, one with each giving way; in
    each, the group that now gives way and every group below it are scheduled again, and a
    child in which one of them cannot be is dropped. Depth first, the cheaper child first
    (the sum of arrival ticks; a tie goes to ``order``), up to the first node with no
    conflict. With ``detour`` set, a group with no schedule on its path tries its other
    paths: those it was given before, then the ``detour``'s for the groups it now gives way
    to, planned one at a time."""

    def __init__(self, paths: Sequence[FloatArray], back: Sequence[int],
                 order: Sequence[int]) -> None:  # fmt: skip
        self.paths = [[p] for p in paths]  # each group's candidate paths, its own first
        self.origin: list[list[tuple[int, int]]] = [[(-1, -1)] for _ in paths]
        self.back = list(back)
        self.rank = {g: i for i, g in enumerate(order)}
        self.detour: Detour | None = None
        self.detours_left = 0
        self.expanded = 0
        self._pairs: dict[tuple[int, int, int, int], BoolArray] = {}
        self._calls = [0] * len(paths)
        self._asked: dict[tuple[int, tuple[int, ...]], tuple[int, Iterator[FloatArray]] | None]
        self._asked = {}

    def conflicts(self, g: int, i: int, h: int, j: int) -> BoolArray:
        """State conflicts of ``g``'s candidate path ``i`` with ``h``'s ``j`` (cached)."""
        key = (g, i, h, j)
        c = self._pairs.get(key)
        if c is None:
            c = state_conflicts(self.paths[g][i], self.paths[h][j],
                                max(self.back[g], self.back[h]))  # fmt: skip
            self._pairs[key] = c
        return c

    def _earliest(self, g: int, i: int, node: _Node) -> IntArray | None:
        above = sorted(node.higher[g])
        lengths = [len(self.paths[h][node.choice[h]]) for h in range(len(self.paths))]
        lengths[g] = len(self.paths[g][i])
        wait = max((len(node.states[h]) for h in above), default=0)
        around = [(self.conflicts(g, i, h, node.choice[h]), node.states[h]) for h in above]
        return _earliest_around(lengths[g], around, sum(lengths) + max(lengths) + 1 + wait)

    def _candidates(self, g: int, node: _Node) -> Iterator[int]:
        # Its path now; with detours, its other paths, then new ones for whom it gives way to.
        yield node.choice[g]
        if self.detour is None:
            return
        yield from (i for i in range(len(self.paths[g])) if i != node.choice[g])
        key = (g, tuple(sorted(node.higher[g], key=self.rank.__getitem__)))
        if key not in self._asked:
            if self.detours_left <= 0:
                return
            self.detours_left -= 1
            call, self._calls[g] = self._calls[g], self._calls[g] + 1
            self._asked[key] = (call, iter(self.detour(g, list(key[1]))))
        asked = self._asked[key]
        if asked is None:
            return
        call, others = asked
        for k, other in enumerate(others):
            self.paths[g].append(np.asarray(other, dtype=float))
            self.origin[g].append((call, k))
            yield len(self.paths[g]) - 1
        self._asked[key] = None  # (all it had)

    def _schedule(self, g: int, node: _Node) -> bool:
        for i in self._candidates(g, node):
            got = self._earliest(g, i, node)
            if got is not None:
                node.choice[g], node.states[g] = i, got
                return True
        return False

    def _child(self, node: _Node, first: int, second: int) -> _Node | None:
        # ``second`` gives way to ``first`` (and so to all that ``first`` gives way to).
        higher = list(node.higher)
        ups = node.higher[first] | {first}
        below = [y for y in range(len(higher)) if y == second or second in higher[y]]
        for y in below:
            higher[y] = higher[y] | ups
        child = _Node(higher, list(node.choice), list(node.states))
        for y in sorted(below, key=lambda y: len(higher[y])):  # (those it gives way to first)
            if not self._schedule(y, child):
                return None
        return child

    def _first_conflict(self, node: _Node) -> tuple[int, int] | None:
        best: tuple[int, int, int] | None = None
        g_n = len(self.paths)
        for a in range(g_n):
            for b in range(a + 1, g_n):
                if a in node.higher[b] or b in node.higher[a]:
                    continue  # (ordered: the one below keeps clear of the other)
                sa, sb = node.states[a], node.states[b]
                t_n = max(len(sa), len(sb))
                at_a = np.full(t_n, sa[-1])
                at_a[: len(sa)] = sa
                at_b = np.full(t_n, sb[-1])
                at_b[: len(sb)] = sb
                hit = self.conflicts(a, node.choice[a], b, node.choice[b])[at_a, at_b]
                if hit.any():
                    t = int(np.argmax(hit))
                    if best is None or t < best[0]:
                        best = (t, a, b)
        return None if best is None else (best[1], best[2])

    def run(self, max_nodes: int) -> Schedules | None:
        """The schedules of the first node with no conflict, within ``max_nodes`` nodes."""
        g_n = len(self.paths)
        root = _Node([frozenset()] * g_n, [0] * g_n, [np.zeros(1, dtype=np.int64)] * g_n)
        for g in range(g_n):
            if not self._schedule(g, root):
                return None
        stack = [root]
        for _ in range(max_nodes):
            if not stack:
                break
            node = stack.pop()
            self.expanded += 1
            pair = self._first_conflict(node)
            if pair is None:
                return self._schedules(node)
            a, b = pair
            children = []
            for first, second in ((a, b), (b, a)):
                child = self._child(node, first, second)
                if child is not None:
                    tie = 0 if self.rank[first] < self.rank[second] else 1
                    children.append((child.cost, tie, child))
            children.sort(key=lambda c: (c[0], c[1]), reverse=True)  # (the best popped next)
            stack.extend(c[2] for c in children)
        return None

    def _schedules(self, node: _Node) -> Schedules:
        g_n = len(self.paths)
        conflicts: list[list[BoolArray | None]] = [
            [self.conflicts(a, node.choice[a], b, node.choice[b]) if a != b else None
             for b in range(g_n)] for a in range(g_n)
        ]  # fmt: skip
        order = sorted(range(g_n), key=lambda g: (len(node.higher[g]), self.rank[g]))
        detoured = {g: self.origin[g][i] for g, i in enumerate(node.choice) if i != 0}
        return Schedules(order, node.states, precedences(node.states, conflicts),
                         self.expanded, detoured)  # fmt: skip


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


__all__ = ["Detour", "Schedules", "allowed_states", "earliest_schedule", "footprint_overlaps",
           "precedences", "prioritised_schedules", "state_conflicts", "wake_states"]  # fmt: skip
