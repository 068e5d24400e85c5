"""Cell lists: an O(N) spatial index for fixed-radius neighbour search.

Robots are binned into square cells of side ``>= cutoff`` with a stable counting sort, so every
pair closer than ``cutoff`` lies in the same or an adjacent cell; robots in a cell keep their
index order, so every sum over neighbours runs in a fixed order and results do not depend on
the number of threads. A cell index is clamped to the grid on both sides: a robot outside the
grid's box goes to the nearest border cell, which keeps "closer than a cell side => adjacent
cells" true (clamping never separates two indices by more than they were), so a grid chosen a
step ahead stays correct even if a robot leaves its box.

``CellGrid`` is the reusable form (arrays allocated once, rebuilt in place);
``build_cell_list`` the one-shot form. The simulator drives the same compiled pieces itself.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from swarmnav._jit import kernel, parallel_kernel, serial_kernel

#: Robots per chunk of the chunked parallel loops: big enough to amortise the scheduling, small
#: enough to balance two to a few dozen threads. Results never depend on it (min, max and
#: integer sums are exact whatever the grouping).
CHUNK = 1024


class CellList(NamedTuple):
    """Robots binned by cell: robots of cell ``c`` are ``order[start[c]:start[c + 1]]``."""

    order: NDArray[np.int64]
    start: NDArray[np.int64]
    cell: NDArray[np.int64]
    nx: int
    ny: int
    xmin: float
    ymin: float
    size: float


def n_chunks(n: int, chunk: int = CHUNK) -> int:
    """Number of chunks of ``chunk`` robots that cover ``n`` robots (at least 1)."""
    return max(1, -(-n // chunk))


def _bounds(positions, chunk):  # pragma: no cover - compiled
    # The box of (N, 2) points: (xmin, ymin, xmax, ymax), by chunks.
    n = positions.shape[0]
    nc = max(1, (n + chunk - 1) // chunk)
    lo = np.full((nc, 2), np.inf)
    hi = np.full((nc, 2), -np.inf)
    for c in numba.prange(nc):
        x0 = np.inf
        y0 = np.inf
        x1 = -np.inf
        y1 = -np.inf
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            x = positions[i, 0]
            y = positions[i, 1]
            x0 = min(x0, x)
            x1 = max(x1, x)
            y0 = min(y0, y)
            y1 = max(y1, y)
        lo[c, 0] = x0
        lo[c, 1] = y0
        hi[c, 0] = x1
        hi[c, 1] = y1
    return lo[:, 0].min(), lo[:, 1].min(), hi[:, 0].max(), hi[:, 1].max()


@kernel
def grid_for(xmin, ymin, xmax, ymax, n, cutoff, max_cells_per_robot):  # pragma: no cover
    """``(nx, ny, xmin, ymin, size)``: cells of side >= ``cutoff`` over the box, at most
    ``max_cells_per_robot * n + 16`` of them."""
    if (
        n == 0
        or not (xmin <= xmax and ymin <= ymax)
        or not (math.isfinite(xmax - xmin) and math.isfinite(ymax - ymin))
    ):
        # No robot, or a box that is not one (NaN or infinite positions): one cell.
        xmin = ymin = 0.0
        xmax = ymax = 0.0
    size = cutoff
    # A sparse swarm spread over a huge area would need more cells than robots: grow the cells
    # (still correct, neighbours are only farther apart) so memory stays O(N).
    limit = max_cells_per_robot * n + 16
    while True:
        nx = int((xmax - xmin) / size) + 1
        ny = int((ymax - ymin) / size) + 1
        if nx * ny <= limit:
            break
        size *= 1.5
    return nx, ny, xmin, ymin, size


@numba.njit(cache=True, error_model="numpy", inline="always")
def cell_index(x, y, xmin, ymin, inv_size, nx, ny):  # pragma: no cover - compiled
    """The (clamped) cell of point ``(x, y)`` on a grid of ``nx`` x ``ny`` cells of side
    ``1 / inv_size`` (a multiplication, not a division: only which cell a point within an ulp
    of a cell edge falls in can change, and either is correct)."""
    # Written so that a NaN lands in cell 0 (max and min would pass it on to int(), whose
    # result is then undefined: an index out of the grid). Finite points: the same cell.
    fx = (x - xmin) * inv_size
    fy = (y - ymin) * inv_size
    cx = int(min(fx, nx - 1.0)) if fx > 0.0 else 0
    cy = int(min(fy, ny - 1.0)) if fy > 0.0 else 0
    return cy * nx + cx


def _assign(positions, xmin, ymin, size, nx, ny, cell):  # pragma: no cover - compiled
    # cell[i] = the (clamped) cell of point i.
    n = positions.shape[0]
    inv = 1.0 / size
    for i in numba.prange(n):
        cell[i] = cell_index(positions[i, 0], positions[i, 1], xmin, ymin, inv, nx, ny)


@kernel
def counting_sort(cell, ncell, start, order):  # pragma: no cover - compiled
    """Stable counting sort of ``cell`` (values below ``ncell``): robots of cell ``c`` are
    ``order[start[c]:start[c + 1]]``, in index order."""
    # start doubles as the fill pointer (no extra array): after the scatter start[c] holds
    # the end of cell c, which is shifted back into place.
    n = cell.shape[0]
    for c in range(ncell + 1):
        start[c] = 0
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    for i in range(n):
        c = cell[i]
        order[start[c]] = i
        start[c] += 1
    for c in range(ncell, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0


bounds_of = parallel_kernel(_bounds)
bounds_of_serial = serial_kernel(_bounds)
assign_cells = parallel_kernel(_assign)
assign_cells_serial = serial_kernel(_assign)


class CellGrid:
    """A cell list whose arrays are allocated once and rebuilt in place.

    ``build`` returns a ``CellList`` viewing this grid's arrays: it is valid until the next
    ``build``. ``start`` grows (never shrinks) when the swarm spreads over more cells.
    """

    def __init__(self, n: int, max_cells_per_robot: int = 4) -> None:
        self.n = int(n)
        self.max_cells_per_robot = int(max_cells_per_robot)
        self.cell = np.zeros(self.n, dtype=np.int64)
        self.order = np.zeros(self.n, dtype=np.int64)
        self._start = np.zeros(2, dtype=np.int64)
        self.current: CellList | None = None

    @property
    def nbytes(self) -> int:
        """Bytes held by this grid's arrays."""
        return self.cell.nbytes + self.order.nbytes + self._start.nbytes

    def build(
        self, positions: NDArray[np.float64], cutoff: float, parallel: bool = True
    ) -> CellList:
        """Bin ``positions (n, 2)`` into cells of side at least ``cutoff`` (on threads if
        ``parallel``)."""
        if cutoff <= 0:
            raise ValueError("cutoff must be positive")
        if len(positions) != self.n:
            raise ValueError(f"expected {self.n} positions, got {len(positions)}")
        bounds, assign = (
            (bounds_of, assign_cells) if parallel else (bounds_of_serial, assign_cells_serial)
        )
        bx0, by0, bx1, by1 = bounds(positions, CHUNK)
        nx, ny, xmin, ymin, size = grid_for(
            bx0, by0, bx1, by1, self.n, float(cutoff), self.max_cells_per_robot
        )
        ncell = nx * ny
        if len(self._start) < ncell + 1:
            self._start = np.zeros(max(ncell + 1, int(1.25 * len(self._start))), dtype=np.int64)
        assign(positions, xmin, ymin, size, nx, ny, self.cell)
        counting_sort(self.cell, ncell, self._start, self.order)
        self.current = CellList(
            self.order, self._start[: ncell + 1], self.cell, nx, ny, xmin, ymin, size
        )
        return self.current


