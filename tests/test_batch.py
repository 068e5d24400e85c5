"""Batched runs (``swarmnav.sim.batch``, ``world.run_worlds``): many small swarms made in one
compiled call give the results each gives alone, bit for bit: metrics, series and final state.
"""

import numpy as np
import pytest

from swarmnav.scenario import load_scenario, resize_scenario
from swarmnav.sim import batch
from swarmnav.sim.batch import pairwise_sum
from swarmnav.world import World, run_worlds

#: Measurements of time: the only metrics a batch may change.
TIMES = {"wall_time_s", "robot_steps_per_s"}


def _scenarios():
    dev, _ = load_scenario("deviation-2groups")
    agg, _ = load_scenario("aggregation")
    out = [
        resize_scenario(dev, n).with_overrides(method=m, seed=s, max_steps=k)
        for n, m, s, k in [(6, "coordinated", 0, 3000), (13, "uncoordinated", 1, 1500),
                           (20, "coordinated", 2, 1500), (9, "abstraction-only", 3, 1500),
                           (2, "uncoordinated", 0, 4000)]
    ]  # fmt: skip
    # A settled completion, several waypoints held, a stride that is not the chunk's.
    out.append(resize_scenario(agg, 12).with_overrides(max_steps=900, record_stride=7))
    # A run that does not stop on completion, and a run of 4 groups.
    out.append(resize_scenario(dev, 8).with_overrides(max_steps=700, stop_on_completion=False))
    four, _ = load_scenario("deviation-4groups")
    out.append(resize_scenario(four, 12).with_overrides(max_steps=600, seed=5))
    return out


@pytest.fixture(scope="module")
def both():
    scenarios = _scenarios()
    worlds = [World(sc) for sc in scenarios]
    assert all(w.batchable() for w in worlds)
    return run_worlds(worlds), [World(sc).run() for sc in scenarios]


def test_batched_runs_equal_runs_alone(both):
    batched, alone = both
    for a, b in zip(batched, alone, strict=True):
        ma = {k: v for k, v in a.metrics.items() if k not in TIMES}
        mb = {k: v for k, v in b.metrics.items() if k not in TIMES}
        assert ma == mb
        assert a.series == b.series  # every sample, the mean speed summed as NumPy sums it
        sa, sb = a.world.state, b.world.state
        for f in ("positions", "velocities", "group", "radius", "params", "rates"):
            assert np.array_equal(getattr(sa, f), getattr(sb, f)), f
        assert a.world.engine.step_count == b.world.engine.step_count
    # The runs are not trivial: some complete, some do not.
    assert {r.metrics["completed"] for r in alone} == {True, False}
    # Each run of the batch reports its share of the batch's time (a figure, not a test of it).
    assert all(isinstance(r.metrics["wall_time_s"], float) for r in batched)


def test_the_batch_and_a_run_alone_compile_one_run_steps(both):
    # Both paths call the engine's compiled loop with the same argument types: a second
    # signature (constants typed as literals in the batch) made numba cache a library that
    # crashed when a later process loaded it.
    from swarmnav.sim import kernels

    assert len(kernels.run_steps.signatures) == 1


def test_a_run_the_batch_leaves_undecided_is_run_again_alone(monkeypatch):
    sc = _scenarios()[:2]
    real = batch.Batch.run

    def undecided_first(self, cancel=None):
        status = real(self, cancel)
        return [batch.UNDECIDED_COMPLETION, *status[1:]]

    monkeypatch.setattr(batch.Batch, "run", undecided_first)
    got = run_worlds([World(s) for s in sc])
    want = [World(s).run() for s in sc]
    for a, b in zip(got, want, strict=True):
        assert {k: v for k, v in a.metrics.items() if k not in TIMES} == {
            k: v for k, v in b.metrics.items() if k not in TIMES
        }


def test_worlds_the_batch_cannot_take_run_alone():
    dev, _ = load_scenario("deviation-2groups")
    small = resize_scenario(dev, 6).with_overrides(max_steps=200)
    sc = small.with_overrides(engine="reference", seed=4)
    w = World(sc)
    assert not w.batchable()  # the reference engine: NumPy, step by step
    got = run_worlds([w, World(small)])
    want = [World(sc).run(), World(small).run()]
    for a, b in zip(got, want, strict=True):
        assert a.metrics["steps"] == b.metrics["steps"]
        assert np.array_equal(a.world.state.positions, b.world.state.positions)


def test_pairwise_sum_is_numpys():
    rng = np.random.default_rng(7)
    for n in [*range(0, 300), 1000, 1023, 4097, 10_000]:
        a = rng.random(n) * 10.0 ** rng.uniform(-3, 3, n)
        assert pairwise_sum(a, 0, n) == a.sum(), n
    a = rng.random(500)
    assert pairwise_sum(a, 100, 371) == a[100:371].sum()


def test_sweep_bench_line(tmp_path):
    from _util import TINY, one_line_error
    from _util import swarmnav_here as swarmnav
    from swarmnav.experiments.bench import sweep_once

    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    line = sweep_once(str(path), "4", 1, True, 1, False)
    assert (line["runs"], line["failures"], line["batched"]) == (2, 0, True)
    assert line["robot_steps"] == 4 * line["steps"] > 0  # counted from the stored rows
    assert line["robot_steps_per_s"] == pytest.approx(line["robot_steps"] / line["wall_s"], 1e-3)
    one_line_error(swarmnav("bench", "--sweep", "--scenario", "arc"), "--sweep")
    one_line_error(swarmnav("bench", "--sweep", "--workers", "0"), "--workers")


def _endless(n: int = 10):
    # Without the hierarchy's forces, and as in the paper (no return term, no waiting, no
    # safety layer), the crowds push each other out of their ellipses and the groups never
    # arrive: a run far longer than any test.
    paper = resize_scenario(load_scenario("deviation-2groups")[0], n).as_in_the_paper()
    return paper.with_overrides(method="abstraction-only", max_steps=10**8)


def test_a_cancelled_batch_makes_no_run():
    runs = batch.Batch()
    worlds = [World(_endless()), World(_endless(12))]
    for w in worlds:
        w._add_to(runs)
    assert runs.run(np.ones(1, dtype=np.int64)) == [batch.CANCELLED] * 2
    assert all(w.step_count == 0 for w in worlds)
    from swarmnav.world import Cancelled

    with pytest.raises(Cancelled):
        run_worlds([World(_endless())], np.ones(1, dtype=np.int64))


def test_a_batch_stops_when_another_thread_cancels_it():
    # The compiled loop holds no GIL and reads its flag every stretch of steps: a batch of
    # endless runs on a thread ends once this thread sets it (the join's timeout only guards
    # against a hang).
    import threading

    from swarmnav.world import Cancelled

    cancel = np.zeros(1, dtype=np.int64)
    worlds = [World(_endless()), World(_endless(12))]
    raised = []

    def go() -> None:
        try:
            run_worlds(worlds, cancel)
        except Cancelled as exc:
            raised.append(exc)

    t = threading.Thread(target=go)
    t.start()
    t.join(0.3)  # the batch is running (this thread got the GIL back: it holds none)
    assert t.is_alive()
    cancel[0] = 1
    t.join(60)
    assert not t.is_alive()
    assert len(raised) == 1
