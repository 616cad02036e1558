"""``softtwin/Grasp-v0``: both env checkers, pickling, seeding, rewards of a held lift."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.config import ConfigError

ID = "softtwin/Grasp-v0"


def scripted(env, close_steps=24, lift_from=120, lift_steps=40, seed=0):
    """Close the pump at full speed, wait, lift at half speed, hold."""
    obs, info = env.reset(seed=seed)
    total, infos = 0.0, []
    for k in range(400):
        a = np.zeros(env.action_space.shape, np.float32)
        a[0] = 1.0 if k < close_steps else 0.0
        a[-1] = 0.5 if lift_from <= k < lift_from + lift_steps else 0.0
        obs, r, term, trunc, info = env.step(a)
        total += r
        infos.append(info)
        if term or trunc:
            break
    return total, infos, term


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make(ID).unwrapped)
    check_env(gym.make(ID, render_mode="rgb_array").unwrapped, skip_render_check=False)


def test_stable_baselines3_env_checker():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(gym.make(ID).unwrapped, warn=True)


def test_a_held_lift_is_rewarded_and_ends_the_episode():
    env = gym.make(ID)
    total, infos, term = scripted(env.unwrapped)
    last = infos[-1]
    assert term and last["success"]
    assert last["object_height"] == pytest.approx(0.05, abs=0.005)
    assert last["reward_success"] == pytest.approx(10.0)
    assert sum(i["reward_lift"] for i in infos) == pytest.approx(last["object_height"] / 0.05)
    assert total > 10.0
    assert np.all(last["forces"] > 0.0)


def test_lifting_without_closing_only_slips():
    env = gym.make(ID).unwrapped
    env.reset(seed=0)
    slip = 0.0
    for _ in range(30):
        _obs, _r, term, _tr, info = env.step(np.array([0.0, 1.0], np.float32))
        slip += info["reward_slip"]
    assert info["object_height"] == 0.0 and not term
    assert slip == pytest.approx(-info["gripper_height"] / 0.05)


def test_a_crushing_grasp_terminates_with_its_penalty():
    env = gym.make(ID, object=dict(kind="cylinder", radius=0.03, mass=0.03, crush_force=1.5))
    _total, infos, term = scripted(env.unwrapped)
    assert term and infos[-1]["reward_crush"] == -10.0 and not infos[-1]["success"]


def test_seeded_resets_repeat_and_domain_randomisation_differs():
    env = gym.make(ID, position_noise=0.003).unwrapped
    o1, i1 = env.reset(seed=3)
    a = np.array([0.8, 0.0], np.float32)
    s1 = [env.step(a)[0] for _ in range(40)]
    o2, i2 = env.reset(seed=3)
    s2 = [env.step(a)[0] for _ in range(40)]
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["object_start"], i2["object_start"])
    np.testing.assert_array_equal(s1, s2)
    env.reset(seed=4)
    s3 = [env.step(a)[0] for _ in range(40)]
    assert not np.array_equal(s1[-1], s3[-1])


def test_pickle_round_trip_continues_identically():
    env = gym.make(ID).unwrapped
    env.reset(seed=1)
    a = np.array([1.0, 0.0], np.float32)
    for _ in range(30):
        env.step(a)
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        np.testing.assert_array_equal(env.step(a)[0], twin.step(a)[0])


def test_bad_actions_and_arguments():
    env = gym.make(ID).unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action\[1\] is NaN"):
        env.step(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match=r"GraspEnv: action\[0\] = 5.0 is outside.*ClipAction"):
        env.step(np.array([5.0, -5.0]))
    obs, *_ = gym.wrappers.ClipAction(env).step(np.array([5.0, -5.0]))
    assert env.observation_space.contains(obs)
    for kwargs, name in (
        (dict(control_period=-1.0), "control_period"),
        (dict(object=dict(kind="cylinder", radius=-0.1, mass=0.1)), "object.radius"),
        (dict(reward_weights={"speed": 1.0}), "speed"),
        (dict(position_noise=-0.1), "position_noise"),
    ):
        with pytest.raises((ConfigError, ValueError), match=name):
            gym.make(ID, **kwargs)
    with pytest.raises(ValueError, match="render_mode"):  # gym.make would wrap "human" instead
        type(env)(render_mode="human")


def test_render_returns_a_frame():
    env = gym.make(ID, render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    env.step(np.array([1.0, 0.0], np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
