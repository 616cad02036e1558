"""The vector step's reward phase (grippers in columns) against the one-gripper form."""

from __future__ import annotations

import numpy as np
import pytest

from softtwin.envs.kernels import (
    FLAG_ROWS,
    VALUE_ROWS,
    _reward_row,
    _vector_rewards,
)


def _batch(n, f, p, rng):
    theta = rng.uniform(-0.2, 2.0, (n, f))
    omega = rng.uniform(-30.0, 30.0, (n, f))
    pressure = rng.uniform(0.0, 160.0, (n, p))
    # non-finite states in some rows (the unstable and NaN paths)
    theta[rng.random((n, f)) < 0.05] = np.nan
    omega[rng.random((n, f)) < 0.03] = np.inf
    pressure[rng.random((n, p)) < 0.03] = np.nan
    target = rng.uniform(0.0, 1.5, (n, f))
    action = rng.uniform(-1.0, 1.0, (n, p))
    return theta, omega, pressure, target, action


@pytest.mark.parametrize("f, p", [(2, 1), (3, 1), (4, 2), (1, 1)])
def test_columns_equal_rows_bit_for_bit(f, p):
    rng = np.random.default_rng(f * 10 + p)
    n = 700
    theta, omega, pressure, target, action = _batch(n, f, p, rng)
    max_pressure = np.full(p, 150.0)
    weights = np.array([1.0, 0.5, 0.01, 10.0, 100.0])
    omega_limit, dt = 20.0, 0.05
    elapsed = np.arange(n, dtype=np.int64)
    resetting = rng.random(n) < 0.1
    values = np.full((len(VALUE_ROWS), n), 7.0)
    flags = np.ones((len(FLAG_ROWS), n), dtype=bool)
    _vector_rewards(
        theta,
        omega,
        pressure,
        target,
        action,
        max_pressure,
        omega_limit,
        weights,
        dt,
        elapsed,
        resetting,
        values,
        flags,
    )
    np.testing.assert_array_equal(elapsed, np.arange(n) + 1)
    assert (
        flags[FLAG_ROWS.index("unstable")].any() and flags[FLAG_ROWS.index("over_pressure")].any()
    )
    rows = [VALUE_ROWS.index(f"reward_{t}") for t in ("tracking", "spread", "effort")]
    rows += [VALUE_ROWS.index(k) for k in ("reward_over_pressure", "reward_unstable")]
    for r in range(n):
        t0, t1, t2, t3, t4, e, spread, o, bad = _reward_row(
            theta, omega, pressure, target, action, r, max_pressure, omega_limit, weights, dt
        )
        if resetting[r]:
            want = np.zeros(len(VALUE_ROWS))
            want[VALUE_ROWS.index("time")] = 7.0
            got = values[:, r]
            assert np.array_equal(got, want)
            assert not flags[FLAG_ROWS.index("terminated"), r]
            continue
        terms = np.array([t0, t1, t2, t3, t4])
        got = values[rows, r]
        # equal bits, signed zeros included
        assert np.array_equal(got.view(np.int64), terms.view(np.int64)), r
        assert values[VALUE_ROWS.index("reward"), r] == t0 + t1 + t2 + t3 + t4
        assert values[VALUE_ROWS.index("tracking_error"), r] == e
        assert values[VALUE_ROWS.index("spread"), r] == spread
        assert flags[FLAG_ROWS.index("over_pressure"), r] == o
        assert flags[FLAG_ROWS.index("unstable"), r] == bad
        assert flags[FLAG_ROWS.index("terminated"), r] == (o or bad)
