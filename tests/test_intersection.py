"""Tests for ``swarmnav.geometry.intersection``.

The main reference works independently of the implementation. It samples the boundary of the
*smaller* ellipse densely, finds sign changes of the other ellipse's implicit function and
bisects them, whereas the implementation solves for critical points on the *larger* one. Shapely
(4096-gon rings) is a second, coarser check. Every returned point is also checked against both
implicit equations, which is exact and does not depend on any reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarmnav.geometry.ellipse import Ellipse, to_local
from swarmnav.geometry.intersection import (
    ellipse_intersection,
    ellipse_intersection_many,
    ellipses_overlap,
    intersection_centroid,
)

# -- helpers ---------------------------------------------------------------------------------


def implicit(params: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Normalised implicit function (lx/s)^2 + (ly/t)^2 - 1 (``params`` broadcasts)."""
    x, y, th, s, t = (params[..., i] for i in range(5))
    q = to_local(pts, x, y, th)
    return (q[..., 0] / s) ** 2 + (q[..., 1] / t) ** 2 - 1.0


def size(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.maximum(np.max(a[..., 3:], axis=-1), np.max(b[..., 3:], axis=-1))


def brute_force(pa: np.ndarray, pb: np.ndarray, n: int = 8192):
    """Reference intersections of many pairs by dense sampling and bisection.

    Samples the smaller ellipse of each pair at ``n`` parameters and evaluates the other's
    implicit function. Returns ``(points, ambiguous)``: a list of ``(k, 2)`` arrays, and a mask
    of pairs with a sampled local extremum of that function within 1e-3 of zero (relative to
    its range). Those are near tangencies, which sampling cannot resolve.
    """
    swap = np.max(pa[:, 3:], axis=1) > np.max(pb[:, 3:], axis=1)
    small = np.where(swap[:, None], pb, pa)
    big = np.where(swap[:, None], pa, pb)
    u = np.linspace(0.0, 2 * math.pi, n, endpoint=False)

    def on_small(idx: np.ndarray, uu: np.ndarray) -> np.ndarray:
        x, y, th, s, t = (small[idx, i][..., None] for i in range(5))
        lx, ly = s * np.cos(uu), t * np.sin(uu)
        c, sn = np.cos(th), np.sin(th)
        return np.stack((x + c * lx - sn * ly, y + sn * lx + c * ly), axis=-1)

    idx = np.arange(len(pa))
    f = implicit(big[:, None, :], on_small(idx, u[None, :]))
    fn = np.roll(f, -1, axis=1)
    fp = np.roll(f, 1, axis=1)
    extremum = (f - fp) * (fn - f) <= 0
    rng = f.max(axis=1) - f.min(axis=1)
    ambiguous = np.any(extremum & (np.abs(f) < 1e-3 * rng[:, None]), axis=1)

    pi_, ji = np.nonzero((f < 0) != (fn < 0))
    lo = u[ji].copy()
    hi = lo + 2 * math.pi / n
    flo = f[pi_, ji]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        fm = implicit(big[pi_], on_small(pi_, mid[:, None])[:, 0])
        left = (fm < 0) == (flo < 0)
        lo = np.where(left, mid, lo)
        flo = np.where(left, fm, flo)
        hi = np.where(left, hi, mid)
    pts = on_small(pi_, (0.5 * (lo + hi))[:, None])[:, 0]
    out = [pts[pi_ == i] for i in range(len(pa))]
    return out, ambiguous


def shapely_points(a: np.ndarray, b: np.ndarray, n: int = 4096) -> np.ndarray:
    ra = shapely.LinearRing(Ellipse.from_array(a).boundary(n))
    rb = shapely.LinearRing(Ellipse.from_array(b).boundary(n))
    return shapely.get_coordinates(ra.intersection(rb))


def assert_same_points(got: np.ndarray, want: np.ndarray, tol: float) -> None:
    got = np.asarray(got, dtype=float).reshape(-1, 2)
    want = np.asarray(want, dtype=float).reshape(-1, 2)
    assert len(got) == len(want), f"{len(got)} points, expected {len(want)}:\n{got}\n{want}"
    if len(got) == 0:
        return
    d = np.linalg.norm(got[:, None, :] - want[None, :, :], axis=-1)
    # With a one-to-one match: every point has a partner, and no partner is used twice.
    assert np.all(d.min(axis=1) <= tol), f"\n{got}\nvs\n{want}\n(max {d.min(axis=1).max()})"
    assert np.all(d.min(axis=0) <= tol), f"\n{got}\nvs\n{want}\n(max {d.min(axis=0).max()})"


def assert_on_both(a: np.ndarray, b: np.ndarray, pts: np.ndarray, tol: float = 1e-7) -> None:
    if len(pts):
        assert np.max(np.abs(implicit(a, pts))) <= tol
        assert np.max(np.abs(implicit(b, pts))) <= tol


def min_crossing_sine(a: Ellipse, b: Ellipse, pts: np.ndarray) -> float:
    """Smallest |sin| of the angle between the two curves at ``pts``.

    A rounding-level change of the inputs moves a crossing by about eps / sin: the tolerance
    of comparisons between two computations must allow for that.
    """
    if len(pts) == 0:
        return 1.0

    def grad(e: Ellipse) -> np.ndarray:
        q = e.to_local(pts)
        gx, gy = q[:, 0] / e.s**2, q[:, 1] / e.t**2
        c, sn = math.cos(e.theta), math.sin(e.theta)
        g = np.column_stack((c * gx - sn * gy, sn * gx + c * gy))
        return g / np.linalg.norm(g, axis=1)[:, None]

    ga, gb = grad(a), grad(b)
    return float(np.min(np.abs(ga[:, 0] * gb[:, 1] - ga[:, 1] * gb[:, 0])))


def inter(a: tuple | np.ndarray, b: tuple | np.ndarray) -> tuple[np.ndarray, bool]:
    return ellipse_intersection(Ellipse(*a), Ellipse(*b))


def random_pairs(rng: np.random.Generator, m: int, offset: float = 0.0, near_similar=False):
    """Pairs whose bounding circles overlap: sizes log-uniform over 0.05..20 (ratios to 400)."""
    sa = np.exp(rng.uniform(np.log(0.05), np.log(20), (m, 2)))
    sb = np.exp(rng.uniform(np.log(0.05), np.log(20), (m, 2)))
    tha = rng.uniform(-math.pi, math.pi, m)
    thb = rng.uniform(-math.pi, math.pi, m)
    if near_similar:
        # b is a scaled copy of a's shape and orientation up to a tiny perturbation: the
        # quartic's leading coefficient is (nearly) zero, the degenerate case.
        lam = rng.uniform(0.3, 1.5, m)[:, None]
        eps = rng.choice([0.0, 1e-14, 1e-11, 1e-8, 1e-5], (m, 2))
        sb = lam * sa * (1 + eps)
        thb = tha + rng.choice([0.0, 1e-13, 1e-9, math.pi, math.pi / 2], m)
        swap = rng.uniform(size=m) < 0.2
        sb[swap] = sb[swap][:, ::-1]
        thb[swap] += math.pi / 2
    ca = offset + rng.uniform(-10, 10, (m, 2))
    r = np.max(sa, axis=1) + np.max(sb, axis=1)
    ang = rng.uniform(0, 2 * math.pi, m)
    dist = r * rng.uniform(0, 1, m)
    cb = ca + np.stack((np.cos(ang), np.sin(ang)), axis=1) * dist[:, None]
    pa = np.column_stack((ca, tha, sa))
    pb = np.column_stack((cb, thb, sb))
    return pa, pb


# -- against the references --------------------------------------------------------------


@pytest.mark.parametrize(
    ("seed", "offset", "near_similar"),
    [(1, 0.0, False), (2, 1e3, False), (3, 0.0, True), (4, -250.0, True)],
)
def test_matches_brute_force_on_random_pairs(seed: int, offset: float, near_similar: bool):
    rng = np.random.default_rng(seed)
    pa, pb = random_pairs(rng, 1000, offset, near_similar)
    ref, ambiguous = brute_force(pa, pb)
    counts, pts, coincident = ellipse_intersection_many(pa, pb)
    sizes = size(pa, pb)
    checked = 0
    for i in range(len(pa)):
        mine = pts[i, : counts[i]]
        assert np.all(np.isfinite(mine))
        assert_on_both(pa[i], pb[i], mine)
        if coincident[i]:
            # Only a few near-similar pairs can be coincident; they must really be the same
            # curve.
            assert near_similar
            probe = Ellipse.from_array(pa[i]).boundary(64)
            assert np.max(np.abs(implicit(pb[i], probe))) < 1e-9
            continue
        if ambiguous[i]:
            continue
        checked += 1
        assert counts[i] == len(ref[i]), (i, pa[i], pb[i], mine, ref[i])
        assert_same_points(mine, ref[i], 1e-9 * sizes[i])
    assert checked > 0.8 * len(pa)
    # Transversal crossings come in pairs; the even counts must all be exercised.
    assert set(counts[~ambiguous].tolist()) >= ({0, 2} if near_similar else {0, 2, 4})


def test_matches_shapely_on_random_pairs():
    rng = np.random.default_rng(11)
    pa, pb = random_pairs(rng, 300)
    _, ambiguous = brute_force(pa, pb)
    counts, pts, _ = ellipse_intersection_many(pa, pb)
    sizes = size(pa, pb)
    for i in np.nonzero(~ambiguous)[0]:
        # A 4096-gon is off the ellipse by ~3e-7 of its size; crossings move by that over the
        # sine of the crossing angle.
        assert_same_points(pts[i, : counts[i]], shapely_points(pa[i], pb[i]), 1e-4 * sizes[i])


def test_single_and_many_agree():
    rng = np.random.default_rng(5)
    pa, pb = random_pairs(rng, 200)
    counts, pts, coincident = ellipse_intersection_many(pa, pb)
    for i in range(len(pa)):
        single, co = inter(pa[i], pb[i])
        assert co == coincident[i]
        np.testing.assert_array_equal(single, pts[i, : counts[i]])
        assert np.all(np.isnan(pts[i, counts[i] :]))


def test_many_broadcasts_and_validates():
    a = np.array([0.0, 0.0, 0.0, 1.0, 1.0])
    bs = np.array([[1.0, 0.0, 0.0, 1.0, 1.0], [5.0, 0.0, 0.0, 1.0, 1.0], [0, 0, 2.0, 1, 1]])
    counts, pts, coincident = ellipse_intersection_many(a, bs)
    assert counts.tolist() == [2, 0, 0]
    assert coincident.tolist() == [False, False, True]
    assert pts.shape == (3, 4, 2)
    with pytest.raises(ValueError):
        ellipse_intersection_many(a, [[0, 0, 0, -1, 1]])
    with pytest.raises(ValueError):
        ellipse_intersection_many(a, [[0, 0, 0, 1]])


# -- constructed cases -------------------------------------------------------------------


def test_two_circles_crossing():
    # x^2 + y^2 = 1 and (x - 1)^2 + y^2 = 1: subtracting gives x = 1/2, y = +-sqrt(3)/2.
    pts, co = inter((0, 0, 0, 1, 1), (1, 0, 0.7, 1, 1))
    assert not co
    assert_same_points(pts, [[0.5, math.sqrt(3) / 2], [0.5, -math.sqrt(3) / 2]], 1e-12)
    # Radii 2 and 1, centres 2 apart: x = (4 - 1 + 4) / 4 = 7/4, y^2 = 4 - 49/16.
    pts, _ = inter((0, 0, 0, 2, 2), (2, 0, 0, 1, 1))
    y = math.sqrt(4 - 49 / 16)
    assert_same_points(pts, [[1.75, y], [1.75, -y]], 1e-12)


def _rigid(p: tuple, ang: float, shift: tuple[float, float]) -> tuple:
    """Apply a rotation by ``ang`` about the origin, then ``shift``, to an ellipse tuple."""
    x, y, th, s, t = p
    c, sn = math.cos(ang), math.sin(ang)
    return (c * x - sn * y + shift[0], sn * x + c * y + shift[1], th + ang, s, t)


def _rigid_pt(p, ang: float, shift: tuple[float, float]) -> np.ndarray:
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    c, sn = math.cos(ang), math.sin(ang)
    return np.column_stack((c * p[:, 0] - sn * p[:, 1], sn * p[:, 0] + c * p[:, 1])) + shift


# (a, b, expected points) constructed by hand.
HAND_CASES = {
    "external circles": ((0, 0, 0, 1, 1), (2, 0, 0.3, 1, 1), [[1, 0]]),
    "external ellipses": ((0, 0, 0, 2, 1), (3, 0, 0, 1, 0.5), [[2, 0]]),
    "external ellipses rotated": ((0, 0, math.pi / 2, 2, 1), (0, 2.5, 0, 1, 0.5), [[0, 2]]),
    # Circle of radius 1/4 < the ellipse's smallest radius of curvature (1/2), tangent inside.
    "internal at u=0": ((0, 0, 0, 2, 1), (1.75, 0, 0, 0.25, 0.25), [[2, 0]]),
    "internal at u=pi": ((0, 0, 0, 2, 1), (-1.75, 0, 0, 0.25, 0.25), [[-2, 0]]),
    # Ellipse inside an ellipse, touching both ends of the minor axis.
    "internal two tangencies": ((0, 0, 0, 3, 1), (0, 0, 0, 2, 1), [[0, 1], [0, -1]]),
    # x^2/9 + y^2/0.04 = 1 and x^2 + y^2 = 1: x^2 = 27/28, y^2 = 1/28.
    "four crossings": (
        (0, 0, 0, 3, 0.2),
        (0, 0, 0, 1, 1),
        [[sx * math.sqrt(27 / 28), sy * math.sqrt(1 / 28)] for sx in (1, -1) for sy in (1, -1)],
    ),
    # x^2/4 + y^2 = 1 and (x - 3/4)^2 + y^2 = (5/4)^2: eliminating y^2 gives
    # 3/4 x^2 - 3/2 x = 0, so x = 2 (y = 0, a double root: the tangency) or x = 0, y = +-1.
    "tangent + two crossings": (
        (0, 0, 0, 2, 1),
        (0.75, 0, 0, 1.25, 1.25),
        [[2, 0], [0, 1], [0, -1]],
    ),
    # The mirror image: the tangency is at parameter u = pi of the parametrised ellipse.
    "tangent at u=pi + two crossings": (
        (0, 0, 0, 2, 1),
        (-0.75, 0, 1.0, 1.25, 1.25),
        [[-2, 0], [0, 1], [0, -1]],
    ),
    "nested": ((0, 0, 0.4, 3, 2), (0.2, 0.1, 1.0, 1, 0.5), []),
    "far apart": ((0, 0, 0, 1, 1), (10, 0, 0, 1, 1), []),
    # Bounding circles overlap but the thin ellipses are parallel and apart.
    "parallel thin": ((0, 0, 0, 3, 0.2), (0, 1.5, 0, 3, 0.2), []),
}


@pytest.mark.parametrize("name", list(HAND_CASES))
@pytest.mark.parametrize(("ang", "shift"), [(0.0, (0.0, 0.0)), (0.7, (3.5, -120.25))])
def test_hand_cases(name: str, ang: float, shift: tuple[float, float]):
    a, b, want = HAND_CASES[name]
    a, b = _rigid(a, ang, shift), _rigid(b, ang, shift)
    want = _rigid_pt(want, ang, shift) if want else np.empty((0, 2))
    for first, second in ((a, b), (b, a)):
        pts, co = inter(first, second)
        assert not co
        assert_same_points(pts, want, 1e-9 * (1 + math.hypot(*shift)))
        assert_on_both(np.array(a), np.array(b), pts)


def test_crossing_at_parameter_pi():
    # Circle centre (-2, 1), radius 1, crosses x^2/4 + y^2 = 1 at (-2, 0), where the ellipse's
    # parameter is u = pi: the point tan(u/2) parametrisations lose. By symmetry in the line
    # through both centres the other crossing is the image of (-2, 0) under it.
    pts, co = inter((0, 0, 0, 2, 1), (-2, 1, 0, 1, 1))
    assert not co and len(pts) == 2
    assert np.min(np.linalg.norm(pts - [-2, 0], axis=1)) < 1e-12
    assert_on_both(np.array([0, 0, 0, 2, 1.0]), np.array([-2, 1, 0, 1, 1.0]), pts, 1e-13)


def test_homothetic_copies_are_the_degenerate_quadratic_case():
    # b similar to a with the same orientation: in a's normalised frame b is a circle, so the
    # quartic loses its leading coefficient. Scaling about a boundary point P by 0 < lam < 1
    # gives an ellipse inside a that touches it only at P; lam < 0 gives one outside touching at P.
    a = Ellipse(0.3, -0.2, 0.4, 2.0, 0.7)
    for lam in (0.3, 0.9, -0.5, -1.0, -2.5):
        for p in a.boundary(7):
            c = p + lam * (a.centre - p)
            b = Ellipse(c[0], c[1], a.theta, abs(lam) * a.s, abs(lam) * a.t)
            for first, second in ((a, b), (b, a)):
                pts, co = ellipse_intersection(first, second)
                assert not co
                assert_same_points(pts, p[None], 1e-9)
    # Translated copies: two crossings, at the points where the tangent is parallel to the shift.
    pts, _ = inter((0, 0, 0, 2, 1), (1e-3, 0, 0, 2, 1))
    y = math.sqrt(1 - 5e-4**2 / 4)
    assert_same_points(pts, [[5e-4, y], [5e-4, -y]], 1e-12)


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ((1, 2, 0.3, 3, 1), (1, 2, 0.3, 3, 1)),
        ((1, 2, 0.3, 3, 1), (1, 2, 0.3 + math.pi, 3, 1)),
        ((1, 2, 0.3, 3, 1), (1, 2, 0.3 - 3 * math.pi, 3, 1)),
        ((1, 2, 0.3, 3, 1), (1, 2, 0.3 + math.pi / 2, 1, 3)),
        ((1, 2, 0.3, 3, 1), (1, 2, 0.3 - math.pi / 2, 1, 3)),
        ((-4, 5, 0.0, 2, 2), (-4, 5, 1.234, 2, 2)),
        ((1e3, -2e3, 1.1, 0.5, 0.2), (1e3, -2e3, 1.1 + math.pi, 0.5, 0.2)),
    ],
)
def test_coincident(a, b):
    for first, second in ((a, b), (b, a)):
        pts, co = inter(first, second)
        assert co
        assert pts.shape == (0, 2)
    assert intersection_centroid(Ellipse(*a), Ellipse(*b)) == (math.inf, None)


