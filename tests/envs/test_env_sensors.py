"""The config's [sensors] in the observations of the physical-tier control env, Grasp-v0 and
SpeedSelection-v0 (GripperControl-v0 on the paper tier: tests/test_sensors_in_twin.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.config import ConfigError, load_config
from softtwin.envs.grasp import GraspEnv
from softtwin.envs.speed_selection import SpeedSelectionEnv, sigma_levels
from softtwin.sim import Gripper
from vector_env_checks import assert_vector_env_matches_singles

CONTROL = "softtwin/GripperControl-v0"


def _with_sensors(name, **sensors):
    return load_config(name).with_updates({f"sensors.{k}": v for k, v in sensors.items()})


def _rollout(env, actions, seed=0):
    obs = [env.reset(seed=seed)[0]]
    for a in actions:
        obs.append(env.step(np.asarray(a, dtype=np.float32))[0])
    return np.array(obs)


# --- GripperControl-v0 on the physical tier -------------------------------------------------


def _physical(**sensors):
    return gym.make(CONTROL, config=_with_sensors("pneumatic", **sensors), max_episode_steps=500)


def _physical_actions():
    return [[1.0]] * 25 + [[-0.6]] * 10 + [[0.4]] * 5


def test_physical_env_angles_lag_by_the_rounded_delay():
    plain, sensed = _physical(), _physical(angle_delay=0.16)  # 3.2 control periods -> 3
    assert sensed.unwrapped._batch.sensors.n_delay == 3
    a, b = _rollout(plain, _physical_actions()), _rollout(sensed, _physical_actions())
    f = 2
    assert np.ptp(a[:, 0]) > 0.2  # the fingers move, so a lag would show
    np.testing.assert_array_equal(b[3:, : 2 * f], a[:-3, : 2 * f])
    np.testing.assert_array_equal(b[:4, : 2 * f], np.repeat(a[:1, : 2 * f], 4, axis=0))
    np.testing.assert_array_equal(b[:, 2 * f :], a[:, 2 * f :])  # line pressure, target
    # a reset starts the delay line again from the episode's first observation
    c, d = _rollout(sensed, [[1.0]] * 5, seed=4), _rollout(plain, [[1.0]] * 5, seed=4)
    np.testing.assert_array_equal(c[:4, : 2 * f], np.repeat(d[:1, : 2 * f], 4, axis=0))
    np.testing.assert_array_equal(c[4:, : 2 * f], d[1:3, : 2 * f])


def test_physical_env_line_pressure_carries_gain_and_offset():
    plain, sensed = _physical(), _physical(pressure_gain=0.9, pressure_offset=3.0)
    a, b = _rollout(plain, _physical_actions()), _rollout(sensed, _physical_actions())
    col = 4  # [theta 2, omega 2, line pressure 1, target 2]
    assert a[:, col].max() > 10.0
    high = sensed.observation_space.high[col]
    expected = np.minimum(np.float32(0.9) * a[:, col] + np.float32(3.0), high)
    np.testing.assert_allclose(b[:, col], expected, rtol=1e-6)
    np.testing.assert_array_equal(np.delete(b, col, axis=1), np.delete(a, col, axis=1))


def test_physical_env_sensor_noise_comes_from_the_env_seed():
    env = _physical(pressure_noise=0.5)
    rest = [[-1.0]] * 200  # the motor holds at its stroke's start: the line stays at 0 kPa
    a, b = _rollout(env, rest, seed=7), _rollout(env, rest, seed=7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _rollout(env, rest, seed=8))
    p = a[:, 4]
    above = p[p > 0]  # clipped at 0 kPa: half-normal above
    assert above.size > 0.35 * p.size
    assert np.sqrt(np.mean(above**2)) == pytest.approx(0.5, rel=0.15)


def test_physical_vector_env_sensors_match_single_envs_through_autoresets():
    cfg = _with_sensors("pneumatic", angle_delay=0.1, pressure_offset=-1.5, angle_noise=0.01)
    assert_vector_env_matches_singles(CONTROL, cfg, steps=60)


# --- Grasp-v0 -------------------------------------------------------------------------------


def _grasp_actions():
    return [[1.0, 0.0]] * 30 + [[0.3, 0.6]] * 10 + [[-0.5, -0.2]] * 5


def test_grasp_env_ideal_sensors_keep_the_observations_and_draws():
    plain = GraspEnv(config="paper", position_noise=0.002)
    ideal = GraspEnv(config=_with_sensors("paper", angle_delay=0.0), position_noise=0.002)
    assert ideal._sensors is None and ideal.settings.sensor_noise is None
    np.testing.assert_array_equal(
        _rollout(plain, _grasp_actions(), seed=3), _rollout(ideal, _grasp_actions(), seed=3)
    )
    assert plain.np_random.bit_generator.state == ideal.np_random.bit_generator.state


def test_grasp_env_angles_lag_by_the_rounded_delay():
    plain = GraspEnv(config="paper")
    sensed = GraspEnv(config=_with_sensors("paper", angle_delay=0.11))  # 2.2 periods -> 2
    a, b = _rollout(plain, _grasp_actions()), _rollout(sensed, _grasp_actions())
    f = 2
    assert np.ptp(a[:, 0]) > 0.3
    np.testing.assert_array_equal(b[2:, : 2 * f], a[:-2, : 2 * f])
    np.testing.assert_array_equal(b[:3, : 2 * f], np.repeat(a[:1, : 2 * f], 3, axis=0))
    np.testing.assert_array_equal(b[:, 2 * f :], a[:, 2 * f :])  # pressure, object, forces
    c, d = _rollout(sensed, _grasp_actions()[:4], seed=1), _rollout(plain, [], seed=1)
    np.testing.assert_array_equal(c[:3, : 2 * f], np.repeat(d[:1, : 2 * f], 3, axis=0))


def test_grasp_env_pressure_carries_gain_and_offset():
    plain = GraspEnv(config="paper")
    sensed = GraspEnv(config=_with_sensors("paper", pressure_gain=1.2, pressure_offset=-2.0))
    a, b = _rollout(plain, _grasp_actions()), _rollout(sensed, _grasp_actions())
    col = 4  # [theta 2, omega 2, pressure 1, object 4, forces 2]
    assert a[:, col].max() > 10.0
    low, high = sensed.observation_space.low[col], sensed.observation_space.high[col]
    expected = np.clip(np.float32(1.2) * a[:, col] + np.float32(-2.0), low, high)
    np.testing.assert_allclose(b[:, col], expected, rtol=1e-6, atol=1e-6)
    assert b[0, col] == 0.0  # an empty pump reads -2 kPa, clipped to the bound 0
    np.testing.assert_array_equal(np.delete(b, col, axis=1), np.delete(a, col, axis=1))


def test_grasp_env_sensor_noise_comes_from_the_env_seed():
    plain = GraspEnv(config="paper")
    sensed = GraspEnv(config=_with_sensors("paper", angle_noise=0.02, pressure_noise=0.3))
    rest = [[0.0, 0.0]] * 200
    a, b = _rollout(sensed, rest, seed=3), _rollout(sensed, rest, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _rollout(sensed, rest, seed=4))
    # the noise is drawn after the episode's own draws: the state is the ideal env's
    np.testing.assert_array_equal(a[:, 5:], _rollout(plain, rest, seed=3)[:, 5:])
    for cols, std in ((slice(0, 2), 0.02), (slice(4, 5), 0.3)):
        x = a[:, cols]  # at rest at 0, clipped at 0: half-normal above
        above = x[x > 0]
        assert above.size > 0.35 * x.size
        assert np.sqrt(np.mean(above**2)) == pytest.approx(std, rel=0.15)


def test_grasp_env_refuses_a_regulator_pump():
    cfg = load_config("paper").with_updates({"pumps.0.source": "regulator"})
    with pytest.raises(ConfigError, match="source"):
        GraspEnv(config=cfg)


# --- SpeedSelection-v0 ----------------------------------------------------------------------


def test_speed_selection_observes_the_sensed_spread():
    """The levels are those of sigma(e_ss) of the final angles as the angle sensor reads them:
    its independent noise adds in quadrature to the spread of the state's angles."""
    noise = 0.1
    plain = SpeedSelectionEnv(config="paper", samples=400)
    sensed = SpeedSelectionEnv(config=_with_sensors("paper", angle_noise=noise), samples=400)
    plain.reset(seed=11)
    sensed.reset(seed=11)
    for action in (0, 5):
        _, r0, _, _, i0 = plain.step(action)
        obs, r1, _, _, i1 = sensed.step(action)
        assert i0["mc_seed"] == i1["mc_seed"]
        np.testing.assert_allclose(i1["sigma_ess"] ** 2 - i0["sigma_ess"] ** 2, noise**2, rtol=0.4)
        np.testing.assert_array_equal(obs, sigma_levels(i1["sigma_ess"], sensed.sigma_edges))
        assert r1 < r0
        # the same numbers as a Monte Carlo of the sensed config with the step's seed
        mc = Gripper(sensed.gripper.config).monte_carlo(
            speed=i1["speed"], samples=400, seed=i1["mc_seed"]
        )
        np.testing.assert_array_equal(i1["sigma_ess"], mc.sigma_ess)
        np.testing.assert_array_equal(mc.final_theta_true, plain.gripper.monte_carlo(
            speed=i1["speed"], samples=400, seed=i1["mc_seed"]
        ).final_theta)  # fmt: skip


def test_speed_selection_reads_the_final_angles_a_delay_earlier():
    cfg = _with_sensors("paper", angle_delay=0.3)
    env = SpeedSelectionEnv(config=cfg, samples=16)
    env.reset(seed=2)
    _, _, _, _, info = env.step(5)
    mc = Gripper(cfg).monte_carlo(speed=info["speed"], samples=16, seed=info["mc_seed"])
    np.testing.assert_array_equal(info["mean_ess"], mc.mean_ess)
    assert not np.array_equal(mc.final_theta, mc.final_theta_true)
