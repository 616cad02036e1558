"""The exact (zero-order hold) path: expm, solve_ivp at rtol = atol = 1e-12, its numpy twin, RK4."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import softtwin as st
from softtwin.engine import threads
from softtwin.engine.rollout import GripperState, advance
from softtwin.engine.zoh import exact_supported, transition
from softtwin.model.params import GripperArrays
from softtwin.model.uncertainty import sigma_at


@pytest.mark.parametrize("zeta", [0.05, 0.7, 1.0, 1.6])
def test_transition_is_the_matrix_exponential(zeta):
    wn = 1.9
    c, k = 2 * zeta * wn, wn * wn
    for d in (0.0, 1e-4, 0.01, 0.37, 3.0):
        ref = expm(np.array([[0.0, 1.0], [-k, -c]]) * d)
        got = np.array(transition(c, k, d)).reshape(2, 2)
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)


def _run(cfg, xi, w, goal, integrator, backend="numba", record=True):
    arrays = GripperArrays.from_config(cfg)
    state = GripperState.initial(xi.shape[0], arrays)
    spread = np.zeros(xi.shape[0])
    th, p, wo, _ = advance(
        arrays,
        xi,
        state,
        w,
        goal,
        cfg.dt,
        cfg.substeps,
        record=record,
        max_spread=spread,
        backend=backend,
        integrator=integrator,
    )
    return state, th, p, wo, spread


def _grasp_release(cfg, speed, n_load, n_rest, travel):
    """Load at ``speed`` to ``travel`` (the motor stops inside a step), rest, unload to 0."""
    n = 2 * (n_load + n_rest)
    w = np.zeros((1, 1, n))
    goal = np.zeros((1, 1, n))
    w[0, 0, :n_load] = speed
    goal[0, 0, : n_load + n_rest] = travel
    w[0, 0, n_load + n_rest : n_load + n_rest + n_load] = -speed
    return w, goal


def _ode_reference(cfg, xi_s, speed, travel, t_switch, t_end, t_eval):
    """solve_ivp (rtol = atol = 1e-12) of every finger under the grasp-and-release command,
    the parameters of each phase (load, then unload from ``t_switch``) from the same tables."""
    a = GripperArrays.from_config(cfg)
    out = []
    t_stop = travel / speed
    for i in range(cfg.n_fingers):
        sz = sigma_at(np.array([speed]), a.table_speed, a.table_sigma_zeta)[0]
        sw = sigma_at(np.array([speed]), a.table_speed, a.table_sigma_wn)[0]
        c_i = a.spread_scale[i]
        wn = a.wn_nom[i] + sw * c_i * xi_s[i, 1]
        a0 = a.wn_nom[i] ** 2 * a.gain[i]
        B = a.B[a.pump_of[i]]

        def pressure(t):
            if t < t_switch:
                return B * speed * min(t, t_stop)
            return B * max(travel - speed * (t - t_switch), 0.0)

        def rhs(t, y, zeta):
            return [y[1], a0 * pressure(t) - 2 * zeta * wn * y[1] - wn * wn * y[0]]

        pieces = []
        y0 = [0.0, 0.0]
        t_unload_stop = t_switch + t_stop
        bounds = [0.0, t_stop, t_switch, t_unload_stop, t_end]
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            z_nom = a.zeta_load[i] if lo < t_switch else a.zeta_unload[i]
            zeta = z_nom + sz * c_i * xi_s[i, 0]
            te = t_eval[(t_eval >= lo) & (t_eval < hi)]
            sol = solve_ivp(
                rhs,
                (lo, hi),
                y0,
                args=(zeta,),
                t_eval=np.append(te, hi),
                rtol=1e-12,
                atol=1e-12,
                method="DOP853",
            )
            pieces.append(sol.y[0, :-1])
            y0 = sol.y[:, -1]
        out.append(np.concatenate(pieces))
    return np.array(out)


def test_exact_path_matches_solve_ivp_to_1e_9_rad(paper_dict, write_config):
    paper_dict["softening"]["d_inf"] = 0.0  # the unloading completes a cycle: no softening
    paper = st.load_config(write_config(paper_dict))
    speed = 2 * np.pi
    travel = 7.3037  # the motor stops inside a step, at a time no grid point hits
    n_load = int(np.ceil(travel / speed / paper.dt))
    n_rest = 400
    w, goal = _grasp_release(paper, speed, n_load, n_rest, travel)
    xi = np.array([[[0.8, -1.1], [-0.4, 0.6]]])
    state, th, p, _, _ = _run(paper, xi, w, goal, "exact")
    n = w.shape[2]
    t = np.arange(n) * paper.dt
    ref = _ode_reference(paper, xi[0], speed, travel, (n_load + n_rest) * paper.dt, n * paper.dt, t)
    # up to the first crossing of the lower stop (which the ODE does not model)
    end = int(np.argmax(np.any(ref < 0.0, axis=0)))
    assert end > n_load + n_rest + n_load  # load, rest and the whole unloading are compared
    err = np.max(np.abs(th[0, :, :end] - ref[:, :end]))
    assert err < 1e-9, err
    # the pressure returns to 0 and the fingers were unloaded with zeta_unload
    assert p[0, 0, -1] == pytest.approx(0.0, abs=1e-12)


def test_rk4_path_stays_within_its_error_of_the_exact_one(paper):
    """The paper preset's RK4 (2 substeps of 5 ms) against the exact steps over a grasp and a
    hold: a global error of a few 1e-11 rad (docs/performance.md), far below the model's
    spread. (Once a finger reaches a stop the two differ more: RK4 clamps at its substeps'
    ends, the exact path at the output steps'.)"""
    speed = 2 * np.pi
    travel = 7.3037
    w, goal = _grasp_release(paper, speed, 117, 400, travel)
    w, goal = w[..., :517].copy(), goal[..., :517].copy()
    xi = np.random.default_rng(4).standard_normal((300, 2, 2))
    _, th_exact, _, _, _ = _run(paper, xi, w, goal, "exact")
    _, th_rk4, _, _, _ = _run(paper, xi, w, goal, "rk4")
    err = np.max(np.abs(th_exact - th_rk4))
    assert 1e-14 < err < 1e-9, err


def _mixed_commands(n_s, n_t, rng):
    """Per-sample commands: speeds changing every few steps, both directions, goals reached
    inside steps, the stroke's end and the pump's pressure limit."""
    w = np.repeat(rng.uniform(-2 * np.pi, 2 * np.pi, (n_s, 1, n_t // 20)), 20, axis=2)
    goal = np.where(w > 0, 40.0, 0.0)  # beyond the stroke: the stroke's end stops the motor
    return np.ascontiguousarray(w), np.ascontiguousarray(goal)


@pytest.mark.parametrize("shared", [True, False])
def test_compiled_exact_path_equals_its_numpy_twin(paper_dict, write_config, shared):
    d = paper_dict
    d["pumps"][0]["max_pressure"] = 100.0  # reached: the pressure's limit splits steps
    d["fingers"][0]["theta_max"] = 0.9  # the upper stop is touched
    d["softening"]["cycle_threshold"] = 0.1  # cycles complete and soften the fingers
    cfg = st.load_config(write_config(d))
    rng = np.random.default_rng(7)
    n_s, n_t = 37, 600
    xi = rng.standard_normal((n_s, 2, 2))
    if shared:
        w, goal = _grasp_release(cfg, 2 * np.pi, 150, 150, 11.0)
    else:
        w, goal = _mixed_commands(n_s, n_t, rng)
    a = _run(cfg, xi, w, goal, "exact", "numba")
    b = _run(cfg, xi, w, goal, "exact", "numpy")
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-11)
    for name in ("theta", "omega", "phi", "pressure", "n_eff"):
        np.testing.assert_allclose(getattr(a[0], name), getattr(b[0], name), rtol=0, atol=1e-11)
    for name in ("cycles", "armed", "direction"):
        np.testing.assert_array_equal(getattr(a[0], name), getattr(b[0], name))
    assert a[0].cycles.sum() > 0  # the test went through cycle counting
    assert np.any(a[1][:, 0] == 0.9)  # and through the upper stop


def test_monte_carlo_exact_agrees_with_rk4_and_covers_only_linear_grippers(paper):
    kw = dict(target=1.0, speed=2 * np.pi, samples=300, seed=5)
    rk4 = st.monte_carlo(paper, **kw)
    exact = st.monte_carlo(paper, integrator="exact", **kw)
    np.testing.assert_allclose(exact.final_theta, rk4.final_theta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(exact.max_spread, rk4.max_spread, rtol=0, atol=1e-9)
    assert not np.array_equal(exact.final_theta, rk4.final_theta)  # another integrator ran
    nonlinear = st.load_config("nonlinear")
    a = GripperArrays.from_config(nonlinear)
    from softtwin.engine.rollout import _params

    (_, fpar, ppar, _, spar), _ = _params(a)
    assert not exact_supported(fpar, ppar, spar)
    kw["speed"] = np.pi
    np.testing.assert_array_equal(
        st.monte_carlo(nonlinear, integrator="exact", **kw).final_theta,
        st.monte_carlo(nonlinear, **kw).final_theta,
    )
    with pytest.raises(st.ConfigError, match="integrator = 'euler'"):
        st.monte_carlo(paper, integrator="euler", **kw)


def test_exact_results_do_not_depend_on_the_split(paper):
    before = threads.get_num_threads()
    try:
        threads.set_num_threads(2)
        kw = dict(target=1.0, speed=np.pi, samples=1000, seed=2, integrator="exact")
        split = st.monte_carlo(paper, **kw)
        with threads.serial():
            one = st.monte_carlo(paper, **kw)
    finally:
        threads.set_num_threads(before)
    np.testing.assert_array_equal(split.final_theta, one.final_theta)
    np.testing.assert_array_equal(split.max_spread, one.max_spread)
