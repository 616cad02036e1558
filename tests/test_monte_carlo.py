"""Monte Carlo uncertainty (paper eqs. 4-5) against closed forms, and determinism of the draws."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial.hermite_e import hermegauss

import softtwin as st
from softtwin.model.params import WN_FLOOR_FRACTION
from softtwin.model.uncertainty import sigma_at

SAMPLES = 4000


def closed_form_ess_moments(cfg, finger, speed, target):
    """Mean, std and the std's standard error of e_ss for the sampled linear finger.

    The final value theorem on theta/Omega with the grasp travel gives
    e_ss = target * (1 - wn_nom^2 / wn^2), wn = wn_nom + sigma_wn(v) c xi, xi ~ N(0, 1);
    its moments come from Gauss-Hermite quadrature, independent of the simulator.
    """
    f = cfg.fingers[finger]
    u = cfg.uncertainty
    sw = float(sigma_at(speed, u.speeds, u.sigma_wn)) * f.spread_scale
    x, wts = hermegauss(120)
    wts = wts / wts.sum()
    e = target * (1 - f.wn**2 / (f.wn + sw * x) ** 2)
    mean = np.sum(wts * e)
    var = np.sum(wts * (e - mean) ** 2)
    m4 = np.sum(wts * (e - mean) ** 4)
    se_std = np.sqrt((m4 / var**2 - 1) / (4 * SAMPLES)) * np.sqrt(var)
    return mean, np.sqrt(var), se_std


@pytest.mark.parametrize("speed", [np.pi / 3, 2 * np.pi])
@pytest.mark.parametrize("seed", [0, 1])
def test_sigma_ess_matches_closed_form(paper, speed, seed):
    mc = st.monte_carlo(paper, target=1.0, speed=speed, samples=SAMPLES, seed=seed)
    for i in range(paper.n_fingers):
        mean, sigma, se = closed_form_ess_moments(paper, i, speed, 1.0)
        assert abs(mc.sigma_ess[i] - sigma) < 4 * se
        assert abs(mc.mean_ess[i] - mean) < 4 * sigma / np.sqrt(SAMPLES)


def test_paper_figure4_spreads(paper):
    """The paper's Fig. 4: about 0.1 rad at low speed and about 0.05-0.06 rad at high speed."""
    low = st.monte_carlo(paper, target=1.0, speed=np.pi / 3, samples=SAMPLES, seed=7).sigma_ess
    high = st.monte_carlo(paper, target=1.0, speed=2 * np.pi, samples=SAMPLES, seed=7).sigma_ess
    assert np.all((low > 0.09) & (low < 0.13))
    assert np.all((high > 0.045) & (high < 0.07))


def test_simulated_and_final_value_errors_agree(paper):
    mc = st.monte_carlo(paper, target=1.0, speed=np.pi / 3, samples=2000, seed=3)
    assert mc.steady_state_error_fvt is not None
    np.testing.assert_allclose(mc.steady_state_error, mc.steady_state_error_fvt, atol=1e-3)
    # nonlinear stiffness has no closed form here
    nl = st.monte_carlo("nonlinear", target=1.0, speed=np.pi, samples=8, seed=0)
    assert nl.steady_state_error_fvt is None


def test_spread_falls_as_speed_rises(paper):
    med = {
        v: np.median(
            st.monte_carlo(paper, target=1.0, speed=v, samples=SAMPLES, seed=11).max_spread
        )
        for v in (np.pi / 12, np.pi / 3, 2 * np.pi)
    }
    assert med[2 * np.pi] < med[np.pi / 3] < med[np.pi / 12]


def test_max_spread_is_the_largest_finger_difference_over_time(paper):
    mc = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=50, seed=5, trajectories=True)
    traj = mc.trajectories
    expected = (traj.max(axis=1) - traj.min(axis=1)).max(axis=1)
    np.testing.assert_allclose(mc.max_spread, expected, rtol=0, atol=0)


def test_same_seed_same_bits(paper):
    a = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=300, seed=42)
    b = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=300, seed=42)
    c = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=300, seed=43)
    assert np.array_equal(a.steady_state_error, b.steady_state_error)
    assert np.array_equal(a.max_spread, b.max_spread)
    assert not np.array_equal(a.steady_state_error, c.steady_state_error)


def test_draws_do_not_depend_on_batch_size_chunks_or_threads(paper):
    big = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=2500, seed=9)
    small = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=10, seed=9)
    chunked = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=2500, seed=9, chunk_size=333)
    assert np.array_equal(big.steady_state_error[:10], small.steady_state_error)
    assert np.array_equal(big.steady_state_error, chunked.steady_state_error)
    assert np.array_equal(big.max_spread, chunked.max_spread)
    import numba

    n = numba.get_num_threads()
    try:
        st.set_num_threads(1)
        single = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=2500, seed=9)
    finally:
        st.set_num_threads(n)
    assert np.array_equal(big.steady_state_error, single.steady_state_error)


def test_simulate_with_seed_is_sample_zero(paper):
    run = st.simulate(paper, target=1.0, speed=np.pi, seed=21)
    mc = st.monte_carlo(paper, target=1.0, speed=np.pi, samples=3, seed=21, trajectories=True)
    np.testing.assert_array_equal(run.theta, mc.trajectories[0])
    nominal = st.simulate(paper, target=1.0, speed=np.pi, nominal=True)
    assert not np.array_equal(run.theta, nominal.theta)


