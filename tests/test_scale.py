"""The scalable engine: same results as the straightforward one, group-level work vectorised,
streamed recordings, memory per robot. No test here asserts a wall-clock time."""

import math

import numba
import numpy as np
import pytest

from swarmnav.control.abstraction import advance_waypoints, within_tolerance
from swarmnav.control.controller import Controller
from swarmnav.control.group import candidate_pairs, deviation_forces_reference
from swarmnav.control.group_kernels import deviation_forces
from swarmnav.control.robot import goal_seeking
from swarmnav.experiments.bench import bench_once, bench_state
from swarmnav.geometry.cells import build_cell_list
from swarmnav.scenario import AbstractionGains, Group, RobotGains, Robots, Simulation
from swarmnav.sim import physics
from swarmnav.sim.engine import Simulator
from swarmnav.sim.loop import make_engine
from swarmnav.sim.recorder import Recorder, StreamingRecorder, iter_chunks, load_recording
from swarmnav.sim.state import SwarmState


def _small_swarm(seed=3, n=180, groups=3, squeeze=0.8):
    """Three groups, packed tighter than at rest (repulsion and contacts active), each with a
    few waypoints, hold times and its own gains."""
    state, specs = bench_state(n, groups, seed=seed)
    rng = np.random.default_rng(seed)
    c = state.params[state.group, :2]
    state.positions[:] = c + (state.positions - c) * squeeze
    state.velocities[:] = rng.normal(scale=0.3, size=state.velocities.shape)
    new_specs = []
    for gi, g in enumerate(specs):
        e = np.asarray(g.ellipse)
        wps = e + np.array([[1.0, 0.5, 0.3, -0.5, 0.5], [2.0, -1.0, 0.8, 0.5, -0.8]])
        new_specs.append(g.model_copy(update={
            "waypoints": wps.tolist(),
            "gains": RobotGains(k1=2.0 + gi, k2=1.0, gamma=3.0 + gi, delta=0.6 + 0.05 * gi,
                                k_rep=0.01),
            "controller": AbstractionGains(max_speed=0.4 + 0.1 * gi, hold=0.2 * gi,
                                           position_tol=0.3),
        }))  # fmt: skip
    return state, new_specs


def _copy_state(st):
    return SwarmState(st.positions.copy(), st.velocities.copy(), st.group.copy(),
                      st.radius.copy(), st.params.copy(), st.rates.copy())  # fmt: skip


def _engine(state, specs, engine, **cfg):
    controller = Controller(specs, method="abstraction-only", engine=engine)
    return make_engine(_copy_state(state), controller, Simulation(dt=0.05, engine=engine, **cfg))


def _run(state, specs, engine, steps, hooks=True, **cfg):
    sim = _engine(state, specs, engine, **cfg)
    if hooks:
        k3 = np.full(state.n_groups, 1.5)
        goals = state.params + np.array([3.0, 0.0, 0.0, 0.0, 0.0])
        speed, k2 = np.full(state.n_groups, 0.3), np.ones(state.n_groups)
        sim.controller.congestion_gain = k3
        sim.robot_hook = lambda sm: 0.2 * goal_seeking(sm.state.positions, sm.state.group,
                                                       goals, speed, k2)  # fmt: skip
    frames = []
    for _ in range(steps):
        sim.step()
        st = sim.state
        frames.append((st.positions.copy(), st.velocities.copy(), st.params.copy()))
    return sim, frames


def test_fast_engine_matches_the_reference_with_several_groups():
    # The compiled engine reorders its arrays by cell every step; what it hands out is in the
    # original order and must follow the NumPy/cKDTree reference to rounding.
    state, specs = _small_swarm()
    fast, a = _run(state, specs, "numba", 120)
    slow, b = _run(state, specs, "reference", 120)
    assert fast.contacts > 0 and fast.contacts == slow.contacts
    assert fast.unresolved_overlaps == slow.unresolved_overlaps
    for (pa, va, ga), (pb, vb, gb) in zip(a, b, strict=True):
        np.testing.assert_allclose(pa, pb, rtol=0, atol=1e-9)
        np.testing.assert_allclose(va, vb, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ga, gb, rtol=0, atol=1e-9)
    assert fast.min_pair_distance == pytest.approx(slow.min_pair_distance, rel=1e-9)
    assert fast.min_intergroup_gap == pytest.approx(slow.min_intergroup_gap, rel=1e-9)
    np.testing.assert_array_equal(fast.controller.waypoint_index, slow.controller.waypoint_index)
    np.testing.assert_array_equal(fast.arrived, slow.arrived)
    assert fast.controller.waypoint_index.max() > 0


