"""Straight motions in the ellipse's space, certified valid at every state along them.

Shared by the planners and the path simplifier: the states of many motions go through the
batched validity checker in a few big calls.

**The bound.** Along the straight motion ``a -> a + d`` (fraction ``f`` in [0, 1]), a point
``c + R(theta) diag(s, t) u`` of the filled ellipse (``|u| <= 1``) moves, between fractions
``f1`` and ``f2``, by at most ``L |f2 - f1|`` with
``L = |(dx, dy)| + |dtheta| max(s, t) + max(|ds|, |dt|)`` (``max(s, t)`` over both ends): the
centre moves by ``|f2 - f1| |(dx, dy)|``, turning the frame moves a point at most ``max(s, t)``
from the centre by at most ``|f2 - f1| |dtheta|``, and changing the semi-axes moves it by at most
``|f2 - f1| max(|ds|, |dt|)``. So every state within ``h`` of a state checked with the margin
grown by ``L h`` keeps the margin.

**The certificate.** A motion is cut into ``n = max(1, ceil(length / resolution))`` stretches,
each checked at its middle state with the margin grown by ``L / (2 n)``; a stretch whose middle
fails that test but keeps the plain margin is halved, each half checked in turn with half the
growth, and so on. The motion is valid when every stretch is certified; invalid when a checked
state breaks the plain margin, or when halving would check more than ``REFINE_FACTOR n +
REFINE_EXTRA`` states beyond the first ``n`` (a motion that grazes the margin along its length;
refused, never let through). Both ends are inside stretches: the motion certifies them too.
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import ValidityChecker

FloatArray = NDArray[np.float64]


class OutOfTime(Exception):
    """A deadline passed in the middle of a batched check (planning gives up in time)."""


#: States per validity call when checking edges: bounds the temporary memory (~40 MB).
CHUNK_STATES = 1 << 20
#: A motion's halvings may check at most ``REFINE_FACTOR n + REFINE_EXTRA`` more states (its
#: ``n`` first ones aside) before it is refused: enough to certify a motion that leaves a state
#: on the margin's very edge (about two states a halving, 50 halvings), not to crawl along one.
REFINE_FACTOR = 8
REFINE_EXTRA = 100


@nb.njit(cache=True)
def _fill_states(a: np.ndarray, d: np.ndarray, n: np.ndarray, out: np.ndarray) -> None:
    # Written in place: fancy indexing (a[owner] + f * d[owner]) costs several times more.
    pos = 0
    for e in range(a.shape[0]):
        inv = 1.0 / n[e]
        for k in range(1, n[e]):
            f = k * inv
            for j in range(5):
                out[pos, j] = a[e, j] + f * d[e, j]
            pos += 1


def _steps(space: EllipseStateSpace, a: FloatArray, b: FloatArray, resolution: float):
    d = space.difference(a, b)
    n = np.maximum(1, np.ceil(space.distance(a, b) / resolution)).astype(np.int64)
    return d, n


def motion_states(
    space: EllipseStateSpace, a: ArrayLike, b: ArrayLike, resolution: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Intermediate states of the straight motions ``a[e] -> b[e]`` (``(E, 5)`` each).

    Each motion of metric length L is cut into ``n = max(1, ceil(L / resolution))`` equal steps;
    the ``n - 1`` interior states are returned, stacked, with the motion index of each.
    Endpoints are not included (they are checked as vertices).
    """
    a = np.ascontiguousarray(a, dtype=float).reshape(-1, 5)
    b = np.asarray(b, dtype=float).reshape(-1, 5)
    d, n = _steps(space, a, b, resolution)
    out = np.empty((int((n - 1).sum()), 5))
    _fill_states(a, np.ascontiguousarray(d), n, out)
    return out, np.repeat(np.arange(len(a)), n - 1)


def motion_rates(a: ArrayLike, d: ArrayLike) -> FloatArray:
    """Per motion ``a -> a + d``, the bound ``L`` (module docstring): no point of the filled
    ellipse moves more than ``L |f2 - f1|`` between fractions ``f1`` and ``f2`` of it."""
    a = np.asarray(a, dtype=float).reshape(-1, 5)
    d = np.asarray(d, dtype=float).reshape(-1, 5)
    b = a + d
    reach = np.max(np.abs(np.hstack((a[:, 3:], b[:, 3:]))), axis=1)
    return (np.hypot(d[:, 0], d[:, 1]) + np.abs(d[:, 2]) * reach
            + np.maximum(np.abs(d[:, 3]), np.abs(d[:, 4])))  # fmt: skip


