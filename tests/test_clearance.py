"""The exact clearance test (``margin > 0``) against shapely distances to dense ellipse polygons.

A configuration with margin m collides iff the closed ellipse's distance to an obstacle is
``<= m``. The reference ellipse is an N_GON-gon inscribed in the true ellipse: it lies inside it
by at most ``max(s, t) (1 - cos(pi / N_GON))``, so shapely's distance overestimates the true one
by at most that much; cases whose reference distance is that close to m are skipped.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon, box

from _util import ellipse_polygons
from swarmnav.geometry.obstacles import (
    PolygonSet,
    ellipse_grid_collide,
    ellipse_polygons_collide,
    grid_collides_one,
    grown_axes,
    inside_bounds,
    occupancy_prefix,
    point_within,
    polygon_collides_one,
    segment_within,
)
from swarmnav.planning.maps import OccupancyGrid, PolygonMap
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import GridValidityChecker, PolygonValidityChecker

N_GON = 4096
MARGINS = (0.0, 0.01, 0.1, 0.4, 2.5)  # 2.5 m: larger than every ellipse below


def ellipse_polys(configs: np.ndarray) -> np.ndarray:
    """Shapely N_GON-gons inscribed in the ellipses (vertices on the true boundary)."""
    return ellipse_polygons(configs, N_GON)


def tolerance(configs: np.ndarray) -> np.ndarray:
    """How far the reference distance may be off (polygon inside the ellipse, rounding)."""
    scale = np.maximum(configs[:, 3], configs[:, 4])
    return scale * (1.0 - math.cos(math.pi / N_GON)) + 1e-6 * np.maximum(scale, 1.0)


def random_configs(rng, m, xlim, ylim, smax=1.5, max_ratio=20.0):
    """Random ellipses, a third of them long and thin (s/t up to max_ratio, t down to 5 mm)."""
    big = rng.uniform(0.05, smax, m)
    ratio = np.where(rng.random(m) < 0.35, rng.uniform(4.0, max_ratio, m), rng.uniform(1, 3, m))
    small = np.maximum(big / ratio, 0.005)
    swap = rng.random(m) < 0.5
    return np.column_stack(
        (
            rng.uniform(*xlim, m),
            rng.uniform(*ylim, m),
            rng.uniform(-math.pi, math.pi, m),
            np.where(swap, small, big),
            np.where(swap, big, small),
        )
    )


def random_polygons(rng, n, lo=0.0, hi=10.0):
    """Random simple polygons: star-shaped about a centre (many non-convex), some slivers."""
    polys = []
    for _ in range(n):
        k = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * math.pi, k))
        rad = rng.uniform(0.1, 1.5, k)
        if rng.random() < 0.25:  # a thin sliver
            rad *= np.where(np.arange(k) % 2 == 0, 1.0, 0.05)
        c = rng.uniform(lo, hi, 2)
        poly = Polygon(np.column_stack((c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang))))
        if poly.is_valid and poly.area > 0:
            polys.append(np.asarray(poly.exterior.coords)[:-1])
    return polys


def definite_mask(dist: np.ndarray, m: float, tol: np.ndarray) -> np.ndarray:
    """Where the reference decides ``dist <= m``: away from ties, or a real overlap (the
    reference polygon is inside the ellipse, so reference distance 0 means distance 0)."""
    return (np.abs(dist - m) > tol) | (dist == 0.0)


def check_against(ours: np.ndarray, dist: np.ndarray, m: float, tol: np.ndarray) -> int:
    """ours must equal ``dist <= m`` away from ties; free must always be really free."""
    definite = definite_mask(dist, m, tol)
    bad = np.flatnonzero(definite & (ours != (dist <= m)))
    assert bad.size == 0, (m, bad[:5], dist[bad[:5]])
    # Every configuration the test accepts keeps at least the margin (up to the reference's
    # overestimate), ties included.
    assert np.all(dist[~ours] > m - tol[~ours])
    return int(definite.sum())


# -- primitives -------------------------------------------------------------------------------


def test_point_within_exact_cases():
    # On the axes: the distance is exact, x - a or y - b.
    assert point_within(3.0, 0.0, 2.0, 1.0, 1.0)
    assert not point_within(3.0, 0.0, 2.0, 1.0, 1.0 - 1e-12)
    assert point_within(0.0, -5.0, 2.0, 1.0, 4.0)
    assert not point_within(0.0, -5.0, 2.0, 1.0, 4.0 - 1e-12)
    # Inside (and on the boundary) is distance 0, for any margin.
    assert point_within(0.3, 0.2, 2.0, 1.0, 0.0)
    assert point_within(2.0, 0.0, 2.0, 1.0, 0.0)
    assert not point_within(2.0 + 1e-12, 0.0, 2.0, 1.0, 0.0)
    # Off the tip of a thin ellipse, diagonally: the closest point is not the tip.
    a, b = 1.0, 0.05
    px, py = 1.1, 0.3
    d = Polygon(ellipse_polys(np.array([[0, 0, 0, a, b]]))[0].exterior).distance(Point(px, py))
    assert point_within(px, py, a, b, d + 1e-6)
    assert not point_within(px, py, a, b, d - 1e-6)


def test_point_and_segment_within_match_shapely():
    rng = np.random.default_rng(10)
    n = 1500
    cfg = random_configs(rng, n, (0, 0), (0, 0), smax=1.0)
    cfg[:, 2] = 0.0  # ellipse frame
    ell = ellipse_polys(cfg)
    scale = np.maximum(cfg[:, 3], cfg[:, 4])
    p = rng.uniform(-1.6, 1.6, (n, 2)) * scale[:, None]
    q = p + rng.normal(0.0, 0.5, (n, 2)) * scale[:, None]
    m = rng.choice(MARGINS, n) * scale
    tol = tolerance(cfg)
    dp = shapely.distance(ell, shapely.points(p))
    ds = shapely.distance(ell, shapely.linestrings(np.stack((p, q), axis=1)))
    a, b = cfg[:, 3], cfg[:, 4]
    ours_p = np.array([point_within(*p[i], a[i], b[i], m[i]) for i in range(n)])
    ours_s = np.array([segment_within(*p[i], *q[i], a[i], b[i], m[i]) for i in range(n)])
    for ours, dist in ((ours_p, dp), (ours_s, ds)):
        definite = definite_mask(dist, m, tol)
        assert definite.mean() > 0.95
        assert ((dist <= m) & definite).any() and ((dist > m) & definite).any()
        bad = np.flatnonzero(definite & (ours != (dist <= m)))
        assert bad.size == 0, (p[bad[:3]], cfg[bad[:3]], m[bad[:3]])
    # Degenerate segment (a point) and a segment whose line crosses the ellipse but not itself.
    assert segment_within(3.0, 0.0, 3.0, 0.0, 2.0, 1.0, 1.0)
    assert not segment_within(3.0, 0.0, 3.0, 0.0, 2.0, 1.0, 0.99)
    assert not segment_within(2.5, 0.0, 4.0, 0.0, 2.0, 1.0, 0.49)
    assert segment_within(2.5, 0.0, 4.0, 0.0, 2.0, 1.0, 0.5)
    # The interior foot: a horizontal segment above the ellipse, distance y - b.
    assert segment_within(-3.0, 1.5, 3.0, 1.5, 2.0, 1.0, 0.5)
    assert not segment_within(-3.0, 1.5, 3.0, 1.5, 2.0, 1.0, 0.5 - 1e-12)
    ref = LineString([(-3.0, 1.5), (3.0, 1.5)])
    assert ref.distance(Point(0.0, 1.0)) == pytest.approx(0.5)


# -- polygons ---------------------------------------------------------------------------------


def test_polygons_exact_against_shapely():
    rng = np.random.default_rng(11)
    polys = random_polygons(rng, 14)
    ps = PolygonSet(polys)
    union = shapely.union_all([Polygon(p) for p in polys])
    configs = random_configs(rng, 1200, (-1, 11), (-1, 11))
    dist = shapely.distance(ellipse_polys(configs), union)
    tol = tolerance(configs)
    n = 0
    for m in MARGINS:
        ours = ellipse_polygons_collide(configs, ps, margin=m)
        assert ours.any() and (~ours).any()
        n += check_against(ours, dist, m, tol)
    assert n > 0.97 * len(MARGINS) * len(configs)


def test_polygons_near_thin_tips():
    """Thin ellipses whose tip region is near a vertex: where grown axes and exact differ."""
    rng = np.random.default_rng(12)
    m = 0.1
    k = 1500
    s = rng.uniform(0.3, 1.2, k)
    t = s / rng.uniform(5, 20, k)
    th = rng.uniform(-math.pi, math.pi, k)
    # A unit square's corner at (0, 0); the ellipse's tip is put near it, off diagonally.
    tip = rng.uniform(-0.5, 0.5, (k, 2)) * (m * 2.5)
    off = np.column_stack((s * np.cos(th), s * np.sin(th)))
    configs = np.column_stack((tip[:, 0] - off[:, 0], tip[:, 1] - off[:, 1], th, s, t))
    square = [[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]]
    dist = shapely.distance(ellipse_polys(configs), Polygon(square[0]))
    ours = ellipse_polygons_collide(configs, square, margin=m)
    check_against(ours, dist, m, tolerance(configs))
    grown = configs.copy()
    for i in range(k):
        grown[i, 3:] = grown_axes(s[i], t[i], m)
    old = ellipse_polygons_collide(grown, square)
    assert not (ours & ~old).any()  # the old test was conservative ...
    assert (old & ~ours).sum() > 0.05 * k  # ... and rejected many valid configurations


def test_regression_tip_corner_now_valid():
    """A thin ellipse with an obstacle corner off its tip, diagonally: valid with 0.1 m of
    clearance, but inside the grown-axes ellipse, so the old conservative test rejected it."""
    cfg = np.array([[0.0, 0.0, 0.0, 1.0, 0.1]])
    m = 0.1
    block = [(1.05, 0.12), (2.0, 0.12), (2.0, 1.0), (1.05, 1.0)]
    d = shapely.distance(ellipse_polys(cfg)[0], Polygon(block))
    assert d > m + 0.01  # really valid: about 0.12 m away
    a, b = grown_axes(1.0, 0.1, m)
    old_cfg = np.array([[0.0, 0.0, 0.0, a, b]])
    assert ellipse_polygons_collide(old_cfg, [block])[0]  # the old test's verdict
    assert not ellipse_polygons_collide(cfg, [block], margin=m)[0]
    space = EllipseStateSpace((-3, -3, 3, 3), (0.05, 2.0), (0.05, 2.0))
    ck = PolygonValidityChecker(space, PolygonMap((-3, -3, 3, 3), [block]), margin=m)
    assert ck.is_valid(cfg)[0] and ck.is_valid_one(*cfg[0])
    # Moving the corner to within the margin makes it collide.
    near = [(1.02, 0.05), (2.0, 0.05), (2.0, 1.0), (1.02, 1.0)]
    assert shapely.distance(ellipse_polys(cfg)[0], Polygon(near)) < m - 0.01
    assert ellipse_polygons_collide(cfg, [near], margin=m)[0]
    # The same on a grid: a cell whose lower-left corner is (1.05, 0.12).
    occ = np.zeros((80, 80), dtype=bool)
    occ[40, 60] = True
    origin = (1.05 - 60 * 0.05, 0.12 - 40 * 0.05)
    assert ellipse_grid_collide(old_cfg, occ, origin, 0.05)[0]
    assert not ellipse_grid_collide(cfg, occ, origin, 0.05, margin=m)[0]
    gck = GridValidityChecker(space, OccupancyGrid(occ, 0.05, origin), margin=m)
    assert gck.is_valid(cfg)[0] and gck.is_valid_one(*cfg[0])


def test_legacy_grown_axes_call_is_conservative():
    """``*_collides_one`` called the old way (grown axes, no margin) still works and is a
    superset of the exact test."""
    rng = np.random.default_rng(13)
    polys = random_polygons(rng, 8)
    ps = PolygonSet(polys)
    occ = rng.random((60, 60)) < 0.05
    prefix = occupancy_prefix(occ)
    m = 0.2
    for x, y, th, s, t in random_configs(rng, 400, (1, 9), (1, 9)).tolist():
        a, b = grown_axes(s, t, m)
        exact = polygon_collides_one(x, y, th, s, t, ps.verts, ps.starts, ps.boxes, m)
        legacy = polygon_collides_one(x, y, th, a, b, ps.verts, ps.starts, ps.boxes)
        assert legacy or not exact
        exact = grid_collides_one(x, y, th, s, t, prefix, -0.5, -0.5, 0.175, m)
        legacy = grid_collides_one(x, y, th, a, b, prefix, -0.5, -0.5, 0.175)
        assert legacy or not exact


# -- grids ------------------------------------------------------------------------------------


def grid_reference(configs, occ, origin, res):
    """Distances to the union of the occupied squares, and to the outside of the grid."""
    ii, jj = np.nonzero(occ)
    ox, oy = origin
    ell = ellipse_polys(configs)
    if len(ii):
        cells = shapely.box(ox + jj * res, oy + ii * res, ox + (jj + 1) * res, oy + (ii + 1) * res)
        d_occ = shapely.distance(ell, shapely.union_all(cells))
    else:
        d_occ = np.full(len(configs), np.inf)
    ext = box(ox, oy, ox + occ.shape[1] * res, oy + occ.shape[0] * res)
    d_out = np.where(shapely.within(ell, ext), shapely.distance(ell, ext.exterior), -1.0)
    return d_occ, d_out


def check_grid(configs, occ, origin, res, margins):
    """Compare with the reference for each margin; returns the collision masks and the
    number of decided cases."""
    d_occ, d_out = grid_reference(configs, occ, origin, res)
    tol = tolerance(configs)
    masks = []
    n = 0
    for m in margins:
        ours, definite = check_grid_margin(configs, occ, origin, res, m, d_occ, d_out, tol)
        masks.append(ours)
        n += int(definite.sum())
    return np.array(masks), n


def check_grid_margin(configs, occ, origin, res, m, d_occ, d_out, tol):
    ours = ellipse_grid_collide(configs, occ, origin, res, margin=m)
    definite = definite_mask(d_occ, m, tol) & (np.abs(d_out - m) > tol)
    truth = (d_occ <= m) | (d_out < m)
    bad = np.flatnonzero(definite & (ours != truth))
    assert bad.size == 0, (m, configs[bad[:3]], d_occ[bad[:3]], d_out[bad[:3]])
    assert np.all(d_occ[~ours] > m - tol[~ours]) and np.all(d_out[~ours] > m - tol[~ours])
    # The whole offset region inside the grid is exactly the bounds test of the offset region.
    bounds = (origin[0], origin[1], origin[0] + occ.shape[1] * res, origin[1] + occ.shape[0] * res)
    assert ours[~inside_bounds(configs, bounds, m)].all()
    return ours, definite


@pytest.mark.parametrize("density", [0.003, 0.03, 0.15])
def test_grid_exact_against_shapely(density):
    rng = np.random.default_rng(14 + int(density * 1000))
    res = 0.13
    occ = rng.random((50, 60)) < density
    origin = (-0.7, 0.4)
    w, h = 60 * res, 50 * res
    configs = random_configs(rng, 700, (origin[0], origin[0] + w), (origin[1], origin[1] + h), 1.2)
    ours, n = check_grid(configs, occ, origin, res, MARGINS[:-1])
    assert ours.any() and (~ours).any()
    assert n > 0.97 * ours.size


@pytest.mark.parametrize("m", [0.05, 0.2, 0.5])
def test_grid_single_cells_near_bounding_box_corners(m):
    """One occupied cell off a corner of the offset region's bounding box, where only the cell's
    corner can come within the margin (and the grown-axes ellipse reaches far beyond)."""
    rng = np.random.default_rng(15 + int(100 * m))
    res = 0.1
    occ = np.zeros((60, 60), dtype=bool)
    occ[30, 30] = True  # the square [3, 3.1]^2
    k = 1200
    configs = random_configs(rng, k, (0, 0), (0, 0), smax=1.0)
    co, si = np.cos(configs[:, 2]), np.sin(configs[:, 2])
    hx = np.hypot(configs[:, 3] * co, configs[:, 4] * si) + m
    hy = np.hypot(configs[:, 3] * si, configs[:, 4] * co) + m
    corner = rng.integers(0, 4, k)
    sx = np.where(corner % 2 == 0, 1.0, -1.0)
    sy = np.where(corner < 2, 1.0, -1.0)
    # The cell's facing corner is near the box corner (cx + sx hx, cy + sy hy).
    cell_cx = np.where(sx > 0, 3.0, 3.1)
    cell_cy = np.where(sy > 0, 3.0, 3.1)
    jitter = rng.uniform(-0.6, 0.3, (k, 2)) * m
    configs[:, 0] = cell_cx - sx * (hx + jitter[:, 0])
    configs[:, 1] = cell_cy - sy * (hy + jitter[:, 1])
    ours, n = check_grid(configs, occ, (0.0, 0.0), res, [m])
    assert n > 0.97 * k and ours.any() and (~ours).any()


def test_grid_few_cells_and_thin_walls():
    rng = np.random.default_rng(16)
    res = 0.05
    occ = np.zeros((120, 120), dtype=bool)
    occ[60, 20:100] = True  # a one-cell wall
    occ[20:100, 30] = True
    occ[rng.integers(0, 120, 6), rng.integers(0, 120, 6)] = True
    configs = random_configs(rng, 900, (0.5, 5.5), (0.5, 5.5), smax=1.0)
    ours, n = check_grid(configs, occ, (0.0, 0.0), res, (0.02, 0.1, 0.3))
    assert n > 0.97 * ours.size and ours.any() and (~ours).any()
    # An empty grid: only the grid's extent matters.
    ours, _ = check_grid(configs[:200], np.zeros((120, 120), dtype=bool), (0.0, 0.0), res, [0.2])
    assert ours.any() and (~ours).any()


# -- checkers ---------------------------------------------------------------------------------


def test_checkers_batch_and_one_agree_with_margin():
    rng = np.random.default_rng(17)
    space = EllipseStateSpace((0, 0, 10, 10), (0.02, 1.5), (0.02, 1.5))
    polys = random_polygons(rng, 10)
    occ = rng.random((100, 100)) < 0.02
    occ[50, 10:90] = True
    grid = OccupancyGrid(occ, 0.1, (0.0, 0.0))
    for m in (0.0, 0.07, 0.3):
        for ck in (
            PolygonValidityChecker(space, PolygonMap((0, 0, 10, 10), polys), margin=m),
            GridValidityChecker(space, grid, margin=m),
        ):
            c = random_configs(rng, 2000, (0, 10), (0, 10), smax=1.5)
            batch = ck.is_valid(c)
            assert batch.any() and (~batch).any()
            one = np.array([ck.is_valid_one(*row) for row in c.tolist()])
            assert np.array_equal(batch, one)
            if isinstance(ck, PolygonValidityChecker):
                hit = ellipse_polygons_collide(c, polys, margin=m)
            else:
                hit = ellipse_grid_collide(c, occ, grid.origin, grid.resolution, margin=m)
            ref = space.satisfies_shape(c) & inside_bounds(c, ck.map.bounds, m) & ~hit
            assert np.array_equal(batch, ref)
