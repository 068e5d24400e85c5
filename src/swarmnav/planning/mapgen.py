"""Seeded generators of realistic occupancy grids, start/goal sampling, and path-length bounds.

``generate_map(kind, seed)`` builds a map like those a robot's laser SLAM produces, at 5 cm per
cell by default, in the map_server trinary encoding (0 occupied, 205 unknown, 254 free):

* ``office``: a building in a large unknown surround, a corridor with rooms on both sides joined
  through 0.8-1.0 m doorways, sometimes a hall at one end; ragged walls, wall stretches left
  unknown (unseen faces), unknown furniture shadows and occupied speckles in the rooms.
* ``warehouse``: a walled hall with parallel rack rows (occupied faces, unknown inside) and
  aisles between them, cross aisles, columns, pallets in a loading area and dock doors.
* ``pillars``: a walled arena with round and square pillars at least 1.2 m apart.

Every random choice comes from ``numpy.random.default_rng(seed)``, so a (kind, seed,
resolution) triple always gives the same map, bit for bit. Each generated map is checked to be
connected for a disc (radius 0.55 m, 0.35 m for the office, whose doorways are narrower) and
redrawn from the same random stream otherwise.

``sample_pairs`` draws start/goal centres with a clearance, connected through the eroded free
space; ``geodesic_lower_bound`` bounds from below the length of any path of a centre between
them that keeps a given clearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from swarmnav.planning.maps import OccupancyGrid, write_map_pair

#: The kinds of map ``generate_map`` makes.
MAP_KINDS = ("office", "warehouse", "pillars")

#: map_server trinary pixel values.
OCCUPIED, UNKNOWN, FREE = 0, 205, 254

#: Radius of the disc each kind's free space stays connected for.
CONNECTIVITY_RADIUS = {"office": 0.35, "warehouse": 0.55, "pillars": 0.55}

#: Worst-case ratio of the 8-connected grid distance to the Euclidean distance (1 / cos 22.5°).
OCTILE_RATIO = 1.0824

_MAX_ATTEMPTS = 40
_SQRT2 = math.sqrt(2.0)

Rect = tuple[int, int, int, int]  # cell indices (i0, j0, i1, j1), half-open


@dataclass(frozen=True, eq=False)
class GeneratedMap:
    """A generated map: trinary ``cells`` (row 0 = lowest y) and what it was made of.

    ``features`` describes the layout in world coordinates; rectangles are
    ``(xmin, ymin, xmax, ymax)``. The office has ``building``, ``corridor``, ``rooms``,
    ``doorways`` (dicts with ``rect``, ``axis`` - the direction the width is measured along,
    ``"x"`` or ``"y"`` - and ``width``) and ``unknown_walls``; the warehouse ``hall``, ``racks``,
    ``aisles``, ``loading_area``, ``columns``, ``pallets`` and ``dock_doors``; the pillars
    ``arena`` and ``pillars`` (dicts with ``x``, ``y``, ``size``, ``shape``, ``angle``).
    """

    cells: NDArray[np.uint8]
    resolution: float
    origin: tuple[float, float]
    kind: str
    seed: int
    features: dict[str, Any] = field(default_factory=dict)

    def grid(self) -> OccupancyGrid:
        """The map as an ``OccupancyGrid``: every cell that is not free is occupied."""
        return OccupancyGrid(
            occupied=self.cells != FREE, resolution=self.resolution, origin=self.origin
        )

    def write(self, yaml_path: str | Path) -> Path:
        """Write a map_server pair (YAML + PGM named after it, top row first); returns the YAML."""
        return write_map_pair(yaml_path, self.cells, self.resolution, self.origin)


# -- map generation ---------------------------------------------------------------------------


class _Canvas:
    """Cells being drawn, with rectangular features kept in cell indices."""

    def __init__(self, h: int, w: int, r: float, fill: int = UNKNOWN) -> None:
        self.a = np.full((h, w), fill, dtype=np.uint8)
        self.r = r
        self.rects: dict[str, list[Rect]] = {}
        self.doors: list[tuple[Rect, str]] = []  # rect, axis the width runs along ("i"/"j")

    def c(self, metres: float) -> int:
        """A length in whole cells (at least one)."""
        return max(1, round(metres / self.r))

    def put(self, rect: Rect, value: int, only: int | None = None) -> None:
        i0, j0, i1, j1 = rect
        view = self.a[max(i0, 0) : i1, max(j0, 0) : j1]
        if only is None:
            view[...] = value
        else:
            view[view == only] = value

    def add(self, name: str, rect: Rect) -> None:
        self.rects.setdefault(name, []).append(rect)

    def transform(self, rng: np.random.Generator) -> None:
        """Randomly transpose and mirror the drawing (features follow)."""
        if rng.random() < 0.5:
            self.a = np.ascontiguousarray(self.a.T)
            self.rects = {
                k: [(j0, i0, j1, i1) for i0, j0, i1, j1 in v] for k, v in self.rects.items()
            }
            self.doors = [((j0, i0, j1, i1), "j" if ax == "i" else "i")
                          for (i0, j0, i1, j1), ax in self.doors]  # fmt: skip
        h, w = self.a.shape
        if rng.random() < 0.5:
            self.a = np.ascontiguousarray(self.a[::-1])
            flip_i = lambda t: (h - t[2], t[1], h - t[0], t[3])  # noqa: E731
            self.rects = {k: [flip_i(t) for t in v] for k, v in self.rects.items()}
            self.doors = [(flip_i(t), ax) for t, ax in self.doors]
        if rng.random() < 0.5:
            self.a = np.ascontiguousarray(self.a[:, ::-1])
            flip_j = lambda t: (t[0], w - t[3], t[2], w - t[1])  # noqa: E731
            self.rects = {k: [flip_j(t) for t in v] for k, v in self.rects.items()}
            self.doors = [(flip_j(t), ax) for t, ax in self.doors]


def _dilate_rect(rect: Rect, d: int) -> Rect:
    return (rect[0] - d, rect[1] - d, rect[2] + d, rect[3] + d)


def _rect_mask(shape: tuple[int, int], rects: list[Rect], grow: int = 0) -> NDArray[np.bool_]:
    m = np.zeros(shape, dtype=bool)
    for i0, j0, i1, j1 in rects:
        m[max(i0 - grow, 0) : i1 + grow, max(j0 - grow, 0) : j1 + grow] = True
    return m


def _rough_faces(cv: _Canvas, rng: np.random.Generator, protect: NDArray[np.bool_],
                 share: float = 0.6) -> None:  # fmt: skip
    """Ragged wall edges: grow occupied surfaces by one cell in random patches."""
    occ = cv.a == OCCUPIED
    face = (cv.a == FREE) & ndimage.binary_dilation(occ) & ~protect
    noise = ndimage.uniform_filter(rng.random(cv.a.shape), size=3)
    cv.a[face & (noise > share)] = OCCUPIED


def _speckle(cv: _Canvas, rng: np.random.Generator, allowed: NDArray[np.bool_],
             density: float) -> None:  # fmt: skip
    """Isolated occupied cells (laser noise) in the allowed free cells."""
    draw = rng.random(cv.a.shape) < density
    cv.a[draw & allowed & (cv.a == FREE)] = OCCUPIED


def _connected(cells: NDArray[np.uint8], r: float, radius: float,
               regions: list[Rect] = (), share: float = 0.995) -> bool:  # fmt: skip
    """Whether almost all of the free space eroded by ``radius`` is one component (8-conn is
    not used: 4-connectivity is the stricter test), touching each of ``regions``."""
    eroded = ndimage.distance_transform_edt(cells == FREE) * r > radius
    labels, n = ndimage.label(eroded)
    if n == 0:
        return False
    sizes = np.bincount(labels.ravel())[1:]
    big = int(np.argmax(sizes)) + 1
    if sizes[big - 1] < share * sizes.sum():
        return False
    return all((labels[i0:i1, j0:j1] == big).any() for i0, j0, i1, j1 in regions)


def _office(rng: np.random.Generator, r: float) -> _Canvas:
    c = lambda m: max(1, round(m / r))  # noqa: E731
    corridor = c(rng.uniform(1.5, 2.5))
    depth = (c(rng.uniform(4.0, 6.5)), c(rng.uniform(4.0, 6.5)))
    length = c(rng.uniform(20.0, 30.0))
    hall = c(rng.uniform(5.0, 8.0)) if rng.random() < 0.5 else 0
    hall_left = bool(rng.random() < 0.5)
    tw = int(rng.integers(2, 4))  # outer wall
    tc = (int(rng.integers(1, 4)), int(rng.integers(1, 4)))  # corridor walls
    th = int(rng.integers(1, 4))  # hall wall
    ml, mr, mb, mt = (c(rng.uniform(4.0, 8.0)) for _ in range(4))
    door_lo, door_hi = math.ceil(0.8 / r - 1e-9), math.floor(1.0 / r + 1e-9)

    bh = 2 * tw + depth[0] + tc[0] + corridor + tc[1] + depth[1]
    bw = 2 * tw + length + (hall + th if hall else 0)
    cv = _Canvas(mb + bh + mt, ml + bw + mr, r)
    bi0, bj0, bi1, bj1 = mb, ml, mb + bh, ml + bw
    cv.add("building", (bi0, bj0, bi1, bj1))
    cv.put((bi0, bj0, bi1, bj1), FREE)
    walls: list[tuple[Rect, str]] = []  # rect, axis it runs along

    def wall(rect: Rect, axis: str) -> None:
        cv.put(rect, OCCUPIED)
        walls.append((rect, axis))

    wall((bi0, bj0, bi0 + tw, bj1), "j")
    wall((bi1 - tw, bj0, bi1, bj1), "j")
    wall((bi0, bj0, bi1, bj0 + tw), "i")
    wall((bi0, bj1 - tw, bi1, bj1), "i")
    ii, jj = bi0 + tw, bj1 - tw  # inner extent
    xs, xe = bj0 + tw, bj1 - tw  # rooms' j range
    if hall:
        if hall_left:
            hj0, hj1, xs = bj0 + tw, bj0 + tw + hall, bj0 + tw + hall + th
            hw = (hj1, xs)
        else:
            hj0, hj1, xe = jj - hall, jj, jj - hall - th
            hw = (xe, hj0)
        cv.add("rooms", (ii, hj0, bi1 - tw, hj1))
    lo_rooms = (ii, ii + depth[0])  # rows of the lower rooms
    ci0 = lo_rooms[1] + tc[0]
    ci1 = ci0 + corridor
    hi_rooms = (ci1 + tc[1], ci1 + tc[1] + depth[1])
    cv.add("corridor", (ci0, xs, ci1, xe))
    corridor_walls = ((lo_rooms[1], ci0), (ci1, hi_rooms[0]))
    for w0, w1 in corridor_walls:
        wall((w0, xs, w1, xe), "j")
    if hall:
        wall((lo_rooms[0], hw[0], lo_rooms[1] + tc[0], hw[1]), "i")
        wall((ci1, hw[0], hi_rooms[1], hw[1]), "i")

    def door(rect: Rect, axis: str) -> None:
        cv.put(rect, FREE)
        cv.doors.append((rect, axis))

    inset = c(0.3)
    for side, (r0, r1) in enumerate((lo_rooms, hi_rooms)):
        w0, w1 = corridor_walls[side]
        cur, prev = xs, None
        while cur < xe:
            width = c(rng.uniform(3.0, 6.0))
            t = int(rng.integers(1, 4))
            if xe - (cur + width + t) < c(3.0):
                room = (r0, cur, r1, xe)
                nxt = xe
            else:
                room = (r0, cur, r1, cur + width)
                wall((r0, cur + width, r1, cur + width + t), "i")
                nxt = cur + width + t
            cv.add("rooms", room)
            dw = int(rng.integers(door_lo, door_hi + 1))
            dj = int(rng.integers(room[1] + inset, room[3] - inset - dw + 1))
            door((w0, dj, w1, dj + dw), "j")
            if prev is not None and rng.random() < 0.3:  # a door to the previous room
                dw = int(rng.integers(door_lo, door_hi + 1))
                di = int(rng.integers(r0 + c(0.5), r1 - c(0.5) - dw + 1))
                door((di, prev[3], di + dw, room[1]), "i")
            prev, cur = room, nxt

    # SLAM artefacts, kept away from doorways and the corridor's middle.
    shape = cv.a.shape
    protect = _rect_mask(shape, [d for d, _ in cv.doors], grow=c(0.6))
    band = c(0.6)
    mid = (ci0 + ci1) // 2
    protect[mid - band : mid + band, xs:xe] = True
    _rough_faces(cv, rng, protect)
    for rect, axis in walls:
        if rng.random() >= 0.4:
            continue
        i0, j0, i1, j1 = rect
        n = c(rng.uniform(0.8, 3.0))
        if axis == "j":
            s = int(rng.integers(j0, max(j0 + 1, j1 - n)))
            stretch = (i0, s, i1, min(s + n, j1))
        else:
            s = int(rng.integers(i0, max(i0 + 1, i1 - n)))
            stretch = (s, j0, min(s + n, i1), j1)
        if protect[stretch[0] : stretch[2], stretch[1] : stretch[3]].any():
            continue
        cv.put(stretch, UNKNOWN, only=OCCUPIED)
        cv.add("unknown_walls", stretch)
    for room in cv.rects["rooms"]:
        for _ in range(int(rng.integers(0, 4))):
            a, b = c(rng.uniform(0.15, 0.5)), c(rng.uniform(0.15, 0.5))
            ci = int(rng.integers(room[0], room[2]))
            cj = int(rng.integers(room[1], room[3]))
            box = (ci - a - 2, cj - b - 2, ci + a + 3, cj + b + 3)
            if protect[max(box[0], 0) : box[2], max(box[1], 0) : box[3]].any():
                continue
            i, j = np.ogrid[box[0] : box[2], box[1] : box[3]]
            blot = ((i - ci) / a) ** 2 + ((j - cj) / b) ** 2 <= 1.0
            view = cv.a[box[0] : box[2], box[1] : box[3]]
            if rng.random() < 0.5:  # the furniture's face the laser saw
                rim = ndimage.binary_dilation(blot) & ~blot & (view == FREE)
                view[rim] = OCCUPIED
            view[blot & (view == FREE)] = UNKNOWN
    _speckle(cv, rng, ~protect, 0.0008)
    return cv


def _hollow(cv: _Canvas, rect: Rect, rim: int) -> None:
    """An object the laser saw the outside of: occupied rim, unknown inside."""
    cv.put(rect, OCCUPIED)
    i0, j0, i1, j1 = rect
    if i1 - i0 > 2 * rim and j1 - j0 > 2 * rim:
        cv.put((i0 + rim, j0 + rim, i1 - rim, j1 - rim), UNKNOWN)


def _rect_gap(a: Rect, b: Rect) -> float:
    di = max(0, a[0] - b[2], b[0] - a[2])
    dj = max(0, a[1] - b[3], b[1] - a[3])
    return math.hypot(di, dj)


def _warehouse(rng: np.random.Generator, r: float) -> _Canvas:
    c = lambda m: max(1, round(m / r))  # noqa: E731
    wh, hh = c(rng.uniform(28.0, 42.0)), c(rng.uniform(20.0, 32.0))
    tw = int(rng.integers(3, 6))
    ml, mr, mb, mt = (c(rng.uniform(1.0, 3.0)) for _ in range(4))
    load_w, end_w = c(rng.uniform(4.0, 7.0)), c(rng.uniform(2.0, 3.0))
    cv = _Canvas(mb + hh + 2 * tw + mt, ml + wh + 2 * tw + mr, r)
    i0, j0 = mb + tw, ml + tw
    i1, j1 = i0 + hh, j0 + wh
    cv.add("hall", (i0, j0, i1, j1))
    cv.put((i0 - tw, j0 - tw, i1 + tw, j1 + tw), OCCUPIED)
    cv.put((i0, j0, i1, j1), FREE)
    cv.add("loading_area", (i0, j0, i1, j0 + load_w))

    # Rack rows along j, split by a middle cross aisle or not.
    rj0, rj1 = j0 + load_w, j1 - end_w
    segments = [(rj0, rj1)]
    if rng.random() < 0.6:
        mw = c(rng.uniform(2.0, 3.0))
        m0 = rj0 + int((rj1 - rj0 - mw) * rng.uniform(0.35, 0.65))
        segments = [(rj0, m0), (m0 + mw, rj1)]
    rows: list[tuple[int, int]] = []
    y = i0 + c(rng.uniform(1.5, 3.0))
    while True:
        d = c(rng.uniform(1.0, 1.2))
        if y + d + c(1.5) > i1:
            break
        rows.append((y, y + d))
        y += d + c(rng.uniform(1.5, 3.0))
    rim = int(rng.integers(1, 3))
    for a, b in rows:
        for s0, s1 in segments:
            rack = (a, s0, b, s1)
            _hollow(cv, rack, rim)
            cv.add("racks", rack)
            if rng.random() < 0.5:  # part of a face unseen
                n = c(rng.uniform(1.0, 4.0))
                s = int(rng.integers(s0, max(s0 + 1, s1 - n)))
                face = (a, s, a + rim, s + n) if rng.random() < 0.5 else (b - rim, s, b, s + n)
                cv.put(face, UNKNOWN)
    edges = [i0, *[v for row in rows for v in row], i1]
    for a, b in zip(edges[0::2], edges[1::2], strict=True):
        cv.add("aisles", (a, rj0, b, rj1))

    # Columns down the loading area, pilasters on the far wall, pallets, dock doors.
    obstacles: list[Rect] = [(i0, rj0, i1, rj1)]
    cj = j0 + load_w // 2
    y = i0 + c(rng.uniform(2.5, 4.0))
    while y < i1 - c(2.5):
        s = c(rng.uniform(0.4, 0.6))
        col = (y - s // 2, cj - s // 2, y - s // 2 + s, cj - s // 2 + s)
        cv.put(col, OCCUPIED)
        cv.add("columns", col)
        obstacles.append(col)
        y += c(rng.uniform(6.0, 9.0))
    y = i0 + c(rng.uniform(2.0, 5.0))
    while y < i1 - c(1.0):
        s, p = c(rng.uniform(0.4, 0.6)), c(rng.uniform(0.2, 0.35))
        col = (y, j1 - p, y + s, j1)
        cv.put(col, OCCUPIED)
        cv.add("columns", col)
        y += c(rng.uniform(6.0, 9.0))
    gap = c(1.3)
    for _ in range(int(rng.integers(2, 7))):
        for _try in range(30):
            s = c(rng.uniform(0.8, 1.2))
            pi = int(rng.integers(i0 + gap, i1 - gap - s))
            pj = int(rng.integers(j0 + gap, max(j0 + gap + 1, j0 + load_w - s)))
            pal = (pi, pj, pi + s, pj + s)
            if all(_rect_gap(pal, o) >= gap for o in obstacles):
                _hollow(cv, pal, rim)
                cv.add("pallets", pal)
                obstacles.append(pal)
                break
    for _ in range(int(rng.integers(1, 4))):
        n = c(rng.uniform(2.5, 4.0))
        s = int(rng.integers(i0, i1 - n))
        dock = (s, j0 - tw, s + n, j0)
        cv.put(dock, UNKNOWN)
        cv.add("dock_doors", dock)

    _rough_faces(cv, rng, np.zeros(cv.a.shape, dtype=bool), share=0.62)
    roomy = ndimage.distance_transform_edt(cv.a == FREE) * r >= 1.4
    _speckle(cv, rng, roomy, 0.0005)
    return cv


def _pillars(rng: np.random.Generator, r: float) -> tuple[_Canvas, list[dict[str, Any]]]:
    c = lambda m: max(1, round(m / r))  # noqa: E731
    w, h = c(rng.uniform(15.0, 30.0)), c(rng.uniform(15.0, 30.0))
    tw = int(rng.integers(2, 5))
    ml, mr, mb, mt = (c(rng.uniform(0.5, 2.0)) for _ in range(4))
    cv = _Canvas(mb + h + 2 * tw + mt, ml + w + 2 * tw + mr, r)
    i0, j0 = mb + tw, ml + tw
    cv.add("arena", (i0, j0, i0 + h, j0 + w))
    cv.put((i0 - tw, j0 - tw, i0 + h + tw, j0 + w + tw), OCCUPIED)
    cv.put((i0, j0, i0 + h, j0 + w), FREE)
    wm, hm = w * r, h * r  # arena in metres, from its lower-left corner
    gap = 1.25
    target = int(rng.uniform(0.05, 0.10) * wm * hm)
    placed: list[tuple[float, float, float, float, str]] = []  # x, y, size, angle, shape
    reach: list[float] = []  # circumscribed radii
    for _ in range(30 * target):
        if len(placed) >= target:
            break
        shape = "round" if rng.random() < 0.5 else "square"
        size = rng.uniform(0.3, 0.8)
        angle = rng.uniform(0.0, math.pi / 2) if shape == "square" else 0.0
        rc = size / 2 if shape == "round" else size / _SQRT2
        lo = rc + gap
        if wm - 2 * lo <= 0 or hm - 2 * lo <= 0:
            continue
        x, y = rng.uniform(lo, wm - lo), rng.uniform(lo, hm - lo)
        if any(
            math.hypot(x - p[0], y - p[1]) < rc + q + gap
            for p, q in zip(placed, reach, strict=True)
        ):
            continue
        placed.append((x, y, size, angle, shape))
        reach.append(rc)
    pillars = []
    for x, y, size, angle, shape in placed:
        rc = size / 2 if shape == "round" else size / _SQRT2
        bi0, bj0 = i0 + int((y - rc) / r) - 1, j0 + int((x - rc) / r) - 1
        bi1, bj1 = i0 + int((y + rc) / r) + 2, j0 + int((x + rc) / r) + 2
        ii, jj = np.ogrid[bi0:bi1, bj0:bj1]
        py, px = (ii - i0 + 0.5) * r - y, (jj - j0 + 0.5) * r - x
        if shape == "round":
            inside = px**2 + py**2 <= (size / 2) ** 2
        else:
            u = np.abs(px * math.cos(angle) + py * math.sin(angle))
            v = np.abs(-px * math.sin(angle) + py * math.cos(angle))
            inside = (u <= size / 2) & (v <= size / 2)
        if not inside.any():
            inside[(bi1 - bi0) // 2, (bj1 - bj0) // 2] = True
        view = cv.a[bi0:bi1, bj0:bj1]
        view[inside] = OCCUPIED
        if size >= 0.5:  # seen from outside only
            core = ndimage.binary_erosion(inside, iterations=int(rng.integers(1, 3)))
            view[core] = UNKNOWN
        pillars.append({"x": x, "y": y, "size": size, "shape": shape, "angle": angle})
    _rough_faces(cv, rng, np.zeros(cv.a.shape, dtype=bool), share=0.64)
    return cv, pillars


def _world_rect(t: Rect, r: float, origin: tuple[float, float]) -> tuple[float, ...]:
    i0, j0, i1, j1 = t
    ox, oy = origin
    return (
        round(ox + j0 * r, 9),
        round(oy + i0 * r, 9),
        round(ox + j1 * r, 9),
        round(oy + i1 * r, 9),
    )


def generate_map(kind: str, seed: int = 0, resolution: float = 0.05) -> GeneratedMap:
    """A seeded, realistic map of ``kind`` (one of ``MAP_KINDS``), ``resolution`` m per cell.

    Maps are about 15-50 m a side (under 1000 x 1000 cells at 5 cm). The free space is
    connected for a disc of radius ``CONNECTIVITY_RADIUS[kind]``: almost all (99.5 %) of the
    free cells whose centres lie farther than that from any non-free cell centre form one
    4-connected component, which in the office reaches every room. The world origin (0, 0) is
    the lower-left corner of the building, hall or arena.
    """
    if kind not in MAP_KINDS:
        raise ValueError(f"kind must be one of {MAP_KINDS}, got {kind!r}")
    resolution = float(resolution)
    if not (math.isfinite(resolution) and 0.02 <= resolution <= 0.2):
        raise ValueError(f"resolution must be in [0.02, 0.2] m, got {resolution}")
    rng = np.random.default_rng(seed)
    r = resolution
    radius = CONNECTIVITY_RADIUS[kind]
    for _ in range(_MAX_ATTEMPTS):
        pillars: list[dict[str, Any]] = []
        if kind == "office":
            cv = _office(rng, r)
        elif kind == "warehouse":
            cv = _warehouse(rng, r)
        else:
            cv, pillars = _pillars(rng, r)
        if kind != "pillars":
            cv.transform(rng)
        regions = cv.rects.get("rooms", []) + [d for d, _ in cv.doors]
        if _connected(cv.a, r, radius, regions):
            break
    else:  # pragma: no cover - the layouts above are built to pass
        raise RuntimeError(f"no connected {kind} map after {_MAX_ATTEMPTS} draws (seed {seed})")

    outline = next(cv.rects[k][0] for k in ("building", "hall", "arena") if k in cv.rects)
    origin = (round(-outline[1] * r, 9), round(-outline[0] * r, 9))
    features: dict[str, Any] = {
        k: (_world_rect(v[0], r, origin) if k in ("building", "hall", "arena", "corridor",
                                                  "loading_area") else
            [_world_rect(t, r, origin) for t in v])
        for k, v in cv.rects.items()
    }  # fmt: skip
    if kind == "office":
        features["doorways"] = [
            {
                "rect": _world_rect(t, r, origin),
                "axis": "x" if ax == "j" else "y",
                "width": round((t[3] - t[1] if ax == "j" else t[2] - t[0]) * r, 9),
            }
            for t, ax in cv.doors
        ]
    if kind == "pillars":
        features["pillars"] = pillars
    cells = np.ascontiguousarray(cv.a)
    cells.setflags(write=False)
    return GeneratedMap(cells, r, origin, kind, int(seed), features)


# -- clearance, start/goal sampling and path-length bounds ------------------------------------


def clearance_map(grid: OccupancyGrid) -> NDArray[np.float64]:
    """For each cell, a lower bound on the distance from its centre to any occupied cell square.

    Outside the grid counts as occupied. The bound is the EDT distance to the nearest occupied
    cell centre less half a cell diagonal (never negative; 0 on occupied cells); it is at most
    ``(sqrt(2) - 1) / 2`` of a cell below the exact distance.
    """
    r = grid.resolution
    occ = np.pad(grid.occupied, 1, constant_values=True)
    d = ndimage.distance_transform_edt(~occ)[1:-1, 1:-1] * r
    out = np.maximum(d - r * _SQRT2 / 2, 0.0)
    out[grid.occupied] = 0.0
    return out


def _usable(grid: OccupancyGrid, erosion: float) -> NDArray[np.bool_]:
    return ~grid.occupied & (clearance_map(grid) >= erosion)


def _cell_of(grid: OccupancyGrid, xy: ArrayLike, name: str) -> tuple[int, int]:
    p = np.asarray(xy, dtype=np.float64)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise ValueError(f"{name} must be a finite (x, y), got {xy!r}")
    xmin, ymin, xmax, ymax = grid.bounds
    if not (xmin <= p[0] <= xmax and ymin <= p[1] <= ymax):
        raise ValueError(f"{name} {tuple(p.tolist())} is outside the grid {grid.bounds}")
    h, w = grid.shape
    j = min(int((p[0] - xmin) // grid.resolution), w - 1)
    i = min(int((p[1] - ymin) // grid.resolution), h - 1)
    return i, j


def usable_centres(grid: OccupancyGrid, clearance: float,
                   erosion: float) -> tuple[NDArray[np.float64], NDArray[np.int32]]:  # fmt: skip
    """The centres ``(K, 2)`` of the free cells whose distance to every occupied cell square
    (and to the outside of the grid) is at least ``clearance`` (``clearance_map``), and the
    label of each in the 4-connected components of the cells at least ``erosion`` clear.
    Raises ``ValueError`` if there is none."""
    clear = clearance_map(grid)
    eroded = ~grid.occupied & (clear >= erosion)
    labels, _ = ndimage.label(eroded)
    ok = eroded & (clear >= clearance)
    ii, jj = np.nonzero(ok)
    if ii.size == 0:
        raise ValueError(f"no cell has clearance {clearance:g} (erosion {erosion:g})")
    xmin, ymin, _, _ = grid.bounds
    r = grid.resolution
    xy = np.column_stack([xmin + (jj + 0.5) * r, ymin + (ii + 0.5) * r])
    return xy, labels[ii, jj]


def sample_pairs(grid: OccupancyGrid, n: int, clearance: float, seed: int = 0,
                 min_distance: float | None = None,
                 erosion: float | None = None) -> NDArray[np.float64]:  # fmt: skip
    """``n`` start/goal pairs of centres, ``(n, 2, 2)``: ``[k, 0]`` the start ``(x, y)``.

    Centres are cell centres whose distance to every occupied cell square (and to the outside
    of the grid) is at least ``clearance`` (see ``clearance_map``). Start and goal lie in one
    4-connected component of the cells eroded by ``erosion`` (default ``clearance``; a cell is
    kept if its ``clearance_map`` value is at least ``erosion``) and at least ``min_distance``
    apart (default a third of the grid's diagonal; halved until pairs exist). Starts are drawn
    uniformly over the usable cells, so pairs spread over the whole map; seeded.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    erosion = clearance if erosion is None else float(erosion)
    xmin, ymin, xmax, ymax = grid.bounds
    if min_distance is None:
        min_distance = math.hypot(xmax - xmin, ymax - ymin) / 3.0
    xy, lab = usable_centres(grid, clearance, erosion)
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(lab.max() + 2))
    rng = np.random.default_rng(seed)
    out = np.empty((n, 2, 2))
    need = float(min_distance)
    k = tries = 0
    best = 0.0  # the farthest connected goal seen from a failed start
    while k < n:
        s = int(rng.integers(xy.shape[0]))
        members = order[bounds[lab[s]] : bounds[lab[s] + 1]]
        dist = np.hypot(*(xy[members] - xy[s]).T)
        far = members[dist >= need]
        if far.size:
            out[k, 0], out[k, 1] = xy[s], xy[far[rng.integers(far.size)]]
            k += 1
            tries = 0
            continue
        best = max(best, float(dist.max()))
        tries += 1
        if tries >= 50:  # nothing that far from 50 starts: relax
            if best <= 0.0:
                raise ValueError("no two connected cells with that clearance")
            need = min(need / 2.0, best)
            tries = 0
            best = 0.0
    return out


