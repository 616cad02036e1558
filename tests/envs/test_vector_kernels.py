"""The compiled helpers of the vector env against their plain numpy references."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils import seeding

from softtwin.envs import kernels, settings
from softtwin.envs.batch import GripperBatch, RowGenerators
from softtwin.envs.kernels import (
    _prepare_inputs,
    _prepare_inputs_reference,
    _vector_step,
    _vector_step_reference,
)
from softtwin.envs.settings import make_settings


def _state(rng, n, f, p, settings):
    theta = rng.uniform(-0.1, 1.2 * settings.arrays.theta_max.max(), (n, f))
    omega = rng.normal(0.0, 0.6 * settings.omega_limit, (n, f))
    pressure = rng.uniform(-1.0, 1.1 * settings.arrays.max_pressure.max(), (n, p))
    theta[rng.random((n, f)) < 0.03] = np.nan
    omega[rng.random((n, f)) < 0.03] = np.inf
    pressure[rng.random((n, p)) < 0.03] = np.nan
    return theta, omega, pressure


def _step_case(s, n, seed, max_elapsed):
    """A random step's inputs for settings ``s``: states with NaN, infinite and too-fast rows,
    targets, actions, motor commands, cycles, elapsed steps, resetting rows, sensor noise (or
    none) and the reward weights."""
    f, p = s.n_fingers, s.n_pumps
    rng = np.random.default_rng(seed)
    theta, omega, pressure = _state(rng, n, f, p, s)
    target = rng.uniform(0.2, 1.0, (n, f))
    action = rng.uniform(-1, 1, (n, p))
    w_cmd = rng.uniform(-5, 5, (n, p, 1))
    cycles = rng.integers(0, 9, (n, f))
    elapsed = rng.integers(0, max_elapsed, n)
    resetting = rng.random(n) < 0.2
    if s.has_noise:
        noise_arr = rng.standard_normal((n, settings.NOISE_BLOCK, 2 * f + p))
        pos = rng.integers(0, settings.NOISE_BLOCK, n)
    else:
        noise_arr, pos = kernels._NO_NOISE, kernels._NO_POS
    weights = np.array([s.reward_weights[t] for t in settings.REWARD_TERMS])
    return (theta, omega, pressure, target, action, w_cmd, cycles, elapsed, resetting,
            noise_arr, pos, weights)  # fmt: skip


@pytest.mark.parametrize(
    "config, noise", [("paper", None), ("four-finger-two-pump", {"angle": 0.02, "pressure": 1.0})]
)
def test_vector_step_matches_numpy_reference(config, noise):
    s = make_settings(config, sensor_noise=noise)
    f, p, n = s.n_fingers, s.n_pumps, 777
    (theta, omega, pressure, target, action, w_cmd, cycles, elapsed, resetting, noise_arr, pos,
     weights) = _step_case(s, n, seed=3, max_elapsed=200)  # fmt: skip
    args = (
        theta,
        omega,
        pressure,
        target,
        action,
        s.arrays.max_pressure,
        s.omega_limit,
        weights,
        s.control_period,
    )
    ref = _vector_step_reference(
        *args,
        noise_arr,
        pos,
        s.noise_std,
        s.obs_low,
        s.obs_high,
        w_cmd,
        cycles,
        elapsed,
        200,
        resetting,
    )
    el, ps = elapsed.copy(), pos.copy()
    obs, values, flags, motor, cyc = kernels.StepArrays.empty(n, s.obs_size, p, f)
    done = np.empty(n, bool)
    n_done = _vector_step(
        *args,
        noise_arr,
        ps,
        s.noise_std,
        s.obs_low,
        s.obs_high,
        w_cmd,
        cycles,
        el,
        200,
        resetting,
        obs,
        values,
        flags,
        motor,
        cyc,
        done,
    )
    r_el, r_pos, r_obs, r_values, r_flags, r_motor, r_cyc, r_done = ref
    np.testing.assert_array_equal(el, r_el)
    np.testing.assert_array_equal(ps, r_pos)
    # sums over fingers may differ by an ulp between numpy's reduction and the loop
    np.testing.assert_allclose(values, r_values, rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(obs, r_obs, rtol=1e-6, atol=0)
    np.testing.assert_array_equal(flags, r_flags)
    np.testing.assert_array_equal(motor, r_motor)
    np.testing.assert_array_equal(cyc, r_cyc)
    np.testing.assert_array_equal(done, r_done)
    assert n_done == int(r_done.sum())
    assert flags[kernels.F_TERMINATED].any() and flags[kernels.F_TRUNCATED].any()
    assert resetting.any()  # every branch was taken


def test_prepare_inputs_matches_numpy_reference():
    s = make_settings("four-finger-two-pump", action_deadband=0.1)
    a = s.arrays
    rng = np.random.default_rng(5)
    n, p = 500, s.n_pumps
    action = rng.uniform(-1.5, 1.5, (n, p)).astype(np.float32)
    action[3, 1] = np.inf
    skip = rng.random(n) < 0.3
    for mask in (skip, kernels._NO_ROWS):
        clipped, w, g = np.empty((n, p)), np.empty((n, p, 1)), np.empty((n, p, 1))
        bad = _prepare_inputs(action, mask, a.max_speed, a.stroke, s.action_deadband, clipped, w, g)
        r_bad, r_clipped, r_w, r_g = _prepare_inputs_reference(
            action, mask, a.max_speed, a.stroke, s.action_deadband
        )
        assert bad == r_bad == -1
        np.testing.assert_array_equal(clipped, r_clipped)
        np.testing.assert_array_equal(w, r_w)
        np.testing.assert_array_equal(g, r_g)
    action[7, 0] = np.nan
    assert (
        _prepare_inputs(action, kernels._NO_ROWS, a.max_speed, a.stroke, 0.1, clipped, w, g) == 14
    )
    skip[:] = False
    skip[7] = True  # a row being reset ignores its action, NaN included
    assert _prepare_inputs(action, skip, a.max_speed, a.stroke, 0.1, clipped, w, g) == -1


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"target_per": "finger", "sensor_noise": {"velocity": 0.1}},
        {"domain_randomization": False},
    ],
)
def test_compiled_reset_draws_equal_per_row_numpy_draws(kwargs):
    """The draws of a reset through RowGenerators equal GripperBatch.reset's numpy calls, and
    leave every generator in the same state."""
    s = make_settings("four-finger-two-pump", **kwargs)
    n = 50
    rows = np.array([0, 3, 4, 17, 49])
    one, two = GripperBatch(s, n), GripperBatch(s, n)
    gens_a = RowGenerators([seeding.np_random(100 + i)[0] for i in range(n)])
    gens_b = [seeding.np_random(100 + i)[0] for i in range(n)]
    for _ in range(3):
        one.reset(rows, gens_a)
        two.reset(rows, [gens_b[i] for i in rows])
        np.testing.assert_array_equal(one.xi, two.xi)
        np.testing.assert_array_equal(one.target, two.target)
        if one._noise is not None:
            np.testing.assert_array_equal(one._noise, two._noise)
            np.testing.assert_array_equal(one._noise_pos, two._noise_pos)
    assert [g.random() for g in gens_a.rngs] == [g.random() for g in gens_b]


@pytest.mark.parametrize(
    "config, noise",
    [
        ("paper", None),
        ("paper", {"angle": 0.02, "pressure": 1.0}),
        ("four-finger-two-pump", None),
        ("four-finger-two-pump", {"angle": 0.02, "pressure": 1.0}),
    ],
)
def test_one_pass_step_equals_the_two_phase_loops_bit_for_bit(config, noise):
    """_vector_step (the vectorised loops, the sizes of the paper preset compiled in, or any
    sizes) against the two loops of the step that resets rows (_vector_rewards, then
    _vector_observe), every output compared bit for bit, over states with NaN, infinite,
    over-pressure and too-fast rows, with and without sensor noise. 641 grippers: two whole
    chunks of the lane loops and a partial one."""
    s = make_settings(config, sensor_noise=noise)
    f, p, n = s.n_fingers, s.n_pumps, 641
    (theta, omega, pressure, target, action, w_cmd, cycles, elapsed, resetting, noise_arr, pos,
     weights) = _step_case(s, n, seed=11, max_elapsed=60)  # fmt: skip
    phys = (theta, omega, pressure, target)
    rew = (action, s.arrays.max_pressure, s.omega_limit, weights, s.control_period)
    obs_args = (s.noise_std, s.obs_low, s.obs_high)
    results = []
    for one_pass in (True, False):
        el, ps = elapsed.copy(), pos.copy()
        out = kernels.StepArrays.empty(n, s.obs_size, p, f)
        for a in out:
            a.fill(7)  # a row left unwritten would show
        done = np.zeros(n, bool)
        if one_pass:
            n_done = _vector_step(
                *phys, *rew, noise_arr, ps, *obs_args, w_cmd, cycles, el, 50, resetting,
                *out, done,
            )  # fmt: skip
        else:
            kernels._vector_rewards(*phys, *rew, el, resetting, out.values, out.flags)
            n_done = kernels._vector_observe(
                *phys, noise_arr, ps, *obs_args, w_cmd, cycles, el, 50, s.control_period,
                resetting, *out, done,
            )  # fmt: skip
        results.append((n_done, el, ps, *out, done))
    for a, b in zip(*results):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes()
    flags = results[0][5]
    assert flags[kernels.F_TERMINATED].any() and flags[kernels.F_TRUNCATED].any()
    assert flags[kernels.F_UNSTABLE].any() and flags[kernels.F_OVER_PRESSURE].any()


def test_speed_table_lookup_is_numpy_interp_inside_and_the_documented_rule_outside():
    """The kernel's spread table (segment by segment) against numpy.interp at and between the
    table's speeds, the floored extrapolation below, the flat top above, and NaN."""
    from softtwin.engine.kernel import _sigma_rows, _table_slopes

    a = make_settings("paper").arrays
    tab_v, tab_z, tab_w = a.table_speed, a.table_sigma_zeta, a.table_sigma_wn
    rng = np.random.default_rng(5)
    v = np.concatenate(
        [
            tab_v,
            rng.uniform(tab_v[0], tab_v[-1], 300),
            np.nextafter(tab_v, np.inf),
            np.nextafter(tab_v, -np.inf),
            rng.uniform(0.0, tab_v[0], 40),
            [0.0, -1.0],
            rng.uniform(tab_v[-1], 3 * tab_v[-1], 40),
            [np.nan],
        ]
    )
    sz, sw = np.zeros(tab_v.size - 1), np.zeros(tab_v.size - 1)
    _table_slopes(tab_v, tab_z, sz)
    _table_slopes(tab_v, tab_w, sw)
    out_z, out_w = np.full(v.size, 9.0), np.full(v.size, 9.0)
    _sigma_rows(v, out_z, out_w, v.size, tab_v, tab_z, tab_w, sz, sw, np.zeros(v.size, np.uint64))
    for table, slope, out in ((tab_z, sz, out_z), (tab_w, sw, out_w)):
        inside = (v >= tab_v[0]) & (v < tab_v[-1])
        np.testing.assert_array_equal(out[inside], np.interp(v[inside], tab_v, table))
        below = v < tab_v[0]
        want = np.maximum(table[0] + slope[0] * (v[below] - tab_v[0]), 0.0)
        np.testing.assert_array_equal(out[below], want)
        np.testing.assert_array_equal(out[v >= tab_v[-1]], table[-1])
        assert np.isnan(out[-1])


