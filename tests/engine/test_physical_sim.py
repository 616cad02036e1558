"""The physical tier through softtwin.sim: the pneumatic preset's planned grasp reaches its
target, Monte Carlo on it, the gripper's strain memory, and a 10 ms twitch that cannot reset
the spread (as it does on the paper tier)."""

from __future__ import annotations

import numpy as np
import pytest

import softtwin.sim as st
from softtwin.config import ConfigError, load_config
from softtwin.engine.physical import PhysicalState, physical_advance
from softtwin.model.mechanics import PhysicalArrays, physical_substeps, plan_physical_grasp
from softtwin.model.uncertainty import standard_draws


@pytest.mark.parametrize("target", [0.3, 1.0, 1.6])
@pytest.mark.parametrize("speed", [np.pi / 3, 2 * np.pi])
def test_planned_grasp_reaches_the_target(target, speed):
    run = st.simulate("pneumatic", target=target, speed=speed, nominal=True)
    np.testing.assert_allclose(run.theta[:, -1], target, atol=2e-3 * max(target, 1))


def test_regulator_grasp_reaches_the_target():
    cfg = load_config("pneumatic").with_updates(
        {"pumps.0.source": "regulator", "pumps.0.tau": 0.1, "pumps.0.rate_limit": 200.0}
    )
    run = st.simulate(cfg, target=1.2, speed=np.pi, nominal=True)
    np.testing.assert_allclose(run.theta[:, -1], 1.2, atol=3e-3)


def test_monte_carlo_on_the_physical_tier():
    mc = st.monte_carlo("pneumatic", speed=np.pi / 3, samples=64, seed=2, chunk_size=20)
    assert mc.final_theta.shape == (64, 2) and mc.extra["tier"] == "physical"
    again = st.simulate("pneumatic", speed=np.pi / 3, seed=2)
    np.testing.assert_allclose(again.theta[:, -1], mc.final_theta[0], rtol=1e-12)
    assert 0.03 < mc.sigma_ess.mean() < 0.3
    np.testing.assert_allclose(mc.wn.mean(), 17.0, rtol=0.05)  # a real finger's structure
    slow = st.monte_carlo("pneumatic", speed=np.pi / 3, samples=200, seed=0)
    fast = st.monte_carlo("pneumatic", speed=2 * np.pi, samples=200, seed=0)
    assert fast.sigma_ess.mean() < slow.sigma_ess.mean()  # a fast loading spreads less
    with pytest.raises(ConfigError, match="speed"):
        st.monte_carlo("pneumatic", speed=7.0, samples=2, seed=0)
    with pytest.raises(ConfigError, match="max_pressure|stroke"):
        st.simulate("pneumatic", target=2.7, speed=1.0, nominal=True)
    with pytest.raises(ConfigError, match="max_speed"):
        st.simulate("pneumatic", motor_speed=np.full((1, 10), 7.0), nominal=True)
    with pytest.raises(ConfigError, match="NaN"):
        st.simulate("pneumatic", motor_speed=np.full((1, 10), np.nan), nominal=True)


