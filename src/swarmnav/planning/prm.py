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
from scipy.spatial import cKDTree

from swarmnav.planning.graph import astar, csr_from_edges
from swarmnav.planning.maps import Map
from swarmnav.planning.motion import CHUNK_STATES, check_motions
from swarmnav.planning.problem import PlanningProblem, PlanResult
from swarmnav.planning.sampling import PassageSampler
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

    ``n_vertices`` valid samples are connected to their ``k`` nearest neighbours (in the
    embedding of ``EllipseStateSpace.embed``) when the straight motion, checked every
    ``resolution`` of the metric, is valid. A share ``passage_fraction`` of the vertices comes
    from a ``PassageSampler`` on ``world`` (default: the checker's ``map`` attribute, if any);
    the rest is uniform. Sampling stops after ``max_samples`` draws (default
    ``500 * n_vertices``), so a map with little free space gives a smaller roadmap, never a hang.
    """

    name = "prm"

    def __init__(
        self,
        space: EllipseStateSpace,
        checker: ValidityChecker,
        n_vertices: int = 1000,
        k: int = 10,
        resolution: float = 0.05,
        seed: int | None = 0,
        max_samples: int | None = None,
        chunk_states: int = CHUNK_STATES,
        passage_fraction: float = 0.1,
        world: Map | None = None,
    ) -> None:
        if n_vertices < 1 or k < 1:
            raise ValueError("n_vertices and k must be positive")
        if not resolution > 0:
            raise ValueError("resolution must be positive")
        self.space = space
        self.checker = checker
        self.n_vertices = int(n_vertices)
        self.k = int(k)
        self.resolution = float(resolution)
        self.seed = seed
        self.max_samples = int(max_samples) if max_samples else 500 * self.n_vertices
        self.chunk_states = int(chunk_states)
        if not 0.0 <= passage_fraction <= 1.0:
            raise ValueError("passage_fraction must be in [0, 1]")
        self.passage_fraction = float(passage_fraction)
        self.world = world if world is not None else getattr(checker, "map", None)
        self._passages: PassageSampler | None = None
        self.rng = np.random.default_rng(seed)
        self.roadmap: Roadmap | None = None

    # -- construction -------------------------------------------------------------------------
    def sample_valid(self, n: int) -> tuple[FloatArray, int]:
        """Up to ``n`` valid configurations (fewer if ``max_samples`` runs out), and draws used.

        A share ``passage_fraction`` comes from the passage sampler (when the map has gaps); if
        it falls short, uniform samples make up the difference.
        """
        n_pass = 0
        if self.passage_fraction > 0 and self.world is not None:
            if self._passages is None:
                self._passages = PassageSampler(self.space, self.world)
            if len(self._passages):
                n_pass = round(self.passage_fraction * n)
        parts, drawn = [], 0
        if n_pass:
            # A modest budget: a map whose gaps nothing fits through must not cost much.
            budget = min(self.max_samples // 2, 50 * n_pass + 1000)
            got, d = self._sample_valid(self._passages.sample, n_pass, budget)
            parts.append(got)
            drawn += d
        have = sum(len(p) for p in parts)
        got, d = self._sample_valid(
            lambda rng, m: self.space.sample(rng, m), n - have, self.max_samples - drawn
        )
        parts.append(got)
        return np.concatenate(parts), drawn + d

    def _sample_valid(self, draw, n: int, budget: int) -> tuple[FloatArray, int]:
        out: list[FloatArray] = [np.zeros((0, 5))]
        have = drawn = 0
        rate = 0.5
        while have < n and drawn < budget:
            want = n - have
            batch = int(min(max(1.2 * want / rate, 256), 1 << 18, budget - drawn))
            cand = draw(self.rng, batch)
            good = cand[self.checker.is_valid(cand)]
            drawn += batch
            # Acceptance rate so far, to size the next batch.
            rate = max((have + len(good)) / drawn, 1e-4)
            out.append(good[:want])
            have += min(len(good), want)
        return np.concatenate(out), drawn

    def build(self) -> Roadmap:
        """Sample vertices and connect them; the roadmap is kept for later queries."""
        t0 = time.perf_counter()
        verts, drawn = self.sample_valid(self.n_vertices)
        n = len(verts)
        edges = np.zeros((0, 2), dtype=np.int64)
        lengths = np.zeros(0)
        checked = 0
        tree = None
        if n > 1:
            tree = cKDTree(self.space.embed(verts))
            kk = min(self.k + 1, n)
            _, nbr = tree.query(self.space.embed(verts), k=kk)
            nbr = nbr.reshape(n, kk)
            rows = np.repeat(np.arange(n), kk)
            cols = nbr.reshape(-1)
            keep = rows != cols
            i = np.minimum(rows[keep], cols[keep])
            j = np.maximum(rows[keep], cols[keep])
            key = np.unique(i * n + j)  # i-j and j-i are the same undirected edge
            i, j = key // n, key % n
            steps = np.ceil(self.space.distance(verts[i], verts[j]) / self.resolution)
            checked = int(np.maximum(steps - 1, 0).sum())
            ok = check_motions(
                self.space, self.checker, verts[i], verts[j], self.resolution, self.chunk_states
            )
            edges = np.stack((i[ok], j[ok]), axis=1).astype(np.int64)
            lengths = self.space.distance(verts[edges[:, 0]], verts[edges[:, 1]])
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
        self.roadmap._tree = tree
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
        if not valid[0]:
            return done(False, empty, math.inf, "start configuration is invalid")
        if not valid[1]:
            return done(False, empty, math.inf, "goal configuration is invalid")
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
        """Build a roadmap if none exists yet, then query it; time includes the build."""
        built = 0.0
        if self.roadmap is None:
            built = self.build().build_time_s
        res = self.query(problem)
        res.planning_time_s += built
        res.extra["build_time_s"] = built
        return res
