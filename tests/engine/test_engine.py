"""The integrator against independent oracles (python-control, solve_ivp) and its numpy twin."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import softtwin as st
from softtwin.engine.rollout import GripperState, advance
from softtwin.model.params import GripperArrays
from softtwin.model.pump import travel_for_target

LINEAR_PRESETS = ["paper", "three-finger", "four-finger-two-pump"]


def exact_input_response(cfg, finger, t_out, t_stop, speed):
    """control.forced_response of the exposed transfer function for w = speed on [0, t_stop)."""
    num, den = st.transfer_function(cfg, finger=finger)
    sys = control.tf(num, den)
    # python-control needs an even grid and holds the input first-order: on a grid 40 times
    # finer the stop instant's interval misplaces at most speed * h / 2 rad of travel
    fine = np.linspace(0.0, t_out[-1], 40 * (len(t_out) - 1) + 1)
    u = np.where(fine < t_stop, speed, 0.0)
    resp = control.forced_response(sys, T=fine, U=u)
    return np.interp(t_out, resp.time, np.ravel(resp.outputs))


@pytest.mark.parametrize("preset", LINEAR_PRESETS)
@pytest.mark.parametrize("speed", [np.pi / 3, np.pi, 2 * np.pi])
def test_nominal_grasp_matches_python_control(preset, speed):
    cfg = st.load_config(preset)
    run = st.simulate(cfg, target=1.0, speed=speed, nominal=True)
    arrays = GripperArrays.from_config(cfg)
    for i in range(cfg.n_fingers):
        travel = 1.0 / (arrays.gain[i] * arrays.B[arrays.pump_of[i]])
        ref = exact_input_response(cfg, i, run.t, travel / speed, speed)
        assert np.max(np.abs(run.theta[i] - ref)) < 1e-3


def test_speed_profile_matches_python_control(paper):
    """An arbitrary non-negative profile, zero-order hold per step."""
    dt = paper.dt
    n = 1500
    k = np.arange(n)
    w = 1.2 + 1.2 * np.sin(2 * np.pi * k * dt / 4.0)  # 9.6 rad of travel, inside the stroke
    w[k * dt > 8.0] = 0.0
    run = st.simulate(paper, motor_speed=w[None, :], nominal=True)
    np.testing.assert_allclose(run.motor_speed[0, :-1], w)
    for i in range(paper.n_fingers):
        sys = control.tf(*st.transfer_function(paper, finger=i))
        reps = 40
        fine_t = np.arange(n * reps + 1) * dt / reps
        fine_u = np.append(np.repeat(w, reps), 0.0)
        resp = control.forced_response(sys, T=fine_t, U=fine_u)
        ref = np.interp(run.t, resp.time, np.ravel(resp.outputs))
        assert np.max(np.abs(run.theta[i] - ref)) < 1e-3


def finger_rhs(cfg, finger, speed, t_stop):
    f = cfg.fingers[finger]
    pump = cfg.pumps[f.pump]
    wn = f.resolved_wn

    def acc(t, th, om):
        p = pump.B * speed * min(t, t_stop)
        return (
            wn**2 * f.G * p
            - 2 * f.zeta_load * wn * om
            - wn**2 * th * (1 + f.k2 * th + f.k3 * th**2)
        )

    return acc


def test_nonlinear_stiffness_matches_solve_ivp():
    cfg = st.load_config("nonlinear")
    speed, target = 2 * np.pi, 1.3
    run = st.simulate(cfg, target=target, speed=speed, duration=12.0, nominal=True)
    a = GripperArrays.from_config(cfg)
    travel = travel_for_target(a, target)[0]
    # the stiffening is large enough to matter: the plan needs well over the linear law's travel
    assert travel > 1.1 * target / (a.gain.mean() * a.B[0])
    for i in range(cfg.n_fingers):
        t_stop = travel / speed
        acc = finger_rhs(cfg, i, speed, t_stop)
        sol = solve_ivp(
            lambda t, y: [y[1], acc(t, y[0], y[1])],
            (0, run.t[-1]),
            [0.0, 0.0],
            t_eval=run.t,
            rtol=1e-11,
            atol=1e-12,
            method="DOP853",
            max_step=0.01,
        )
        assert np.max(np.abs(run.theta[i] - sol.y[0])) < 1e-4


def test_hard_stop_matches_event_driven_solve_ivp(paper):
    """Pressed past theta_max the finger sits on the stop, and leaves it when the pump deflates."""
    cfg = paper.with_updates({"fingers.0.theta_max": 1.02, "fingers.1.theta_max": 1.02})
    dt = cfg.dt
    w = np.concatenate(
        [np.full(150, 2 * np.pi), np.zeros(400), np.full(100, -2 * np.pi), np.zeros(400)]
    )
    run = st.simulate(cfg, motor_speed=w[None, :], nominal=True)
    grid_t = np.arange(len(w) + 1) * dt
    travel = np.concatenate([[0.0], np.cumsum(w) * dt])
    f0, b = cfg.fingers[0], cfg.pumps[0].B
    wn, theta_max = f0.resolved_wn, f0.theta_max

    def acc(t, th, om):
        k = min(int(t / dt), len(w) - 1)
        moving = np.nonzero(w[: k + 1])[0]
        zeta = f0.zeta_unload if len(moving) and w[moving[-1]] < 0 else f0.zeta_load
        p = b * np.interp(t, grid_t, travel)
        return wn**2 * f0.G * p - 2 * zeta * wn * om - wn**2 * th

    def hit(t, y):
        return y[0] - theta_max

    hit.terminal, hit.direction = True, 1
    t_end = grid_t[-1]
    # phase 1: free until the stop is hit
    s1 = solve_ivp(
        lambda t, y: [y[1], acc(t, *y)],
        (0, t_end),
        [0.0, 0.0],
        events=hit,
        rtol=1e-10,
        atol=1e-12,
        max_step=dt / 2,
        dense_output=True,
    )
    t_hit = s1.t[-1]
    # phase 2: held while the net push into the stop is positive
    fine = np.linspace(t_hit, t_end, 200001)
    push = np.array([acc(tt, theta_max, 0.0) for tt in fine])
    t_leave = fine[np.argmax(push < 0)]
    assert t_hit < 3.0 and 5.5 < t_leave < 6.5  # hits while inflating, leaves while deflating
    # phase 3: free again
    s3 = solve_ivp(
        lambda t, y: [y[1], acc(t, *y)],
        (t_leave, t_end),
        [theta_max, 0.0],
        rtol=1e-10,
        atol=1e-12,
        max_step=dt / 2,
        dense_output=True,
    )
    tt = run.t
    ref = np.where(
        tt < t_hit,
        s1.sol(np.minimum(tt, t_hit))[0],
        np.where(tt < t_leave, theta_max, s3.sol(np.maximum(tt, t_leave))[0]),
    )
    sat = run.theta[0] >= theta_max - 1e-12
    assert sat.sum() > 300  # it really sat on the stop
    assert np.max(np.abs(run.theta[0] - ref)) < 5e-3


def random_case(rng, n_samples=7, n_steps=600, linear=False):
    """A config with every effect on, a mixed-sign profile for two pumps, and random draws."""
    cfg = st.load_config("four-finger-two-pump")
    updates = {"pumps.0.tau_leak": 5.0, "softening.tau_rec": 3.0, "softening.cycle_threshold": 0.15}
    for i in range(4):
        k2, k3 = (
            float(rng.uniform(-0.05, 0.1)),
            float(rng.uniform(0.0, 0.2)),
        )  # same draws either way
        updates[f"fingers.{i}.k2"] = 0.0 if linear else k2
        updates[f"fingers.{i}.k3"] = 0.0 if linear else k3
        updates[f"fingers.{i}.theta_max"] = float(rng.uniform(0.35, 0.6))
        updates[f"fingers.{i}.spread_scale"] = float(rng.uniform(0.5, 1.5))
    cfg = cfg.with_updates(updates)
    a = GripperArrays.from_config(cfg)
    t = np.arange(n_steps) * cfg.dt
    w = np.stack(
        [2 * np.pi * np.sin(2 * np.pi * t / 3.0), 4.0 * np.sign(np.sin(2 * np.pi * t / 0.9))]
    )
    w[:, 250:270] = 0.0
    goal = np.where(w > 0, a.stroke[:, None], 0.0)
    goal[0, :100] = 3.0  # a travel goal that stops the motor mid-step
    w_cmd = np.broadcast_to(w, (n_samples, 2, n_steps)).copy()
    w_cmd *= rng.uniform(0.5, 1.0, (n_samples, 1, 1))
    xi = rng.standard_normal((n_samples, 4, 2))
    return cfg, a, xi, w_cmd, np.broadcast_to(goal, w_cmd.shape).copy()


@pytest.mark.parametrize("linear", [False, True])  # linear fingers take the kernel's fast paths
def test_numba_kernel_matches_numpy_reference(linear):
    rng = np.random.default_rng(1234)
    cfg, a, xi, w_cmd, goal = random_case(rng, linear=linear)
    results = {}
    for backend in ("numba", "numpy"):
        state = GripperState.initial(xi.shape[0], a, n_eff=[2.0, 0.0, 1.0, 5.0])
        out = advance(a, xi, state, w_cmd, goal, cfg.dt, 3, record=True, backend=backend)
        results[backend] = (state, out)
    (s1, o1), (s2, o2) = results["numba"], results["numpy"]
    for x, y in zip(o1, o2):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-10)
    for name in ("theta", "omega", "phi", "pressure", "v_last", "n_eff"):
        np.testing.assert_allclose(getattr(s1, name), getattr(s2, name), rtol=1e-10, atol=1e-10)
    for name in ("direction", "cycles", "armed"):
        np.testing.assert_array_equal(getattr(s1, name), getattr(s2, name))
    # the case exercises what it claims to
    assert s1.cycles.sum() > 0
    assert (o1[0] >= a.theta_max[None, :, None] - 1e-12).any()
    assert (o1[2] < 0).any() and (o1[2] > 0).any()


def test_simulate_backends_agree(paper):
    r1 = st.simulate(paper, target=0.8, speed=np.pi, seed=3, release=True)
    r2 = st.simulate(paper, target=0.8, speed=np.pi, seed=3, release=True, backend="numpy")
    np.testing.assert_allclose(r1.theta, r2.theta, atol=1e-12)
    np.testing.assert_array_equal(r1.cycles, r2.cycles)


def test_unknown_backend_is_refused(paper):
    with pytest.raises(ValueError, match="backend"):
        st.simulate(paper, speed=1.0, backend="cuda", nominal=True)
