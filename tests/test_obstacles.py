"""Ellipse-versus-obstacle tests against shapely with dense ellipse polygons."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from _util import ellipse_polygons
from swarmnav.geometry.obstacles import (
    PolygonSet,
    ellipse_grid_collide,
    ellipse_polygons_collide,
    half_extents,
    inflation_factor,
    inside_bounds,
)

N_GON = 2000


def ellipse_polys(configs: np.ndarray, grow: float = 0.0) -> np.ndarray:
    """Shapely 2000-gons of the ellipses with semi-axes (s + grow, t + grow)."""
    return ellipse_polygons(configs, N_GON, grow)


def definite_truth(configs: np.ndarray, target, rel: float = 1e-3):
    """(truth, definite): intersection of the ellipse with ``target`` where the answer does
    not change when the ellipse shrinks or grows by ``rel`` of its size (far from tangency)."""
    eps = rel * np.maximum(configs[:, 3], configs[:, 4])
    inner = shapely.intersects(ellipse_polys(configs, -eps[:, None]), target)
    outer = shapely.intersects(ellipse_polys(configs, eps[:, None]), target)
    return outer, inner == outer


def random_configs(rng, m, xlim, ylim, smax=2.0):
    return np.column_stack(
        (
            rng.uniform(*xlim, m),
            rng.uniform(*ylim, m),
            rng.uniform(-math.pi, math.pi, m),
            rng.uniform(0.05, smax, m),
            rng.uniform(0.05, smax, m),
        )
    )


POLYS = [
    [(1, 1), (4, 1), (4, 2), (1, 2)],  # rectangle
    [(6, 1), (9, 2), (7, 4)],  # triangle
    [(2, 5), (5, 5), (5, 8), (4, 8), (4, 6), (3, 6), (3, 8), (2, 8)],  # non-convex U
    [(7, 6), (7.1, 6), (7.1, 9), (7, 9)],  # thin wall
    [(8.5, 5.5), (9.5, 6.5), (8.5, 7.5), (8.9, 6.5)],  # non-convex arrowhead
]


def test_polygons_match_shapely():
    rng = np.random.default_rng(1)
    configs = random_configs(rng, 3000, (-1, 11), (-1, 10))
    union = shapely.union_all([Polygon(p) for p in POLYS])
    truth, definite = definite_truth(configs, union)
    ours = ellipse_polygons_collide(configs, POLYS)
    assert definite.mean() > 0.97  # the excluded tangency band is thin
    assert truth[definite].any() and (~truth[definite]).any()
    bad = np.flatnonzero(definite & (ours != truth))
    assert bad.size == 0, configs[bad[:5]]


def test_polygon_containment_cases():
    square = [[(0, 0), (10, 0), (10, 10), (0, 10)]]
    # Ellipse strictly inside the polygon: no edge meets it, the centre test must catch it.
    assert ellipse_polygons_collide([[5, 5, 0.3, 1.0, 2.0]], square)[0]
    # Polygon strictly inside the ellipse.
    tri = [[(0, 0), (0.1, 0), (0, 0.1)]]
    assert ellipse_polygons_collide([[0.02, 0.02, 0.0, 3.0, 1.0]], tri)[0]
    # Touching counts (closed sets): an axis-aligned ellipse tangent to the square's side.
    assert ellipse_polygons_collide([[12.0, 5.0, 0.0, 2.0, 1.0]], square)[0]
    assert not ellipse_polygons_collide([[12.0 + 1e-9, 5.0, 0.0, 2.0, 1.0]], square)[0]
    # Rotated: the same ellipse at theta = pi/2 reaches only x = 11.
    assert not ellipse_polygons_collide([[12.0, 5.0, math.pi / 2, 2.0, 1.0]], square)[0]
    assert ellipse_polygons_collide([[11.0, 5.0, math.pi / 2, 2.0, 1.0]], square)[0]
    # No polygons at all.
    assert not ellipse_polygons_collide([[1.0, 1.0, 0.0, 1.0, 1.0]], []).any()


def test_margin_is_exact_between_inner_and_grown_ellipses():
    rng = np.random.default_rng(2)
    configs = random_configs(rng, 1500, (-1, 11), (-1, 10), smax=1.5)
    m = 0.3
    ps = PolygonSet(POLYS)
    with_margin = ellipse_polygons_collide(configs, ps, margin=m)
    rho = inflation_factor(configs[:, 3], configs[:, 4])
    grown = configs.copy()
    grown[:, 3:] += (rho * m)[:, None]
    grown_hit = ellipse_polygons_collide(grown, ps)
    # The naive (s + m, t + m) ellipse lies inside the offset region, the grown one contains it.
    naive = configs.copy()
    naive[:, 3:] += m
    naive_hit = ellipse_polygons_collide(naive, ps)
    assert not (with_margin & ~grown_hit).any()
    assert not (naive_hit & ~with_margin).any()
    # Both bounds differ from the exact test somewhere (elongated ellipses near tips).
    assert (grown_hit & ~with_margin).any() and (with_margin & ~naive_hit).any()
    union = shapely.union_all([Polygon(p) for p in POLYS])
    dist = shapely.distance(ellipse_polys(configs), union)
    tol = 1e-5
    # Exact: free iff the ellipse keeps more than the margin (the 2000-gon lies inside the
    # ellipse by up to 1.5 * (1 - cos(pi / 2000)) < 2e-6).
    assert dist[~with_margin].min() >= m - tol
    assert not with_margin[dist > m + tol].any()


def test_inside_bounds_matches_shapely():
    rng = np.random.default_rng(3)
    configs = random_configs(rng, 2000, (-1, 11), (-1, 9))
    bounds = (0.0, 0.0, 10.0, 8.0)
    eps = 1e-3 * np.maximum(configs[:, 3], configs[:, 4])
    frame = box(*bounds)
    inner = shapely.within(ellipse_polys(configs, -eps[:, None]), frame)
    outer = shapely.within(ellipse_polys(configs, eps[:, None]), frame)
    definite = inner == outer
    ours = inside_bounds(configs, bounds)
    assert ours[definite].any() and (~ours[definite]).any()
    assert np.array_equal(ours[definite], outer[definite])
    # The half-extents are tight: the dense polygon's bounding box matches.
    h = half_extents(configs[:50])
    b = shapely.bounds(ellipse_polys(configs[:50]))
    assert np.allclose(b[:, 2] - configs[:50, 0], h[:, 0], atol=1e-5 * 2.0)
    assert np.allclose(b[:, 3] - configs[:50, 1], h[:, 1], atol=1e-5 * 2.0)


def _grid_union(occ: np.ndarray, origin, r):
    ii, jj = np.nonzero(occ)
    ox, oy = origin
    cells = [
        box(ox + j * r, oy + i * r, ox + (j + 1) * r, oy + (i + 1) * r)
        for i, j in zip(ii, jj, strict=True)
    ]
    return shapely.union_all(cells)


@pytest.mark.parametrize("res", [0.25, 0.1])
def test_grid_matches_shapely(res):
    rng = np.random.default_rng(4)
    h, w = round(6 / res), round(8 / res)
    occ = rng.random((h, w)) < 0.04
    occ[h // 3 : h // 3 + 3, 2 : w // 2] = True  # a wall
    origin = (-1.3, 2.1)
    extent = box(origin[0], origin[1], origin[0] + w * res, origin[1] + h * res)
    # Leaving the grid counts as a collision: the obstacle set is cells + outside of extent.
    outside = box(-100, -100, 100, 100).difference(extent)
    target = shapely.union_all([_grid_union(occ, origin, res), outside])
    configs = random_configs(rng, 2500, (origin[0], origin[0] + 8), (origin[1], origin[1] + 6), 1.2)
    truth, definite = definite_truth(configs, target)
    ours = ellipse_grid_collide(configs, occ, origin, res)
    assert truth[definite].any() and (~truth[definite]).any()
    # The kernel is exact for closed cells: it agrees away from tangency (far tighter than
    # the one-cell tolerance the method allows).
    bad = np.flatnonzero(definite & (ours != truth))
    assert bad.size == 0, configs[bad[:5]]


def test_grid_single_cell_cases():
    occ = np.zeros((10, 10), dtype=bool)
    occ[5, 5] = True  # cell [5, 6] x [5, 6] with resolution 1 and origin 0
    # Ellipse centre inside the occupied cell, ellipse smaller than the cell.
    assert ellipse_grid_collide([[5.5, 5.5, 0.7, 0.2, 0.1]], occ, (0, 0), 1.0)[0]
    # A thin rotated ellipse whose tip crosses the cell's corner region.
    assert ellipse_grid_collide([[4.0, 4.0, math.pi / 4, 1.6, 0.05]], occ, (0, 0), 1.0)[0]
    assert not ellipse_grid_collide([[4.0, 4.0, -math.pi / 4, 1.6, 0.05]], occ, (0, 0), 1.0)[0]
    # Leaving the grid is a collision.
    assert ellipse_grid_collide([[0.5, 2.0, 0.0, 0.6, 0.3]], occ, (0, 0), 1.0)[0]
    assert not ellipse_grid_collide([[1.5, 2.0, 0.0, 0.6, 0.3]], occ, (0, 0), 1.0)[0]
