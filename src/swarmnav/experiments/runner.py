"""Writing a run's results: the world runs it (``swarmnav.world``), this module writes it.

Outputs of ``write_results`` in the output folder: ``metrics.json``, ``trajectory.npz``,
``scenario.yaml`` (fully resolved: running it again gives the same run), ``snapshots.png`` and
``animation.gif`` (each written atomically).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmnav.io import atomic_save, atomic_write_json, atomic_write_text
from swarmnav.world import RunResult, run_scenario

__all__ = ["RunResult", "run_scenario", "write_results"]


def write_results(result: RunResult, out: Path, render: bool = True) -> list[Path]:
    """Write a run's files into ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "metrics.json", out / "trajectory.npz", out / "scenario.yaml"]
    atomic_write_json(written[0], result.metrics)
    rec = dict(result.recording)
    for k, v in result.series.items():
        rec[f"series_{k}"] = np.asarray(v)
    atomic_save(written[1], lambda p: np.savez_compressed(p, **rec))
    atomic_write_text(written[2], result.scenario.to_yaml())
    from swarmnav.viz.figures import save_animation, save_snapshots

    title = result.scenario.name
    obs = result.obstacles
    written.append(
        save_snapshots(result.recording, result.scenario, out / "snapshots.png", title, obs)
    )
    if render:
        written.append(
            save_animation(result.recording, result.scenario, out / "animation.gif", obstacles=obs)
        )
    return written
