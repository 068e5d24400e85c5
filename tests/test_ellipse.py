"""The abstraction (eqs. 1-3) against independent references."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _util import random_ellipses
from swarmnav import Ellipse
from swarmnav.geometry import ellipse as geo

finite = st.floats(-50, 50, allow_nan=False)
axis = st.floats(0.2, 10, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)


def _boundary_radius(e: Ellipse, pts: np.ndarray) -> np.ndarray:
    """Distance from the centre to the boundary along the ray through each point (polar form)."""
    q = e.to_local(pts)
    a = np.arctan2(q[:, 1], q[:, 0])
    return 1.0 / np.sqrt((np.cos(a) / e.s) ** 2 + (np.sin(a) / e.t) ** 2)


@settings(max_examples=200, deadline=None)
@given(finite, finite, angle, axis, axis, st.integers(0, 2**32 - 1))
def test_phi_sign_and_value_against_the_polar_form(x, y, theta, s, t, seed):
    e = Ellipse(x, y, theta, s, t)
    rng = np.random.default_rng(seed)
    pts = e.centre + rng.uniform(-2, 2, (64, 2)) * max(s, t)
    ph = e.phi(pts)
    implicit = (e.to_local(pts) ** 2 / np.array([s, t]) ** 2).sum(axis=1) - 1.0
    clear = np.abs(implicit) > 1e-9
    assert np.all(np.sign(ph[clear]) == np.sign(implicit[clear]))
    rho = np.hypot(*(pts - e.centre).T)
    np.testing.assert_allclose(ph, rho - _boundary_radius(e, pts), atol=1e-9 * max(s, t))


@settings(max_examples=100, deadline=None)
@given(finite, finite, angle, axis, axis)
def test_phi_is_zero_on_the_boundary(x, y, theta, s, t):
    e = Ellipse(x, y, theta, s, t)
    assert np.abs(e.phi(e.boundary(97))).max() < 1e-9 * max(s, t, abs(x), abs(y), 1)
    assert e.contains(e.centre[None])[0]


def test_potential_is_one_on_the_boundary_and_zero_at_the_centre():
    e = Ellipse(1, -2, 0.3, 5, 8)
    np.testing.assert_allclose(e.potential(e.boundary(50), 1.0), 1.0, atol=1e-12)
    assert e.potential(e.centre[None], 1.0)[0] == 0.0
    np.testing.assert_array_equal(e.potential_grad(e.centre[None], 1.0), [[0.0, 0.0]])


def test_potential_grad_matches_central_finite_differences(rng):
    worst = 0.0
    for params in random_ellipses(rng, 300):
        e = Ellipse.from_array(params)
        gamma = rng.uniform(0.2, 5.0)
        # Points away from the centre (beyond the centre cutoff) and where U is not negligible.
        r = rng.uniform(0.2, 1.8, 20)
        a = rng.uniform(0, 2 * math.pi, 20)
        local = np.column_stack((r * e.s * np.cos(a), r * e.t * np.sin(a)))
        c, sn = math.cos(e.theta), math.sin(e.theta)
        pts = e.centre + local @ np.array([[c, sn], [-sn, c]])
        g = e.potential_grad(pts, gamma)
        h = 1e-6 * max(e.s, e.t)
        fd = np.empty_like(g)
        for k in range(2):
            dp = np.zeros(2)
            dp[k] = h
            fd[:, k] = (e.potential(pts + dp, gamma) - e.potential(pts - dp, gamma)) / (2 * h)
        norm = np.linalg.norm(fd, axis=1)
        ok = norm > 1e-6
        rel = np.linalg.norm(g - fd, axis=1)[ok] / norm[ok]
        worst = max(worst, float(rel.max(initial=0.0)))
    assert worst < 1e-5


def test_gradient_points_inwards_inside_and_outwards_outside(rng):
    for params in random_ellipses(rng, 200):
        e = Ellipse.from_array(params)
        pts = e.centre + rng.uniform(-2.5, 2.5, (100, 2)) * max(e.s, e.t)
        ph = e.phi(pts)
        force = -e.potential_grad(pts, 2.0)  # the aggregation term's direction
        radial = np.einsum("ij,ij->i", force, pts - e.centre)
        strong = np.linalg.norm(force, axis=1) > 1e-9
        inside = (ph < -1e-6) & strong
        outside = (ph > 1e-6) & strong
        assert np.all(radial[inside] < 0), "members must be pulled towards the centre"
        assert np.all(radial[outside] > 0), "non-members must be pushed away"


def test_potential_grad_is_finite_and_vanishes_continuously_at_the_centre():
    e = Ellipse(0.5, -1, 0.4, 6, 1.2)
    cutoff = geo.CENTRE_CUTOFF * 1.2
    a = np.linspace(0, 2 * math.pi, 90, endpoint=False)
    unit = np.column_stack((np.cos(a), np.sin(a)))
    on_cutoff = np.linalg.norm(e.potential_grad(e.centre + cutoff * unit, 1.0), axis=1)
    for rho in (1e-300, 1e-200, 1e-12, 1e-6, 1e-4, 0.3 * cutoff, 0.99 * cutoff):
        g = np.linalg.norm(e.potential_grad(e.centre + rho * unit, 1.0), axis=1)
        assert np.all(np.isfinite(g))
        # Scaled down linearly inside the cutoff: no spike, and 0 in the limit.
        assert np.all(g <= 1.05 * on_cutoff * rho / cutoff + 1e-300)
    np.testing.assert_array_equal(e.potential_grad(e.centre[None], 1.0), [[0.0, 0.0]])


@settings(max_examples=100, deadline=None)
@given(finite, finite, angle, axis, axis, angle, finite, finite)
def test_invariance_under_rotating_and_translating_the_scene(x, y, theta, s, t, rot, bx, by):
    e = Ellipse(x, y, theta, s, t)
    pts = e.centre + np.random.default_rng(7).uniform(-2, 2, (32, 2)) * max(s, t)
    c, sn = math.cos(rot), math.sin(rot)
    rmat = np.array([[c, -sn], [sn, c]])
    b = np.array([bx, by])
    moved = Ellipse(*(rmat @ e.centre + b), theta + rot, s, t)
    pts2 = pts @ rmat.T + b
    np.testing.assert_allclose(moved.phi(pts2), e.phi(pts), atol=1e-9 * (1 + max(s, t)))
    np.testing.assert_allclose(moved.potential(pts2, 1.5), e.potential(pts, 1.5), atol=1e-9)
    np.testing.assert_allclose(
        moved.potential_grad(pts2, 1.5), e.potential_grad(pts, 1.5) @ rmat.T, atol=1e-7
    )


def test_half_turn_and_axis_swap_give_the_same_field(rng):
    e = Ellipse(2, 3, 0.7, 4, 1.5)
    pts = rng.uniform(-5, 8, (200, 2))
    for same in (Ellipse(2, 3, 0.7 + math.pi, 4, 1.5), Ellipse(2, 3, 0.7 + math.pi / 2, 1.5, 4)):
        np.testing.assert_allclose(same.phi(pts), e.phi(pts), atol=1e-9)
        np.testing.assert_allclose(same.potential_grad(pts, 2), e.potential_grad(pts, 2), atol=1e-9)


def test_contains_matches_phi_sign(rng):
    e = Ellipse(-1, 4, 2.0, 3, 0.7)
    pts = rng.uniform(-6, 8, (5000, 2))
    np.testing.assert_array_equal(e.contains(pts), e.phi(pts) < 0)


def test_vectorised_per_point_ellipses_match_the_scalar_calls(rng):
    es = random_ellipses(rng, 50)
    pts = es[:, :2] + rng.normal(size=(50, 2))
    vec = geo.potential_grad(pts, *es.T, 1.3)
    one = np.array(
        [
            Ellipse.from_array(e).potential_grad(p[None], 1.3)[0]
            for e, p in zip(es, pts, strict=False)
        ]
    )
    np.testing.assert_array_equal(vec, one)


def test_construction_validates_and_round_trips():
    e = Ellipse.from_array([1, 2, 3, 4, 5])
    assert e == Ellipse.from_array(e.to_array())
    assert e.area == pytest.approx(math.pi * 20)
    for bad in ([0, 0, 0, 0, 1], [0, 0, 0, 1, -2], [0, 0, math.nan, 1, 1], [0, 0, 0, math.inf, 1]):
        with pytest.raises(ValueError):
            Ellipse.from_array(bad)
    with pytest.raises(ValueError):
        Ellipse.from_array([1, 2, 3])
    with pytest.raises(AttributeError):
        e.x = 3.0  # immutable
    assert -math.pi / 2 <= e.canonical().theta < math.pi / 2


def test_compiled_one_point_forms_equal_the_numpy_functions_bit_for_bit(rng):
    # The compiled observers and eq. 5's kernels test membership point by point; the NumPy
    # functions are the definition, and the answers must be the same, not just close.
    import numba

    from swarmnav.geometry.ellipse_kernels import contains_one, to_local_one

    @numba.njit
    def both(pts, e):
        inside = np.empty(len(pts), dtype=np.bool_)
        local = np.empty_like(pts)
        for k in range(len(pts)):
            inside[k] = contains_one(pts[k, 0], pts[k, 1], e)
            local[k] = to_local_one(pts[k, 0], pts[k, 1], e)
        return inside, local

    for _ in range(20):
        e = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-4, 4), *rng.uniform(0.2, 6, 2)])
        pts = e[:2] + rng.normal(scale=4.0, size=(2000, 2))
        inside, local = both(pts, e)
        np.testing.assert_array_equal(inside, geo.contains(pts, *e))
        np.testing.assert_array_equal(local, geo.to_local(pts, *e[:3]))
        assert inside.any() and not inside.all()
