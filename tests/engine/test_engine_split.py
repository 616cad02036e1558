"""The kernel's block ranges, the driver's thread split and the kernel's fast paths give the same
numbers as one whole call, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

import softtwin as st
from softtwin.config import load_config
from softtwin.engine import threads as engine_threads
from softtwin.engine.kernel import BLOCK, _rk4p, _rk4p_linear, rollout_blocks, rollout_kernel
from softtwin.engine.rollout import GripperState, advance, kernel_arguments
from softtwin.model.params import GripperArrays

FIELDS = ("theta", "omega", "phi", "pressure", "direction", "v_last", "cycles", "n_eff", "armed")


def _case(preset: str, n: int, n_t: int, shared: bool, seed: int = 7):
    a = GripperArrays.from_config(load_config(preset))
    rng = np.random.default_rng(seed)
    lead = 1 if shared else n
    # fill and empty twice (cycles, the motor stopping at the stroke's ends), random speeds
    sign = np.where((np.arange(n_t) // (n_t // 4)) % 2 == 0, 1.0, -1.0)
    w_cmd = rng.uniform(0.3, 1.0, (lead, a.n_pumps, n_t)) * sign * a.max_speed[None, :, None]
    goal = np.where(w_cmd > 0, a.stroke[None, :, None], 0.0)
    xi = rng.standard_normal((n, a.n_fingers, 2))
    return a, xi, w_cmd, goal


def _run(a, xi, w_cmd, goal, ranges, n_t, record=True):
    """Advance a fresh state in the given block ranges (None: one rollout_kernel call)."""
    n = xi.shape[0]
    state = GripperState.initial(n, a, n_eff=np.linspace(0.0, 30.0, a.n_fingers))
    max_spread = np.zeros(n)
    outs = tuple(np.full((n, m, n_t), np.nan) for m in (a.n_fingers, a.n_pumps, a.n_pumps))
    args = kernel_arguments(a, xi, state, w_cmd, goal, 0.05, 2, max_spread)
    if record:
        theta_out, p_out, w_out = outs
        args = args._replace(record=True, theta_out=theta_out, p_out=p_out, w_out=w_out)
    if ranges is None:
        rollout_kernel(*args)
    else:
        for lo, hi in ranges:
            rollout_blocks(lo, hi, *args)
    return state, max_spread, outs


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("preset", ["paper", "nonlinear"])
def test_block_ranges_match_one_call(preset, shared):
    n, n_t = 3 * BLOCK + 17, 320  # a partial last block; 16 s
    a, xi, w_cmd, goal = _case(preset, n, n_t, shared)
    whole = _run(a, xi, w_cmd, goal, None, n_t)
    n_blocks = -(-n // BLOCK)
    for ranges in ([(2, n_blocks), (0, 2)], [(0, 1), (1, 3), (3, n_blocks)]):
        part = _run(a, xi, w_cmd, goal, ranges, n_t)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(part[0], name), getattr(whole[0], name), name)
        np.testing.assert_array_equal(part[1], whole[1])
        for x, y in zip(part[2], whole[2]):
            np.testing.assert_array_equal(x, y)
    # the case exercises cycles and stops, and every step was recorded
    assert whole[0].cycles.sum() > 0 and abs(whole[0].phi).min() < 1e-12
    assert np.isfinite(whole[2][0]).all()


def test_a_range_leaves_the_other_samples_alone():
    n, n_t = 2 * BLOCK, 10
    a, xi, w_cmd, goal = _case("paper", n, n_t, shared=False)
    state, spread, outs = _run(a, xi, w_cmd, goal, [(1, 2)], n_t)
    assert (state.theta[:BLOCK] == 0).all() and (state.phi[:BLOCK] == 0).all()
    assert np.isnan(outs[0][:BLOCK]).all() and (spread[:BLOCK] == 0).all()
    assert (state.phi[BLOCK:] != 0).any()


def test_untracked_spread_changes_nothing_else():
    n, n_t = BLOCK + 5, 30
    a, xi, w_cmd, goal = _case("paper", n, n_t, shared=False)
    tracked = GripperState.initial(n, a)
    untracked = GripperState.initial(n, a)
    ms = np.zeros(n)
    rollout_kernel(*kernel_arguments(a, xi, tracked, w_cmd, goal, 0.05, 2, ms))
    rollout_kernel(*kernel_arguments(a, xi, untracked, w_cmd, goal, 0.05, 2, np.zeros(0)))
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(tracked, name), getattr(untracked, name))
    assert ms.max() > 0.0
    # advance accepts an empty max_spread too, on both backends
    for backend in ("numba", "numpy"):
        st_ = GripperState.initial(n, a)
        out = advance(a, xi, st_, w_cmd, goal, 0.05, 2, max_spread=np.zeros(0), backend=backend)
        assert out[3].shape == (0,)
        np.testing.assert_allclose(st_.theta, tracked.theta, rtol=1e-12, atol=1e-12)


def test_thread_split_matches_one_thread():
    n, n_t = 8 * BLOCK + 3, 12
    a, xi, w_cmd, goal = _case("nonlinear", n, n_t, shared=False)
    before = engine_threads.get_num_threads()
    results = []
    try:
        for threads in (1, 2):
            st.set_num_threads(threads)
            assert (engine_threads.split_bounds(n, n_t) is None) == (threads == 1)
            state = GripperState.initial(n, a)
            out = advance(a, xi, state, w_cmd, goal, 0.05, 2, record=True)
            results.append((state, out))
    finally:
        st.set_num_threads(before)
    (s1, o1), (s2, o2) = results
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(s1, name), getattr(s2, name))
    for x, y in zip(o1, o2):
        np.testing.assert_array_equal(x, y)


finite = hs.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    th=finite,
    om=finite,
    u=hs.floats(1e-4, 0.1),
    p0=hs.floats(0.0, 150.0),
    pm=hs.floats(0.0, 150.0),
    p1=hs.floats(0.0, 150.0),
    a0=hs.floats(0.0, 1.0),
    c=hs.floats(0.0, 10.0),
    k=hs.floats(0.0, 20.0),
)
def test_linear_rk4_step_is_the_general_one_bit_for_bit(th, om, u, p0, pm, p1, a0, c, k):
    assert _rk4p_linear(th, om, u, p0, pm, p1, a0, c, k) == _rk4p(
        th, om, u, p0, pm, p1, a0, c, k, 0.0, 0.0
    )


def test_parallel_regions_one_at_a_time_and_not_in_a_fork(monkeypatch):
    before = engine_threads.get_num_threads()
    try:
        st.set_num_threads(1)
        assert not engine_threads.parallel_region_begin()  # one thread: never
        st.set_num_threads(2)
        assert engine_threads.parallel_region_begin()
        try:
            assert not engine_threads.parallel_region_begin()  # another caller meanwhile: refused
        finally:
            engine_threads.parallel_region_end()
        monkeypatch.setattr(
            engine_threads, "_region_pid", -1
        )  # as if forked after the first region
        assert not engine_threads.parallel_region_begin()
    finally:
        st.set_num_threads(before)


@pytest.mark.parametrize("preset", ["paper", "nonlinear", "three-finger"])
def test_kernel_spread_table_is_the_references_interpolation_bit_for_bit(preset):
    """The kernel's look-up of the sampled spreads equals model.uncertainty.sigma_at (numpy's
    interp inside the table, the linear extrapolation floored at 0 below it, flat above), at
    random speeds, at the table's speeds and next to them."""
    from softtwin.engine.kernel import _sigma_rows, _table_slopes
    from softtwin.model.uncertainty import sigma_at

    a = GripperArrays.from_config(load_config(preset))
    tv, tz, tw = a.table_speed, a.table_sigma_zeta, a.table_sigma_wn
    rng = np.random.default_rng(0)
    v = np.concatenate(
        [
            rng.uniform(0.0, 1.5 * tv[-1], 4000),
            tv,
            np.nextafter(tv, 0.0),
            np.nextafter(tv, np.inf),
            [0.0],
        ]
    )
    n = v.size
    out_z, out_w, idx = np.empty(n), np.empty(n), np.empty(n, dtype=np.uint64)
    slope_z, slope_w = np.zeros(max(tv.size - 1, 1)), np.zeros(max(tv.size - 1, 1))
    _table_slopes(tv, tz, slope_z)
    _table_slopes(tv, tw, slope_w)
    _sigma_rows(v, out_z, out_w, n, tv, tz, tw, slope_z, slope_w, idx)
    np.testing.assert_array_equal(out_z, sigma_at(v, tv, tz))
    np.testing.assert_array_equal(out_w, sigma_at(v, tv, tw))


def test_a_grasp_split_over_threads_matches_one_thread():
    """The contact kernel split over two threads (600 grippers: five blocks, two ranges) gives
    the outcomes and forces of one thread, bit for bit."""
    from softtwin.grasp import grasp_success

    paper = load_config("paper")
    obj = dict(kind="cylinder", radius=0.03, mass=0.065)
    before = engine_threads.get_num_threads()
    runs = []
    try:
        for threads in (1, 2):
            st.set_num_threads(threads)
            assert (engine_threads.split_bounds(600, 100) is None) == (threads == 1)
            runs.append(grasp_success(paper, obj=obj, speed=np.pi / 3, samples=600, seed=4))
    finally:
        st.set_num_threads(before)
    one, two = runs
    np.testing.assert_array_equal(one.outcome, two.outcome)
    np.testing.assert_array_equal(one.force_max, two.force_max)
    np.testing.assert_array_equal(one.lift_z, two.lift_z)
    assert len(set(one.outcome.tolist())) > 1  # held and failed grasps both occur