def _octile_graph(usable: NDArray[np.bool_], r: float) -> tuple[Any, NDArray[np.int64]]:
    h, w = usable.shape
    index = np.full((h, w), -1, dtype=np.int64)
    count = int(usable.sum())
    index[usable] = np.arange(count)
    rows, cols, weights = [], [], []
    for di, dj, length in ((0, 1, r), (1, 0, r), (1, 1, r * _SQRT2), (1, -1, r * _SQRT2)):
        a = index[: h - di, max(0, -dj) : w - max(0, dj)]
        b = index[di:, max(0, dj) : w - max(0, -dj)]
        both = (a >= 0) & (b >= 0)
        rows.append(a[both])
        cols.append(b[both])
        weights.append(np.full(int(both.sum()), length))
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
        shape=(count, count),
    ).tocsr()
    return graph, index


def geodesic_lower_bound(grid: OccupancyGrid, start_xy: ArrayLike, goal_xy: ArrayLike,
                         erosion: float) -> float:  # fmt: skip
    """A lower bound on the length of a centre's path from ``start_xy`` to ``goal_xy``.

    The 8-connected grid distance (steps ``r`` and ``r sqrt(2)``) between the cells holding the
    two points, through the cells whose ``clearance_map`` value is at least ``erosion`` (the
    centre of any path keeping that clearance stays in them), divided by ``OCTILE_RATIO``, and
    never below the straight line. ``math.inf`` if the cells are not connected (or a point's
    cell is not usable); ``ValueError`` if a point is outside the grid.
    """
    si, sj = _cell_of(grid, start_xy, "start")
    gi, gj = _cell_of(grid, goal_xy, "goal")
    straight = math.dist(np.asarray(start_xy, float).tolist(), np.asarray(goal_xy, float).tolist())
    usable = _usable(grid, float(erosion))
    if not (usable[si, sj] and usable[gi, gj]):
        return math.inf
    labels, _ = ndimage.label(usable, structure=np.ones((3, 3), dtype=bool))
    if labels[si, sj] != labels[gi, gj]:
        return math.inf
    if (si, sj) == (gi, gj):
        return straight
    component = labels == labels[si, sj]
    # Only the bounding box of the component matters.
    rows, cols = np.nonzero(np.any(component, axis=1))[0], np.nonzero(np.any(component, axis=0))[0]
    i0, i1, j0, j1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    graph, index = _octile_graph(component[i0:i1, j0:j1], grid.resolution)
    s, g = index[si - i0, sj - j0], index[gi - i0, gj - j0]
    dist = dijkstra(graph, directed=False, indices=int(s))
    return max(float(dist[g]) / OCTILE_RATIO, straight)