def test_the_gripper_remembers_its_strain():
    g = st.Gripper("pneumatic")
    first = g.simulate(target=1.5, speed=np.pi, nominal=True, release=True)
    assert np.all(first.softening < 0.9)
    memory = g.__dict__["_phys_memory"].copy()
    second = g.simulate(target=1.0, speed=np.pi, nominal=True)
    # the plan is made for the softened fingers (as the paper tier plans with its softening):
    # they reach the target with less travel than a fresh gripper needs
    np.testing.assert_allclose(second.theta[:, -1], 1.0, atol=2e-3)
    pa = PhysicalArrays.from_config(g.config)
    used = plan_physical_grasp(g.config, pa, 1.0, np.pi, 0.01, memory=memory)
    fresh = plan_physical_grasp(g.config, pa, 1.0, np.pi, 0.01)
    assert used.travel[0] < fresh.travel[0] - 0.1
    # driven by each plan (step API), a softened finger reaches the target only with its own
    # plan; a fresh one with the fresh plan
    n_sub = physical_substeps(pa, 0.01, 1)
    for plan, mem, want in ((used, memory, 1.0), (fresh, memory, 1.0168), (used, None, 0.9825)):
        state = PhysicalState.initial(1, pa)
        if mem is not None:
            state.finger[0, :, 5:7] = mem
        physical_advance(pa, np.zeros((1, 2, 2)), state, plan.w_cmd[None], plan.goal[None],
                         0.01, n_sub)  # fmt: skip
        np.testing.assert_allclose(state.theta[0], want, atol=1e-3)
    g.reset()
    np.testing.assert_allclose(g.simulate(target=1.0, speed=np.pi, nominal=True).theta[:, -1],
                               1.0, atol=2e-3)  # fmt: skip
    mc = st.Gripper("pneumatic")
    mc.simulate(target=1.5, speed=np.pi, nominal=True, release=True)
    res = mc.monte_carlo(target=1.0, speed=np.pi, nominal=True, samples=2)
    np.testing.assert_allclose(res.final_theta, 1.0, atol=2e-3)


def _settled(cfg_name: str, twitch: bool, seeds: int = 200) -> np.ndarray:
    """Settled angle of finger 0 after a slow grasp, with or without a 10 ms full-speed step."""
    cfg = load_config(cfg_name)
    dt, slow = cfg.dt, np.pi / 3
    if cfg.physical is None:
        travel = 1.0 / (cfg.fingers[0].G * cfg.pumps[0].B)
    else:
        pa = PhysicalArrays.from_config(cfg)
        travel = float(plan_physical_grasp(cfg, pa, 1.0, slow, dt).travel[0])
    n1 = int(round(travel / slow / dt))
    prof = np.concatenate([np.full(n1, slow), np.zeros(500)])
    if twitch:
        prof[n1] = 2 * np.pi
    if cfg.physical is None:
        return np.array(
            [st.simulate(cfg, motor_speed=prof[None], seed=s).theta[0, -1] for s in range(seeds)]
        )
    xi = np.concatenate([standard_draws(s, 0, 1, 2) for s in range(seeds)])
    state = PhysicalState.initial(seeds, pa)
    u = prof[None, None]
    physical_advance(pa, xi, state, u, np.full_like(u, 28.0), dt, physical_substeps(pa, dt))
    return state.theta[:, 0]


def test_a_twitch_cannot_reset_the_spread():
    phys = _settled("pneumatic", False), _settled("pneumatic", True)
    paper = _settled("paper", False), _settled("paper", True)
    # the paper tier keys the spread to the last motor speed: the twitch halves it
    assert paper[1].std(ddof=1) < 0.6 * paper[0].std(ddof=1)
    # the physical tier's rate memory averages over the loading's travel
    assert phys[1].std(ddof=1) > 0.9 * phys[0].std(ddof=1)
    assert phys[0].std(ddof=1) > 0.05


def test_physical_simulate_matches_a_sample_of_the_step_api():
    cfg = load_config("pneumatic")
    run = st.simulate(cfg, speed=2.0, seed=5)
    pa = PhysicalArrays.from_config(cfg)
    plan = plan_physical_grasp(cfg, pa, 1.0, 2.0, cfg.dt)
    state = PhysicalState.initial(1, pa)
    n_sub = physical_substeps(pa, cfg.dt, cfg.substeps)
    half = plan.w_cmd.shape[1] // 2
    xi = standard_draws(5, 0, 1, 2)
    for sl in (slice(0, half), slice(half, None)):  # two calls continue one run
        physical_advance(pa, xi, state, plan.w_cmd[None, :, sl], plan.goal[None, :, sl],
                         cfg.dt, n_sub)  # fmt: skip
    np.testing.assert_allclose(state.theta[0], run.theta[:, -1], rtol=1e-13)


