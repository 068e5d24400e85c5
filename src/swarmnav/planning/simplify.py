"""Shortcutting and smoothing of planned paths, after OMPL's ``PathSimplifier``.

A path is ``(P, 5)`` configurations ``(x, y, theta, s, t)`` joined by straight motions of the
``EllipseStateSpace`` (theta turns the shortest way modulo pi). Four operations shorten it:

* ``reduce_vertices`` (OMPL ``reduceVertices``): random vertex pairs ``(i, j)``, ``j - i >= 2``,
  the second drawn within ``RANGE_RATIO`` of the vertex count of the first (OMPL's range bias
  towards nearby pairs); when the straight motion ``i -> j`` is valid the vertices between go.
  Then a deterministic greedy pass joins each kept vertex to the farthest later vertex that a
  valid straight motion reaches (all candidate motions of a vertex in one batched check).
* ``shortcut`` (OMPL ``shortcutPath``): two random points anywhere on the path (by arc length
  in the space's metric, the second within ``RANGE_RATIO`` of the path length of the first,
  snapped to a vertex when within ``SNAP_TO_VERTEX`` of the length of one); when the straight
  motion between them is valid and shorter than the path between them, it replaces it.
* ``smooth`` (OMPL ``smoothBSpline``): subdivide the segments, then move every original
  interior vertex halfway towards the midpoint of its neighbours (corner cutting), keeping a
  move only when both new motions are valid and the path does not get longer.
* ``simplify``: rounds of the three until a round gains less than ``REL_TOL`` of the length.

Randomised steps are batched: ``BATCH`` candidates are drawn at once, all their motions are
checked in one ``check_motions`` call, and the valid ones are applied best gain first as long
as they do not overlap (each touches its own segments), so one batch may apply several.

Guarantees: the first configuration never changes; the last keeps x, y, s, t exactly and theta
modulo pi (thetas are unwrapped along the result, so a path whose turning changes may end on
``theta + k pi``: the same ellipse). Every modification is checked (new vertices with
``is_valid``, new motions and the remainders of cut segments certified, ``planning.motion``),
so the result passes ``path_is_valid``; ``simplify`` checks that again at the end, and falls back
to the input if the check ever failed. Lengths never increase. All randomness comes from the
generator given, so results are reproducible for a seed; wall-clock time only matters when a
``time_limit`` is given.

Input: a path that is not valid under the checker raises ``ValueError`` (naming the first bad
vertex or segment): there is nothing sound to shortcut from.

Keeping clearance: with ``prefer``, a stricter checker (e.g. the same map with a larger
margin), a modification that replaces a stretch of the path by new motions is accepted only if
the new motions and vertices are valid under ``checker`` and either (a) they are also valid
under ``prefer``, or (b) the replaced stretch was itself not entirely valid under ``prefer``.
A stretch that had the preferred clearance therefore never loses it, while in narrow places,
where the path did not have it anyway, the exact ``checker`` decides. The test is per
modification: one state without the preferred clearance anywhere in the replaced stretch (say,
a start in a tight spot) lets the whole new motion fall back to the exact checker.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav.planning.motion import check_motions, path_is_valid
from swarmnav.planning.space import EllipseStateSpace, unwrap_thetas
from swarmnav.planning.validity import ValidityChecker

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Candidates drawn and checked together in one batch of the randomised passes.
BATCH = 64
#: OMPL's ``rangeRatio``: how far apart (share of vertices / of path length) a pair may be.
RANGE_RATIO = 0.33
#: OMPL's ``snapToVertex``: shortcut points this close to a vertex (share of length) snap to it.
SNAP_TO_VERTEX = 0.005
#: ``simplify`` stops after a round that shortened the path by less than this share.
REL_TOL = 1e-3


@dataclass
class SimplifyResult:
    """A simplified path and what it cost.

    ``configurations (P, 5)`` with thetas unwrapped; lengths in the space's metric
    (``length_*``) and of the xy polyline of the centre (``centre_length_*``); ``rounds`` of
    reduce / shortcut / smooth run; ``fell_back`` if the final check failed and the input was
    returned (never expected); ``timed_out`` if ``time_limit`` stopped it.
    """

    configurations: FloatArray
    length_before: float
    length_after: float
    centre_length_before: float
    centre_length_after: float
    time_s: float
    rounds: int
    vertices_before: int
    vertices_after: int
    fell_back: bool = False
    timed_out: bool = False


def path_length(space: EllipseStateSpace, configs: ArrayLike) -> float:
    """Length of a path in the space's metric."""
    c = np.asarray(configs, dtype=float).reshape(-1, 5)
    return float(space.distance(c[:-1], c[1:]).sum()) if len(c) > 1 else 0.0