def test_fast_engine_is_bit_for_bit_deterministic_whatever_the_threads():
    state, specs = _small_swarm(seed=4)
    runs = []
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        numba.set_num_threads(threads)
        try:
            runs.append(_run(state, specs, "numba", 60)[1])
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    runs.append(_run(state, specs, "numba", 60)[1])
    for other in runs[1:]:
        for fa, fb in zip(runs[0], other, strict=True):
            for x, y in zip(fa, fb, strict=True):
                np.testing.assert_array_equal(x, y)


def test_unlimited_speed_falls_back_to_a_fresh_contact_list(rng):
    # No speed limit and a big time step: robots move farther than the cell list allows for,
    # so the contact pass must bin them afresh, and still agree with the reference.
    state, specs = _small_swarm(seed=5, squeeze=0.7)
    state.velocities[:] *= 10  # up to ~0.15 m a step: beyond the list's 0.1 m margin
    kw = dict(max_speed=0.0)
    fast, a = _run(state, specs, "numba", 20, hooks=False, **kw)
    slow, b = _run(state, specs, "reference", 20, hooks=False, **kw)
    assert fast.contacts == slow.contacts > 0
    # So many contacts make the case chaotic: the reference itself, started a few ulps away,
    # drifts by up to ~1e-8 in 20 steps. Rounding differences may grow as fast, no faster.
    nudged = _copy_state(state)
    nudged.positions = nudged.positions + rng.uniform(-4e-15, 4e-15, nudged.positions.shape)
    _, c = _run(nudged, specs, "reference", 20, hooks=False, **kw)
    envelope = 0.0
    for (pa, va, _), (pb, vb, _), (pc, vc, _) in zip(a, b, c, strict=True):
        envelope = max(envelope, np.abs(pc - pb).max(), np.abs(vc - vb).max())
        assert max(np.abs(pa - pb).max(), np.abs(va - vb).max()) <= 10 * envelope + 1e-12
    assert envelope < 1e-6  # the nudge stayed a perturbation: the comparison means something


def test_changes_made_through_sim_state_are_taken_back():
    # The runner edits sim.state's arrays in place between steps (obstacle contacts).
    state, specs = _small_swarm(seed=6)
    sims = [_engine(state, specs, e) for e in ("numba", "reference")]
    for k in range(30):
        for sim in sims:
            sim.step()
            if k % 7 == 3:
                st = sim.state
                st.positions[::5] += 0.01
                st.velocities[::3] *= 0.5
    np.testing.assert_allclose(sims[0].state.positions, sims[1].state.positions, atol=1e-9)
    np.testing.assert_allclose(sims[0].state.velocities, sims[1].state.velocities, atol=1e-9)
    assert sims[0].state.n_robots == state.n_robots


def test_a_hook_reading_the_state_during_the_step_changes_nothing():
    # The hook reads sim.state inside the step; nobody reads it between steps.
    state, specs = _small_swarm(seed=9)
    goals = state.params + np.array([3.0, 0.0, 0.0, 0.0, 0.0])
    speed, k2 = np.full(state.n_groups, 0.3), np.ones(state.n_groups)
    out = []
    for engine in ("numba", "reference"):
        sim = _engine(state, specs, engine)
        sim.robot_hook = lambda sm: goal_seeking(sm.state.positions, sm.state.group, goals,
                                                 speed, k2)  # fmt: skip
        for _ in range(40):
            sim.step()
        out.append(sim.state.positions.copy())
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-9)


