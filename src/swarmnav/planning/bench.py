"""Roadmap construction speed: the batched PRM against OMPL's PRM on the corridor problem."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from swarmnav.planning.prm import PRMPlanner
from swarmnav.planning.problems import PlanningSetup, corridor_problem


def _warm_up(setup: PlanningSetup) -> None:
    # The first validity call compiles (or loads) the numba kernels: keep it out of timings.
    setup.checker.is_valid(setup.space.sample(np.random.default_rng(0), 16))


def bench_prm(setup: PlanningSetup, n: int, k: int, seed: int) -> dict[str, Any]:
    """Build one roadmap of ``n`` vertices and query it once."""
    planner = PRMPlanner(
        setup.space, setup.checker, n_vertices=n, k=k, resolution=setup.resolution, seed=seed
    )
    rm = planner.build()
    res = planner.query(setup.problem)
    return {
        "planner": "swarmnav-PRM",
        "vertices": rm.n_vertices,
        "edges": rm.n_edges,
        "k": k,
        "build_s": rm.build_time_s,
        "vertices_per_s": rm.n_vertices / rm.build_time_s,
        "edges_per_s": rm.n_edges / rm.build_time_s,
        "query_s": res.planning_time_s,
        "found": res.found,
        "length": res.length if res.found else None,
        "samples_drawn": rm.samples_drawn,
        "validity_checks": rm.samples_drawn + rm.motion_states_checked,
        "validity_checks_per_s": (rm.samples_drawn + rm.motion_states_checked) / rm.build_time_s,
    }


def bench_ompl_prm(
    setup: PlanningSetup, seconds: float, k: int, seed: int, min_vertices: int = 1
) -> dict[str, Any]:
    """Grow OMPL's PRM roadmap for ``seconds`` with the project's checker, one state a call,
    then on in slices of 0.05 s until it holds ``min_vertices`` (so that its rates are never
    those of an empty roadmap, however slow the machine; at most a minute more)."""
    from swarmnav.planning.ompl_backend import OmplSpace, import_ompl, seed_ompl

    ob, og, ou = import_ompl()
    ou.setLogLevel(ou.LOG_WARN)
    seed_ompl(seed)
    osp = OmplSpace(setup.space, setup.checker, setup.resolution)
    pdef = ob.ProblemDefinition(osp.si)
    pdef.setStartAndGoalStates(osp.state(setup.problem.start), osp.state(setup.problem.goal))
    prm = og.PRM(osp.si)
    prm.setMaxNearestNeighbors(k)
    prm.setProblemDefinition(pdef)
    prm.setup()
    t0 = time.perf_counter()
    prm.growRoadmap(float(seconds))
    while prm.milestoneCount() < min_vertices and time.perf_counter() - t0 < seconds + 60.0:
        prm.growRoadmap(0.05)
    elapsed = time.perf_counter() - t0
    v, e = prm.milestoneCount(), prm.edgeCount()
    return {
        "planner": "ompl-PRM.growRoadmap",
        "vertices": v,
        "edges": e,
        "k": k,
        "build_s": elapsed,
        "vertices_per_s": v / elapsed,
        "edges_per_s": e / elapsed,
        "validity_checks": osp.calls,
        "validity_checks_per_s": osp.calls / elapsed,
    }


def bench_plan(
    vertices: Sequence[int] = (1000, 5000),
    k: int = 10,
    seed: int = 0,
    ompl_seconds: float = 2.0,
    with_ompl: bool = True,
    ompl_min_vertices: int = 1,
) -> list[dict[str, Any]]:
    """One dict per line: the batched PRM for each size, OMPL's PRM (``bench_ompl_prm``: grown
    for ``ompl_seconds`` and until it holds ``ompl_min_vertices``), and the speed ratio.

    The problem is ``corridor_problem()`` (a gap narrower than the start circle). OMPL's line is
    skipped, with a note, when ``ompl`` is not installed.
    """
    setup = corridor_problem()
    _warm_up(setup)
    rows = [bench_prm(setup, int(n), k, seed) for n in vertices]
    if not with_ompl:
        return rows
    try:
        ompl_row = bench_ompl_prm(setup, ompl_seconds, k, seed, ompl_min_vertices)
    except ImportError as exc:
        rows.append({"planner": "ompl-PRM.growRoadmap", "skipped": str(exc)})
        return rows
    rows.append(ompl_row)
    ours = rows[len(vertices) - 1]
    rows.append(
        {
            "planner": "ratio swarmnav/ompl",
            "vertices": ours["vertices"],
            "vertices_per_s_ratio": ours["vertices_per_s"] / ompl_row["vertices_per_s"],
            "edges_per_s_ratio": ours["edges_per_s"] / max(ompl_row["edges_per_s"], 1e-12),
            "validity_checks_per_s_ratio": ours["validity_checks_per_s"]
            / max(ompl_row["validity_checks_per_s"], 1e-12),
        }
    )
    return rows


if __name__ == "__main__":  # python -m swarmnav.planning.bench
    import json

    for row in bench_plan():
        print(json.dumps(row))