def centre_length(configs: ArrayLike) -> float:
    """Length of the polyline of the ellipse's centre (x, y)."""
    c = np.asarray(configs, dtype=float).reshape(-1, 5)
    return float(np.hypot(*np.diff(c[:, :2], axis=0).T).sum()) if len(c) > 1 else 0.0


def _join(parts: list[FloatArray]) -> FloatArray:
    return unwrap_thetas(np.concatenate([np.reshape(q, (-1, 5)) for q in parts]))


class PathSimplifier:
    """Shortens and smooths valid paths; see the module docstring for the algorithms.

    ``checker`` decides validity (motions certified at ``resolution``, as
    ``path_is_valid``); ``seed_or_rng`` seeds (or is) the random generator; ``prefer`` is an
    optional stricter checker whose clearance is kept where the path already has it.
    Methods take and return ``(P, 5)`` paths; the input is never modified.
    """

    def __init__(
        self,
        space: EllipseStateSpace,
        checker: ValidityChecker,
        resolution: float,
        seed_or_rng: int | np.random.Generator | None = 0,
        prefer: ValidityChecker | None = None,
    ) -> None:
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be positive, got {resolution}")
        self.space = space
        self.checker = checker
        self.resolution = float(resolution)
        self.prefer = prefer
        if isinstance(seed_or_rng, np.random.Generator):
            self.rng = seed_or_rng
        else:
            self.rng = np.random.default_rng(seed_or_rng)
        self._deadline: float | None = None

    # -- checking -----------------------------------------------------------------------------
    def validate(self, path: ArrayLike) -> FloatArray:
        """The path as a ``(P, 5)`` array with thetas unwrapped; ``ValueError`` if invalid."""
        p = np.array(path, dtype=float)
        if p.ndim != 2 or p.shape[1] != 5 or len(p) < 1:
            raise ValueError(f"a path must be a non-empty (P, 5) array, got shape {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError("a path must have finite configurations")
        p = unwrap_thetas(p)
        bad = np.flatnonzero(~self.checker.is_valid(p))
        if bad.size:
            raise ValueError(f"path is invalid: vertex {bad[0]} is not a valid configuration")
        ok = check_motions(self.space, self.checker, p[:-1], p[1:], self.resolution)
        if not ok.all():
            k = int(np.flatnonzero(~ok)[0])
            raise ValueError(
                f"path is invalid: the motion from vertex {k} to {k + 1} leaves the free space "
                f"(certified at a resolution of {self.resolution} of the metric)"
            )
        return p

    def _timed_out(self) -> bool:
        return self._deadline is not None and time.perf_counter() >= self._deadline

    def _motions_ok(
        self,
        ck: ValidityChecker,
        a: FloatArray,
        b: FloatArray,
        owner: IntArray,
        n: int,
        sampled: bool = False,
    ) -> BoolArray:
        ok = np.ones(n, dtype=bool)
        if len(a):
            good = check_motions(self.space, ck, a, b, self.resolution, sampled=sampled)
            ok[owner[~good]] = False
        return ok

    def _states_ok(self, ck: ValidityChecker, states: FloatArray, owner: IntArray, n: int):
        ok = np.ones(n, dtype=bool)
        if len(states):
            ok[owner[~ck.is_valid(states)]] = False
        return ok

    def _prefer_counts(self, p: FloatArray) -> tuple[IntArray, IntArray]:
        """Prefix counts of vertices / segments of ``p`` not valid under ``prefer``.

        Bad vertices in ``[i, j)``: ``vc[j] - vc[i]``; bad segments ``i .. j-1``:
        ``sc[j] - sc[i]`` (a segment's flag covers its interior states).
        """
        assert self.prefer is not None
        vbad = ~self.prefer.is_valid(p)
        # Whether a stretch is clean is sampled, not certified: a path that grazes the
        # preferred clearance keeps it, and must not lose it to a shortcut.
        sbad = ~check_motions(self.space, self.prefer, p[:-1], p[1:], self.resolution,
                              sampled=True)  # fmt: skip
        zero = np.zeros(1, dtype=np.int64)
        return np.concatenate((zero, np.cumsum(vbad))), np.concatenate((zero, np.cumsum(sbad)))

    def _judge(
        self,
        n: int,
        new: tuple[FloatArray, FloatArray, IntArray],
        support: tuple[FloatArray, FloatArray, IntArray] | None,
        points: tuple[FloatArray, IntArray] | None,
        replaced_clean: Callable[[IntArray], BoolArray],
    ) -> BoolArray:
        """Which of ``n`` candidate modifications to accept.

        ``new``: the new motions ``(a, b, owner)``; ``support``: motions only re-discretised
        (remainders of cut segments), checked with ``checker`` only; ``points``: new vertices
        ``(states, owner)``; ``replaced_clean(idx)``: whether the stretch candidate ``idx``
        replaces is entirely valid under ``prefer`` (asked only when it matters).
        """
        na, nb, nown = new
        a, b, own = na, nb, nown
        if support is not None and len(support[0]):
            a = np.concatenate((na, support[0]))
            b = np.concatenate((nb, support[1]))
            own = np.concatenate((nown, support[2]))
        ok = np.ones(n, dtype=bool)
        pts = points if points is not None else (np.zeros((0, 5)), np.zeros(0, dtype=np.int64))
        ok &= self._states_ok(self.checker, pts[0], pts[1], n)
        live = ok[own]
        ok &= self._motions_ok(self.checker, a[live], b[live], own[live], n)
        if self.prefer is None or not ok.any():
            return ok
        pm = ok[pts[1]]
        good = self._states_ok(self.prefer, pts[0][pm], pts[1][pm], n) & ok
        mm = good[nown]
        good &= self._motions_ok(self.prefer, na[mm], nb[mm], nown[mm], n)
        need = np.flatnonzero(ok & ~good)
        if need.size:
            clean = replaced_clean(need)
            ok[need[clean]] = False
        return ok

    @staticmethod
    def _select(first: IntArray, last: IntArray, gain: FloatArray, ok: BoolArray, nseg: int):
        """Accepted candidates with disjoint segment ranges ``[first, last]``, best gain
        first; returned in path order."""
        idx = np.flatnonzero(ok)
        order = idx[np.argsort(-gain[idx], kind="stable")]
        used = np.zeros(nseg + 1, dtype=bool)
        chosen = []
        for c in order.tolist():
            lo, hi = int(first[c]), int(last[c])
            if not used[lo : hi + 1].any():
                used[lo : hi + 1] = True
                chosen.append(c)
        return sorted(chosen, key=lambda c: int(first[c]))

    # -- reduce vertices ----------------------------------------------------------------------
    def reduce_vertices(
        self,
        path: ArrayLike,
        max_steps: int | None = None,
        max_empty_steps: int | None = None,
        greedy: bool = True,
    ) -> FloatArray:
        """Drop vertices between pairs joined by a valid straight motion.

        ``max_steps`` random pairs at most (default ``max(BATCH, 2 P)``), stopping after
        ``max_empty_steps`` (default ``max(BATCH, P)``) pairs in a row changed nothing; then,
        if ``greedy``, the deterministic farthest-reachable pass.
        """
        p = self.validate(path)
        p = self._reduce_random(p, max_steps, max_empty_steps)
        return self._reduce_greedy(p) if greedy else p

    def _remove_between(self, p: FloatArray, pairs: list[tuple[int, int]]) -> FloatArray:
        parts, cur = [], 0
        for i, j in pairs:
            parts.append(p[cur : i + 1])
            cur = j
        parts.append(p[cur:])
        return _join(parts)

    def _reduce_random(
        self, p: FloatArray, max_steps: int | None, max_empty_steps: int | None
    ) -> FloatArray:
        max_steps = max_steps if max_steps is not None else max(BATCH, 2 * len(p))
        max_empty = max_empty_steps if max_empty_steps is not None else max(BATCH, len(p))
        steps = empty = 0
        while steps < max_steps and empty < max_empty and len(p) >= 3 and not self._timed_out():
            n_pts = len(p)
            m = min(BATCH, max_steps - steps)
            steps += m
            span = 1 + math.floor(0.5 + n_pts * RANGE_RATIO)
            p1 = self.rng.integers(0, n_pts, m)
            lo = np.maximum(p1 - span, 0)
            hi = np.minimum(p1 + span, n_pts - 1)
            p2 = lo + np.minimum((self.rng.random(m) * (hi - lo + 1)).astype(np.int64), hi - lo)
            # OMPL: a pair closer than 2 becomes (p1, p1 + 2) or (p1 - 2, p1).
            near = np.abs(p2 - p1) < 2
            p2 = np.where(near & (p1 < n_pts - 2), p1 + 2, np.where(near, p1 - 2, p2))
            i, j = np.minimum(p1, p2), np.maximum(p1, p2)
            keep = (i >= 0) & (j - i >= 2)
            key = np.unique(i[keep] * n_pts + j[keep])
            if key.size == 0:
                empty += m
                continue
            i, j = key // n_pts, key % n_pts
            accepted = self._try_pairs(p, i, j)
            if accepted:
                p = self._remove_between(p, accepted)
                empty = 0
            else:
                empty += m
        return p

    def _try_pairs(self, p: FloatArray, i: IntArray, j: IntArray) -> list[tuple[int, int]]:
        """Of the vertex pairs ``i < j - 1``, the accepted, disjoint ones (path order)."""
        seg = self.space.distance(p[:-1], p[1:])
        cum = np.concatenate(([0.0], np.cumsum(seg)))
        gain = cum[j] - cum[i] - self.space.distance(p[i], p[j])
        n = len(i)
        counts = self._prefer_counts(p) if self.prefer is not None else None

        def clean(idx: IntArray) -> BoolArray:
            vc, sc = counts
            a, b = i[idx], j[idx]
            return (vc[b] - vc[a + 1] == 0) & (sc[b] - sc[a] == 0)

        ok = self._judge(n, (p[i], p[j], np.arange(n)), None, None, clean)
        ok &= gain >= -1e-12 * max(cum[-1], 1.0)
        chosen = self._select(i, j - 1, gain, ok, len(seg))
        return [(int(i[c]), int(j[c])) for c in chosen]

    def _reduce_greedy(self, p: FloatArray) -> FloatArray:
        n_pts = len(p)
        if n_pts < 3:
            return p
        counts = self._prefer_counts(p) if self.prefer is not None else None
        keep, i = [0], 0
        while i < n_pts - 1:
            best = i + 1
            hi = n_pts - 1
            while hi >= i + 2 and not self._timed_out():
                lo = max(i + 2, hi - BATCH + 1)
                js = np.arange(lo, hi + 1)

                def clean(idx: IntArray, js: IntArray = js, i: int = i) -> BoolArray:
                    vc, sc = counts
                    b = js[idx]
                    return (vc[b] - vc[i + 1] == 0) & (sc[b] - sc[i] == 0)

                n = len(js)
                a = np.broadcast_to(p[i], (n, 5))
                ok = self._judge(n, (a, p[js], np.arange(n)), None, None, clean)
                if ok.any():
                    best = int(js[ok].max())
                    break
                hi = lo - 1
            keep.append(best)
            i = best
        return unwrap_thetas(p[keep])

    # -- shortcut -----------------------------------------------------------------------------
    def shortcut(
        self, path: ArrayLike, max_steps: int = 1024, max_empty_steps: int = 256
    ) -> FloatArray:
        """OMPL's ``shortcutPath``: replace the path between two random points on it by the
        straight motion when that is valid and shorter; ``max_steps`` candidate pairs at most,
        stopping after ``max_empty_steps`` in a row changed nothing."""
        return self._shortcut(self.validate(path), max_steps, max_empty_steps)

    def _locate(
        self, cum: FloatArray, seg: FloatArray, u: FloatArray, thr: float
    ) -> tuple[IntArray, FloatArray]:
        """Segment and fraction of arc positions ``u``; fraction 0 means the vertex itself."""
        nseg = len(seg)
        k = np.clip(np.searchsorted(cum, u, side="right") - 1, 0, nseg - 1)
        sk = seg[k]
        f = np.where(sk > 0, (u - cum[k]) / np.where(sk > 0, sk, 1.0), 0.0)
        f = np.clip(f, 0.0, 1.0)
        to_end = (1.0 - f) * sk < thr
        f = np.where((f * sk < thr) | to_end, 0.0, f)
        k = np.where(to_end & ~(f * sk < thr), k + 1, k)
        return k.astype(np.int64), f

    def _points(self, p: FloatArray, k: IntArray, f: FloatArray) -> FloatArray:
        out = p[k].copy()
        m = f > 0
        if m.any():
            km = k[m]
            out[m] = p[km] + f[m, None] * self.space.difference(p[km], p[km + 1])
        return out

    def _shortcut(self, p: FloatArray, max_steps: int, max_empty_steps: int) -> FloatArray:
        steps = empty = 0
        while steps < max_steps and empty < max_empty_steps and len(p) >= 3:
            if self._timed_out():
                break
            m = min(BATCH, max_steps - steps)
            steps += m
            seg = self.space.distance(p[:-1], p[1:])
            cum = np.concatenate(([0.0], np.cumsum(seg)))
            total = float(cum[-1])
            if not total > 0:
                break
            d0 = self.rng.random(m) * total
            rd = RANGE_RATIO * total
            lo, hi = np.maximum(0.0, d0 - rd), np.minimum(total, d0 + rd)
            d1 = lo + self.rng.random(m) * (hi - lo)
            u, w = np.minimum(d0, d1), np.maximum(d0, d1)
            thr = SNAP_TO_VERTEX * total
            ka, fa = self._locate(cum, seg, u, thr)
            kb, fb = self._locate(cum, seg, w, thr)
            # At least one vertex strictly between the two points.
            keep = np.where(fb > 0, kb >= ka + 1, kb >= ka + 2) & (w - u >= thr)
            if not keep.any():
                empty += m
                continue
            ka, fa, kb, fb = ka[keep], fa[keep], kb[keep], fb[keep]
            accepted = self._try_shortcuts(p, seg, cum, ka, fa, kb, fb)
            if accepted is None:
                empty += m
                continue
            p = accepted
            empty = 0
        return p

    def _try_shortcuts(
        self,
        p: FloatArray,
        seg: FloatArray,
        cum: FloatArray,
        ka: IntArray,
        fa: FloatArray,
        kb: IntArray,
        fb: FloatArray,
    ) -> FloatArray | None:
        n = len(ka)
        segp = np.append(seg, 0.0)
        pa, pb = self._points(p, ka, fa), self._points(p, kb, fb)
        old = (cum[kb] + fb * segp[kb]) - (cum[ka] + fa * segp[ka])
        gain = old - self.space.distance(pa, pb)
        better = gain > 1e-9 * cum[-1]
        if not better.any():
            return None
        idx = np.arange(n)
        ma, mb = better & (fa > 0), better & (fb > 0)
        support = (
            np.concatenate((p[ka[ma]], pb[mb])),
            np.concatenate((pa[ma], p[kb[mb] + 1])),
            np.concatenate((idx[ma], idx[mb])),
        )
        points = (np.concatenate((pa[ma], pb[mb])), np.concatenate((idx[ma], idx[mb])))
        counts = self._prefer_counts(p) if self.prefer is not None else None

        def clean(sel: IntArray) -> BoolArray:
            vc, sc = counts
            a0, a1, b0, b1 = ka[sel], fa[sel], kb[sel], fb[sel]
            c = len(sel)
            ok = np.ones(c, dtype=bool)
            loc = np.arange(c)
            # Partial first / last pieces (A -> v[ka+1], v[kb] -> B) and the points A, B.
            pa_m, pb_m = a1 > 0, b1 > 0
            ok &= self._motions_ok(
                self.prefer,
                np.concatenate((pa[sel][pa_m], p[b0[pb_m]])),
                np.concatenate((p[a0[pa_m] + 1], pb[sel][pb_m])),
                np.concatenate((loc[pa_m], loc[pb_m])),
                c,
                sampled=True,
            )
            ok &= self._states_ok(
                self.prefer,
                np.concatenate((pa[sel][pa_m], pb[sel][pb_m])),
                np.concatenate((loc[pa_m], loc[pb_m])),
                c,
            )
            # Whole segments: ka (when A is its start vertex) through kb - 1, except a partial
            # first one; vertices ka (if A is it) .. kb.
            s_lo = np.where(pa_m, a0 + 1, a0)
            ok &= sc[np.maximum(b0, s_lo)] - sc[s_lo] == 0
            v_lo = np.where(pa_m, a0 + 1, a0)
            ok &= vc[b0 + 1] - vc[v_lo] == 0
            return ok

        ok = self._judge(n, (pa, pb, idx), support, points, clean) & better
        chosen = self._select(ka, np.where(fb > 0, kb, kb - 1), gain, ok, len(seg))
        if not chosen:
            return None
        parts, cur = [], 0
        for c in chosen:
            parts.append(p[cur : ka[c] + 1])
            if fa[c] > 0:
                parts.append(pa[c])
            if fb[c] > 0:
                parts.append(pb[c])
                cur = int(kb[c]) + 1
            else:
                cur = int(kb[c])
        parts.append(p[cur:])
        return _join(parts)

    # -- smoothing ----------------------------------------------------------------------------
    def smooth(self, path: ArrayLike, iterations: int = 3) -> FloatArray:
        """OMPL's ``smoothBSpline``: ``iterations`` of subdivide + corner cutting.

        Each iteration splits every segment longer than ``2 resolution`` at its midpoint
        (when both halves check valid), then moves each original interior vertex whose two
        segments were split to ``v / 2 + (l + r) / 4`` (halfway towards the midpoint of its
        neighbours ``l``, ``r``), keeping the move only when the two new motions are valid and
        the path does not get longer. Vertices left nearly collinear are then removed.
        """
        return self._smooth(self.validate(path), iterations)

    def _smooth(self, p: FloatArray, iterations: int) -> FloatArray:
        sp = self.space
        for _ in range(int(iterations)):
            if len(p) < 3 or self._timed_out():
                break
            n_pts = len(p)
            d = sp.difference(p[:-1], p[1:])
            seg = sp.distance(p[:-1], p[1:])
            split = seg > 2.0 * self.resolution
            ks = np.flatnonzero(split)
            mids = p[ks] + 0.5 * d[ks]
            own = np.arange(len(ks))
            good = self._states_ok(self.checker, mids, own, len(ks))
            good &= self._motions_ok(
                self.checker,
                np.concatenate((p[ks], mids)),
                np.concatenate((mids, p[ks + 1])),
                np.concatenate((own, own)),
                len(ks),
            )
            split[ks[~good]] = False
            ks = ks[good]
            mids = mids[good]
            # The subdivided path q, and where the original vertices went.
            pos = np.arange(n_pts) + np.concatenate(([0], np.cumsum(split)))
            q = np.empty((n_pts + len(ks), 5))
            q[pos] = p
            q[pos[ks] + 1] = mids
            cand = np.flatnonzero(split[:-1] & split[1:]) + 1  # original interior vertices
            if cand.size == 0:
                break
            at = pos[cand]
            v, left, right = q[at], q[at - 1], q[at + 1]
            new = v + 0.25 * (sp.difference(v, left) + sp.difference(v, right))
            before = sp.distance(left, v) + sp.distance(v, right)
            after = sp.distance(left, new) + sp.distance(new, right)
            moves = (sp.distance(v, new) > 1e-9 * self.resolution) & (after <= before)
            at, new, left, right = at[moves], new[moves], left[moves], right[moves]
            n = len(at)
            if n == 0:
                break
            counts = self._prefer_counts(q) if self.prefer is not None else None

            def clean(idx: IntArray, at: IntArray = at, counts=counts) -> BoolArray:
                vc, sc = counts
                k = at[idx]
                return (vc[k + 1] - vc[k] == 0) & (sc[k + 1] - sc[k - 1] == 0)

            own = np.arange(n)
            ok = self._judge(
                n,
                (
                    np.concatenate((left, new)),
                    np.concatenate((new, right)),
                    np.concatenate((own, own)),
                ),
                None,
                (new, own),
                clean,
            )
            if not ok.any():
                break
            q[at[ok]] = new[ok]
            p = unwrap_thetas(q)
        return self._collapse(p)

    def _collapse(self, p: FloatArray, tol: float | None = None) -> FloatArray:
        """Remove interior vertices within ``tol`` (default ``resolution / 20``) of the chord
        of their neighbours when that chord is a valid motion (never longer: triangle
        inequality). Non-adjacent vertices are removed together, alternating parity."""
        sp = self.space
        tol = self.resolution / 20.0 if tol is None else tol
        stale = 0
        parity = 1
        while len(p) >= 3 and stale < 2:
            k = np.arange(parity, len(p) - 1, 2)
            k = k[k >= 1]
            parity ^= 1
            if k.size == 0:
                stale += 1
                continue
            left, v, right = p[k - 1], p[k], p[k + 1]
            dl, dr = sp.distance(left, v), sp.distance(v, right)
            tot = dl + dr
            f = np.where(tot > 0, dl / np.where(tot > 0, tot, 1.0), 0.0)
            chord = left + f[:, None] * sp.difference(left, right)
            close = sp.distance(v, chord) <= tol
            k = k[close]
            if k.size == 0:
                stale += 1
                continue
            n = len(k)
            counts = self._prefer_counts(p) if self.prefer is not None else None

            def clean(idx: IntArray, k: IntArray = k, counts=counts) -> BoolArray:
                vc, sc = counts
                kk = k[idx]
                return (vc[kk + 1] - vc[kk] == 0) & (sc[kk + 1] - sc[kk - 1] == 0)

            ok = self._judge(n, (p[k - 1], p[k + 1], np.arange(n)), None, None, clean)
            if not ok.any():
                stale += 1
                continue
            mask = np.ones(len(p), dtype=bool)
            mask[k[ok]] = False
            p = unwrap_thetas(p[mask])
            stale = 0
        return p

    # -- all together -------------------------------------------------------------------------
    def simplify(
        self,
        path: ArrayLike,
        time_limit: float | None = None,
        max_rounds: int = 10,
        smooth_iterations: int = 3,
    ) -> SimplifyResult:
        """Rounds of reduce_vertices (random + greedy), shortcut and smooth, until a round
        shortens the path by less than ``REL_TOL`` of its length, ``max_rounds`` rounds ran or
        ``time_limit`` seconds passed. ``ValueError`` if the input path is invalid."""
        t0 = time.perf_counter()
        p_in = self.validate(path)
        length0 = path_length(self.space, p_in)
        self._deadline = None if time_limit is None else t0 + float(time_limit)
        p, rounds = p_in, 0
        try:
            while rounds < max_rounds and len(p) >= 3 and not self._timed_out():
                before = path_length(self.space, p)
                p = self._reduce_random(p, None, None)
                p = self._reduce_greedy(p)
                p = self._shortcut(p, 1024, 256)
                p = self._smooth(p, smooth_iterations)
                rounds += 1
                if before - path_length(self.space, p) < REL_TOL * before:
                    break
            timed_out = self._timed_out()
        finally:
            self._deadline = None
        p = unwrap_thetas(p)
        # Undo the float drift of unwrapping on the last theta (exact when the turn is kept).
        p[-1, 2] = p_in[-1, 2] + math.pi * round((p[-1, 2] - p_in[-1, 2]) / math.pi)
        length1 = path_length(self.space, p)
        ends_ok = (
            np.array_equal(p[0], p_in[0])
            and np.array_equal(p[-1, [0, 1, 3, 4]], p_in[-1, [0, 1, 3, 4]])
            and abs(math.remainder(p[-1, 2] - p_in[-1, 2], math.pi)) < 1e-9
        )
        fell_back = not (
            ends_ok
            and length1 <= length0 * (1 + 1e-12) + 1e-12
            and path_is_valid(self.space, self.checker, p, self.resolution)
        )
        if fell_back:
            p, length1 = p_in, length0
        return SimplifyResult(
            configurations=p,
            length_before=length0,
            length_after=length1,
            centre_length_before=centre_length(p_in),
            centre_length_after=centre_length(p),
            time_s=time.perf_counter() - t0,
            rounds=rounds,
            vertices_before=len(p_in),
            vertices_after=len(p),
            fell_back=fell_back,
            timed_out=timed_out,
        )


def simplify_path(
    space: EllipseStateSpace,
    checker: ValidityChecker,
    configs: ArrayLike,
    resolution: float,
    seed: int | None = 0,
    time_limit: float | None = None,
    prefer: ValidityChecker | None = None,
) -> SimplifyResult:
    """Simplify ``configs``: ``PathSimplifier(...).simplify(configs, time_limit)``."""
    return PathSimplifier(space, checker, resolution, seed, prefer).simplify(configs, time_limit)
