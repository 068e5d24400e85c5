"""Probabilistic Roadmap (Kavraki et al., 1996) for the ellipse, with A* queries (paper §3.3;
docs/method.md, section 8).

Everything is batched: valid vertices are sampled in vectorised batches, candidate edges come
from a k-d tree, and the intermediate states of ALL candidate edges go through the validity
checker in a few big calls. Every random choice comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from swarmnav.planning.graph import astar, csr_from_edges
from swarmnav.planning.maps import Map
from swarmnav.planning.motion import CHUNK_STATES, OutOfTime, check_motions
from swarmnav.planning.problem import PlanningProblem, PlanResult
from swarmnav.planning.sampling import FreeSpaceSampler, PassageSampler
from swarmnav.planning.space import EllipseStateSpace, unwrap_thetas
from swarmnav.planning.validity import ValidityChecker

FloatArray = NDArray[np.float64]


@dataclass
class Roadmap:
    """A PRM graph: valid ``vertices (N, 5)``, undirected ``edges (E, 2)`` with ``i < j``, and their
    metric ``lengths (E,)``. Reusable for many queries; ``save`` / ``load`` to ``.npz``."""

    vertices: FloatArray
    edges: NDArray[np.int64]
    lengths: FloatArray
    resolution: float
    k: int
    seed: int | None = None
    build_time_s: float = 0.0
    samples_drawn: int = 0
    motion_states_checked: int = 0
    space: dict[str, Any] | None = None
    _tree: cKDTree | None = field(default=None, init=False, repr=False, compare=False)
    _csr: tuple | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def csr(self) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
        """Symmetric CSR adjacency ``(indptr, indices, weights)`` (cached)."""
        if self._csr is None:
            self._csr = csr_from_edges(self.n_vertices, self.edges, self.lengths)
        return self._csr

    def tree(self, space: EllipseStateSpace) -> cKDTree:
        """k-d tree on the vertices' embedding (cached)."""
        if self._tree is None:
            self._tree = cKDTree(space.embed(self.vertices))
        return self._tree

    def save(self, path: str | Path) -> None:
        """Write to an ``.npz`` file."""
        meta = {
            "resolution": self.resolution,
            "k": self.k,
            "seed": -1 if self.seed is None else self.seed,
            "build_time_s": self.build_time_s,
            "samples_drawn": self.samples_drawn,
            "motion_states_checked": self.motion_states_checked,
        }
        space = self.space or {}
        np.savez_compressed(
            path,
            vertices=self.vertices,
            edges=self.edges,
            lengths=self.lengths,
            **{f"meta_{k}": np.asarray(v) for k, v in meta.items()},
            **{f"space_{k}": np.asarray(v, dtype=float) for k, v in space.items()},
        )

    @classmethod
    def load(cls, path: str | Path) -> Roadmap:
        """Read a roadmap written by ``save``."""
        with np.load(path) as z:
            seed = int(z["meta_seed"])
            space = {k[6:]: z[k].tolist() for k in z.files if k.startswith("space_")}
            return cls(
                vertices=z["vertices"].astype(float),
                edges=z["edges"].astype(np.int64),
                lengths=z["lengths"].astype(float),
                resolution=float(z["meta_resolution"]),
                k=int(z["meta_k"]),
                seed=None if seed < 0 else seed,
                build_time_s=float(z["meta_build_time_s"]),
                samples_drawn=int(z["meta_samples_drawn"]),
                motion_states_checked=int(z.get("meta_motion_states_checked", 0)),
                space=space or None,
            )