def test_spread_table_interpolation(paper):
    u = paper.uncertainty
    v = np.array(u.speeds)
    np.testing.assert_allclose(sigma_at(v, u.speeds, u.sigma_wn), u.sigma_wn)
    mid = 0.5 * (v[0] + v[1])
    assert sigma_at(mid, u.speeds, u.sigma_zeta) == pytest.approx(0.5 * (0.12 + 0.1))
    # linear extrapolation below the first speed, constant above the last, never negative
    slope = (u.sigma_zeta[1] - u.sigma_zeta[0]) / (v[1] - v[0])
    low = np.pi / 12
    assert sigma_at(low, u.speeds, u.sigma_zeta) == pytest.approx(
        u.sigma_zeta[0] + slope * (low - v[0])
    )
    assert sigma_at(100.0, u.speeds, u.sigma_zeta) == pytest.approx(u.sigma_zeta[-1])
    assert sigma_at(0.0, [1.0, 2.0], [0.1, 0.5]) == 0.0


def test_draws_stay_positive(paper):
    """Huge spreads: the sampled zeta and wn are floored, never zero or negative.

    sigma_wn = 1 rad/s is about half the nominal wn (a draw below -1.8 sigma hits the floor) and
    still inside the config's RK4 stability bound, which refuses spreads whose fastest draw would
    make the step unstable.
    """
    cfg = paper.with_updates(
        {"uncertainty.sigma_wn": [1.0] * 6, "uncertainty.sigma_zeta": [2.0] * 6}
    )
    mc = st.monte_carlo(cfg, target=0.5, speed=np.pi, samples=500, seed=0, duration=15.0)
    assert np.all(mc.wn > 0) and np.all(mc.zeta_load > 0) and np.all(mc.zeta_unload > 0)
    floor = WN_FLOOR_FRACTION * np.array([f.resolved_wn for f in cfg.fingers])
    assert np.any(np.isclose(mc.wn, floor)), "no draw reached the floor: the test proves nothing"
    assert np.all(mc.wn >= floor * (1 - 1e-12))
    assert np.all(np.isfinite(mc.steady_state_error))


def test_seed_none_draws_fresh_entropy_and_nominal_is_explicit(paper):
    """Like numpy, seed=None means fresh entropy; the nominal twin is asked for by name."""
    a = st.monte_carlo(paper, target=1.0, speed=2 * np.pi, samples=64)
    b = st.monte_carlo(paper, target=1.0, speed=2 * np.pi, samples=64)
    assert np.all(a.sigma_ess > 0) and not np.array_equal(a.final_theta, b.final_theta)
    again = st.monte_carlo(paper, target=1.0, speed=2 * np.pi, samples=64, seed=a.seed)
    assert np.array_equal(again.final_theta, a.final_theta)  # the fresh seed is kept
    nominal = st.monte_carlo(paper, target=1.0, speed=2 * np.pi, samples=3, nominal=True)
    assert np.all(nominal.sigma_ess == 0)
    run = st.simulate(paper, target=1.0, speed=2 * np.pi, nominal=True)
    assert np.array_equal(nominal.final_theta[0], run.theta[:, -1])
    with pytest.raises(st.ConfigError, match="seed = 3: the nominal twin"):
        st.monte_carlo(paper, target=1.0, speed=2 * np.pi, samples=3, seed=3, nominal=True)
    with pytest.raises(st.ConfigError, match="nominal = 1"):
        st.simulate(paper, target=1.0, speed=2 * np.pi, nominal=1)


def test_public_calls_take_keywords_after_the_config(paper):
    with pytest.raises(TypeError):
        st.monte_carlo(paper, 1.0, 2 * np.pi)
    with pytest.raises(TypeError):
        st.simulate(paper, 1.0, 2 * np.pi)
    with pytest.raises(TypeError):
        st.transfer_function(paper, 0)


def test_the_module_functions_have_the_methods_keywords(paper):
    """simulate and monte_carlo take exactly the keyword-only parameters of the Gripper
    methods, with the same defaults (one signature, written out, no **kwargs)."""
    import inspect

    for fn, method in (
        (st.simulate, st.Gripper.simulate),
        (st.monte_carlo, st.Gripper.monte_carlo),
    ):
        outer = inspect.signature(fn).parameters
        inner = inspect.signature(method).parameters
        assert list(outer)[0] == "cfg" and list(inner)[0] == "self"
        assert all(p.kind is p.KEYWORD_ONLY for p in list(outer.values())[1:])
        assert [(p.name, p.default) for p in list(outer.values())[1:]] == [
            (p.name, p.default) for p in list(inner.values())[1:]
        ]


def test_every_result_has_plot_and_to_dict(paper):
    import json

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    mc = st.monte_carlo(paper, target=1.0, speed=2 * np.pi, samples=32, seed=0)
    run = st.simulate(paper, target=1.0, speed=2 * np.pi, seed=0)
    for res in (mc, run):
        assert isinstance(res.plot(), Figure)
        json.dumps(res.to_dict())
    d = mc.to_dict()
    assert d["sigma_ess"] == mc.sigma_ess.tolist() and d["samples"] == 32 and d["seed"] == 0
    assert not hasattr(mc, "summary")
    fig = Figure()
    ax = fig.add_subplot()
    assert mc.plot(ax=ax) is fig
