"""Points where two ellipse boundaries meet (the ``z`` and ``p`` of eq. 5).

Method. Map ``a``, the ellipse with the larger semi-axis, to the unit circle
``p(u) = (cos u, sin u)``. On it the other ellipse's normalised implicit function is a
trigonometric polynomial of degree two,
``f(u) = |M p(u) + m|^2 - 1``, and the intersections are the real zeros of ``f``. Solving
``f = 0`` directly is fragile at tangencies, where a double root splits or vanishes under
rounding. Instead we first find the critical points of ``f``. They are the unit-modulus roots of
``z^2 f'(u)``, a quartic in ``z = exp(iu)``; we get them from the eigenvalues of its companion
matrix and polish them with Newton. They cut the circle into arcs on which ``f`` is monotone.
An arc whose ends have opposite signs holds exactly one simple root, which safeguarded Newton
(with bisection as the fallback) finds to full precision. A critical value within rounding of
zero is a tangency, and it is reported once. Why this is robust:

* a root is never looked for near a double root: every search is bracketed on a monotone arc,
  and tangencies come from the well-conditioned extremum of ``f``, not from its root;
* ``z = exp(iu)`` covers the whole circle, so no parameter value is lost (``tan(u/2)`` loses
  ``u = pi``). The one degenerate case is ``b`` being a circle in ``a``'s frame (equal aspect and
  orientation); there the quartic drops to degree two, and that case is handled in closed form;
* the whole circle's extrema are known, so coincidence means ``|f| <= tol`` everywhere, which is
  a test rather than a guess;
* pairs whose bounding circles are apart are rejected before any of this.

The price of the zero tolerance: two crossings closer than about ``sqrt(tol)`` (relative) come
out as one tangent point, and a crossing within about ``tol ** (1/3)`` of a tangency (near
third-order contact) merges with it. Here ``tol`` is ``64 eps`` times the size of the terms,
which grows with ``|coordinates| / size``.

The kernel is compiled with numba; :func:`ellipse_intersection_many` loops over many pairs in
compiled code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.geometry.ellipse import Ellipse, FloatArray, contains

__all__ = [
    "ellipse_intersection",
    "ellipse_intersection_into",
    "ellipse_intersection_many",
    "ellipses_overlap",
    "intersection_centroid",
]

_EPS = 2.220446049250313e-16
_TWO_PI = 2.0 * math.pi
#: Zero tolerance on ``f``, in units of eps times the size of the terms that form ``f``.
#: Rounded tangencies in the tests land within 2 of these units, so 64 leaves a wide margin.
#: Critical values below the tolerance count as zero, which turns a rounded tangency into
#: exactly one point.
_TOL_FACTOR = 64.0
#: Below this ratio ``|2 c2| / |c1|`` the quartic is treated as the quadratic it nearly is. The
#: two roots dropped then have modulus about 1e14, far from the unit circle.
_DEGREE_DROP = 1e-14
#: Roots whose parameters are this close (radians on ``a``) are one point.
_DEDUP = 1e-10


@njit(cache=True, inline="always")
def _f012(
    m00: float, m01: float, m10: float, m11: float, v0: float, v1: float, u: float
) -> tuple[float, float, float]:
    """``f``, ``f'`` and ``f''`` at parameter ``u``."""
    c = math.cos(u)
    s = math.sin(u)
    a0 = m00 * c + m01 * s  # M p
    a1 = m10 * c + m11 * s
    g0 = a0 + v0  # M p + m
    g1 = a1 + v1
    h0 = m01 * c - m00 * s  # M p'
    h1 = m11 * c - m10 * s
    f = g0 * g0 + g1 * g1 - 1.0
    d1 = 2.0 * (g0 * h0 + g1 * h1)
    d2 = 2.0 * (h0 * h0 + h1 * h1) - 2.0 * (g0 * a0 + g1 * a1)  # p'' = -p
    return f, d1, d2