def test_near_coincident_is_not_coincident():
    a = (1, 2, 0.3, 3, 1)
    c, sn = math.cos(0.3), math.sin(0.3)
    # s larger by 1e-6: the curves touch only at the ends of the shared t axis. These tangent
    # points are ill-conditioned (f'' ~ 1e-6 there): rounding moves them by ~1e-9.
    ends = [[1 - sn * 1, 2 + c * 1], [1 + sn * 1, 2 - c * 1]]
    for b in ((1, 2, 0.3, 3 + 1e-6, 1), (1, 2, 0.3 + math.pi, 3 - 1e-6, 1)):
        pts, co = inter(a, b)
        assert not co
        assert_same_points(pts, ends, 1e-8)
    # Same for t, at the ends of the s axis.
    pts, co = inter(a, (1, 2, 0.3, 3, 1 + 1e-6))
    assert not co
    assert_same_points(pts, [[1 + 3 * c, 2 + 3 * sn], [1 - 3 * c, 2 - 3 * sn]], 1e-8)
    # Rotated by 1e-6 about the centre: four crossings where r(phi) = r(phi - 1e-6), i.e. at
    # polar angles (in a's frame) 0.5e-6 + k pi/2.
    d = 1e-6
    pts, co = inter(a, (1, 2, 0.3 + d, 3, 1))
    assert not co
    want = []
    for k in range(4):
        ph = d / 2 + k * math.pi / 2
        r = 1 / math.sqrt(math.cos(ph) ** 2 / 9 + math.sin(ph) ** 2)
        want.append([1 + r * math.cos(ph + 0.3), 2 + r * math.sin(ph + 0.3)])
    assert_same_points(pts, want, 1e-9)
    # Shifted by 1e-6: two crossings, not coincident.
    pts, co = inter(a, (1 + 1e-6, 2, 0.3, 3, 1))
    assert not co and len(pts) == 2