def test_listed_contact_pass_equals_the_full_jacobi_sweeps(rng):
    # resolve_contacts visits only robots that can overlap; the reference visits every pair.
    for _ in range(3):
        pos = rng.uniform(-4, 4, (500, 2))
        vel = rng.normal(size=(500, 2))
        radius = rng.choice([0.1, 0.15], 500)
        ref_pos, ref_vel = pos.copy(), vel.copy()
        c, left = physics.resolve_contacts(pos, vel, radius, build_cell_list(pos, 0.6), 30)
        rc, rleft = physics.resolve_contacts_reference(ref_pos, ref_vel, radius, 30)
        assert (c, left) == (rc, rleft) and c > 0
        np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(vel, ref_vel, rtol=0, atol=1e-12)


def test_candidate_pairs_are_the_groups_whose_bounding_circles_overlap(rng):
    for g, side in ((2, 1.0), (60, 20.0), (400, 40.0), (50, 5000.0)):
        params = np.column_stack(
            (rng.uniform(0, side, g), rng.uniform(0, side, g), rng.uniform(-3, 3, g),
             rng.uniform(0.3, 3, g), rng.uniform(0.3, 3, g))
        )  # fmt: skip
        r = params[:, 3:].max(axis=1)
        d = np.hypot(*(params[:, None, :2] - params[None, :, :2]).T).T
        i, j = np.nonzero(np.triu(d <= r[:, None] + r[None, :], k=1))
        got = candidate_pairs(params)
        np.testing.assert_array_equal(got[np.lexsort(got.T[::-1])], np.column_stack((i, j)))


def test_vectorised_group_forces_equal_the_per_pair_version(rng):
    for g in (2, 7, 40, 300):
        side = math.sqrt(g) * 3.0
        params = np.column_stack(
            (rng.uniform(0, side, g), rng.uniform(0, side, g), rng.uniform(-3, 3, g),
             rng.uniform(0.3, 3, g), rng.uniform(0.3, 3, g))
        )  # fmt: skip
        if g >= 7:  # the open cases of eq. 5: same curve, nested, concentric cross
            params[1] = params[0] + [0, 0, math.pi, 0, 0]
            params[3] = params[2] * [1, 1, 1, 0.3, 0.3]
            params[5] = [*params[4, :2], params[4, 2] + math.pi / 2, *params[4, 3:]]
        k3 = rng.uniform(0.5, 2, g)
        np.testing.assert_allclose(
            deviation_forces(params, k3), deviation_forces_reference(params, k3), rtol=0,
            atol=1e-12,
        )  # fmt: skip
    assert not deviation_forces(np.array([[0, 0, 0, 1, 1], [9, 0, 0, 1, 1.0]]), [1, 1]).any()


def _advance_waypoints_loop(groups, dt, params, rates, index, hold_left, arrived):
    # The per-group loop the vectorised rule replaced, on copies of the bookkeeping.
    for gi, g in enumerate(groups):
        wps, c = g.path(), g.controller
        target = np.asarray(wps[min(int(index[gi]), len(wps) - 1)])[None]
        last = index[gi] >= len(wps) - 1
        f = 1.0 if last else c.pass_factor
        ok = within_tolerance(
            params[gi : gi + 1], rates[gi : gi + 1], target,
            c.position_tol * f, c.angle_tol * f, c.shape_tol * f,
            c.max_speed * 0.1 if last or c.hold > 0 else None,
        )[0]  # fmt: skip
        if not ok:
            continue
        if hold_left[gi] > 0:
            hold_left[gi] -= dt
            continue
        if last:
            arrived[gi] = True
        else:
            index[gi] += 1
            hold_left[gi] = c.hold


