"""A picture of a plan: obstacles, the roadmap, the path and the ellipse along it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse as EllipsePatch
from matplotlib.patches import Polygon as PolygonPatch

from swarmnav.planning.maps import Map, OccupancyGrid, PolygonMap
from swarmnav.planning.prm import Roadmap
from swarmnav.planning.problem import PlanResult

#: Above this many roadmap edges, a random subset (fixed seed) of this size is drawn.
MAX_EDGES_DRAWN = 20_000


def plot_plan(
    world: Map,
    roadmap: Roadmap | None,
    result: PlanResult | None,
    path_png: str | Path,
    n_ellipses: int = 12,
    title: str | None = None,
) -> Path:
    """Draw and save to ``path_png`` (matplotlib's Agg canvas, no global pyplot state)."""
    fig = Figure(figsize=(10, 10 * _aspect(world)), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    xmin, ymin, xmax, ymax = world.bounds
    if isinstance(world, OccupancyGrid):
        ax.imshow(
            world.occupied,
            origin="lower",
            extent=(xmin, xmax, ymin, ymax),
            cmap="Greys",
            vmin=0,
            vmax=1.25,
            interpolation="nearest",
        )
    elif isinstance(world, PolygonMap):
        for verts in world.obstacles:
            ax.add_patch(PolygonPatch(verts, closed=True, fc="0.35", ec="0.1", lw=0.8))
    if roadmap is not None and roadmap.n_edges:
        edges = roadmap.edges
        if len(edges) > MAX_EDGES_DRAWN:
            pick = np.random.default_rng(0).choice(len(edges), MAX_EDGES_DRAWN, replace=False)
            edges = edges[pick]
        segs = roadmap.vertices[edges][:, :, :2]
        ax.add_collection(LineCollection(segs, colors="tab:blue", linewidths=0.3, alpha=0.25))
        ax.plot(roadmap.vertices[:, 0], roadmap.vertices[:, 1], ".", ms=1, color="tab:blue")
    if result is not None and result.found and len(result.configurations):
        c = np.asarray(result.configurations)
        ax.plot(c[:, 0], c[:, 1], "-", color="tab:red", lw=1.8, label="path")
        # Ellipses evenly spaced along the path's centre line, start and goal included.
        seg = np.hypot(np.diff(c[:, 0]), np.diff(c[:, 1]))
        arc = np.concatenate(([0.0], np.cumsum(seg)))
        marks = np.linspace(0.0, arc[-1], max(2, n_ellipses)) if arc[-1] > 0 else [0.0]
        for m in marks:
            i = min(int(np.searchsorted(arc, m, side="right")) - 1, len(c) - 2)
            i = max(i, 0)
            f = 0.0 if len(c) < 2 or seg[i] == 0 else (m - arc[i]) / seg[i]
            q = c[i] if len(c) < 2 else c[i] + f * (c[i + 1] - c[i])
            ax.add_patch(
                EllipsePatch(
                    (q[0], q[1]),
                    2 * q[3],
                    2 * q[4],
                    angle=math.degrees(q[2]),
                    fc="none",
                    ec="tab:orange",
                    lw=1.0,
                )
            )
        for q, col in ((c[0], "tab:green"), (c[-1], "tab:purple")):
            ax.add_patch(
                EllipsePatch(
                    (q[0], q[1]), 2 * q[3], 2 * q[4], angle=math.degrees(q[2]),
                    fc="none", ec=col, lw=2.0,
                )
            )  # fmt: skip
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    if title is None and result is not None:
        status = f"length {result.length:.2f}" if result.found else "no path"
        title = (
            f"{result.planner}: {status}, {result.planning_time_s:.2f} s, "
            f"{result.roadmap_vertices} vertices / {result.roadmap_edges} edges"
        )
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    out = Path(path_png)
    fig.savefig(out)
    return out


def _aspect(world: Map) -> float:
    xmin, ymin, xmax, ymax = world.bounds
    return float(np.clip((ymax - ymin) / (xmax - xmin), 0.3, 1.5))