def test_intersection_centroid():
    z, p = intersection_centroid(Ellipse(0, 0, 0, 1, 1), Ellipse(1, 0, 0, 1, 1))
    assert z == 2
    np.testing.assert_allclose(p, [0.5, 0.0], atol=1e-12)
    z, p = intersection_centroid(Ellipse(0, 0, 0, 2, 1), Ellipse(0.75, 0, 0, 1.25, 1.25))
    assert z == 3
    np.testing.assert_allclose(p, [2 / 3, 0.0], atol=1e-12)
    assert intersection_centroid(Ellipse(0, 0, 0, 1, 1), Ellipse(5, 0, 0, 1, 1)) == (0, None)
    z, p = intersection_centroid(Ellipse(0, 0, 0, 1, 1), Ellipse(2, 0, 0, 1, 1))
    assert z == 1
    np.testing.assert_allclose(p, [1.0, 0.0], atol=1e-12)


# -- random tangencies -------------------------------------------------------------------


def test_random_external_tangencies():
    # Two convex curves touching at P with opposite outward normals lie on opposite sides of
    # the common tangent line, so P is their only common point.
    rng = np.random.default_rng(21)
    for _ in range(400):
        a = Ellipse(*rng.uniform(-50, 50, 2), rng.uniform(-4, 4), *rng.uniform(0.1, 5, 2))
        u = rng.uniform(0, 2 * math.pi)
        p = _point(a, u)
        n = _normal(a, u)
        thb, sb, tb = rng.uniform(-4, 4), *rng.uniform(0.1, 5, 2)
        # b's boundary point whose outward normal is -n: (cos v, sin v) ~ (sb n'_x, tb n'_y).
        c, sn = math.cos(thb), math.sin(thb)
        nl = np.array([-(c * n[0] + sn * n[1]), -(-sn * n[0] + c * n[1])])
        v = math.atan2(tb * nl[1], sb * nl[0])
        lx, ly = sb * math.cos(v), tb * math.sin(v)
        cb = p - np.array([c * lx - sn * ly, sn * lx + c * ly])
        b = Ellipse(cb[0], cb[1], thb, sb, tb)
        for first, second in ((a, b), (b, a)):
            pts, co = ellipse_intersection(first, second)
            assert not co
            assert_same_points(pts, p[None], 1e-7 * max(a.s, a.t, sb, tb))


