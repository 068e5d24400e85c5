"""Writing a run's results: the world runs it (``swarmnav.world``), this module writes it.

Outputs of ``write_results`` in the output folder: ``metrics.json``, ``trajectory.npz``,
``scenario.yaml`` (fully resolved: running it again gives the same run), ``snapshots.png``,
``animation.gif`` and ``view.html``, the interactive replay (each written atomically).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmnav.io import atomic_save, atomic_write_json, atomic_write_text
from swarmnav.world import RunResult, run_scenario

__all__ = ["RunResult", "run_scenario", "write_results"]


#: Every file of a run's result set, ``metrics.json`` last.
RESULT_FILES = ("trajectory.npz", "scenario.yaml", "snapshots.png", "animation.gif",
                "view.html", "metrics.json")  # fmt: skip


def write_results(
    result: RunResult, out: Path, render: bool = True, view: bool = False
) -> list[Path]:
    """Write a run's files into ``out``; returns the paths written.

    ``render``: the GIF (``animation.gif``); ``view``: the interactive replay (``view.html``,
    ``swarmnav.viz.viewer``). Each file is written atomically, and ``metrics.json`` last, after
    the previous one is removed: a folder with a ``metrics.json`` holds one run's complete set.
    A file of the set that this run does not write (``animation.gif`` without ``render``,
    ``view.html`` without ``view``) is removed, so no file of an earlier run stays beside the
    new ones.
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").unlink(missing_ok=True)
    if not render:
        (out / "animation.gif").unlink(missing_ok=True)
    if not view:
        (out / "view.html").unlink(missing_ok=True)
    from swarmnav.viz.figures import save_animation, save_snapshots

    rec = dict(result.recording)
    for k, v in result.series.items():
        rec[f"series_{k}"] = np.asarray(v)
    written = [out / "trajectory.npz", out / "scenario.yaml"]
    atomic_save(written[0], lambda p: np.savez_compressed(p, **rec))
    atomic_write_text(written[1], result.scenario.to_yaml())
    title = result.scenario.name
    obs = result.obstacles
    written.append(
        save_snapshots(result.recording, result.scenario, out / "snapshots.png", title, obs)
    )
    if render:
        written.append(
            save_animation(result.recording, result.scenario, out / "animation.gif", obstacles=obs)
        )
    if view:
        from swarmnav.viz.viewer import Run, write_viewer

        replay = Run(rec, result.metrics, result.scenario, str(out))
        written.append(write_viewer(replay, out / "view.html"))
    atomic_write_json(out / "metrics.json", result.metrics)
    return [out / "metrics.json", *written]
