"""The full-speed action wrapper: its mapping, its checks and both env checkers."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softtwin  # noqa: F401  (registers the environments)
from softtwin.envs.gripper_control import GripperControlEnv
from softtwin.envs.wrappers import FULL_SPEED_LEVELS, FullSpeedActions, full_speed_action


def test_choices_map_to_stop_forward_back():
    assert full_speed_action(np.array([0, 1, 2])).tolist() == [0.0, 1.0, -1.0]
    assert full_speed_action(np.array([1], dtype=np.int8)).dtype == np.float32
    for bad in ([3], [-1], [0.5]):
        with pytest.raises(ValueError, match="allowed one of 0"):
            full_speed_action(np.array(bad))


def test_wrapped_env_steps_like_the_env_at_full_speed():
    plain = gym.make("softtwin/GripperControl-v0")
    wrapped = FullSpeedActions(gym.make("softtwin/GripperControl-v0"))
    assert wrapped.action_space == gym.spaces.MultiDiscrete([3])
    a, _ = plain.reset(seed=5)
    b, _ = wrapped.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    for choice in (1, 1, 0, 2, 1):
        a, ra, *_ = plain.step(FULL_SPEED_LEVELS[[choice]])
        b, rb, *_ = wrapped.step(np.array([choice]))
        np.testing.assert_array_equal(a, b)
        assert ra == rb


def test_env_checkers_pass():
    # built directly, without a registry spec: the checker would re-make a spec'd env with the
    # wrapper recorded in the spec applied a second time
    env = FullSpeedActions(GripperControlEnv())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the checker warns for every wrapper that a wrapper is applied; only that is allowed
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(env, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(FullSpeedActions(GripperControlEnv()))


def test_only_box_actions_are_wrapped():
    with pytest.raises(ValueError, match="Box action space"):
        FullSpeedActions(gym.make("softtwin/SpeedSelection-v0"))