def test_vectorised_waypoints_match_a_per_group_loop(rng):
    groups = []
    for gi in range(60):
        w = int(rng.integers(1, 5))
        wps = rng.normal(scale=0.3, size=(w, 5)) + np.array([0, 0, 0, 2, 2])
        groups.append(Group(
            name=f"g{gi}", robots=Robots(count=1), ellipse=[0, 0, 0, 1, 1],
            waypoints=wps.tolist(),
            controller=AbstractionGains(
                max_speed=float(rng.uniform(0.1, 1)), hold=float(rng.choice([0.0, 0.05, 0.2])),
                position_tol=float(rng.uniform(0.05, 0.5)),
                angle_tol=float(rng.uniform(0.05, 0.5)), shape_tol=float(rng.uniform(0.05, 0.5)),
                pass_factor=float(rng.uniform(1, 6)),
            ),
        ))  # fmt: skip
    ctl = Controller(groups)
    p = ctl.paths
    index, hold, arrived = p.waypoint_index.copy(), p.hold_left.copy(), p.arrived.copy()
    for _ in range(40):
        # Configurations near the current targets, some within tolerance, some not.
        t = p.current_targets()
        params, rates = t + rng.normal(scale=0.15, size=t.shape), rng.normal(0, 0.05, t.shape)
        last = p.waypoint_index >= p.n_waypoints - 1
        advance_waypoints(
            params, rates, t, last, p.waypoint_index, p.hold_left, p.arrived, p.hold,
            *(getattr(ctl.group_gains, f) for f in ("position_tol", "angle_tol", "shape_tol",
                                                  "pass_factor", "speed_tol")), 0.05,
        )  # fmt: skip
        _advance_waypoints_loop(groups, 0.05, params, rates, index, hold, arrived)
        np.testing.assert_array_equal(p.waypoint_index, index)
        np.testing.assert_array_equal(p.hold_left, hold)
        np.testing.assert_array_equal(p.arrived, arrived)
    assert index.max() > 0 and arrived.any()


@pytest.mark.parametrize("forces", ["hook", "built-in", "both"])
def test_compiled_group_step_equals_the_numpy_one(forces):
    # Controller.advance: the compiled advance_groups against the NumPy laws, bit for bit.
    _, specs = _small_swarm(seed=7, n=60, groups=12)
    specs = [g.model_copy(update={"controller": g.controller.model_copy(
        update={"hold": 0.1 * (i % 3)})}) for i, g in enumerate(specs)]  # fmt: skip
    a = Controller(specs, method="abstraction-only")
    b = Controller(specs, method="abstraction-only", engine="reference")
    k3 = np.full(a.n_groups, 2.0)
    push = np.linspace(-0.3, 0.3, 2 * a.n_groups).reshape(-1, 2)
    for ctl in (a, b):
        if forces in ("hook", "both"):
            ctl.group_hook = lambda c: (
                deviation_forces(c.params, k3) + (push if forces == "both" else 0.0)
            )
        if forces in ("built-in", "both"):
            ctl.congestion_gain = k3
    pushed = 0
    for _ in range(200):
        pushed += bool(deviation_forces(a.params, k3).any())
        a.advance(0.05)
        b.advance(0.05)
        np.testing.assert_array_equal(a.params, b.params)
        np.testing.assert_array_equal(a.rates, b.rates)
        np.testing.assert_array_equal(a.waypoint_index, b.waypoint_index)
        np.testing.assert_array_equal(a.paths.hold_left, b.paths.hold_left)
        np.testing.assert_array_equal(a.arrived, b.arrived)
    assert a.waypoint_index.max() > 0 and pushed > 0


