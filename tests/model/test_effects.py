"""The soft-material effects: hysteresis, softening, and the transfer function they rest on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

import softtwin as st
from softtwin.model.softening import softening_factor


def loop_area(pressure, theta):
    """Area enclosed by the (pressure, angle) path, kPa rad (shoelace formula)."""
    return 0.5 * abs(np.sum(pressure[:-1] * theta[1:] - pressure[1:] * theta[:-1]))


def release_run(cfg, speed):
    return st.simulate(cfg, target=1.0, speed=speed, release=True, nominal=True)


def test_unloading_path_is_slower_than_loading(paper):
    run = release_run(paper, 2 * np.pi)
    w = run.motor_speed[0]
    k_stop = np.argmax(w[: np.argmax(w < 0)] == 0)  # motor reaches the grasp travel
    k_rel = np.argmax(w < 0)  # release starts
    k_end = k_rel + np.argmax(w[k_rel:] == 0)  # motor back at zero travel
    for i in range(paper.n_fingers):
        th = run.theta[i]
        hold = th[k_rel]
        # time after the motor stops for the finger to come within 2% of where it goes
        load = np.argmax(np.abs(th[k_stop:k_rel] - hold) < 0.02 * hold)
        unload = np.argmax(np.abs(th[k_end:]) < 0.02 * hold)
        assert unload > load
    # and it is the damping that does it: with equal damping both paths mirror each other
    same = paper.with_updates(
        {f"fingers.{i}.zeta_unload": paper.fingers[i].zeta_load for i in range(paper.n_fingers)}
    )
    mirror = release_run(same, 2 * np.pi)
    th = mirror.theta[0]
    hold = th[k_rel]
    load = np.argmax(np.abs(th[k_stop:k_rel] - hold) < 0.02 * hold)
    unload = np.argmax(np.abs(th[k_end:]) < 0.02 * hold)
    assert abs(unload - load) <= 1


def test_loop_encloses_area_that_shrinks_as_the_cycle_slows(paper):
    areas = [
        loop_area(r.pressure[0], r.theta[0])
        for r in (release_run(paper, v) for v in (2 * np.pi, np.pi, np.pi / 3))
    ]
    assert areas[0] > 0.5  # kPa rad: a visible loop at speed
    assert areas[0] > areas[1] > areas[2] > 0


def test_transfer_function_form(paper):
    num, den = st.transfer_function(paper, finger=1)
    f = paper.fingers[1]
    assert den[0] == 1.0 and den[-1] == 0.0
    np.testing.assert_allclose(den, [1, 2 * f.zeta_load * f.wn, f.wn**2, 0])
    np.testing.assert_allclose(num, [f.G * paper.pumps[0].B * f.wn**2])
    _, den_u = st.transfer_function(paper, finger=1, direction="unload")
    assert den_u[1] == pytest.approx(2 * f.zeta_unload * f.wn)
    with pytest.raises(ValueError, match="finger"):
        st.transfer_function(paper, finger=2)


def test_geometric_stiffness_form(paper_dict, write_config):
    """wn from E, I, L and M_eq (paper eq. 2) is the wn the model uses."""
    E, I, L, M = 6.0e5, 2.0e-10, 0.1, 0.2  # noqa: E741
    f = paper_dict["fingers"][0]
    del f["wn"]
    f.update(E=E, I=I, L=L, M_eq=M)
    cfg = st.load_config(write_config(paper_dict))
    wn = np.sqrt(2 * E * I / L**2 / M)
    assert cfg.fingers[0].resolved_wn == pytest.approx(wn)
    _, den = st.transfer_function(cfg, finger=0)
    assert den[2] == pytest.approx(wn**2)


def grasp_hold_angle(run):
    """Angle just before the release starts, rad."""
    k_rel = np.argmax(run.motor_speed[0] < 0)
    return run.theta[:, k_rel - 1]


def test_softening_lowers_stiffness_and_raises_the_angle(paper):
    g = st.Gripper(paper)
    holds, soft = [], []
    for n in range(6):
        run = g.simulate(target=1.0, speed=2 * np.pi, release=True, nominal=True)
        holds.append(grasp_hold_angle(run))
        soft.append(g.softening.copy())
        assert np.all(g.cycles == n + 1)  # one completed load-unload cycle per grasp
    holds, soft = np.array(holds), np.array(soft)
    assert np.all(np.diff(soft, axis=0) < 0)
    assert np.all(np.diff(holds, axis=0) > 0)
    # closed form: s(N) and the nominal steady angle target / s(N) of the grasp after N cycles
    n = np.arange(6)[:, None]
    s_before = softening_factor(n, paper.softening.d_inf, paper.softening.N_c)
    s_after = softening_factor(n + 1, paper.softening.d_inf, paper.softening.N_c)
    np.testing.assert_allclose(soft, np.broadcast_to(s_after, soft.shape))
    np.testing.assert_allclose(holds, np.broadcast_to(1.0 / s_before, holds.shape), atol=2e-3)


def test_cycle_count_persists_and_resets(paper):
    g = st.Gripper(paper)
    g.simulate(target=1.0, speed=2 * np.pi, release=True, nominal=True)
    g.simulate(target=1.0, speed=2 * np.pi, release=True, nominal=True)
    assert np.all(g.cycles == 2)
    # a grasp without release completes no cycle, and a Monte Carlo batch does not age it
    g.simulate(target=1.0, speed=2 * np.pi, nominal=True)
    g.monte_carlo(target=1.0, speed=2 * np.pi, samples=16, seed=0)
    assert np.all(g.cycles == 2)
    worn = g.simulate(target=1.0, speed=2 * np.pi, nominal=True).theta[:, -1]
    g.reset()
    assert np.all(g.cycles == 0) and np.all(g.softening == 1.0)
    fresh = g.simulate(target=1.0, speed=2 * np.pi, nominal=True).theta[:, -1]
    assert np.all(worn > fresh)
    # a plain config never carries softening between calls
    a = st.simulate(paper, target=1.0, speed=2 * np.pi, release=True, nominal=True)
    b = st.simulate(paper, target=1.0, speed=2 * np.pi, release=True, nominal=True)
    np.testing.assert_array_equal(a.theta, b.theta)


def test_recovery_at_rest(paper):
    cfg = paper.with_updates({"softening.tau_rec": 20.0})
    g = st.Gripper(cfg)
    for _ in range(3):
        g.simulate(target=1.0, speed=2 * np.pi, release=True, nominal=True)
    before = g.effective_cycles
    g.simulate(motor_speed=np.zeros((1, 2000)), nominal=True)  # 20 s at rest
    after = g.effective_cycles
    # recovery runs only while the finger rests below the threshold; it did for most of the
    # release run's tail and the whole 20 s rest
    np.testing.assert_allclose(after, before * np.exp(-20.0 / 20.0), rtol=1e-6)
    assert np.all(g.cycles == 3)  # the count of completed cycles itself stays


@settings(max_examples=25, deadline=None)
@given(
    wn=hs.floats(0.8, 4.0),
    zeta=hs.floats(0.2, 1.5),
    target=hs.floats(0.05, 1.5),
    speed=hs.floats(0.3, 2 * np.pi),
)
def test_a_stable_nominal_finger_settles_on_its_target(paper, wn, zeta, target, speed):
    cfg = paper.with_updates({"fingers.0.wn": wn, "fingers.0.zeta_load": zeta})
    run = st.simulate(cfg, target=target, speed=speed, nominal=True)
    assert abs(run.steady_state_error[0]) < 1e-3
    assert np.all(run.theta >= 0) and np.all(run.theta <= cfg.fingers[0].theta_max)
    assert abs(run.theta[0, -1] - run.theta[0, -2]) < 1e-5  # at rest
