"""Eq. 4, the cell lists, the bodies' physics, against straightforward references."""

import math

import numpy as np
import pytest
from scipy.spatial.distance import pdist, squareform

from swarmnav.control.robot import GAP_FLOOR, repulsion_magnitude, robot_control_reference
from swarmnav.control.robot_kernels import robot_control
from swarmnav.geometry.cells import build_cell_list, overlapping_circles
from swarmnav.geometry.ellipse import potential_grad
from swarmnav.sim import physics


def _swarm(rng, n=400, groups=3, spread=6.0):
    pos = rng.uniform(-spread, spread, (n, 2))
    vel = rng.normal(scale=0.3, size=(n, 2))
    group = rng.integers(0, groups, n)
    radius = rng.choice([0.15, 0.2], n)
    ellipses = np.column_stack(
        (
            rng.uniform(-3, 3, groups),
            rng.uniform(-3, 3, groups),
            rng.uniform(-3, 3, groups),
            rng.uniform(1, 5, groups),
            rng.uniform(1, 5, groups),
        )
    )
    gains = dict(
        k1=rng.uniform(0.5, 4, groups),
        k2=rng.uniform(0.1, 2, groups),
        gamma=rng.uniform(0.5, 5, groups),
        delta=rng.uniform(0.5, 0.9, groups),
        k_rep=rng.uniform(0.001, 0.01, groups),
    )
    return pos, vel, group, radius, ellipses, gains


def test_overlapping_circles_match_brute_force(rng):
    # Circles of radius 0.4 overlap where their centres are within 0.8.
    for spread in (2.0, 10.0, 1000.0):  # dense, sparse, and far too sparse for a full grid
        pos = rng.uniform(-spread, spread, (700, 2))
        pairs = overlapping_circles(pos, np.full(len(pos), 0.4))
        d = squareform(pdist(pos))
        i, j = np.nonzero(np.triu(d <= 0.8, k=1))
        np.testing.assert_array_equal(pairs, np.column_stack((i, j)))


def test_verlet_list_holds_each_close_pair_once(rng):
    from swarmnav.geometry.cells import VerletList

    def brute(srt, reach):
        d = squareform(pdist(srt))
        i, j = np.nonzero(np.triu(d < reach, k=1))
        return np.column_stack((i, j))

    for spread, reach in ((2.0, 0.9), (10.0, 0.9), (300.0, 5.0)):
        pos = rng.uniform(-spread, spread, (900, 2))
        cl = build_cell_list(pos, reach)
        srt = np.ascontiguousarray(pos[cl.order])  # robots stored sorted by cell
        verlet = VerletList(len(pos))
        verlet.build(srt, cl.start, cl.nx, cl.ny, reach)
        listed = verlet.pairs(cl.start, cl.nx, cl.ny)
        assert np.all(listed[:, 0] < listed[:, 1])  # each as (earlier slot, later slot)
        np.testing.assert_array_equal(listed[np.lexsort(listed.T[::-1])], brute(srt, reach))
    # Rebuilt in place, each row's room sized by the last build's partners per robot: robots
    # moved a little fit that room (one scan); robots packed into the lower rows, denser,
    # outgrow it (the scan runs again). The list stays exact.
    pos = rng.uniform(0.0, 20.0, (2000, 2))
    pos[:2] = ((0.0, 0.0), (20.0, 20.0))  # keeps the box, hence the grid
    moved = pos + rng.uniform(-0.05, 0.05, pos.shape)
    packed = pos.copy()
    packed[:, 1] = rng.uniform(0.0, 5.0, len(pos))
    verlet = VerletList(len(pos))
    for new, scans in ((pos, None), (moved, 1), (packed, 2)):
        new[:2] = pos[:2]
        cl = build_cell_list(new, 0.9)
        assert (cl.nx, cl.ny) == (23, 23)
        srt = np.ascontiguousarray(new[cl.order])
        before = verlet.scans
        verlet.build(srt, cl.start, cl.nx, cl.ny, 0.9)
        assert scans is None or verlet.scans - before == scans
        listed = verlet.pairs(cl.start, cl.nx, cl.ny)
        np.testing.assert_array_equal(listed[np.lexsort(listed.T[::-1])], brute(srt, 0.9))


def test_cell_list_holds_every_robot_once(rng):
    pos = rng.normal(size=(1000, 2)) * 5
    cl = build_cell_list(pos, 0.6)
    assert sorted(cl.order.tolist()) == list(range(1000))
    assert cl.size >= 0.6
    for c in rng.integers(0, cl.nx * cl.ny, 50):
        members = cl.order[cl.start[c] : cl.start[c + 1]]
        assert np.all(cl.cell[members] == c)
        assert np.all(np.diff(members) > 0)  # stable: index order inside a cell