def build_cell_list(
    positions: NDArray[np.float64],
    cutoff: float,
    max_cells_per_robot: int = 4,
    parallel: bool = True,
) -> CellList:
    """Bin ``positions (N, 2)`` into cells of side at least ``cutoff``."""
    if cutoff <= 0:
        raise ValueError("cutoff must be positive")
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    return CellGrid(len(pos), max_cells_per_robot).build(pos, cutoff, parallel)


@numba.njit(cache=True, error_model="numpy", inline="always")
def neighbourhood(ci, nx, ny):  # pragma: no cover - compiled
    """The 3 x 3 block of cells around cell ``ci``, clipped to the grid: ``(y0, y1, x0, x1)``.

    Rows ``y0 .. y1 - 1``; in each row ``oy`` the cells ``oy * nx + x0 .. oy * nx + x1 - 1`` are
    consecutive, so are their robots: ``start[oy * nx + x0] .. start[oy * nx + x1]``.
    """
    cy = ci // nx
    cx = ci - cy * nx
    return max(cy - 1, 0), min(cy + 2, ny), max(cx - 1, 0), min(cx + 2, nx)


@numba.njit(cache=True, error_model="numpy")
def overlapping_circle_pairs(centres, radius):  # pragma: no cover - compiled
    """:func:`overlapping_circles` for compiled callers (contiguous float64 arrays)."""
    # One serial compiled pass (a few groups to a few thousand: thread start-up and NumPy
    # glue would cost more than the work). Cells of side >= twice the largest radius, so an
    # overlapping pair is in the same or adjacent cells; pairs come out sorted by (i, j).
    g = centres.shape[0]
    out = np.empty((max(16, 4 * g), 2), dtype=np.int64)
    if g < 2:
        return out[:0]
    xmin = ymin = np.inf
    xmax = ymax = -np.inf
    for i in range(g):
        xmin = min(xmin, centres[i, 0])
        xmax = max(xmax, centres[i, 0])
        ymin = min(ymin, centres[i, 1])
        ymax = max(ymax, centres[i, 1])
    cutoff = max(2.0 * radius.max() * (1.0 + 1e-9), 1e-300)
    nx, ny, x0, y0, size = grid_for(xmin, ymin, xmax, ymax, g, cutoff, np.int64(4))
    inv = 1.0 / size
    cell = np.empty(g, dtype=np.int64)
    for i in range(g):
        cell[i] = cell_index(centres[i, 0], centres[i, 1], x0, y0, inv, nx, ny)
    start = np.empty(nx * ny + 1, dtype=np.int64)
    order = np.empty(g, dtype=np.int64)
    counting_sort(cell, nx * ny, start, order)
    found = np.empty(g, dtype=np.int64)
    m = 0
    for i in range(g):
        nf = 0
        r0, r1, c0, c1 = neighbourhood(cell[i], nx, ny)
        for oy in range(r0, r1):
            for k in range(start[oy * nx + c0], start[oy * nx + c1]):
                j = order[k]
                dx = centres[i, 0] - centres[j, 0]
                dy = centres[i, 1] - centres[j, 1]
                rr = radius[i] + radius[j]
                # The decision is hypot's (as a reference computes it); the squares only skip
                # hypot for pairs that are clearly apart.
                if j > i and dx * dx + dy * dy <= rr * rr * (1.0 + 1e-9):
                    if math.hypot(dx, dy) <= rr:
                        # insertion sort: a handful of partners per group
                        q = nf
                        while q > 0 and found[q - 1] > j:
                            found[q] = found[q - 1]
                            q -= 1
                        found[q] = j
                        nf += 1
        if m + nf > out.shape[0]:
            grown = np.empty((2 * (m + nf), 2), dtype=np.int64)
            grown[:m] = out[:m]
            out = grown
        for q in range(nf):
            out[m, 0] = i
            out[m, 1] = found[q]
            m += 1
    return out[:m]