def test_built_in_congestion_term_equals_the_hook_bit_for_bit():
    # congestion_gain computes eq. 7's term inside the compiled group step; a group_hook
    # calling deviation_forces is the form it replaces. Same trajectory, bit for bit.
    state, specs = _small_swarm(seed=3, n=80, groups=8)
    k3 = np.linspace(0.5, 2.0, state.n_groups)
    runs = []
    for built_in in (True, False):
        sim = _engine(state, specs, "numba")
        if built_in:
            sim.controller.congestion_gain = k3
        else:
            sim.controller.group_hook = lambda c: deviation_forces(c.params, k3)
        for _ in range(150):
            sim.step()
        runs.append((sim.state.positions.copy(), sim.state.params.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    moved = _engine(state, specs, "numba")
    for _ in range(150):
        moved.step()
    assert np.abs(moved.state.params - runs[0][1]).max() > 1e-3  # the term did act
    with pytest.raises(ValueError, match="one k3 per group"):
        moved.controller.congestion_gain = np.ones(state.n_groups + 1)
    # An ellipse that is no longer one (a NaN from outside) is an error, in both forms.
    moved.controller.congestion_gain = k3
    bad = moved.state.params.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match="finite with positive semi-axes"):
        deviation_forces(bad, k3)
    moved.state.params = bad
    with pytest.raises(ValueError, match="finite with positive semi-axes"):
        moved.step()


def test_streaming_recorder_reads_back_the_in_memory_recording(tmp_path):
    state, specs = _small_swarm(seed=8, n=90)
    sim = _engine(state, specs, "numba")
    mem = Recorder(stride=3)
    with StreamingRecorder(tmp_path / "run", stride=3, chunk=4) as disk:
        for rec in (mem, disk):
            rec.maybe_record(sim, force=True)
        for _ in range(50):
            sim.step()
            for rec in (mem, disk):
                rec.maybe_record(sim)
            assert disk.buffered < 4  # a full chunk goes to disk at once
        for rec in (mem, disk):
            rec.maybe_record(sim, force=True)
    a, b = mem.arrays(sim), load_recording(tmp_path / "run")
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    chunks = list(iter_chunks(tmp_path / "run"))
    assert len(chunks) == math.ceil(len(mem.steps) / 4)
    assert all(len(c["steps"]) <= 4 for c in chunks)


def test_streaming_recorder_sizes_its_chunk_by_bytes(tmp_path):
    state, specs = bench_state(5000, 1)
    sim = Simulator(state, Controller(specs), Simulation(dt=0.05))
    rec = StreamingRecorder(tmp_path / "big", stride=1, chunk_bytes=1_000_000)
    for _ in range(12):
        rec.maybe_record(sim)
        sim.step()
        assert rec.buffered * 5000 * 40 <= 1_000_000  # 32 B of state, 8 of heading
    rec.close()
    assert rec.chunk == 1_000_000 // (5000 * 40 + 40)
    assert len(load_recording(tmp_path / "big")["steps"]) == 12


def test_state_and_index_take_at_most_256_bytes_per_robot():
    for groups in (1, 100):
        state, specs = bench_state(100_000, groups)
        sim = Simulator(state, Controller(specs), Simulation(dt=0.05))
        for _ in range(2):
            sim.step()
        mem = sim.memory_bytes()
        # The figure is a sum over the real arrays: check it against them.
        robots = sum(a.nbytes for a in sim._cur.arrays()) + sim._lists.pos_built.nbytes
        lists = (sim._lists.cell, sim._lists.order, sim._lists.start)
        assert mem["engine"] == robots
        assert mem["cells"] == sum(a.nbytes for a in lists) + sim._lists.verlet.nbytes
        assert mem["state"] >= 48 * 100_000
        assert mem["bytes_per_robot"] <= 256, mem


def test_bench_reports_the_fields_the_cli_prints():
    r = bench_once(3000, 4, 2)
    for key in ("engine", "robots", "groups", "steps", "robot_steps_per_s", "peak_rss_mb",
                "bytes_per_robot", "threads"):  # fmt: skip
        assert key in r
    # (The benchmark runs the safety layer: its constraint lists add 97 bytes a robot.)
    assert r["robots"] == 3000 and r["groups"] == 4 and r["bytes_per_robot"] <= 256 + 97
    pytest.importorskip("pyrvo")
    from swarmnav.experiments.bench import bench_rvo2

    r = bench_rvo2(500, 2, 2)
    assert r["engine"] == "rvo2" and r["robots"] == 500 and r["steps"] == 2
    assert "robot_steps_per_s" in r and "peak_rss_mb" in r


def test_rvo2_runs_the_same_held_workload_and_the_ratio_is_reported():
    pytest.importorskip("pyrvo")
    from swarmnav.experiments.bench import run_bench, rvo2_workload, speedup

    # Held by their circles, RVO2's agents keep the start's density (as the robots do): they
    # spread a little where the lattice's jitter overlaps them, and do not pack to the centre.
    sim, set_preferred, state = rvo2_workload(2000, 1)
    start = state.positions
    for _ in range(40):
        set_preferred()
        sim.do_step()
    pos = np.array([[p.x, p.y] for p in (sim.get_agent_position(i) for i in range(2000))])
    centre, hold = state.params[0, :2], state.params[0, 3]
    assert np.hypot(*(pos - centre).T).max() <= hold + 0.3
    assert np.median(np.hypot(*(pos - start).T)) < 0.1
    ours, theirs = run_bench([400], 1, 3, compare="rvo2")
    assert (ours["engine"], theirs["engine"]) == ("swarmnav", "rvo2")
    assert (ours["robots"], theirs["robots"], theirs["steps"]) == (400, 400, 3)
    assert "swarmnav_over_rvo2" in theirs
    # The ratio itself, on figures given by hand (measured ones belong to the benchmark).
    rate = "robot_steps_per_s"
    assert speedup({rate: 3.0e7}, {rate: 1.2e6}) == 25.0
    assert speedup({rate: 1.0e6}, {rate: 3.0e6}) == 0.33


def test_repeated_bench_interleaves_the_runs_and_reports_medians(monkeypatch):
    from swarmnav.experiments import bench

    # Figures given by hand: each run's throughput says which run it is.
    calls = []
    fake = {("numba", 1): [4.0e7, 2.0e7, 3.0e7], ("numba", 100): [2.0e7, 2.0e7, 2.0e7],
            ("rvo2", 1): [1.0e6, 2.0e6, 1.0e6], ("rvo2", 100): [1.0e6, 1.0e6, 1.0e6]}  # fmt: skip

    def run_child(n, groups, steps, engine):
        k = sum(1 for c in calls if c[1:] == (groups, engine))
        calls.append((n, groups, engine))
        return {"engine": "rvo2" if engine == "rvo2" else "swarmnav", "robots": n,
                "groups": groups, "steps": steps, "peak_rss_mb": 10.0 + k,
                "robot_steps_per_s": fake[engine, groups][k], "wall_s": 1.0}  # fmt: skip

    monkeypatch.setattr(bench, "_run_child", run_child)
    lines = list(bench.run_bench([500], [1, 100], 5, compare="rvo2", repeat=3))
    # Round after round, each group count with RVO2 right after it.
    assert calls == [(500, 1, "numba"), (500, 1, "rvo2"), (500, 100, "numba"),
                     (500, 100, "rvo2")] * 3  # fmt: skip
    runs, medians = lines[:12], lines[12:]
    assert [x["run"] for x in runs] == [1] * 4 + [2] * 4 + [3] * 4
    assert [x["swarmnav_over_rvo2"] for x in runs if x["engine"] == "rvo2"] == [
        40.0, 20.0, 10.0, 20.0, 30.0, 20.0]  # fmt: skip
    assert [x["slowdown"] for x in runs if "slowdown" in x] == [2.0, 1.0, 1.5]
    ours1, rvo1, ours100, rvo100 = medians
    assert ours1["statistic"] == "median" and ours1["runs"] == 3 and "run" not in ours1
    assert ours1["robot_steps_per_s"] == 3.0e7 and ours1["peak_rss_mb"] == 12.0
    assert rvo1["swarmnav_over_rvo2"] == 30.0 and rvo1["robot_steps_per_s"] == 1.0e6
    assert rvo1["swarmnav_over_rvo2_runs"] == [40.0, 10.0, 30.0]
    assert ours100["slowdown"] == 1.5 and ours100["baseline_groups"] == 1
    assert rvo100["swarmnav_over_rvo2"] == 20.0
    # One round: no median lines.
    calls.clear()
    assert len(list(bench.run_bench([500], 1, 5, compare="rvo2"))) == 2
    with pytest.raises(ValueError):
        list(bench.run_bench([500], [], 5))


def test_reading_the_state_keeps_the_lists_and_a_far_move_rebuilds_them():
    state, specs = _small_swarm(seed=7)
    sims = [_engine(state, specs, "numba") for _ in range(3)]
    counts = np.zeros((3, 12), dtype=int)
    for k in range(12):
        for i, sim in enumerate(sims):
            if i > 0:
                _ = sim.state.positions  # read, not written
            if i == 2 and k == 8:
                sim.state.positions[0] += 2.0  # a jump far beyond half the skin
            sim.step()
            counts[i, k] = sim.counts.rebuilds
    # Reads change nothing, not even when the lists are rebuilt; the jump forces a rebuild.
    np.testing.assert_array_equal(sims[0].state.positions, sims[1].state.positions)
    np.testing.assert_array_equal(counts[0], counts[1])
    assert counts[1, -1] < 12
    np.testing.assert_array_equal(counts[2, :8], counts[1, :8])
    assert counts[2, 8] == counts[2, 7] + 1
    ref = _engine(state, specs, "reference")
    for k in range(12):
        if k == 8:
            ref.state.positions[0] += 2.0
        ref.step()
    np.testing.assert_allclose(sims[2].state.positions, ref.state.positions, rtol=0, atol=1e-9)


def test_serial_twins_give_the_bits_of_the_threaded_kernels():
    # Small swarms run the serial twins, large ones the threaded kernels: same trajectory.
    state, specs = _small_swarm(seed=11, n=300, groups=4)
    runs = []
    for parallel in (True, False):
        controller = Controller(specs)
        sim = Simulator(_copy_state(state), controller, Simulation(dt=0.05), parallel=parallel)
        assert sim.parallel is parallel and sim.threads is None
        frames = []
        for _ in range(80):
            sim.step()
            frames.append((sim.state.positions.copy(), sim.state.params.copy()))
        runs.append((frames, sim.contacts, sim.counts.rebuilds))
    (a, ca, ra), (b, cb, rb) = runs
    assert ca == cb and ra == rb > 1
    for (pa, ga), (pb, gb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(ga, gb)


def test_compiled_stretches_of_steps_equal_single_steps():
    # run_compiled makes many steps in one compiled loop (rebuilding between loops); the same
    # steps one by one give the same bits, and it stops where it is told to.
    from swarmnav.sim.kernels import RAN, STRIDE
    from swarmnav.sim.observers import Observed

    state, specs = _small_swarm(seed=12, n=200, groups=3)
    a = Simulator(_copy_state(state), Controller(specs), Simulation(dt=0.05))
    b = Simulator(_copy_state(state), Controller(specs), Simulation(dt=0.05))
    g = state.n_groups
    # A World's own record (a plain tuple would compile a second form of the loop).
    observer = Observed(goals=state.params.copy(), slow=0.03, missing=np.zeros(g, np.int64),
                        group_done=np.full(g, -1, np.int64), congestion=np.zeros(1, np.int64),
                        kind=0, speed=0.05, cohesion=0.95,
                        outside=np.zeros(state.n_robots, np.int64),
                        longest=np.zeros(state.n_robots, np.int64))  # fmt: skip
    made, why, _ = a.run_compiled(37, observer, 10**9, False, None)
    assert (made, why) == (37, RAN)
    made, why, _ = a.run_compiled(50, observer, 20, False, None)
    assert (made, why) == (3, STRIDE) and a.step_count == 40
    for _ in range(40):
        b.step()
    np.testing.assert_array_equal(a.state.positions, b.state.positions)
    np.testing.assert_array_equal(a.state.velocities, b.state.velocities)
    np.testing.assert_array_equal(a.state.params, b.state.params)
    assert (a.contacts, a.counts.rebuilds, a.min_pair_distance) == (b.contacts, b.counts.rebuilds,
                                                             b.min_pair_distance)  # fmt: skip
    assert a.counts.rebuilds > 1


def test_the_thread_chooser_keeps_the_faster_way():
    from swarmnav.sim.engine import ThreadChooser

    def run(serial_s, threads_s, steps=600):
        c = ThreadChooser(first=32, every=128, probe=8, window=16)
        used = []
        for _ in range(steps):
            par = c.choose()
            used.append(par)
            c.record(par, threads_s if par else serial_s)
        return c, used

    c, used = run(serial_s=1.0, threads_s=0.5)  # threads pay: they stay on
    assert c.parallel and c.switches == 0 and not all(used)  # ... after probing one thread
    assert sum(not u for u in used) <= 8 * (600 // 128 + 1)
    c, used = run(serial_s=1.0, threads_s=10.0)  # a busy machine: one thread from the probe on
    assert not c.parallel and c.switches == 1 and used[-100:].count(True) <= 8
    # A stretch of steps is recorded at once.
    c = ThreadChooser(first=0, probe=8)
    assert c.choose() is False and c.steps_before_change() == 8
    c.record(False, 8 * 0.1, steps=8)
    assert c.parallel is True  # no time on threads yet: nothing to compare with, no switch
