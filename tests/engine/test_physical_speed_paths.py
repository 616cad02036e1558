"""The physical kernel's fast paths give every sample the same bits however the batch is
grouped: lane width (vector body and scalar remainder of the lane loops), sample ranges and
the last, partial group (engine/physical.py, physical_run)."""

from __future__ import annotations

import numpy as np
import pytest

from softtwin.config import load_config
from softtwin.engine.physical import LANES, PhysicalState, _args, physical_run
from softtwin.model.mechanics import PhysicalArrays


def _case(regulator: bool):
    updates = {"physical.material.recovery_time": 3.0}
    if regulator:
        updates |= {"pumps.0.source": "regulator", "pumps.0.tau": 0.05,
                    "pumps.0.rate_limit": 400.0}  # fmt: skip
    pa = PhysicalArrays.from_config(load_config("pneumatic").with_updates(updates))
    n_s, n_t, dt = 37, 160, 0.01
    t = dt * np.arange(n_t)
    w = np.where(t < 0.9, 6.0, np.where(t < 1.2, 0.0, -4.0))
    u = np.minimum(np.cumsum(10.9 * w * dt).clip(0), 120.0) if regulator else w
    u = np.broadcast_to(u, (n_s, 1, n_t)) * (1.0 + 0.01 * np.arange(n_s))[:, None, None]
    goal = np.where(u >= 0, 28.0, 0.0)
    rng = np.random.default_rng(11)
    xi = rng.standard_normal((n_s, 2, 2))
    hold = np.full((n_s, 2), np.inf)
    hold[::5, 0] = 0.35  # some samples have a blocked finger
    gain = 1.0 + 0.05 * rng.standard_normal((n_s, 2))
    return pa, np.ascontiguousarray(u), np.ascontiguousarray(goal), xi, hold, gain, dt


def _run(case, pieces, lanes):
    pa, u, goal, xi, hold, gain, dt = case
    n_s, n_t = u.shape[0], u.shape[2]
    state = PhysicalState.initial(n_s, pa)
    rec = [np.zeros((n_s, 2, n_t)), np.zeros((n_s, 2, n_t)), np.zeros((n_s, 1, n_t)),
           np.zeros((n_s, 1, n_t))]  # fmt: skip
    pp, fp, glob, tab = _args(pa)
    for lo, hi in pieces:
        physical_run(pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold, gain, dt,
                     2, True, *rec, state.spread, lo, hi, lanes)  # fmt: skip
    return state, rec


@pytest.mark.parametrize("regulator", [False, True])
def test_lane_width_and_ranges_leave_every_sample_bit_identical(regulator):
    case = _case(regulator)
    n_s = case[1].shape[0]
    ref_state, ref_rec = _run(case, [(0, n_s)], LANES)
    assert np.ptp(ref_state.finger[:, :, 1]) > 0.05  # the samples differ: a real comparison
    # widths that leave scalar remainders (37 = 9 x 4 + 1), one lane (all scalar), and ranges
    # cut at odd places, run in a different order
    for lanes, pieces in ((1, [(0, n_s)]), (5, [(0, n_s)]), (8, [(13, 37), (0, 13)]),
                          (LANES, [(30, 37), (0, 3), (3, 30)])):  # fmt: skip
        state, rec = _run(case, pieces, lanes)
        np.testing.assert_array_equal(state.finger, ref_state.finger)
        np.testing.assert_array_equal(state.pump, ref_state.pump)
        np.testing.assert_array_equal(state.spread, ref_state.spread)
        for x, y in zip(rec, ref_rec):
            np.testing.assert_array_equal(x, y)


def test_compiled_static_law_matches_the_plain_python_one():
    from softtwin.model.mechanics import (
        _static_pressure_reference,
        static_angle,
        static_pressure,
    )

    cfg = load_config("pneumatic").with_updates({"physical.material.mullins_cyclic": 0.03})
    pa = PhysicalArrays.from_config(cfg)
    tmax = float(pa.col("theta_max")[0])
    for memory, cyclic in ((0.0, 0.0), (0.6, 0.004), (2.5, 0.02)):
        for theta in np.linspace(0.0, tmax, 23):
            want = _static_pressure_reference(pa, 0, theta, memory, cyclic)
            got = static_pressure(pa, 0, theta, memory, cyclic)
            assert abs(got - want) <= 1e-12 * max(abs(want), 1.0)
        # the inverse against a bisection of the plain law
        for p in (5.0, 40.0, 90.0):
            lo, hi = 0.0, tmax
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if _static_pressure_reference(pa, 0, mid, memory, cyclic) <= p:
                    lo = mid
                else:
                    hi = mid
            assert abs(static_angle(pa, 0, p, memory, cyclic) - 0.5 * (lo + hi)) <= 1e-12


def test_far_lanes_gathers_the_flagged_lanes_in_order():
    from softtwin.engine.physical import _far_lanes

    rng = np.random.default_rng(2)
    for lanes in (1, 5, LANES):
        for share in (0.0, 0.1, 0.5, 1.0):
            fl = (rng.random(lanes) < share) * rng.integers(1, 4, lanes)
            idx = np.full(lanes, -1, dtype=np.int64)
            n_far = _far_lanes(fl, idx, lanes)
            assert n_far == np.count_nonzero(fl)
            np.testing.assert_array_equal(idx[:n_far], np.flatnonzero(fl))