def test_random_internal_tangencies():
    # A disc of radius below the ellipse's smallest radius of curvature min(s,t)^2/max(s,t),
    # tangent from inside at P, lies inside and touches only at P.
    rng = np.random.default_rng(22)
    for _ in range(400):
        a = Ellipse(*rng.uniform(-50, 50, 2), rng.uniform(-4, 4), *rng.uniform(0.1, 5, 2))
        u = rng.uniform(0, 2 * math.pi)
        p, n = _point(a, u), _normal(a, u)
        r = rng.uniform(0.1, 0.9) * min(a.s, a.t) ** 2 / max(a.s, a.t)
        c = p - r * n
        b = Ellipse(c[0], c[1], rng.uniform(-4, 4), r, r)
        for first, second in ((a, b), (b, a)):
            pts, co = ellipse_intersection(first, second)
            assert not co
            assert_same_points(pts, p[None], 1e-7 * max(a.s, a.t))


def _point(e: Ellipse, u: float) -> np.ndarray:
    lx, ly = e.s * math.cos(u), e.t * math.sin(u)
    c, sn = math.cos(e.theta), math.sin(e.theta)
    return np.array([e.x + c * lx - sn * ly, e.y + sn * lx + c * ly])


def _normal(e: Ellipse, u: float) -> np.ndarray:
    nx, ny = math.cos(u) / e.s, math.sin(u) / e.t
    c, sn = math.cos(e.theta), math.sin(e.theta)
    n = np.array([c * nx - sn * ny, sn * nx + c * ny])
    return n / np.linalg.norm(n)


