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
    ax.set_xlabel("number of robots")
    ax.set_ylabel("iterations to completion")
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_save(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    return path
