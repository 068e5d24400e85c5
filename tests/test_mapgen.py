"""Generated maps (office, warehouse, pillars), start/goal sampling and the geodesic bound."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage
from shapely.geometry import Point, box
from shapely.ops import unary_union

from swarmnav.planning.mapgen import (
    MAP_KINDS,
    OCTILE_RATIO,
    clearance_map,
    generate_map,
    geodesic_lower_bound,
    sample_pairs,
)
from swarmnav.planning.maps import OccupancyGrid, load_occupancy_grid

FREE, UNKNOWN, OCCUPIED = 254, 205, 0


def cells_of(m, rect):
    """The cells of a world rectangle ``(x0, y0, x1, y1)`` (row 0 = lowest y)."""
    r = m.resolution
    ox, oy = m.origin
    x0, y0, x1, y1 = rect
    j0, j1 = round((x0 - ox) / r), round((x1 - ox) / r)
    i0, i1 = round((y0 - oy) / r), round((y1 - oy) / r)
    return i0, j0, i1, j1


def eroded_components(cells, r, radius):
    eroded = ndimage.distance_transform_edt(cells == FREE) * r > radius
    labels, n = ndimage.label(eroded)
    assert n >= 1
    sizes = np.bincount(labels.ravel())[1:]
    return labels, int(np.argmax(sizes)) + 1, sizes


def test_same_seed_same_map_other_seed_other_map():
    for kind in MAP_KINDS:
        a, b, c = generate_map(kind, 3), generate_map(kind, 3), generate_map(kind, 4)
        assert a.cells.shape == b.cells.shape and np.array_equal(a.cells, b.cells)
        assert a.origin == b.origin and a.features == b.features
        assert a.cells.shape != c.cells.shape or not np.array_equal(a.cells, c.cells)


@pytest.mark.parametrize("kind", MAP_KINDS)
def test_trinary_cells_and_realistic_size(kind):
    m = generate_map(kind, 0)
    assert m.cells.dtype == np.uint8 and m.kind == kind and m.seed == 0
    assert set(np.unique(m.cells).tolist()) == {OCCUPIED, UNKNOWN, FREE}
    h, w = m.cells.shape
    assert h <= 1000 and w <= 1000
    assert 15.0 <= max(h, w) * m.resolution <= 50.0 and min(h, w) * m.resolution >= 10.0
    grid = m.grid()
    assert np.array_equal(grid.occupied, m.cells != FREE)
    assert grid.resolution == 0.05 and grid.origin == m.origin


def test_coarser_resolution_and_bad_arguments():
    m = generate_map("office", 1, resolution=0.1)
    assert m.resolution == 0.1
    for d in m.features["doorways"]:
        assert 0.8 - 1e-9 <= d["width"] <= 1.0 + 1e-9
    with pytest.raises(ValueError, match="kind"):
        generate_map("castle")
    with pytest.raises(ValueError, match="resolution"):
        generate_map("office", resolution=1.0)


@pytest.mark.parametrize("kind", MAP_KINDS)
def test_map_server_round_trip(kind, tmp_path):
    m = generate_map(kind, 0)
    yaml_path = m.write(tmp_path / f"{kind}.yaml")
    text = yaml_path.read_text()
    for line in ("negate: 0", "occupied_thresh: 0.65", "free_thresh: 0.196", "mode: trinary"):
        assert line in text
    img = np.asarray(Image.open(tmp_path / f"{kind}.pgm"))
    assert np.array_equal(img[0], m.cells[-1])  # top row first
    loaded = load_occupancy_grid(yaml_path)
    grid = m.grid()
    assert loaded.shape == grid.shape and np.array_equal(loaded.occupied, grid.occupied)
    assert loaded.resolution == grid.resolution and loaded.origin == grid.origin


@pytest.mark.parametrize("kind", MAP_KINDS)
@pytest.mark.parametrize("seed", range(5))
def test_free_space_connected_for_a_disc(kind, seed):
    m = generate_map(kind, seed)
    radius = 0.35 if kind == "office" else 0.55
    labels, big, sizes = eroded_components(m.cells, m.resolution, radius)
    assert sizes[big - 1] >= 0.99 * sizes.sum()
    if kind == "office":  # every room reachable through its doorway
        for rect in m.features["rooms"]:
            i0, j0, i1, j1 = cells_of(m, rect)
            assert (labels[i0:i1, j0:j1] == big).any(), rect


def test_office_unknown_surround_walls_and_shadows():
    saw_unknown_walls = 0
    for seed in range(5):
        m = generate_map("office", seed)
        c = m.cells
        i0, j0, i1, j1 = cells_of(m, m.features["building"])
        outside = np.ones(c.shape, dtype=bool)
        outside[i0:i1, j0:j1] = False
        assert (c[outside] == UNKNOWN).all()
        assert (c == UNKNOWN).mean() > 0.4  # a large unknown surround, like SLAM maps
        for rect in m.features["unknown_walls"]:
            a0, b0, a1, b1 = cells_of(m, rect)
            patch = c[a0:a1, b0:b1]
            assert (patch == UNKNOWN).any() and not (patch == FREE).any()
            saw_unknown_walls += 1
        # Unknown cells touching free space inside the building, away from the outer wall.
        inner = np.zeros(c.shape, dtype=bool)
        inner[i0 + 10 : i1 - 10, j0 + 10 : j1 - 10] = True
        touching = ndimage.binary_dilation(c == FREE) & (c == UNKNOWN) & inner
        assert touching.sum() > 20
        # Isolated occupied speckles in free space.
        free_around = ndimage.convolve(
            (c == FREE).astype(int), np.ones((3, 3), int), mode="constant"
        )
        assert ((c == OCCUPIED) & (free_around == 8)).sum() >= 5
    assert saw_unknown_walls >= 3


def test_office_walls_are_thin_and_ragged():
    for seed in range(3):
        m = generate_map("office", seed)
        i0, j0, i1, j1 = cells_of(m, m.features["corridor"])
        c = m.cells if j1 - j0 > i1 - i0 else m.cells.T  # corridor along axis 1
        if j1 - j0 <= i1 - i0:
            i0, j0, i1, j1 = j0, i0, j1, i1
        mid = (i0 + i1) // 2
        runs = []
        for j in range(j0 + 20, j1 - 20):
            for step, edge in ((-1, i0 - 1), (1, i1)):  # from the middle out through a wall
                i = mid
                while c[i, j] == FREE and i != edge + step:
                    i += step
                if c[i, j] == FREE:
                    continue  # a doorway
                run = 0
                while c[i, j] != FREE and run < 40:
                    i += step
                    run += 1
                runs.append(run)
        runs = np.array(runs)
        # Walls of 1-3 cells, one more cell where an edge is ragged; some shadows make runs
        # longer, so only most columns need to show the wall.
        assert ((runs >= 1) & (runs <= 5)).mean() > 0.9
        assert len(set(runs.tolist())) >= 3  # ragged: not one straight thickness


def test_office_doorways():
    for seed in range(5):
        m = generate_map("office", seed)
        c = m.cells
        doors = m.features["doorways"]
        assert len(doors) >= len(m.features["rooms"]) - 1
        for d in doors:
            i0, j0, i1, j1 = cells_of(m, d["rect"])
            w = (j1 - j0 if d["axis"] == "x" else i1 - i0) * m.resolution
            assert 0.8 - 1e-9 <= w <= 1.0 + 1e-9 and math.isclose(w, d["width"])
            assert (c[i0:i1, j0:j1] == FREE).all()
            # Measured in the map: the free run along the wall through the doorway's middle.
            if d["axis"] == "x":
                line, at = c[(i0 + i1) // 2], (j0 + j1) // 2
            else:
                line, at = c[:, (j0 + j1) // 2], (i0 + i1) // 2
            lo = hi = at
            while line[lo - 1] == FREE:
                lo -= 1
            while line[hi + 1] == FREE:
                hi += 1
            assert math.isclose((hi - lo + 1) * m.resolution, w)
            # No speckle, bump or shadow just in front of or behind the doorway.
            k = round(0.3 / m.resolution)
            if d["axis"] == "x":
                assert (c[i0 - k : i1 + k, j0:j1] == FREE).all()
            else:
                assert (c[i0:i1, j0 - k : j1 + k] == FREE).all()


def test_warehouse_racks_and_aisles():
    for seed in range(3):
        m = generate_map("warehouse", seed)
        racks = m.features["racks"]
        assert len(racks) >= 6
        for x0, y0, x1, y1 in racks:
            depth = min(x1 - x0, y1 - y0)
            assert 1.0 - 1e-9 <= depth <= 1.2 + 1e-9 and max(x1 - x0, y1 - y0) > 5.0
            i0, j0, i1, j1 = cells_of(m, (x0, y0, x1, y1))
            patch = m.cells[i0:i1, j0:j1]
            assert not (patch == FREE).any() and (patch == UNKNOWN).mean() > 0.5
        for x0, y0, x1, y1 in m.features["aisles"]:
            assert min(x1 - x0, y1 - y0) >= 1.5 - 1e-9
        assert m.features["columns"] and m.features["loading_area"]


def test_pillars_sizes_and_gaps():
    for seed in range(3):
        m = generate_map("pillars", seed)
        ps = m.features["pillars"]
        assert len(ps) >= 10
        for p in ps:
            assert 0.3 <= p["size"] <= 0.8 and p["shape"] in ("round", "square")
        reach = [p["size"] / 2 if p["shape"] == "round" else p["size"] / math.sqrt(2) for p in ps]
        for a in range(len(ps)):
            for b in range(a):
                d = math.hypot(ps[a]["x"] - ps[b]["x"], ps[a]["y"] - ps[b]["y"])
                assert d - reach[a] - reach[b] >= 1.0


def exact_clearance(grid, x, y, reach):
    """Shapely distance from (x, y) to the occupied cell squares near it and to the outside."""
    r = grid.resolution
    ox, oy = grid.origin
    i, j = int((y - oy) / r), int((x - ox) / r)
    k = int(reach / r) + 3
    sub = grid.occupied[max(i - k, 0) : i + k + 1, max(j - k, 0) : j + k + 1]
    ii, jj = np.nonzero(sub)
    ii, jj = ii + max(i - k, 0), jj + max(j - k, 0)
    boxes = [
        box(ox + b * r, oy + a * r, ox + (b + 1) * r, oy + (a + 1) * r)
        for a, b in zip(ii, jj, strict=True)
    ]
    p = Point(x, y)
    near = p.distance(unary_union(boxes)) if boxes else math.inf
    xmin, ymin, xmax, ymax = grid.bounds
    return min(near, x - xmin, xmax - x, y - ymin, ymax - y)


@pytest.mark.parametrize("kind", ["office", "warehouse"])
def test_sample_pairs_clear_connected_and_spread(kind):
    m = generate_map(kind, 1)
    grid = m.grid()
    clearance = 0.4
    pairs = sample_pairs(grid, 12, clearance, seed=5)
    assert pairs.shape == (12, 2, 2)
    xmin, ymin, xmax, ymax = grid.bounds
    diag = math.hypot(xmax - xmin, ymax - ymin)
    r = grid.resolution
    # Connectivity by an independent erosion: EDT to occupied centres (outside counts) less
    # half a cell diagonal.
    occ = np.pad(grid.occupied, 1, constant_values=True)
    clear = ndimage.distance_transform_edt(~occ)[1:-1, 1:-1] * r - r * math.sqrt(2) / 2
    labels, _ = ndimage.label(~grid.occupied & (clear >= clearance))
    for start, goal in pairs:
        assert np.linalg.norm(goal - start) >= diag / 3 - 1e-9
        cells = []
        for x, y in (start, goal):
            assert exact_clearance(grid, x, y, clearance) >= clearance - 1e-9
            cells.append((int((y - ymin) / r), int((x - xmin) / r)))
        assert labels[cells[0]] == labels[cells[1]] != 0
        assert math.isfinite(geodesic_lower_bound(grid, start, goal, clearance))
    # Spread over the map: the starts are not bunched in one place.
    assert pairs[:, 0].std(axis=0).min() > 0.1 * min(xmax - xmin, ymax - ymin)
    if kind == "office":
        rooms = [cells_of(m, rect) for rect in m.features["rooms"]]
        hit = set()
        for x, y in pairs.reshape(-1, 2):
            i, j = int((y - ymin) / r), int((x - xmin) / r)
            hit |= {n for n, (a0, b0, a1, b1) in enumerate(rooms) if a0 <= i < a1 and b0 <= j < b1}
        assert len(hit) >= 3


def test_sample_pairs_seeded_and_min_distance():
    grid = generate_map("pillars", 2).grid()
    a = sample_pairs(grid, 8, 0.3, seed=1)
    assert np.array_equal(a, sample_pairs(grid, 8, 0.3, seed=1))
    assert not np.array_equal(a, sample_pairs(grid, 8, 0.3, seed=2))
    b = sample_pairs(grid, 8, 0.3, seed=1, min_distance=12.0, erosion=0.5)
    assert (np.linalg.norm(b[:, 1] - b[:, 0], axis=1) >= 12.0).all()
    c = sample_pairs(grid, 4, 0.3, seed=1, min_distance=1e6)  # impossible: relaxed
    assert c.shape == (4, 2, 2)
    with pytest.raises(ValueError):
        sample_pairs(grid, 2, 100.0)


def test_clearance_map_is_a_tight_lower_bound():
    rng = np.random.default_rng(7)
    occ = rng.random((25, 25)) < 0.08
    grid = OccupancyGrid(occupied=occ, resolution=0.1, origin=(-1.0, 2.0))
    cm = clearance_map(grid)
    assert (cm[occ] == 0).all()
    r = grid.resolution
    for i, j in zip(*np.nonzero(~occ), strict=True):
        x, y = -1.0 + (j + 0.5) * r, 2.0 + (i + 0.5) * r
        true = exact_clearance(grid, x, y, 3.0)
        assert true - 0.21 * r - 1e-9 <= cm[i, j] <= true + 1e-9


def reference_geodesic(usable, r, s, g):
    """Plain heapq Dijkstra over the 8-connected usable cells."""
    h, w = usable.shape
    dist = {s: 0.0}
    heap = [(0.0, s)]
    while heap:
        d, (i, j) = heapq.heappop(heap)
        if (i, j) == g:
            return d
        if d > dist[(i, j)]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if (di or dj) and 0 <= a < h and 0 <= b < w and usable[a, b]:
                    nd = d + (r * math.sqrt(2) if di and dj else r)
                    if nd < dist.get((a, b), math.inf):
                        dist[(a, b)] = nd
                        heapq.heappush(heap, (nd, (a, b)))
    return math.inf


def brute_usable(occ, r, erosion):
    """Cells whose centre is at least ``erosion`` from every occupied square (and the outside),
    with the documented half-diagonal margin, computed by brute force."""
    h, w = occ.shape
    pad = np.pad(occ, 1, constant_values=True)
    oi, oj = np.nonzero(pad)
    usable = np.zeros_like(occ)
    for i in range(h):
        for j in range(w):
            if not occ[i, j]:
                d = np.sqrt((oi - (i + 1)) ** 2 + (oj - (j + 1)) ** 2).min() * r
                usable[i, j] = d - r * math.sqrt(2) / 2 >= erosion
    return usable


@pytest.mark.parametrize(("erosion", "density"), [(0.0, 0.2), (0.1, 0.04)])
def test_geodesic_matches_brute_force(erosion, density):
    rng = np.random.default_rng(11)
    r = 0.1
    occ = rng.random((30, 30)) < density
    grid = OccupancyGrid(occupied=occ, resolution=r, origin=(0.5, -1.0))
    usable = brute_usable(occ, r, erosion)
    free = np.argwhere(usable)
    finite = 0
    for _ in range(25):
        s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
        sxy = (0.5 + (s[1] + rng.random()) * r, -1.0 + (s[0] + rng.random()) * r)
        gxy = (0.5 + (g[1] + rng.random()) * r, -1.0 + (g[0] + rng.random()) * r)
        ref = reference_geodesic(usable, r, tuple(s), tuple(g))
        got = geodesic_lower_bound(grid, sxy, gxy, erosion)
        if math.isinf(ref):
            assert math.isinf(got)
        else:
            finite += 1
            want = max(ref / OCTILE_RATIO, math.dist(sxy, gxy))
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
    assert finite >= 5


def test_geodesic_straight_line_in_empty_grid_inf_when_cut_and_errors():
    r = 0.05
    grid = OccupancyGrid(occupied=np.zeros((80, 120), dtype=bool), resolution=r)
    rng = np.random.default_rng(3)
    for _ in range(20):
        (ai, aj), (bi, bj) = rng.integers(10, 70, size=(2, 2))
        a, b = ((aj + 0.5) * r, (ai + 0.5) * r), ((bj + 0.5) * r, (bi + 0.5) * r)
        assert geodesic_lower_bound(grid, a, b, 0.2) == pytest.approx(math.dist(a, b), abs=1e-12)
    # Off-centre points: still never below the straight line.
    a, b = (0.51, 0.52), (5.43, 3.21)
    assert geodesic_lower_bound(grid, a, b, 0.2) >= math.dist(a, b)
    # A wall across the grid: disconnected.
    occ = np.zeros((80, 120), dtype=bool)
    occ[:, 60:62] = True
    cut = OccupancyGrid(occupied=occ.copy(), resolution=r)
    assert geodesic_lower_bound(cut, (1.0, 2.0), (5.0, 2.0), 0.1) == math.inf
    # A gap of 6 cells (0.3 m): passable at erosion 0.05, not at 0.2.
    occ[37:43, 60:62] = False
    gap = OccupancyGrid(occupied=occ.copy(), resolution=r)
    assert math.isfinite(geodesic_lower_bound(gap, (1.0, 2.0), (5.0, 2.0), 0.05))
    assert geodesic_lower_bound(gap, (1.0, 2.0), (5.0, 2.0), 0.2) == math.inf
    with pytest.raises(ValueError, match="outside"):
        geodesic_lower_bound(grid, (-0.1, 1.0), (1.0, 1.0), 0.1)
    with pytest.raises(ValueError, match="outside"):
        geodesic_lower_bound(grid, (1.0, 1.0), (1.0, 4.5), 0.1)
