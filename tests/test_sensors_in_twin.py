"""Pressure sources, sensors and the between-session gain spread in simulate and Monte Carlo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softtwin.config import GripperConfig, load_config
from softtwin.engine.driven import drive_fingers
from softtwin.model.source import regulator_pressure
from softtwin.sim import monte_carlo, simulate
from vector_env_checks import assert_vector_env_matches_singles

SPEED = 5.0


def _cfg(name: str = "one-finger", pump=None, sensors=None, sigma_gain=None) -> GripperConfig:
    d = load_config(name).model_dump()
    for p in d["pumps"]:
        p.update(pump or {})
    if sensors is not None:
        d["sensors"] = sensors
    if sigma_gain is not None:
        d["uncertainty"]["sigma_gain"] = sigma_gain
    return GripperConfig.model_validate(d)


# --- pressure sources ----------------------------------------------------------------------


def test_regulator_without_lag_or_limit_reproduces_the_syringe():
    syr = simulate(_cfg(), target=0.4, speed=SPEED, nominal=True, release=True)
    reg = simulate(
        _cfg(pump={"source": "regulator"}), target=0.4, speed=SPEED, nominal=True, release=True
    )
    np.testing.assert_allclose(reg.pressure, syr.pressure, rtol=0, atol=1e-9)
    # the syringe stops inside a step, the regulator's pressure is linear over it: O(dt^2)
    np.testing.assert_allclose(reg.theta, syr.theta, rtol=0, atol=1e-5)
    assert syr.setpoint is None and reg.setpoint.shape == reg.pressure.shape


def test_regulator_pressure_follows_its_set_point_exactly_at_the_output_times():
    cfg = _cfg(pump={"source": "regulator", "tau": 0.25, "rate_limit": 30.0})
    run = simulate(cfg, target=0.4, speed=SPEED, nominal=True, release=True)
    expected = regulator_pressure(run.t, run.setpoint[0], tau=0.25, rate_limit=30.0)
    np.testing.assert_allclose(run.pressure[0], expected, rtol=0, atol=1e-9)
    assert np.abs(np.diff(run.pressure[0])).max() <= 30.0 * cfg.dt * (1 + 1e-9)
    # the set point ramps at B * speed to the target's pressure G^-1 target
    b = cfg.pumps[0].B
    assert run.setpoint[0].max() == pytest.approx(0.4 / cfg.fingers[0].G, rel=1e-9)
    assert np.diff(run.setpoint[0]).max() == pytest.approx(b * SPEED * cfg.dt, rel=1e-9)
    assert run.theta[0].max() == pytest.approx(0.4, rel=1e-3)
    assert run.theta[0, -1] < 0.01


def test_regulator_fingers_match_the_driven_fingers():
    cfg = _cfg(pump={"source": "regulator", "tau": 0.2, "rate_limit": 60.0})
    run = simulate(cfg, target=0.4, speed=SPEED, nominal=True, release=True)
    direction = np.where(run.motor_speed[0] < 0, -1, 1)
    direction = np.maximum.accumulate(np.arange(direction.size) * (direction < 0)) > 0
    theta = drive_fingers(
        cfg, run.t, run.pressure[0], direction=np.where(direction, -1, 1), substeps=cfg.substeps
    )
    np.testing.assert_allclose(run.theta, theta, rtol=0, atol=1e-9)


def test_regulator_monte_carlo_spreads_like_the_syringe_at_its_speed():
    reg = _cfg(pump={"source": "regulator", "tau": 0.1})
    mc = monte_carlo(reg, speed=SPEED, samples=200, seed=5)
    syr = monte_carlo(_cfg(), speed=SPEED, samples=200, seed=5)
    np.testing.assert_allclose(mc.wn, syr.wn)  # the same draws at the same speed
    np.testing.assert_allclose(mc.final_theta, syr.final_theta, rtol=0, atol=1e-4)


# --- sensors -------------------------------------------------------------------------------


def test_ideal_sensors_change_nothing():
    base = load_config("paper")
    explicit = GripperConfig.model_validate({**base.model_dump(), "sensors": {}})
    a = simulate(base, target=1.0, speed=2 * np.pi, seed=3)
    b = simulate(explicit, target=1.0, speed=2 * np.pi, seed=3)
    np.testing.assert_array_equal(a.theta_measured, a.theta)
    np.testing.assert_array_equal(a.pressure_measured, a.pressure)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert set(a.to_dict()) == {
        "config",
        "t",
        "theta",
        "pressure",
        "motor_speed",
        "target",
        "speed",
        "cycles",
        "max_spread",
    }
    m = monte_carlo(base, speed=2 * np.pi, samples=50, seed=3)
    assert m.final_theta_true is None and m.gain is None


def test_simulate_reports_delayed_offset_and_scaled_sensors():
    sensors = {"angle_delay": 0.12, "pressure_offset": 3.0, "pressure_gain": 1.05}
    run = simulate(_cfg(sensors=sensors), target=0.4, speed=SPEED, nominal=True)
    plain = simulate(_cfg(), target=0.4, speed=SPEED, nominal=True)
    np.testing.assert_array_equal(run.theta, plain.theta)  # the state is the true state
    expected = np.interp(run.t - 0.12, run.t, run.theta[0])
    np.testing.assert_allclose(run.theta_measured[0], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.pressure_measured, 1.05 * run.pressure + 3.0, atol=1e-12)
    d = run.to_dict()
    assert d["sensors"]["angle_delay"] == 0.12
    assert np.allclose(d["theta_measured"], run.theta_measured)


def test_sensor_noise_comes_from_the_seed():
    cfg = _cfg(sensors={"angle_noise": 0.01, "pressure_noise": 0.5})
    a = simulate(cfg, target=0.4, speed=SPEED, seed=11)
    b = simulate(cfg, target=0.4, speed=SPEED, seed=11)
    c = simulate(cfg, target=0.4, speed=SPEED, seed=12)
    np.testing.assert_array_equal(a.theta_measured, b.theta_measured)
    assert not np.array_equal(a.theta_measured, c.theta_measured)
    noise = a.theta_measured - a.theta
    assert noise.std() == pytest.approx(0.01, rel=0.15)
    assert (a.pressure_measured - a.pressure).std() == pytest.approx(0.5, rel=0.15)
    nominal = simulate(cfg, target=0.4, speed=SPEED, nominal=True)
    np.testing.assert_array_equal(nominal.theta_measured, nominal.theta)  # no draws


def test_monte_carlo_final_angles_are_the_sensor_readings():
    delay = 0.537
    cfg = _cfg(sensors={"angle_delay": delay}, pump={})
    mc = monte_carlo(cfg, speed=SPEED, samples=40, seed=2, duration=1.5, trajectories=True)
    t = mc.dt * np.arange(mc.trajectories.shape[2])
    for s in range(mc.samples):
        expected = np.interp(t[-1] - delay, t, mc.trajectories[s, 0])
        assert mc.final_theta[s, 0] == pytest.approx(expected, abs=1e-9)
    np.testing.assert_allclose(mc.final_theta_true, mc.trajectories[:, :, -1], atol=1e-9)
    assert np.all(mc.final_theta < mc.final_theta_true)  # still rising at 1.5 s
    np.testing.assert_allclose(mc.steady_state_error, mc.target - mc.final_theta)


def test_monte_carlo_sensor_noise_is_per_sample_and_reproducible():
    cfg = _cfg(sensors={"angle_noise": 0.02})
    a = monte_carlo(cfg, speed=SPEED, samples=3000, seed=4)
    b = monte_carlo(cfg, speed=SPEED, samples=3000, seed=4, chunk_size=700)
    np.testing.assert_array_equal(a.final_theta, b.final_theta)
    noise = a.final_theta - a.final_theta_true
    assert noise.std() == pytest.approx(0.02, rel=0.06)
    assert abs(noise.mean()) < 4 * 0.02 / np.sqrt(3000)


# --- between-session gain spread -----------------------------------------------------------


def test_gain_spread_scales_each_settled_angle_by_its_draw():
    sigma = 0.2
    cfg = _cfg(sigma_gain=sigma)
    mc = monte_carlo(cfg, speed=SPEED, samples=2000, seed=9)
    g = mc.gain[:, 0] / cfg.fingers[0].G
    # linear finger at rest: theta = wn_nom^2 G g p* / wn^2 = target g (wn_nom / wn)^2
    r = (cfg.fingers[0].wn / mc.wn[:, 0]) ** 2
    np.testing.assert_allclose(mc.final_theta[:, 0], mc.target[0] * g * r, rtol=1e-4)
    assert g.std() == pytest.approx(sigma, rel=0.06)
    assert abs(g.mean() - 1.0) < 4 * sigma / np.sqrt(2000)
    # var(T g r) with g, r independent: T^2 ((1 + sigma^2) E[r^2] - E[r]^2)
    tgt = mc.target[0]
    closed = tgt * np.sqrt((1 + sigma**2) * np.mean(r**2) - np.mean(r) ** 2)
    assert mc.final_theta[:, 0].std() == pytest.approx(closed, rel=0.08)
    plain = monte_carlo(_cfg(), speed=SPEED, samples=2000, seed=9)
    assert mc.final_theta[:, 0].std() > 3 * plain.final_theta[:, 0].std()
    np.testing.assert_array_equal(mc.wn, plain.wn)  # the spread table read at the same speed


def test_gain_draw_is_shared_by_a_pumps_fingers_and_zero_changes_nothing():
    cfg = _cfg("paper", sigma_gain=0.1)
    mc = monte_carlo(cfg, speed=2 * np.pi, samples=300, seed=1)
    g = mc.gain / np.array([f.G for f in cfg.fingers])
    np.testing.assert_allclose(g[:, 0], g[:, 1], rtol=1e-12)
    a = monte_carlo("paper", speed=2 * np.pi, samples=300, seed=1)
    b = monte_carlo(_cfg("paper", sigma_gain=0.0), speed=2 * np.pi, samples=300, seed=1)
    np.testing.assert_array_equal(a.final_theta, b.final_theta)
    run = simulate(cfg, target=1.0, speed=2 * np.pi, seed=1)
    np.testing.assert_allclose(run.gain, mc.gain[0])  # simulate is sample 0


# --- environments --------------------------------------------------------------------------


def _env_pair(sensors, **kw):
    from softtwin.envs.gripper_control import GripperControlEnv

    base = load_config("paper")
    plain = GripperControlEnv(config=base, **kw)
    sensed = GripperControlEnv(
        config=GripperConfig.model_validate({**base.model_dump(), "sensors": sensors}), **kw
    )
    return plain, sensed


def _rollout(env, actions, seed=0):
    obs = [env.reset(seed=seed)[0]]
    for a in actions:
        obs.append(env.step(a)[0])
    return np.array(obs)


def test_env_observations_lag_by_the_rounded_delay():
    plain, sensed = _env_pair({"angle_delay": 0.12}, control_period=0.05)  # 2.4 -> 2 steps
    assert sensed.unwrapped._batch.sensors.n_delay == 2
    actions = [np.array([0.8])] * 12 + [np.array([-0.5])] * 6
    a, b = _rollout(plain, actions), _rollout(sensed, actions)
    f = 2
    np.testing.assert_array_equal(b[2:, : 2 * f], a[:-2, : 2 * f])  # angle and speed lag
    np.testing.assert_array_equal(b[:3, : 2 * f], np.repeat(a[:1, : 2 * f], 3, axis=0))
    np.testing.assert_array_equal(b[:, 2 * f :], a[:, 2 * f :])  # pressure, target on time
    # a new episode starts its buffer again from its first observation
    c = _rollout(sensed, actions[:3], seed=1)
    d = _rollout(plain, actions[:3], seed=1)
    np.testing.assert_array_equal(c[:3, : 2 * f], np.repeat(d[:1, : 2 * f], 3, axis=0))


def test_env_pressure_observations_carry_gain_and_offset():
    plain, sensed = _env_pair({"pressure_gain": 1.1, "pressure_offset": 2.0})
    actions = [np.array([0.6])] * 10
    a, b = _rollout(plain, actions), _rollout(sensed, actions)
    col = 4  # [theta 2, omega 2, pressure 1, target 2]
    high = sensed.observation_space.high[col]
    expected = np.minimum(np.float32(1.1) * a[:, col] + np.float32(2.0), high)
    np.testing.assert_allclose(b[:, col], expected, rtol=1e-6)
    np.testing.assert_array_equal(np.delete(b, col, axis=1), np.delete(a, col, axis=1))


def test_env_sensor_noise_comes_from_the_env_seed():
    _, sensed = _env_pair({"angle_noise": 0.02})
    actions = [np.array([0.0])] * 300
    a = _rollout(sensed, actions, seed=3)
    b = _rollout(sensed, actions, seed=3)
    np.testing.assert_array_equal(a, b)
    # the finger rests at 0: the angle readings are clipped noise, half of them above 0
    above = a[:, :2][a[:, :2] > 0]
    assert above.size > 0.35 * a[:, :2].size
    assert np.sqrt(np.mean(above**2)) == pytest.approx(0.02, rel=0.15)


def test_vector_env_applies_the_sensors_like_the_single_env():
    from softtwin.envs.gripper_control import GripperControlEnv
    from softtwin.envs.gripper_vector import GripperControlVectorEnv

    cfg = GripperConfig.model_validate(
        {**load_config("paper").model_dump(), "sensors": {"angle_delay": 0.1}}
    )
    vec = GripperControlVectorEnv(num_envs=3, config=cfg, max_episode_steps=50)
    obs_v, _ = vec.reset(seed=[10, 11, 12])
    singles = [GripperControlEnv(config=cfg) for _ in range(3)]
    obs_s = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs_v, np.array(obs_s))
    for _ in range(8):
        act = np.full((3, 1), 0.7)
        obs_v = vec.step(act)[0]
        obs_s = [e.step(act[i])[0] for i, e in enumerate(singles)]
        np.testing.assert_array_equal(obs_v, np.array(obs_s))


def test_env_refuses_a_regulator_pump():
    from softtwin.config import ConfigError
    from softtwin.envs.gripper_control import GripperControlEnv

    with pytest.raises(ConfigError, match="source"):
        GripperControlEnv(config=_cfg(pump={"source": "regulator"}))


def test_grasp_trials_refuse_a_regulator_pump():
    from softtwin.config import ConfigError
    from softtwin.grasp import grasp_run

    cfg = _cfg("paper", pump={"source": "regulator"})
    with pytest.raises(ConfigError, match="source"):
        grasp_run(cfg, obj={"kind": "cylinder", "radius": 0.03, "mass": 0.065}, speed=2 * np.pi)


def test_vector_env_sensors_match_single_envs_through_autoresets():
    import softtwin.envs  # noqa: F401  (registers the environments)

    cfg = GripperConfig.model_validate(
        {
            **load_config("paper").model_dump(),
            "sensors": {"angle_delay": 0.15, "pressure_offset": -1.5, "angle_noise": 0.01},
        }
    )
    assert_vector_env_matches_singles("softtwin/GripperControl-v0", cfg, steps=80)


def test_cli_simulate_csv_carries_set_points_and_sensor_readings(tmp_path):
    import csv
    import subprocess
    import sys

    d = load_config("one-finger").model_dump()
    toml = (
        (Path(__file__).parents[1] / "src" / "softtwin" / "presets" / "one-finger.toml")
        .read_text()
        .replace("tau_leak = 0.0", 'tau_leak = 0.0\nsource = "regulator"\ntau = 0.2')
    )
    toml += "\n[sensors]\nangle_delay = 0.1\npressure_offset = 3.0\n"
    cfg_path, out = tmp_path / "reg.toml", tmp_path / "run.csv"
    cfg_path.write_text(toml)
    done = subprocess.run(
        [sys.executable, "-m", "softtwin", "simulate", "--config", str(cfg_path), "--speed", "5"]
        + ["--csv", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    with out.open() as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    assert rows[0] == [
        "t",
        "theta_0",
        "pressure_0",
        "motor_speed_0",
        "setpoint_0",
        "theta_0_measured",
        "pressure_0_measured",
    ]
    table = np.array(rows[1:], dtype=float)
    d["pumps"][0].update(source="regulator", tau=0.2)
    d["sensors"] = {"angle_delay": 0.1, "pressure_offset": 3.0}
    run = simulate(GripperConfig.model_validate(d), speed=5.0, nominal=True)
    expected = np.vstack(
        [run.t, run.theta, run.pressure, run.motor_speed, run.setpoint]
        + [run.theta_measured, run.pressure_measured]
    ).T
    np.testing.assert_allclose(table, expected, rtol=1e-15, atol=0)