def test_compiled_control_matches_the_reference(rng):
    for _ in range(5):
        pos, vel, group, radius, ellipses, gains = _swarm(rng)
        args = (pos, vel, group, radius, ellipses, *gains.values())
        u_fast, d_fast, g_fast = robot_control(*args)
        u_ref, d_ref, g_ref = robot_control_reference(*args)
        np.testing.assert_allclose(u_fast, u_ref, rtol=1e-10, atol=1e-10)
        assert d_fast == pytest.approx(d_ref, rel=1e-12)
        assert g_fast == pytest.approx(g_ref, rel=1e-12)
        # Brute force: the smallest gap between robots of different groups within delta.
        d = squareform(pdist(pos))
        gap = d - radius[:, None] - radius[None, :]
        mask = (group[:, None] != group[None, :]) & (d < gains["delta"][group][:, None])
        assert g_ref == pytest.approx(gap[mask].min(), rel=1e-12)


def test_each_robot_is_evaluated_against_its_own_group_only(rng):
    pos, vel, group, radius, ellipses, gains = _swarm(rng, n=60, spread=30)
    gains["k_rep"][:] = 0.0  # isolate the aggregation and damping terms
    u, _, _ = robot_control(pos, vel, group, radius, ellipses, *gains.values())
    e = ellipses[group]
    expected = (
        -gains["k1"][group][:, None] * potential_grad(pos, *e.T, gains["gamma"][group])
        - gains["k2"][group][:, None] * vel
    )
    np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-14)