def overlapping_circles(
    centres: NDArray[np.float64], radius: NDArray[np.float64]
) -> NDArray[np.int64]:
    """All pairs ``(i, j)``, ``i < j``, of circles that overlap or touch (``|c_i - c_j| <= r_i
    + r_j``), sorted; shape ``(P, 2)``. O(n) over cell lists, in one compiled call."""
    c = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
    r = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
    if len(r) != len(c):
        raise ValueError(f"expected {len(c)} radii, got {len(r)}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(r)) and np.all(r >= 0)):
        raise ValueError("centres and radii must be finite, radii non-negative")
    return overlapping_circle_pairs(c, r).copy()


@numba.njit(cache=True, error_model="numpy", inline="always")
def half_stencil(k, cx, row, nx, ny, start):  # pragma: no cover - compiled
    """The slots slot ``k`` (in cell ``row + cx`` of a cell list sorted by cell) meets once:
    ``(same_hi, lo, hi)``, the rest of its cell and the next one, ``k + 1 .. same_hi - 1``,
    and the three cells below, ``lo .. hi - 1``. Over every slot, each pair of robots in the
    same or adjacent cells comes up exactly once, always as (earlier slot, later slot)."""
    same_hi = start[row + min(cx + 2, nx)]
    if row // nx + 1 < ny:
        return same_hi, start[row + nx + max(cx - 1, 0)], start[row + nx + min(cx + 2, nx)]
    return same_hi, 0, 0


@numba.njit(cache=True, error_model="numpy", inline="always")
def _partners_in(lo, hi, px, py, positions, reach2, m, limit, need, partners):  # pragma: no cover
    # Slots lo .. hi - 1 closer than sqrt(reach2) to (px, py), written from m on without a
    # branch (which robot is close is unpredictable): every candidate is written, and m moves
    # on past the close ones only, never past limit. need counts them all.
    for kk in range(lo, hi):
        dx = px - positions[kk, 0]
        dy = py - positions[kk, 1]
        close = dx * dx + dy * dy < reach2
        partners[m] = kk
        m = min(m + close, limit)
        need += close
    return m, need


def _fill_rows(
    positions, start, nx, ny, reach2, row_base, offsets, partners, row_end, need
):  # pragma: no cover - compiled
    # Row cy's slots write their partners from row_base[cy] on, within the row's room (its
    # last entry, row_base[cy + 1] - 1, only takes the last candidate's write); slot k's
    # start at offsets[k], the row's end at row_end[cy]; need[cy] is how many the row has,
    # more than its room if it overflowed. Rows are independent: one per task.
    for cy in numba.prange(ny):
        row = cy * nx
        m = row_base[cy]
        limit = row_base[cy + 1] - 1
        count = 0
        for cx in range(nx):
            for k in range(start[row + cx], start[row + cx + 1]):
                same_hi, lo, hi = half_stencil(k, cx, row, nx, ny, start)
                px = positions[k, 0]
                py = positions[k, 1]
                offsets[k] = m
                m, count = _partners_in(k + 1, same_hi, px, py, positions, reach2, m, limit,
                                        count, partners)  # fmt: skip
                m, count = _partners_in(lo, hi, px, py, positions, reach2, m, limit, count,
                                        partners)  # fmt: skip
        row_end[cy] = m
        need[cy] = count


fill_rows = parallel_kernel(_fill_rows)
fill_rows_serial = serial_kernel(_fill_rows)


@numba.njit(cache=True, error_model="numpy")
def _size_rows(start, nx, ny, per_robot, room, row_base):  # pragma: no cover - compiled
    # VerletList.build's room per row of cells: ceil(robots * per_robot) + 16, and the rows'
    # bases (one spare entry each); returns the total. (Compiled: as NumPy calls these small
    # steps cost a quarter of a build at 10^4 robots.)
    row_base[0] = 0
    for cy in range(ny):
        room[cy] = math.ceil((start[(cy + 1) * nx] - start[cy * nx]) * per_robot) + 16
        row_base[cy + 1] = row_base[cy] + room[cy] + 1
    return row_base[ny]


@numba.njit(cache=True, error_model="numpy")
def _regrow_rows(need, room, row_base):  # pragma: no cover - compiled
    # -1 if every row had room for its partners; else room enough for what each found (plus
    # an eighth and 16), the new bases, and the new total.
    ny = need.shape[0]
    if np.all(need <= room):
        return -1
    row_base[0] = 0
    for cy in range(ny):
        room[cy] = max(room[cy], need[cy] + need[cy] // 8 + 16)
        row_base[cy + 1] = row_base[cy] + room[cy] + 1
    return row_base[ny]


@numba.njit(cache=True, error_model="numpy")
def _densest_rate(start, nx, ny, need, rate_rows):  # pragma: no cover - compiled
    # Partners per robot of the densest row of at least rate_rows robots; with none that big,
    # 1.5 times the mean rate plus 0.5.
    best = -1.0
    total = 0
    robots = 0
    for cy in range(ny):
        r = start[(cy + 1) * nx] - start[cy * nx]
        total += need[cy]
        robots += r
        if r >= rate_rows:
            best = max(best, need[cy] / r)
    if best >= 0.0:
        return best
    return total / max(robots, 1) * 1.5 + 0.5


#: Rows of cells with fewer robots than this do not set a Verlet list's rate (too noisy).
RATE_ROWS = 32


@numba.njit(cache=True, error_model="numpy")
def build_verlet(
    positions, start, nx, ny, reach2, rate, offsets, partners, row_base, row_end, need, room
):  # pragma: no cover - compiled
    """``VerletList.build`` on one thread, compiled (for compiled callers too): the list of
    the pairs closer than ``sqrt(reach2)``. The arrays are reused, or replaced when too small:
    returns ``(partners, row_base, row_end, need, room, rate, scans)``. (A compiled function
    calls no parallel kernel: numba's cache does not hold those; ``VerletList.build`` runs
    the threaded scan from Python.)"""
    if need.shape[0] != ny:
        need = np.zeros(ny, dtype=np.int64)
        row_end = np.zeros(ny, dtype=np.int64)
        room = np.zeros(ny, dtype=np.int64)
        row_base = np.zeros(ny + 1, dtype=np.int64)
    total = _size_rows(start, nx, ny, 1.15 * rate, room, row_base)
    scans = 0
    while True:
        if partners.shape[0] < total:
            partners = np.empty(total + total // 8 + 16, dtype=np.int32)
        fill_rows_serial(positions, start, nx, ny, reach2, row_base, offsets, partners, row_end,
                         need)  # fmt: skip
        scans += 1
        total = _regrow_rows(need, room, row_base)
        if total < 0:
            break
    rate = _densest_rate(start, nx, ny, need, np.int64(RATE_ROWS))
    return partners, row_base, row_end, need, room, rate, scans


class VerletList:
    """A Verlet list, rebuilt in place: for robots stored sorted by cell (cells of side
    >= ``reach``, robots of cell ``c`` at slots ``start[c]:start[c + 1]``), each slot's later
    partners closer than ``reach``, once per pair, in a fixed order.

    Slot ``k`` of row of cells ``cy`` (slots ``start[cy nx] .. start[(cy + 1) nx] - 1``) has
    its partners at ``partners[offsets[k]:end]``, ``end`` being ``offsets[k + 1]``, or
    ``row_end[cy]`` for the row's last slot (rows have room to spare between them).

    One scan: each row writes into room sized from its robots and the largest number of
    partners per robot a row had at the previous build (rows of at least 32 robots), plus 15%
    and 16, so there is no counting pass. (Sizing rows by their own previous count fails
    often: a shift of the grid by a few cm moves a whole lattice row from one row of cells to
    the next.) A row that outgrew its room gets room for what it found and the scan runs
    again (``scans`` counts them).
    """

    #: Rows with fewer robots than this do not set the rate (too noisy).
    RATE_ROWS = RATE_ROWS

    def __init__(self, n: int) -> None:
        self.offsets = np.zeros(n + 1, dtype=np.int64)
        self.partners = np.zeros(0, dtype=np.int32)
        self.row_base = np.zeros(1, dtype=np.int64)
        self.row_end = np.zeros(0, dtype=np.int64)
        self.need = np.zeros(0, dtype=np.int64)
        self.room = np.zeros(0, dtype=np.int64)
        self.rate = 4.0  # partners per robot of the densest row at the last build
        self.scans = 0  # fill scans run, over all builds

    @property
    def nbytes(self) -> int:
        """Bytes held by this list's arrays."""
        arrays = (self.offsets, self.partners, self.row_base, self.row_end, self.need, self.room)
        return sum(a.nbytes for a in arrays)

    def build(
        self,
        positions: NDArray[np.float64],
        start: NDArray[np.int64],
        nx: int,
        ny: int,
        reach: float,
        parallel: bool = True,
    ) -> None:
        """List the pairs of ``positions`` (sorted by cell, see the class) closer than ``reach``
        (rows of cells on threads if ``parallel``; the same list either way)."""
        if not parallel:
            out = build_verlet(positions, start, nx, ny, reach * reach, self.rate, self.offsets,
                               self.partners, self.row_base, self.row_end, self.need,
                               self.room)  # fmt: skip
            self.partners, self.row_base, self.row_end, self.need, self.room = out[:5]
            self.rate = out[5]
            self.scans += out[6]
            return
        # build_verlet's steps, the scans on threads.
        if len(self.need) != ny:
            self.need = np.zeros(ny, dtype=np.int64)
            self.row_end = np.zeros(ny, dtype=np.int64)
            self.room = np.zeros(ny, dtype=np.int64)
            self.row_base = np.zeros(ny + 1, dtype=np.int64)
        total = _size_rows(start, nx, ny, 1.15 * self.rate, self.room, self.row_base)
        while True:
            if len(self.partners) < total:
                self.partners = np.empty(total + total // 8 + 16, dtype=np.int32)
            fill_rows(positions, start, nx, ny, reach * reach, self.row_base, self.offsets,
                      self.partners, self.row_end, self.need)  # fmt: skip
            self.scans += 1
            total = _regrow_rows(self.need, self.room, self.row_base)
            if total < 0:
                break
        self.rate = _densest_rate(start, nx, ny, self.need, self.RATE_ROWS)

    def pairs(self, start: NDArray[np.int64], nx: int, ny: int) -> NDArray[np.int64]:
        """The listed pairs as ``(slot, partner slot)`` rows, slot by slot (for inspection)."""
        out = []
        for cy in range(ny):
            k0, k1 = int(start[cy * nx]), int(start[(cy + 1) * nx])
            for k in range(k0, k1):
                end = self.offsets[k + 1] if k + 1 < k1 else self.row_end[cy]
                for q in range(self.offsets[k], end):
                    out.append((k, int(self.partners[q])))
        return np.array(out, dtype=np.int64).reshape(-1, 2)