class PRMPlanner:
    """PRM over an ``EllipseStateSpace`` with a batched ``ValidityChecker``.

    Valid samples are connected to their ``k`` nearest neighbours (in the embedding of
    ``EllipseStateSpace.embed``) when the straight motion is certified valid
    (``planning.motion``, stretches of at most ``resolution`` of the metric). A share
    ``passage_fraction`` of the vertices comes from a
    ``PassageSampler`` on ``world`` (default: the checker's ``map`` attribute, if any); the rest
    is uniform over the centres that can be valid (``FreeSpaceSampler``: never inside unknown or
    occupied space).

    ``plan`` is anytime: it grows the roadmap in batches (``first_batch`` vertices, then twice
    as many each time, at most ``max_batch``) until the start and goal are connected, the
    roadmap holds ``n_vertices`` vertices (an upper bound) or ``time_limit`` seconds have
    passed; after the first connection ``improve_batches`` more batches may give a shorter
    path; then the shortest is shortcut and smoothed (``simplify``). ``build`` makes a roadmap of
    exactly ``n_vertices`` samples for many later ``query`` calls. Sampling stops after
    ``max_samples`` draws per batch (default ``500`` per vertex asked), so a map with little
    free space gives a smaller roadmap, never a hang.
    """

    name = "prm"

    def __init__(
        self,
        space: EllipseStateSpace,
        checker: ValidityChecker,
        n_vertices: int = 100_000,
        k: int = 10,
        resolution: float = 0.05,
        seed: int | None = 0,
        max_samples: int | None = None,
        chunk_states: int = CHUNK_STATES,
        passage_fraction: float = 0.3,
        world: Map | None = None,
        time_limit: float | None = 10.0,
        first_batch: int = 500,
        max_batch: int = 16_000,
        simplify: bool = True,
        prefer_clearance: float | None = None,
        improve_batches: int = 1,
    ) -> None:
        if n_vertices < 1 or k < 1:
            raise ValueError("n_vertices and k must be positive")
        if not resolution > 0:
            raise ValueError("resolution must be positive")
        if time_limit is not None and not time_limit > 0:
            raise ValueError("time_limit must be positive")
        if first_batch < 1 or max_batch < first_batch:
            raise ValueError("need 1 <= first_batch <= max_batch")
        self.space = space
        self.checker = checker
        self.n_vertices = int(n_vertices)
        self.k = int(k)
        self.resolution = float(resolution)
        self.seed = seed
        self.max_samples = int(max_samples) if max_samples else None
        self.chunk_states = int(chunk_states)
        if not 0.0 <= passage_fraction <= 1.0:
            raise ValueError("passage_fraction must be in [0, 1]")
        self.passage_fraction = float(passage_fraction)
        self.world = world if world is not None else getattr(checker, "map", None)
        self.time_limit = None if time_limit is None else float(time_limit)
        self.first_batch = int(first_batch)
        self.max_batch = int(max_batch)
        self.simplify = bool(simplify)
        self.prefer_clearance = prefer_clearance
        self.improve_batches = int(improve_batches)
        self._passages: PassageSampler | None = None
        self._free: FreeSpaceSampler | None = None
        self.rng = np.random.default_rng(seed)
        self.roadmap: Roadmap | None = None

    # -- construction -------------------------------------------------------------------------
    def _uniform(self, rng: np.random.Generator, n: int) -> FloatArray:
        if self.world is None:
            return self.space.sample(rng, n)
        if self._free is None:
            self._free = FreeSpaceSampler(
                self.space, self.world, float(getattr(self.checker, "margin", 0.0))
            )
        if not len(self._free):
            return np.zeros((0, 5))
        return self._free.sample(rng, n)

    def sample_valid(
        self, n: int, deadline: float | None = None, max_samples: int | None = None
    ) -> tuple[FloatArray, int]:
        """Up to ``n`` valid configurations (fewer if ``max_samples`` runs out), and draws used.

        A share ``passage_fraction`` comes from the passage sampler (when the map has gaps); if
        it falls short, uniform samples make up the difference.
        """
        budget = max_samples or self.max_samples or 500 * n
        n_pass = 0
        if self.passage_fraction > 0 and self.world is not None:
            if self._passages is None:
                margin = float(getattr(self.checker, "margin", 0.0))
                self._passages = PassageSampler(self.space, self.world, margin=margin)
            if len(self._passages):
                n_pass = round(self.passage_fraction * n)
        parts, drawn = [], 0
        if n_pass:
            # A modest budget: a map whose gaps nothing fits through must not cost much.
            small = min(budget // 2, 50 * n_pass + 1000)
            got, d = self._sample_valid(self._passages.sample, n_pass, small, deadline)
            parts.append(got)
            drawn += d
        have = sum(len(p) for p in parts)
        got, d = self._sample_valid(self._uniform, n - have, budget - drawn, deadline)
        parts.append(got)
        return np.concatenate(parts), drawn + d

    def _sample_valid(
        self, draw, n: int, budget: int, deadline: float | None = None
    ) -> tuple[FloatArray, int]:
        out: list[FloatArray] = [np.zeros((0, 5))]
        have = drawn = 0
        rate = 0.5
        while have < n and drawn < budget:
            if deadline is not None and time.perf_counter() > deadline:
                raise OutOfTime
            want = n - have
            batch = int(min(max(1.2 * want / rate, 256), 1 << 18, budget - drawn))
            cand = draw(self.rng, batch)
            if not len(cand):
                break
            good = cand[self.checker.is_valid(cand)]
            drawn += batch
            # Acceptance rate so far, to size the next batch.
            rate = max((have + len(good)) / drawn, 1e-4)
            out.append(good[:want])
            have += min(len(good), want)
        return np.concatenate(out), drawn

    def _connect_new(
        self, verts: FloatArray, new: NDArray[np.int64], deadline: float | None = None
    ) -> tuple[NDArray[np.int64], FloatArray, int]:
        """Valid edges from the vertices ``new`` to their k nearest among all ``verts``.

        Returns ``(edges (E, 2) with i < j, lengths, motion states checked)``; the k-d tree on
        all vertices is kept in ``self._tree``.
        """
        n = len(verts)
        self._tree = cKDTree(self.space.embed(verts)) if n else None
        if n < 2 or not len(new):
            return np.zeros((0, 2), dtype=np.int64), np.zeros(0), 0
        kk = min(self.k + 1, n)
        _, nbr = self._tree.query(self.space.embed(verts[new]), k=kk)
        nbr = np.asarray(nbr).reshape(len(new), kk)
        rows = np.repeat(new, kk)
        cols = nbr.reshape(-1)
        keep = rows != cols
        i = np.minimum(rows[keep], cols[keep])
        j = np.maximum(rows[keep], cols[keep])
        key = np.unique(i * n + j)  # i-j and j-i are the same undirected edge
        i, j = key // n, key % n
        steps = np.ceil(self.space.distance(verts[i], verts[j]) / self.resolution)
        checked = int(np.maximum(steps - 1, 0).sum())
        ok = check_motions(
            self.space, self.checker, verts[i], verts[j], self.resolution, self.chunk_states,
            deadline,
        )  # fmt: skip
        edges = np.stack((i[ok], j[ok]), axis=1).astype(np.int64)
        lengths = self.space.distance(verts[edges[:, 0]], verts[edges[:, 1]])
        return edges, lengths, checked

    def build(self) -> Roadmap:
        """Sample ``n_vertices`` vertices and connect them; kept for later queries."""
        t0 = time.perf_counter()
        verts, drawn = self.sample_valid(self.n_vertices)
        edges, lengths, checked = self._connect_new(verts, np.arange(len(verts)))
        self.roadmap = Roadmap(
            vertices=verts,
            edges=edges,
            lengths=lengths,
            resolution=self.resolution,
            k=self.k,
            seed=self.seed,
            build_time_s=time.perf_counter() - t0,
            samples_drawn=drawn,
            motion_states_checked=checked,
            space=self.space.to_dict(),
        )
        self.roadmap._tree = self._tree
        return self.roadmap

    # -- queries ------------------------------------------------------------------------------
    def _connect(self, roadmap: Roadmap, config: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Roadmap vertices reachable from ``config`` by a valid straight motion, and lengths.

        Tries the k nearest, then 4k, then 16k, until at least one connects; all valid ones
        among the tried candidates are kept (the nearest might lie in a dead-end component).
        """
        n = roadmap.n_vertices
        if n == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        tree = roadmap.tree(self.space)
        tried = 0
        for kk in (self.k, 4 * self.k, 16 * self.k):
            kk = min(kk, n)
            if kk <= tried:
                break
            _, idx = tree.query(self.space.embed(config[None, :]), k=kk)
            idx = np.asarray(idx).reshape(-1)[tried:]
            tried = kk
            targets = roadmap.vertices[idx]
            ok = check_motions(
                self.space,
                self.checker,
                np.broadcast_to(config, targets.shape),
                targets,
                self.resolution,
                self.chunk_states,
            )
            if ok.any():
                good = idx[ok]
                return good.astype(np.int64), self.space.distance(config, roadmap.vertices[good])
        return np.zeros(0, dtype=np.int64), np.zeros(0)

    def query(self, problem: PlanningProblem, roadmap: Roadmap | None = None) -> PlanResult:
        """Connect start and goal to the roadmap and search it with A*."""
        t0 = time.perf_counter()
        rm = roadmap if roadmap is not None else self.roadmap
        if rm is None:
            raise ValueError("no roadmap: call build() first or pass one")
        start, goal = problem.start, problem.goal

        def done(found: bool, configs: FloatArray, length: float, msg: str = "") -> PlanResult:
            return PlanResult(
                found=found,
                configurations=configs,
                length=length,
                planning_time_s=time.perf_counter() - t0,
                roadmap_vertices=rm.n_vertices,
                roadmap_edges=rm.n_edges,
                planner=self.name,
                message=msg,
            )

        empty = np.zeros((0, 5))
        valid = self.checker.is_valid(np.stack((start, goal)))
        for ok, which, config in ((valid[0], "start", start), (valid[1], "goal", goal)):
            if not ok:
                return done(False, empty, math.inf, invalid_message(self.checker, which, config))
        # The straight motion is the geodesic of this flat metric: if valid, it is optimal.
        if check_motions(self.space, self.checker, start[None], goal[None], self.resolution)[0]:
            path = unwrap_thetas(np.stack((start, goal)))
            return done(True, path, float(self.space.distance(start, goal)))
        s_idx, s_len = self._connect(rm, start)
        if s_idx.size == 0:
            return done(False, empty, math.inf, "start cannot be connected to the roadmap")
        g_idx, g_len = self._connect(rm, goal)
        if g_idx.size == 0:
            return done(False, empty, math.inf, "goal cannot be connected to the roadmap")
        n = rm.n_vertices
        s_node, g_node = n, n + 1
        edges = np.concatenate(
            (
                rm.edges,
                np.stack((s_idx, np.full_like(s_idx, s_node)), axis=1),
                np.stack((g_idx, np.full_like(g_idx, g_node)), axis=1),
            )
        )
        lengths = np.concatenate((rm.lengths, s_len, g_len))
        indptr, indices, weights = csr_from_edges(n + 2, edges, lengths)
        nodes = np.concatenate((rm.vertices, start[None], goal[None]))
        h = self.space.distance(nodes, goal)
        path_idx, cost = astar(indptr, indices, weights, h, s_node, g_node)
        if not path_idx:
            return done(False, empty, math.inf, "start and goal are in different components")
        return done(True, unwrap_thetas(nodes[path_idx]), float(cost))

    def plan(self, problem: PlanningProblem) -> PlanResult:
        """A path from start to goal: grow the roadmap until they connect, then simplify it.

        A roadmap already held (from ``build`` or loaded) is queried first and grown further if
        that fails; the start and goal join the roadmap as vertices. Batches are sized
        independently of the clock, and ``time_limit`` bounds only the search for a first path
        (the batches more and the simplification after it are bounded by size, and may end a
        little past the limit), so a path found is the same on every run for a seed, however
        busy the machine. ``first_solution_s`` is the time to the first path (before
        simplification); ``message`` says why when none is found.
        """
        t0 = time.perf_counter()
        deadline = None if self.time_limit is None else t0 + self.time_limit
        start, goal = problem.start, problem.goal
        extra: dict[str, Any] = {}

        def done(
            found: bool, configs: FloatArray, msg: str = "", n_v=0, n_e=0, first=None
        ) -> PlanResult:
            if found and first is None:
                first = time.perf_counter() - t0
            length = math.inf
            if found:
                configs, length = self._simplified(configs, extra)
            return PlanResult(
                found=found, configurations=configs, length=length,
                planning_time_s=time.perf_counter() - t0, roadmap_vertices=n_v,
                roadmap_edges=n_e, planner=self.name, message=msg, first_solution_s=first,
                extra=extra,
            )  # fmt: skip

        empty = np.zeros((0, 5))
        valid = self.checker.is_valid(np.stack((start, goal)))
        for ok, which, config in ((valid[0], "start", start), (valid[1], "goal", goal)):
            if not ok:
                return done(False, empty, invalid_message(self.checker, which, config))
        # The straight motion is the geodesic of this flat metric: if valid, it is optimal.
        if check_motions(self.space, self.checker, start[None], goal[None], self.resolution)[0]:
            return done(True, unwrap_thetas(np.stack((start, goal))))
        rm = self.roadmap
        if rm is not None and rm.n_vertices:
            res = self.query(problem, rm)
            if res.found:
                return done(True, res.configurations, "", rm.n_vertices, rm.n_edges)
        # Start and goal are vertices 0 and 1 of the growing roadmap.
        verts = np.stack((start, goal))
        edge_parts: list[NDArray[np.int64]] = [np.zeros((0, 2), dtype=np.int64)]
        length_parts: list[FloatArray] = [np.zeros(0)]
        if rm is not None and rm.n_vertices:
            verts = np.concatenate((verts, rm.vertices))
            edge_parts.append(rm.edges + 2)
            length_parts.append(rm.lengths)
        new = np.array([0, 1], dtype=np.int64)
        batch, drawn, checked, batches = self.first_batch, 0, 0, 0
        reason = ""
        best: FloatArray | None = None
        best_length, first, improve = math.inf, None, self.improve_batches
        while True:
            # The clock bounds the search for a first path only: what follows it (the batches
            # more, the simplification) is bounded by size, so the path is the same on a busy
            # machine as on an idle one.
            try:
                e, lengths, c = self._connect_new(verts, new, deadline if best is None else None)
            except OutOfTime:
                reason = "" if best is not None else "time"
                break
            edge_parts.append(e)
            length_parts.append(lengths)
            checked += c
            edges = np.concatenate(edge_parts)
            n = len(verts)
            graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
            _, labels = connected_components(graph, directed=False)
            room = self.n_vertices - (n - 2)
            if labels[0] == labels[1]:
                weights = np.concatenate(length_parts)
                indptr, indices, w = csr_from_edges(n, edges, weights)
                path_idx, cost = astar(indptr, indices, w, self.space.distance(verts, goal), 0, 1)
                if cost < best_length:
                    best, best_length = unwrap_thetas(verts[path_idx]), cost
                if first is None:
                    first = time.perf_counter() - t0
                # A sparse roadmap's first path may go the long way round (another homotopy
                # class): a few more batches let a shorter one appear before simplifying.
                if improve <= 0 or room <= 0:
                    break
                improve -= 1
            if room <= 0:
                reason = "vertices"
                break
            try:
                got, d = self.sample_valid(min(batch, room), deadline if best is None else None)
            except OutOfTime:
                reason = "" if best is not None else "time"
                break
            drawn += d
            if not len(got):
                reason = "" if best is not None else "samples"
                break
            # The start and goal look for neighbours again among the denser roadmap.
            new = np.concatenate((np.arange(n, n + len(got)), [0, 1]))
            verts = np.concatenate((verts, got))
            batch = min(2 * batch, self.max_batch)
            batches += 1
        edges = np.concatenate(edge_parts)
        weights = np.concatenate(length_parts)
        self.roadmap = Roadmap(
            vertices=verts, edges=edges, lengths=weights, resolution=self.resolution, k=self.k,
            seed=self.seed, build_time_s=time.perf_counter() - t0, samples_drawn=drawn,
            motion_states_checked=checked, space=self.space.to_dict(),
        )  # fmt: skip
        extra.update(batches=batches, samples_drawn=drawn, motion_states_checked=checked)
        n, n_e = len(verts), len(edges)
        extra["improve_batches"] = self.improve_batches - improve if best is not None else 0
        if not reason:
            return done(True, best, "", n, n_e, first)
        return done(False, empty, self._why(reason, verts, edges, drawn), n, n_e)

    def _why(self, reason: str, verts: FloatArray, edges: NDArray[np.int64], drawn: int) -> str:
        """A user's explanation of a failure: what stopped the search, and where it stands."""
        n = len(verts) - 2
        if reason == "time":
            head = f"no path within the time limit of {self.time_limit:g} s"
        elif reason == "vertices":
            head = f"no path with the largest roadmap allowed ({self.n_vertices} vertices)"
        else:
            return (
                f"no valid configuration found in {drawn} draws: the group does not fit in the "
                "free space with this margin and these shape bounds"
            )
        degree = np.bincount(edges.reshape(-1), minlength=len(verts))
        if degree[0] == 0:
            tail = "the start connects to no roadmap vertex (it may be boxed in)"
        elif degree[1] == 0:
            tail = "the goal connects to no roadmap vertex (it may be boxed in)"
        else:
            tail = "start and goal are in different components (a passage may be too narrow)"
        return f"{head}: {n} vertices sampled; {tail}"

    def _simplified(self, configs: FloatArray, extra: dict[str, Any]) -> tuple[FloatArray, float]:
        """The path shortcut and smoothed (when ``simplify``), its length; stats in ``extra``."""
        raw = float(self.space.distance(configs[:-1], configs[1:]).sum())
        centre = float(np.hypot(*np.diff(configs[:, :2], axis=0).T).sum())
        extra.update(length_before=raw, centre_length_before=centre)
        if self.simplify and len(configs) > 2:
            from swarmnav.planning.simplify import simplify_path

            # Not cut by the clock (see ``plan``): bounded by its rounds and the path's size.
            out = simplify_path(
                self.space, self.checker, configs, self.resolution, seed=self.seed or 0,
                prefer=self._prefer(),
            )  # fmt: skip
            configs = out.configurations
            extra["simplify_time_s"] = out.time_s
        length = float(self.space.distance(configs[:-1], configs[1:]).sum())
        centre = float(np.hypot(*np.diff(configs[:, :2], axis=0).T).sum())
        extra.update(length_after=length, centre_length_after=centre)
        return configs, length

    def _prefer(self) -> ValidityChecker | None:
        return preferred_checker(self.space, self.checker, self.world, self.prefer_clearance)


def invalid_message(checker: ValidityChecker, which: str, config: FloatArray) -> str:
    """``"start configuration is invalid: why"`` (the why when the checker can tell)."""
    why = getattr(checker, "why_invalid", None)
    reason = why(*(float(v) for v in config)) if why is not None else ""
    return f"{which} configuration is invalid" + (f": {reason}" if reason else "")


def preferred_checker(
    space: EllipseStateSpace,
    checker: ValidityChecker,
    world: Map | None,
    prefer_clearance: float | None = None,
) -> ValidityChecker | None:
    """The stricter checker a simplified path keeps to where space allows.

    The same map with the margin grown by ``prefer_clearance`` (default: the checker's margin
    again, i.e. twice the clearance). None without a map, a margin, or any extra clearance.
    """
    margin = getattr(checker, "margin", None)
    if world is None or margin is None:
        return None
    extra = margin if prefer_clearance is None else prefer_clearance
    if extra <= 0:
        return None
    from swarmnav.planning.validity import make_checker

    return make_checker(space, world, margin + extra)