def test_pair_repulsion_follows_the_documented_formula():
    r, delta, k = 0.2, 0.6, 0.004
    for d in (0.41, 0.45, 0.5, 0.59, 0.61, 0.39):
        pos = np.array([[0.0, 0.0], [d, 0.0]])
        args = (pos, np.zeros((2, 2)), np.zeros(2, np.int64), np.full(2, r),
                np.array([[50.0, 50.0, 0, 1, 1]]), np.zeros(1), np.zeros(1), np.ones(1),
                np.full(1, delta), np.full(1, k))  # fmt: skip
        u, _, _ = robot_control(*args)
        gap, gap0 = d - 2 * r, delta - 2 * r
        g = max(gap, GAP_FLOOR * r)
        mag = k * (1 / g - 1 / gap0) / g**2 if d < delta else 0.0
        np.testing.assert_allclose(u[0], [-mag, 0.0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(u[1], [mag, 0.0], rtol=1e-12, atol=1e-15)
    # It grows without bound as the gap closes (up to the floor) and vanishes at delta.
    gaps = np.array([0.1, 0.01, 0.001])
    m = repulsion_magnitude(gaps, 0.2, 1.0, 0.2)
    assert np.all(np.diff(m) > 0) and m[-1] > 1e8
    assert repulsion_magnitude(np.array([0.2]), 0.2, 1.0, 0.2)[0] == 0.0


@pytest.mark.parametrize("compiled", [True, False])
def test_contact_pass_separates_overlapping_discs_and_stops_approach(rng, compiled):
    pos = rng.uniform(-3, 3, (300, 2))  # dense: many overlaps
    vel = rng.normal(size=(300, 2))
    radius = np.full(300, 0.1)
    before = pdist(pos)
    n_over = int((before < 0.2 * (1 - physics.CONTACT_RTOL)).sum())
    if compiled:
        cl = build_cell_list(pos, 0.6)
        contacts, left = physics.resolve_contacts(pos, vel, radius, cl, max_sweeps=200)
    else:
        contacts, left = physics.resolve_contacts_reference(pos, vel, radius, max_sweeps=200)
    assert contacts == n_over > 0
    assert left == 0
    assert pdist(pos).min() >= 0.2 * (1 - 1e-6)


def test_contact_pass_cancels_the_approach_speed_of_a_head_on_pair():
    pos = np.array([[0.0, 0.0], [0.35, 0.0]])
    vel = np.array([[1.0, 0.5], [-1.0, 0.0]])
    radius = np.full(2, 0.2)
    contacts, left = physics.resolve_contacts(pos, vel, radius, build_cell_list(pos, 0.6))
    assert (contacts, left) == (1, 0)
    np.testing.assert_allclose(pos[1] - pos[0], [0.4 * (1 + physics.CONTACT_SKIN), 0.0])
    np.testing.assert_allclose(vel, [[0.0, 0.5], [0.0, 0.0]])  # normal parts cancelled


def test_integration_respects_the_limits(rng):
    pos = np.zeros((500, 2))
    vel = rng.normal(size=(500, 2))
    u = rng.normal(scale=50, size=(500, 2))
    ref_pos, ref_vel = pos.copy(), vel.copy()
    physics.integrate(pos, vel, u, 0.05, 0.8, 3.0)
    physics.integrate_reference(ref_pos, ref_vel, u, 0.05, 0.8, 3.0)
    np.testing.assert_allclose(pos, ref_pos, atol=1e-15)
    np.testing.assert_allclose(vel, ref_vel, atol=1e-15)
    assert np.hypot(*vel.T).max() <= 0.8 * (1 + 1e-12)
    np.testing.assert_allclose(pos, vel * 0.05)  # semi-implicit: the new speed moves the robot
    assert math.isclose(np.hypot(*(vel - (ref_vel)).T).max(), 0.0, abs_tol=1e-15)


def test_the_gradient_skipped_deep_inside_or_far_outside_is_negligible(rng):
    # The compiled kernels return 0 where rho alone guarantees gamma phi^2 >= NEGLIGIBLE_ARG;
    # the exact gradient there (just past the threshold, where it is largest) is negligible.
    from swarmnav.control.robot import NEGLIGIBLE_ARG

    worst = 0.0
    for _ in range(40):
        s, t = rng.uniform(0.5, 20.0, 2)
        gamma = rng.uniform(0.5, 50.0)
        m = math.sqrt(NEGLIGIBLE_ARG / gamma)
        e = np.array([[rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3), s, t]])
        ang = rng.uniform(0, 2 * np.pi, 400)
        rho = np.concatenate((
            rng.uniform(0.9, 1.0, 200) * max(min(s, t) - m, 0.0),
            (max(s, t) + m) * rng.uniform(1.0, 1.1, 200),
        ))  # fmt: skip
        c, sn = math.cos(e[0, 2]), math.sin(e[0, 2])
        lx, ly = rho * np.cos(ang), rho * np.sin(ang)
        pos = np.column_stack((e[0, 0] + c * lx - sn * ly, e[0, 1] + sn * lx + c * ly))
        n = len(pos)
        zeros = np.zeros(1)
        u, _, _ = robot_control(
            pos, np.zeros((n, 2)), np.zeros(n, np.int64), np.full(n, 0.01), e, np.ones(1),
            zeros, np.full(1, gamma), np.full(1, 0.05), zeros,
        )  # fmt: skip
        exact = -potential_grad(pos, *e[0], gamma)
        peak = math.sqrt(2 * gamma / math.e)
        worst = max(worst, float(np.abs(u - exact).max()) / peak)
    assert worst < 1e-17


def test_vectorised_exp_is_within_two_ulps_of_libm(rng):
    # exp_batch replaces math.exp in the batched grad U; it must agree with libm to rounding,
    # over the arguments grad U gives it (-gamma phi^2 > -NEGLIGIBLE_ARG, with margin) and
    # down to its floor.
    import numba

    from swarmnav.control.robot_kernels import exp_batch

    @numba.njit
    def run(x):
        y = x.copy()
        exp_batch(len(y), y, np.empty(len(y), dtype=np.int64))
        return y

    x = np.concatenate(
        (
            np.linspace(-80.0, 0.0, 100_001),
            -rng.exponential(5.0, 50_000),
            rng.uniform(-708.0, 0.0, 50_000),
            [0.0, -1e-300, -0.5 * math.log(2)],
        )
    )
    ref = np.array([math.exp(v) for v in x])
    err = np.abs(run(x) - ref) / np.spacing(ref)
    assert err.max() <= 2.0
    # Below the floor (subnormal results), exp(-708): still < 4e-308.
    assert np.all(run(np.array([-708.5, -745.0, -1e4])) == run(np.array([-708.0]))[0])


def test_the_group_table_holds_each_setting_in_its_named_column():
    # The kernels read the table by the COL_* names: each must be the column group_table
    # writes that setting to, and together they fill the table.
    from swarmnav.control import robot_kernels as rk

    ellipses = np.array([[1.0, -2.0, 0.3, 1.5, 0.7], [4.0, 5.0, -1.1, 0.9, 0.8]])
    gains = {"k1": [2.0, 3.0], "k2": [0.5, 0.6], "gamma": [9.0, 4.0], "delta": [0.8, 0.9],
             "k_rep": [0.01, 0.02]}  # fmt: skip
    extra = {"k_return": [0.4, 0.0], "safety_rate": [0.5, 0.0], "safety_brake": [1.5, 2.5],
             "safety_margin": [0.05, 0.07]}  # fmt: skip
    t = rk.group_table(ellipses, **{k: np.array(v) for k, v in gains.items()},
                       **{k: np.array(v) for k, v in extra.items()})  # fmt: skip
    cols = [getattr(rk, n) for n in dir(rk) if n.startswith("COL_")]
    assert sorted(cols) == list(range(rk.TABLE_COLUMNS)) == list(range(t.shape[1]))
    for name, v in {**gains, **extra}.items():
        assert np.array_equal(t[:, getattr(rk, "COL_" + name.upper())], v), name
    np.testing.assert_array_equal(t[:, rk.COL_X], ellipses[:, 0])
    np.testing.assert_array_equal(t[:, rk.COL_Y], ellipses[:, 1])
    np.testing.assert_allclose(t[:, rk.COL_COS], np.cos(ellipses[:, 2]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(t[:, rk.COL_SIN], np.sin(ellipses[:, 2]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(t[:, rk.COL_WALL], 1.0 / np.sqrt(gains["gamma"]))
    np.testing.assert_array_equal(t[:, rk.COL_S], ellipses[:, 3])
    np.testing.assert_array_equal(t[:, rk.COL_T], ellipses[:, 4])
    # The squared radii between which grad U matters: around the semi-axes.
    lo, hi = ellipses[:, 3:].min(axis=1), ellipses[:, 3:].max(axis=1)
    assert np.all(t[:, rk.COL_INNER2] < lo**2) and np.all(t[:, rk.COL_OUTER2] > hi**2)