def test_sensors_report_the_physical_tier_as_the_paper_tier():
    cfg = load_config("pneumatic").with_updates(
        {"sensors.pressure_offset": 2.0, "sensors.pressure_gain": 1.1, "sensors.angle_delay": 0.2}
    )
    run = st.simulate(cfg, speed=np.pi, nominal=True)
    np.testing.assert_allclose(run.pressure_measured, 1.1 * run.pressure + 2.0, rtol=1e-12)
    k = int(round(0.2 / cfg.dt))
    np.testing.assert_allclose(run.theta_measured[:, k:], run.theta[:, :-k], atol=1e-12)
    assert run.chamber_pressure.shape == run.theta.shape
    # at rest the chambers hold the line's pressure
    np.testing.assert_allclose(run.chamber_pressure[:, -1], run.pressure[0, -1], atol=0.05)
    mc = st.monte_carlo(cfg, speed=np.pi, samples=8, seed=1)
    ideal = st.monte_carlo("pneumatic", speed=np.pi, samples=8, seed=1)
    np.testing.assert_allclose(mc.final_theta_true, ideal.final_theta, rtol=1e-12)
    assert np.all(mc.final_theta != mc.final_theta_true)  # read 0.2 s before the end
    np.testing.assert_allclose(mc.final_theta, mc.final_theta_true, atol=2e-3)


def test_sigma_gain_scales_the_torque_of_a_pumps_fingers():
    cfg = load_config("pneumatic").with_updates({"uncertainty.sigma_gain": 0.2})
    mc = st.monte_carlo(cfg, speed=np.pi, samples=6, seed=3)
    g0 = np.array([f.G for f in cfg.fingers])
    factor = mc.gain / g0
    np.testing.assert_allclose(factor[:, 0], factor[:, 1], rtol=1e-15)  # one draw per pump
    assert factor[:, 0].std() > 0.05
    # oracle: each sample with its torque scale T_p set to the drawn factor in the config and
    # no gain spread, under the same command
    pa = PhysicalArrays.from_config(cfg)
    plan = plan_physical_grasp(cfg, pa, cfg.default_target, np.pi, cfg.dt)
    n_sub = physical_substeps(pa, cfg.dt, cfg.substeps)
    t_p = cfg.physical.mechanics.torque_per_kpa
    for k in range(6):
        scaled = cfg.with_updates({"physical.mechanics.torque_per_kpa": t_p * factor[k, 0],
                                   "uncertainty.sigma_gain": 0.0})  # fmt: skip
        state = PhysicalState.initial(1, pa)
        physical_advance(PhysicalArrays.from_config(scaled), standard_draws(3, k, k + 1, 2),
                         state, plan.w_cmd[None], plan.goal[None], cfg.dt, n_sub)  # fmt: skip
        np.testing.assert_allclose(mc.final_theta[k], state.theta[0], rtol=1e-12)
    # a single run is sample 0 of the Monte Carlo, with its gain
    run = st.simulate(cfg, speed=np.pi, seed=3)
    np.testing.assert_allclose(run.theta[:, -1], mc.final_theta[0], rtol=1e-12)
    np.testing.assert_allclose(run.gain, mc.gain[0], rtol=1e-15)
    # the shared draw widens the spread and moves a pump's fingers together
    wide = st.monte_carlo(cfg, speed=np.pi, samples=200, seed=1)
    plain = st.monte_carlo("pneumatic", speed=np.pi, samples=200, seed=1)
    assert wide.sigma_ess.mean() > 1.3 * plain.sigma_ess.mean()
    dev = wide.final_theta - wide.final_theta.mean(axis=0)
    assert (
        np.corrcoef(dev.T)[0, 1]
        > np.corrcoef((plain.final_theta - plain.final_theta.mean(0)).T)[0, 1] + 0.2
    )
    assert plain.gain is None
