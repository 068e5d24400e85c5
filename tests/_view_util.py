"""Run folders for the viewer's tests, made without a simulation: small, known trajectories."""

import json
import math
import textwrap
from pathlib import Path

import numpy as np

from swarmnav.scenario import parse_scenario
from swarmnav.viz.viewer import Run

#: Two groups of two robots, a square obstacle and a group on waypoints: every layer has
#: something to draw, far from the others.
SCENARIO = textwrap.dedent(
    """\
    name: view-test
    world: {xmin: -10, xmax: 10, ymin: -8, ymax: 8}
    map:
      obstacles:
        - [[6, 5], [8, 5], [8, 7], [6, 7]]
    groups:
      - name: east
        robots: {count: 2, radius: 0.2}
        ellipse: [-6, -4, 0, 1.2, 0.8]
        waypoints: [[-6, -4, 0, 1.2, 0.8], [0, -6, 0, 1.2, 0.8], [6, -4, 0, 1.2, 0.8]]
      - name: west
        robots: {count: 2, radius: 0.2, MODEL}
        ellipse: [6, 2, 0, 1.0, 1.0]
        target: [-6, 4, 0, 1.0, 1.0]
    simulation: {dt: 0.1, max_steps: 40, record_stride: 10}
    """
)

#: Recorded frames: robots move 1.5 m a frame, so a frame's robots never cover another's.
FRAMES = 5


def make_run(differential: bool = False) -> Run:
    """A run of ``FRAMES`` frames of the scenario above, the robots on straight lines."""
    model = "model: differential_drive" if differential else "model: double_integrator"
    sc = parse_scenario(__import__("yaml").safe_load(SCENARIO.replace("MODEL", model)), "test")
    steps = np.arange(FRAMES) * 10
    k = np.arange(FRAMES, dtype=float)[:, None]
    # east's robots go right along y = -4 and -3.3; west's go left along y = 2 and 1.3.
    east = np.stack(
        [np.column_stack((-6.4 + 1.5 * k[:, 0], np.full(FRAMES, y))) for y in (-4.0, -3.3)], 1
    )
    west = np.stack(
        [np.column_stack((6.4 - 1.5 * k[:, 0], np.full(FRAMES, y))) for y in (2.0, 1.3)], 1
    )
    positions = np.concatenate((east, west), axis=1)
    params = np.zeros((FRAMES, 2, 5))
    params[:, 0] = [-6, -4, 0, 1.2, 0.8]
    params[:, 0, 0] += 1.5 * k[:, 0]
    params[:, 1] = [6, 2, 0.5, 1.0, 0.7]
    params[:, 1, 0] -= 1.5 * k[:, 0]
    headings = np.zeros((FRAMES, 4))
    headings[:, 2:] = math.pi  # west's robots face west
    rec = {
        "steps": steps,
        "time": steps * 0.1,
        "positions": positions,
        "velocities": np.zeros_like(positions),
        "headings": headings,
        "params": params,
        "group": np.array([0, 0, 1, 1]),
        "radius": np.full(4, 0.2),
        "series_time": (steps[1:] * 0.1).astype(float),
        "series_cohesion": np.array([1.0, 0.75, 1.0, 1.0]),
        "series_coherence": np.ones(FRAMES - 1),
        "series_mean_speed": np.array([0.5, 1.0, 1.5, 1.0]),
        "series_at_goal": np.array([0.0, 0.0, 0.25, 0.5]),
        "series_congested": np.zeros(FRAMES - 1),
    }
    metrics = {"scenario": "view-test", "method": "coordinated", "n_robots": 4, "steps": 40,
               "completed": False, "completion_step": None, "plans": {}}  # fmt: skip
    return Run(rec, metrics, sc, "test")


def write_run_folder(folder: Path, run: Run) -> Path:
    """The run's files as ``swarmnav run`` writes them."""
    folder.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(folder / "trajectory.npz", **run.recording)
    (folder / "scenario.yaml").write_text(run.scenario.to_yaml())
    (folder / "metrics.json").write_text(json.dumps(run.metrics))
    return folder


def make_grid_run(folder: Path) -> Path:
    """A run folder of the plain run on the bundled occupancy grid ``rooms`` (20 x 12 m)."""
    import yaml

    from swarmnav.scenario import load_scenario

    run = make_run()
    data = run.scenario.model_dump(mode="json")
    data["map"] = {"grid": "rooms"}
    data["world"] = {"xmin": -10, "xmax": 20, "ymin": -8, "ymax": 12}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scenario.yaml").write_text(yaml.safe_dump(data))
    scenario, _ = load_scenario(folder / "scenario.yaml")
    return write_run_folder(folder, Run(run.recording, run.metrics, scenario, str(folder)))