# -- properties --------------------------------------------------------------------------

ellipses = st.builds(
    Ellipse,
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(-4, 4),
    st.floats(0.1, 4),
    st.floats(0.1, 4),
)


def _clear(a: Ellipse, b: Ellipse) -> bool:
    """Not near a tangency (by the sampling reference), so the count is well defined."""
    _, amb = brute_force(a.to_array()[None], b.to_array()[None], 4096)
    return not amb[0]


@settings(max_examples=100, deadline=None)
@given(ellipses, ellipses, st.floats(-math.pi, math.pi), st.floats(-100, 100), st.floats(-9, 9))
def test_invariant_under_common_rigid_motion(a: Ellipse, b: Ellipse, ang, tx, ty):
    assume(_clear(a, b))
    pts, co = ellipse_intersection(a, b)
    assume(not co)
    ma = Ellipse(*_rigid(tuple(a.to_array()), ang, (tx, ty)))
    mb = Ellipse(*_rigid(tuple(b.to_array()), ang, (tx, ty)))
    moved, co2 = ellipse_intersection(ma, mb)
    assert not co2
    scale = max(a.s, a.t, b.s, b.t) + math.hypot(tx, ty) + 3
    tol = scale * (1e-9 + 1e-14 / min_crossing_sine(a, b, pts))
    assert_same_points(moved, _rigid_pt(pts, ang, (tx, ty)) if len(pts) else pts, tol)