def check_motions(
    space: EllipseStateSpace,
    checker: ValidityChecker,
    a: ArrayLike,
    b: ArrayLike,
    resolution: float,
    chunk_states: int = CHUNK_STATES,
    deadline: float | None = None,
    sampled: bool = False,
) -> NDArray[np.bool_]:
    """Which straight motions ``a[e] -> b[e]`` keep the checker's margin at every state along
    them, ends included (the certificate of the module docstring).

    With ``sampled``, or for a checker without ``certify_motions`` (one of the caller's own),
    the plain test of the states every ``resolution`` between the ends, which are assumed
    valid: no certificate (for judgements such as which stretch of a path keeps a preferred
    clearance, where a graze must not count as a breach). Motions go to the
    checker in groups of about ``chunk_states`` stretches; with a ``deadline`` (a
    ``time.perf_counter()`` value), ``OutOfTime`` is raised between groups once it has passed.
    """
    a = np.ascontiguousarray(a, dtype=float).reshape(-1, 5)
    b = np.asarray(b, dtype=float).reshape(-1, 5)
    m = len(a)
    ok = np.ones(m, dtype=bool)
    if m == 0:
        return ok
    d, n = _steps(space, a, b, resolution)
    d = np.ascontiguousarray(d)
    certify = getattr(checker, "certify_motions", None)
    if certify is None or sampled:
        return _check_sampled(checker, a, d, n, ok, chunk_states, deadline)
    rate = motion_rates(a, d)
    cap = REFINE_FACTOR * n + REFINE_EXTRA
    for lo, hi, _ in _groups(np.cumsum(n), chunk_states, deadline):
        ok[lo:hi] = certify(a[lo:hi], d[lo:hi], n[lo:hi], rate[lo:hi], cap[lo:hi])
    return ok


def _groups(cum: NDArray[np.int64], chunk_states: int, deadline: float | None):
    """Consecutive motions ``[lo, hi)`` of about ``chunk_states`` states (``cum``: the running
    count of each motion's states), with the count before ``lo``; ``OutOfTime`` between groups
    once ``deadline`` has passed."""
    lo, m = 0, len(cum)
    while lo < m:
        if deadline is not None and time.perf_counter() > deadline:
            raise OutOfTime
        base = cum[lo - 1] if lo else 0
        hi = max(int(np.searchsorted(cum, base + chunk_states, side="right")), lo + 1)
        yield lo, hi, base
        lo = hi


def _check_sampled(checker, a, d, n, ok, chunk_states, deadline) -> NDArray[np.bool_]:
    """The interior states every ``resolution`` (``motion_states``), plain test."""
    per = n - 1
    cum = np.cumsum(per)
    buf = np.empty((max(1, min(int(cum[-1]), chunk_states + int(per.max()))), 5))
    for lo, hi, base in _groups(cum, chunk_states, deadline):
        count = int(cum[hi - 1] - base)
        if count:
            states = buf[:count]
            _fill_states(a[lo:hi], d[lo:hi], n[lo:hi], states)
            bad = np.flatnonzero(~checker.is_valid(states))
            if bad.size:
                owner = np.searchsorted(cum[lo:hi] - base, bad, side="right")
                ok[lo + np.unique(owner)] = False
    return ok


def warm_up(space: EllipseStateSpace, checker: ValidityChecker, config: ArrayLike) -> None:
    """Compile (or load) the validity and certificate kernels now, on one configuration, so
    that a planner's clock that starts next measures planning, not compiling."""
    # A writable copy: numba compiles a kernel apart for read-only arrays (a scenario's frozen
    # start, say), which the planner's own arrays never are.
    c = np.array(config, dtype=float).reshape(1, 5)
    checker.is_valid(c)
    check_motions(space, checker, c, c, 1.0)
    motion_states(space, c, c, 1.0)


def path_is_valid(
    space: EllipseStateSpace, checker: ValidityChecker, configs: ArrayLike, resolution: float
) -> bool:
    """Whether every waypoint is valid and every motion between waypoints is certified
    (``check_motions``)."""
    c = np.asarray(configs, dtype=float).reshape(-1, 5)
    if not checker.is_valid(c).all():
        return False
    return bool(check_motions(space, checker, c[:-1], c[1:], resolution).all())
