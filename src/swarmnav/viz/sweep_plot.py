"""Fig. 8 of the paper: iterations to completion vs number of robots, per method."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

# A bare Figure on the Agg canvas: no pyplot, so no global backend or figure state to manage.
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from swarmnav.io import atomic_save

# The paper draws coordinated dashed and uncoordinated solid.
_STYLE = {
    "coordinated": {"linestyle": "--", "marker": "o", "color": "tab:blue"},
    "uncoordinated": {"linestyle": "-", "marker": "s", "color": "tab:red"},
    "abstraction-only": {"linestyle": ":", "marker": "^", "color": "tab:green"},
}


def plot_sweep(
    summary: Sequence[dict[str, Any]],
    path: str | Path,
    title: str = "",
    fit: dict[str, float] | None = None,
) -> Path:
    """Mean ± standard deviation (error bars) of the iterations vs robots, one curve per
    method, and the least-squares line of the coordinated curve with its equation and R².

    ``summary`` is :func:`swarmnav.experiments.summary.summarise`'s output, ``fit`` its
    ``linear_fit`` (drawn if given); sizes where a method has no completed run are left out of
    its curve. Written atomically as PNG.
    """
    path = Path(path)
    fig = Figure(figsize=(6.4, 4.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    methods = list(dict.fromkeys(s["method"] for s in summary))
    for m in methods:
        pts = [s for s in summary if s["method"] == m and s["mean"] is not None]
        if not pts:
            continue
        x = np.array([s["robots"] for s in pts], dtype=float)
        y = np.array([s["mean"] for s in pts], dtype=float)
        e = np.array([s["std"] or 0.0 for s in pts], dtype=float)
        missed = sum(s["n_not_completed"] for s in summary if s["method"] == m)
        label = m if not missed else f"{m} ({missed} run(s) not completed, left out)"
        ax.errorbar(x, y, yerr=e, capsize=3, label=label, **_STYLE.get(m, {"marker": "o"}))
    if fit is not None:
        xs = np.array(sorted({s["robots"] for s in summary}), dtype=float)
        ax.plot(
            xs,
            fit["slope"] * xs + fit["intercept"],
            color="black",
            linestyle=":",
            linewidth=1.2,
            label=f"fit (coordinated): y = {fit['slope']:.2f} x + {fit['intercept']:.1f}, "
            f"R² = {fit['r2']:.3f}",
        )
    sizes = sorted({s["robots"] for s in summary})
    if len(sizes) <= 12:  # the paper's 10, 20, ..., 110: a tick at every size
        ax.set_xticks(sizes)
    else:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    return _finish(fig, ax, path, "number of robots", "iterations to completion", title)


def _finish(fig: Figure, ax: Any, path: Path, x_label: str, y_label: str, title: str) -> Path:
    # Labels, grid and legend; the figure written atomically as PNG.
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_save(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    return path


def plot_study(
    points: Sequence[dict[str, Any]], path: str | Path, x_label: str, y_label: str,
    title: str = "",
) -> Path:  # fmt: skip
    """A metric against a swept field (``experiments.summary.study_points``): one curve per
    method (and other swept values), the mean with its spread (mean ± sample standard
    deviation, shaded). Non-numeric values of the field are drawn at equal spacing, labelled.
    Written atomically as PNG."""
    path = Path(path)
    fig = Figure(figsize=(6.4, 4.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    xs = list(dict.fromkeys(p["x"] for p in points))
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in xs)
    where = {v: (float(v) if numeric else float(k)) for k, v in enumerate(xs)}
    for curve in dict.fromkeys(p["curve"] for p in points):
        pts = [p for p in points if p["curve"] == curve and p["mean"] is not None]
        if not pts:
            continue
        x = np.array([where[p["x"]] for p in pts])
        y = np.array([p["mean"] for p in pts])
        e = np.array([p["std"] or 0.0 for p in pts])
        style = dict(_STYLE.get(pts[0]["method"], {"marker": "o"}))
        if curve != pts[0]["method"]:
            style.pop("color", None)  # several curves of one method: colours of their own
        (line,) = ax.plot(x, y, label=curve, **style)
        ax.fill_between(x, y - e, y + e, color=line.get_color(), alpha=0.18, linewidth=0)
    if not numeric:
        ax.set_xticks([where[v] for v in xs], [str(v) for v in xs])
    return _finish(fig, ax, path, x_label, y_label, title)