@settings(max_examples=100, deadline=None)
@given(ellipses, ellipses, st.booleans())
def test_symmetric_in_its_arguments(a: Ellipse, b: Ellipse, same_size: bool):
    if same_size:
        # Equal largest semi-axes, so both orders parametrise the first argument.
        b = Ellipse(b.x, b.y, b.theta, max(a.s, a.t), min(b.s, b.t, max(a.s, a.t)))
    assume(_clear(a, b))
    ab, co1 = ellipse_intersection(a, b)
    ba, co2 = ellipse_intersection(b, a)
    assert co1 == co2
    tol = max(a.s, a.t, b.s, b.t) * (1e-9 + 1e-14 / min_crossing_sine(a, b, ab))
    assert_same_points(ab, ba, tol)
    assert_on_both(a.to_array(), b.to_array(), ab)


def test_overlap_matches_shapely_on_random_pairs():
    """``ellipses_overlap`` against shapely's polygons of the two ellipses (1024 vertices),
    on pairs apart, crossing and nested, leaving out those within the polygons' error of
    touching."""
    rng = np.random.default_rng(11)
    n = 600
    pa = np.column_stack((rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, n),
                          rng.uniform(0.1, 2, (n, 2))))  # fmt: skip
    pb = np.column_stack((rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, n),
                          rng.uniform(0.1, 2, (n, 2))))  # fmt: skip
    got = ellipses_overlap(pa, pb)
    checked = 0
    for i in range(n):
        a = shapely.Polygon(Ellipse.from_array(pa[i]).boundary(1024))
        b = shapely.Polygon(Ellipse.from_array(pb[i]).boundary(1024))
        meet = a.intersects(b)
        if (meet and a.intersection(b).area < 1e-5) or (not meet and a.distance(b) < 1e-3):
            continue  # (touching, within the polygons' error)
        assert got[i] == meet, i
        checked += 1
    assert checked > 0.95 * n and 0.1 < got.mean() < 0.9
    # A (5,) row against many, and nested ellipses (no boundary point in common).
    assert ellipses_overlap(pa[0], pb[:5]).shape == (5,)
    assert ellipses_overlap([0, 0, 0, 3, 2], [0.5, 0, 1, 1, 0.5])[0]
    assert not ellipses_overlap([0, 0, 0, 1, 0.5], [3, 0, 0, 1, 0.5])[0]
