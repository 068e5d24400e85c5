"""Straight motions in the ellipse's space, checked state by state at a resolution.

Shared by the planners and the path simplifier: the intermediate states of many motions go
through the batched validity checker in a few big calls.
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


def check_motions(
    space: EllipseStateSpace,
    checker: ValidityChecker,
    a: ArrayLike,
    b: ArrayLike,
    resolution: float,
    chunk_states: int = CHUNK_STATES,
    deadline: float | None = None,
) -> NDArray[np.bool_]:
    """Which straight motions ``a[e] -> b[e]`` have every interior state valid at ``resolution``.

    Endpoints are assumed valid. Motions are processed in groups of about ``chunk_states``
    interior states, each group in one validity call. With a ``deadline`` (a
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
    per = n - 1
    cum = np.cumsum(per)
    buf = np.empty((max(1, min(int(cum[-1]), chunk_states + int(per.max()))), 5))
    lo = 0
    while lo < m:
        if deadline is not None and time.perf_counter() > deadline:
            raise OutOfTime
        base = cum[lo - 1] if lo else 0
        hi = max(int(np.searchsorted(cum, base + chunk_states, side="right")), lo + 1)
        count = int(cum[hi - 1] - base)
        if count:
            states = buf[:count]
            _fill_states(a[lo:hi], d[lo:hi], n[lo:hi], states)
            bad = np.flatnonzero(~checker.is_valid(states))
            if bad.size:
                owner = np.searchsorted(cum[lo:hi] - base, bad, side="right")
                ok[lo + np.unique(owner)] = False
        lo = hi
    return ok


def path_is_valid(
    space: EllipseStateSpace, checker: ValidityChecker, configs: ArrayLike, resolution: float
) -> bool:
    """Whether every waypoint and every state between waypoints (at ``resolution``) is valid."""
    c = np.asarray(configs, dtype=float).reshape(-1, 5)
    if not checker.is_valid(c).all():
        return False
    return bool(check_motions(space, checker, c[:-1], c[1:], resolution).all())
