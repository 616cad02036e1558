"""The speed-selection MDP: Gymnasium's checker, seeding, spaces, rewards and bad arguments."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softtwin as st
from softtwin.envs.speed_selection import DEFAULT_SIGMA_EDGES, SpeedSelectionEnv, sigma_levels

ENV_ID = "softtwin/SpeedSelection-v0"
PAPER_SPEEDS = np.pi / 3 * np.arange(1, 7)


def small_env(**kw):
    kw.setdefault("samples", 16)
    return gym.make(ENV_ID, **kw)


def test_registered_on_import():
    assert ENV_ID in gym.envs.registry
    assert gym.spec(ENV_ID).max_episode_steps == 10


def test_passes_gymnasium_checker():
    env = small_env()
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_passes_sb3_checker():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(SpeedSelectionEnv(samples=16), warn=True)


def test_spaces_of_the_paper_preset():
    env = small_env()
    assert env.action_space == gym.spaces.Discrete(6)
    n_levels = len(DEFAULT_SIGMA_EDGES) + 1
    assert env.observation_space == gym.spaces.MultiDiscrete([n_levels + 1] * 2)
    np.testing.assert_allclose(env.unwrapped.speeds, PAPER_SPEEDS)
    obs, info = env.reset(seed=0)
    assert obs.tolist() == [n_levels, n_levels]  # "not measured yet"
    assert info == {}


def trajectory(seed, actions, **kw):
    env = small_env(**kw)
    obs, _ = env.reset(seed=seed)
    out = [obs.tolist()]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.tolist(), r, term, trunc, info["sigma_ess"].tolist(), info["mc_seed"]))
    return out


def test_same_seed_same_trajectory():
    actions = [0, 5, 3, 3, 1]
    assert trajectory(7, actions) == trajectory(7, actions)
    assert trajectory(7, actions) != trajectory(8, actions)


def test_reset_without_seed_continues_the_stream():
    env = small_env()
    env.reset(seed=3)
    _, r1, *_ = env.step(2)
    env.reset()
    _, r2, *_ = env.step(2)
    assert r1 != r2  # a new batch of draws, not the first again


def test_step_is_the_library_monte_carlo():
    env = small_env()
    env.reset(seed=11)
    obs, reward, terminated, truncated, info = env.step(4)
    mc = st.monte_carlo("paper", speed=PAPER_SPEEDS[4], samples=16, seed=info["mc_seed"])
    # same draws, same kernel; numpy's SIMD reductions may round the std differently by an ulp
    # depending on how the arrays are aligned, so equal to rounding, not to the bit
    np.testing.assert_allclose(info["sigma_ess"], mc.sigma_ess, rtol=1e-12, atol=0)
    assert reward == pytest.approx(-mc.sigma_ess.mean())
    assert obs.tolist() == sigma_levels(mc.sigma_ess, DEFAULT_SIGMA_EDGES).tolist()
    assert terminated is False and truncated is False
    assert info["speed"] == pytest.approx(PAPER_SPEEDS[4])
    assert info["reward_terms"] == {"uncertainty": reward}


def test_reward_max_combination():
    env = small_env(combine="max")
    env.reset(seed=1)
    _, reward, *_, info = env.step(0)
    assert reward == pytest.approx(-info["sigma_ess"].max())


def test_truncates_after_ten_steps():
    env = small_env()
    env.reset(seed=0)
    flags = [env.step(5)[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]


def test_sigma_levels():
    edges = (0.07, 0.09, 0.11)
    assert sigma_levels([0.0, 0.069, 0.07, 0.1, 0.2], edges).tolist() == [0, 0, 1, 2, 3]


def test_custom_speeds_and_edges():
    env = small_env(speeds=[np.pi / 12, np.pi], sigma_edges=[0.08])
    assert env.action_space.n == 2
    assert env.observation_space.nvec.tolist() == [3, 3]


def test_pickle_round_trip():
    env = SpeedSelectionEnv(samples=16)
    clone = pickle.loads(pickle.dumps(env))
    env.reset(seed=5)
    clone.reset(seed=5)
    assert env.step(1)[1] == clone.step(1)[1]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"speeds": [1.0, 7.0]}, r"speeds\[1\] = 7 rad/s: allowed 0 < speeds\[1\] <= max_speed"),
        ({"speeds": [0.0]}, r"speeds\[0\]"),
        ({"speeds": []}, "non-empty"),
        ({"samples": 1}, "samples"),
        ({"sigma_edges": [0.1, 0.05]}, "strictly increasing"),
        ({"combine": "median"}, "combine"),
        ({"target": 9.0}, "target"),
        ({"config": "no-such-preset"}, "not a preset"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(st.ConfigError, match=match):
        SpeedSelectionEnv(**kwargs)


def test_bad_action():
    env = small_env()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.unwrapped.step(6)