def test_the_step_pool_hands_out_a_buffer_again_only_when_nothing_of_it_is_held():
    from softtwin.envs.kernels import StepArrayPool

    pool = StepArrayPool(16, 7, 1, 2)

    def address(arrays):
        return arrays.obs.__array_interface__["data"][0]

    first = pool.take()
    a0 = address(first)
    for hold in (
        lambda s: s,  # the tuple itself
        lambda s: s.obs,  # one of its arrays
        lambda s: s.obs[3],  # a view of one
        lambda s: s.values[0],  # a row of the values
        lambda s: s.cycles.reshape(-1),  # a reshaped one
    ):
        kept = hold(first)
        del first
        other = pool.take()
        assert address(other) != a0  # something of the first buffer is alive: another one
        del other, kept
        first = pool.take()
        assert address(first) == a0  # all released: the first buffer again


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_compiled_range_check_finds_the_first_entry_numpy_finds(dtype):
    from softtwin.envs.kernels import _first_outside

    rng = np.random.default_rng(5)
    limit = 1.0 + 1e-6
    for trial in range(60):
        a = rng.uniform(-1, 1, rng.integers(1, 300)).astype(dtype)
        for _ in range(rng.integers(0, 4)):
            a[rng.integers(a.size)] = rng.choice([np.nan, np.inf, -np.inf, 1.5, -1.0000011, 1.0])
        bad = np.flatnonzero(~(np.abs(a) <= dtype(limit)))
        assert _first_outside(a, limit) == (int(bad[0]) if bad.size else -1), trial