@njit(cache=True)
def _bracket_root(
    m00: float,
    m01: float,
    m10: float,
    m11: float,
    v0: float,
    v1: float,
    lo: float,
    hi: float,
    flo: float,
    fhi: float,
) -> float:
    """The root of ``f`` in ``(lo, hi)`` where ``f(lo)`` and ``f(hi)`` differ in sign.

    Newton from the regula-falsi point, falling back to bisection whenever a step leaves the
    bracket, so it always converges; on a monotone arc it converges quadratically.
    """
    x = lo - flo * (hi - lo) / (fhi - flo)
    if not (lo < x < hi):
        x = 0.5 * (lo + hi)
    for _ in range(100):
        fx, dfx, _d2 = _f012(m00, m01, m10, m11, v0, v1, x)
        if fx == 0.0:
            return x
        if (fx < 0.0) == (flo < 0.0):
            lo = x
            flo = fx
        else:
            hi = x
        xn = x - fx / dfx if dfx != 0.0 else lo - 1.0
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= 4.0 * _EPS * (1.0 + abs(x)) or hi - lo <= 4.0 * _EPS * (1.0 + abs(x)):
            return xn
        x = xn
    return x


@njit(cache=True)
def ellipse_intersection_into(
    xa: float,
    ya: float,
    tha: float,
    sa: float,
    ta: float,
    xb: float,
    yb: float,
    thb: float,
    sb: float,
    tb: float,
    out: NDArray[np.float64],
) -> int:
    """Write the intersection points into ``out[:k]`` (``out`` is ``(4, 2)``) and return ``k``.

    Returns ``-1`` when the two boundaries are the same curve. The compiled, scalar form of
    :func:`ellipse_intersection`, for compiled callers.
    """
    # Parametrise the larger ellipse: the smaller one's implicit function over it is then
    # dominated by its quadratic term, far from the degree-two degenerate case.
    if max(sb, tb) > max(sa, ta):
        xa, ya, tha, sa, ta, xb, yb, thb, sb, tb = xb, yb, thb, sb, tb, xa, ya, tha, sa, ta
    dx = xa - xb
    dy = ya - yb
    if math.hypot(dx, dy) > (max(sa, ta) + max(sb, tb)) * (1.0 + 1e-10):
        return 0  # bounding circles apart

    # Point of a at parameter u, in b's normalised frame: M p(u) + m.
    cp = math.cos(tha - thb)
    sp = math.sin(tha - thb)
    m00 = cp * sa / sb
    m01 = -sp * ta / sb
    m10 = sp * sa / tb
    m11 = cp * ta / tb
    cb = math.cos(thb)
    snb = math.sin(thb)
    v0 = (cb * dx + snb * dy) / sb
    v1 = (cb * dy - snb * dx) / tb

    # Fourier coefficients of f = sum_k c_k z^k (c_{-k} = conj(c_k)).
    g00 = m00 * m00 + m10 * m10
    g11 = m01 * m01 + m11 * m11
    g01 = m00 * m01 + m10 * m11
    w0 = m00 * v0 + m10 * v1
    w1 = m01 * v0 + m11 * v1
    c2 = complex(0.25 * (g00 - g11), -0.5 * g01)
    c1 = complex(w0, -w1)
    c0 = 0.5 * (g00 + g11) + v0 * v0 + v1 * v1 - 1.0

    # Rounding in f is about eps times the size of the terms that cancel in M p + m. That
    # includes the absolute coordinates, whose own rounding shifts m.
    coord = max(max(abs(xa), abs(ya)), max(abs(xb), abs(yb)))
    scale = 1.0 + math.sqrt(g00 + g11) + math.hypot(v0, v1) + coord / min(sb, tb)
    tol = _TOL_FACTOR * _EPS * scale

    parts = np.empty(8)
    npart = 0
    a1 = abs(c1)
    a2 = abs(c2)
    if a1 == 0.0 and a2 == 0.0:
        # f is constant: b is a circle concentric with a's image (coincident or nested).
        return -1 if abs(c0) <= tol else 0
    if 2.0 * a2 <= _DEGREE_DROP * a1:
        # b is a circle in a's frame: f' = 0 at u = -arg(c1) and its antipode.
        u0 = -math.atan2(c1.imag, c1.real)
        parts[0] = u0
        parts[1] = u0 + math.pi
        npart = 2
    else:
        # Critical points: roots of 2 c2 z^4 + c1 z^3 - conj(c1) z - 2 conj(c2).
        comp = np.zeros((4, 4), dtype=np.complex128)
        den = 2.0 * c2
        comp[0, 0] = -c1 / den
        comp[0, 2] = c1.conjugate() / den
        comp[0, 3] = 2.0 * c2.conjugate() / den
        comp[1, 0] = 1.0
        comp[2, 1] = 1.0
        comp[3, 2] = 1.0
        roots = np.linalg.eigvals(comp)
        for r in roots:
            if not (math.isfinite(r.real) and math.isfinite(r.imag)) or r == 0:
                continue
            u0 = math.atan2(r.imag, r.real)
            # Keep the raw estimate as well as the polished one: extra cut points are harmless
            # (f stays monotone between them), a missing critical point is not.
            parts[npart] = u0
            npart += 1
            # Newton on f'. No convergence test is needed to keep the result: where f is
            # nearly flat, rounding stops the steps from shrinking, yet the point is still
            # better than the raw one.
            u = u0
            for _ in range(8):
                _f, d1, d2 = _f012(m00, m01, m10, m11, v0, v1, u)
                if d2 == 0.0:
                    break
                step = d1 / d2
                u -= step
                if abs(step) <= 1e-15 or abs(u - u0) > 1.0:
                    break
            if math.isfinite(u) and abs(u - u0) <= 1.0:
                parts[npart] = u
                npart += 1
    if npart == 0:
        return 0
    if npart == 1:
        parts[1] = parts[0] + math.pi
        npart = 2

    # Sort the cut points on [0, 2 pi) (insertion sort: at most 8).
    for i in range(npart):
        parts[i] = parts[i] % _TWO_PI
    for i in range(1, npart):
        key = parts[i]
        j = i - 1
        while j >= 0 and parts[j] > key:
            parts[j + 1] = parts[j]
            j -= 1
        parts[j + 1] = key
    fv = np.empty(npart)
    j0 = -1
    for i in range(npart):
        fv[i] = _f012(m00, m01, m10, m11, v0, v1, parts[i])[0]
        if j0 < 0 and abs(fv[i]) > tol:
            j0 = i
    if j0 < 0:
        return -1  # |f| <= tol at every extremum, hence everywhere: the same curve

    # Walk once round the circle from a point where f is clearly nonzero. A run of near-zero
    # cut points is one contact: a crossing if f changes sign across it, else a tangency.
    found = np.empty(8)
    fabs = np.empty(8)
    nfound = 0
    prev = 0  # offsets from j0; the point at offset npart is j0 again
    off = 1
    while off <= npart:
        j = (j0 + off) % npart
        if abs(fv[j]) > tol:
            nxt = off
            best = -1
        else:
            best = j
            nxt = off
            while abs(fv[(j0 + nxt) % npart]) <= tol:
                if abs(fv[(j0 + nxt) % npart]) < abs(fv[best]):
                    best = (j0 + nxt) % npart
                nxt += 1
        ip = (j0 + prev) % npart
        inx = (j0 + nxt) % npart
        fp = fv[ip]
        fn = fv[inx]
        if (fp < 0.0) != (fn < 0.0):
            lo = parts[ip] + _TWO_PI * ((j0 + prev) // npart)
            hi = parts[inx] + _TWO_PI * ((j0 + nxt) // npart)
            u = _bracket_root(m00, m01, m10, m11, v0, v1, lo, hi, fp, fn)
            found[nfound] = u
            fabs[nfound] = abs(_f012(m00, m01, m10, m11, v0, v1, u)[0])
            nfound += 1
        elif best >= 0:
            found[nfound] = parts[best]
            fabs[nfound] = abs(fv[best])
            nfound += 1
        prev = nxt
        off = nxt + 1

    # Drop duplicates (a safety net; the walk already reports each contact once).
    k = 0
    for i in range(nfound):
        ui = found[i] % _TWO_PI
        dup = False
        for j in range(k):
            d = abs(ui - found[j])
            if min(d, _TWO_PI - d) <= _DEDUP:
                dup = True
                if fabs[i] < fabs[j]:
                    found[j] = ui
                    fabs[j] = fabs[i]
                break
        if not dup:
            found[k] = ui
            fabs[k] = fabs[i]
            k += 1
    # At most 4 real intersections (Bezout); keep the best if rounding ever produced more.
    while k > 4:
        worst = 0
        for i in range(1, k):
            if fabs[i] > fabs[worst]:
                worst = i
        found[worst] = found[k - 1]
        fabs[worst] = fabs[k - 1]
        k -= 1

    ca = math.cos(tha)
    sna = math.sin(tha)
    for i in range(k):
        lx = sa * math.cos(found[i])
        ly = ta * math.sin(found[i])
        out[i, 0] = xa + ca * lx - sna * ly
        out[i, 1] = ya + sna * lx + ca * ly
    return k


@njit(cache=True)
def _intersect_many(
    pa: NDArray[np.float64],
    pb: NDArray[np.float64],
    counts: NDArray[np.int64],
    points: NDArray[np.float64],
    coincident: NDArray[np.bool_],
) -> None:
    for i in range(pa.shape[0]):
        k = ellipse_intersection_into(
            pa[i, 0], pa[i, 1], pa[i, 2], pa[i, 3], pa[i, 4],
            pb[i, 0], pb[i, 1], pb[i, 2], pb[i, 3], pb[i, 4],
            points[i],
        )  # fmt: skip
        if k < 0:
            coincident[i] = True
            counts[i] = 0
        else:
            counts[i] = k


def ellipse_intersection(a: Ellipse, b: Ellipse) -> tuple[FloatArray, bool]:
    """Points where the boundaries of ``a`` and ``b`` meet, and whether they are one curve.

    Returns ``(points, coincident)``. ``points`` is a ``(k, 2)`` array, with ``k`` in 0..4, and
    each tangency appears once. When ``coincident`` is True the curves are the same within
    rounding, and ``points`` is empty ``(0, 2)``.
    """
    out = np.empty((4, 2))
    k = ellipse_intersection_into(a.x, a.y, a.theta, a.s, a.t, b.x, b.y, b.theta, b.s, b.t, out)
    if k < 0:
        return np.empty((0, 2)), True
    return out[:k].copy(), False


def ellipse_intersection_many(
    params_a: ArrayLike, params_b: ArrayLike
) -> tuple[NDArray[np.int64], FloatArray, NDArray[np.bool_]]:
    """:func:`ellipse_intersection` for many pairs at once.

    ``params_a`` and ``params_b`` are ``(M, 5)`` arrays of ``[x, y, theta, s, t]``. A single
    ``(5,)`` row broadcasts against the other side. Returns ``(counts, points, coincident)``:
    ``counts`` ``(M,)`` int, ``points`` ``(M, 4, 2)``, where only ``points[i, :counts[i]]`` is
    meaningful (the rest is NaN), and ``coincident`` ``(M,)`` bool, where coincident rows have
    count 0.
    """
    pa = np.atleast_2d(np.asarray(params_a, dtype=float))
    pb = np.atleast_2d(np.asarray(params_b, dtype=float))
    if pa.shape[-1] != 5 or pb.shape[-1] != 5 or pa.ndim != 2 or pb.ndim != 2:
        raise ValueError(f"expected (M, 5) parameter arrays, got {pa.shape} and {pb.shape}")
    pa, pb = np.broadcast_arrays(pa, pb)
    pa = np.ascontiguousarray(pa)
    pb = np.ascontiguousarray(pb)
    for p in (pa, pb):
        if not np.all(np.isfinite(p)) or np.any(p[:, 3:] <= 0):
            raise ValueError("ellipse parameters must be finite with positive semi-axes")
    m = pa.shape[0]
    counts = np.zeros(m, dtype=np.int64)
    points = np.full((m, 4, 2), np.nan)
    coincident = np.zeros(m, dtype=np.bool_)
    _intersect_many(pa, pb, counts, points, coincident)
    return counts, points, coincident


def ellipses_overlap(params_a: ArrayLike, params_b: ArrayLike) -> NDArray[np.bool_]:
    """Whether the closed ellipses ``params_a`` and ``params_b`` (``(M, 5)`` each, or a
    ``(5,)`` row against many) share a point: their boundaries meet (touching included), or
    one holds the other, and then it holds the other's centre."""
    pa = np.atleast_2d(np.asarray(params_a, dtype=float))
    pb = np.atleast_2d(np.asarray(params_b, dtype=float))
    counts, _, coincident = ellipse_intersection_many(pa, pb)
    pa, pb = np.broadcast_arrays(pa, pb)
    inside = contains(pb[:, :2], *pa[:, :5].T) | contains(pa[:, :2], *pb[:, :5].T)
    return (counts > 0) | coincident | inside


def intersection_centroid(a: Ellipse, b: Ellipse) -> tuple[float, FloatArray | None]:
    """Eq. 5's ``(z, p)``: the number of intersection points and their centroid.

    ``z`` is ``math.inf`` for coincident boundaries. ``p`` is None when ``z`` is 0 or inf.
    """
    points, coincident = ellipse_intersection(a, b)
    if coincident:
        return math.inf, None
    if len(points) == 0:
        return 0, None
    return len(points), points.mean(axis=0)
