"""Actions outside the action space are refused by every continuous environment, on both tiers;
float32 rounding at the bounds is tolerated and taken as the bound."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.envs.gripper_vector import GripperControlVectorEnv
from softtwin.envs.inputs import ACTION_TOLERANCE, checked_actions

CONTROL = "softtwin/GripperControl-v0"
GRASP = "softtwin/Grasp-v0"


def _first_obs(env_id, action, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=3)
    return env.step(np.asarray(action))[0]


def test_float32_rounding_at_the_bounds_is_taken_as_the_bound():
    up = np.nextafter(np.float32(1.0), np.float32(2.0))  # 1 + 1.19e-7
    down = np.nextafter(np.float32(-1.0), np.float32(-2.0))
    assert up > 1.0 and 1.0 + ACTION_TOLERANCE > up
    for edge, bound in ((up, 1.0), (down, -1.0), (1.0 + ACTION_TOLERANCE, 1.0)):
        got = _first_obs(CONTROL, np.array([edge]))
        np.testing.assert_array_equal(got, _first_obs(CONTROL, np.array([bound], np.float32)))
    # just past the tolerance: refused
    past = np.nextafter(1.0 + ACTION_TOLERANCE, 2.0)
    with pytest.raises(ValueError, match="outside the action space"):
        checked_actions([past], (1, 1))
    with pytest.raises(ValueError, match="outside the action space"):
        checked_actions([-past], (1, 1))
    assert checked_actions([-1.0 - ACTION_TOLERANCE], (1, 1)).shape == (1, 1)


def test_the_message_names_env_entry_value_range_and_the_wrapper():
    with pytest.raises(ValueError) as err:
        checked_actions(np.array([0.2, -0.3, 2.5, 7.0]), (1, 4), "GraspEnv")
    msg = str(err.value)
    assert msg.startswith("GraspEnv: action[2] = 2.5 is outside the action space [-1, 1]")
    assert msg.endswith(
        "wrap the environment in gymnasium.wrappers.ClipAction to clip unbounded actions to it"
    )
    with pytest.raises(ValueError) as err:
        checked_actions(np.array([[0.0], [np.inf]]), (2, 1), "GripperControlVectorEnv", True)
    assert str(err.value).startswith("GripperControlVectorEnv: action[1, 0] = inf is outside")
    assert "gymnasium.wrappers.vector.ClipAction" in str(err.value)
    # NaN is not pointed to the clip wrapper: clipping keeps a NaN
    with pytest.raises(ValueError) as err:
        checked_actions(np.array([[np.nan], [9.0]]), (2, 1), "GripperControlVectorEnv", True)
    assert (
        str(err.value) == "GripperControlVectorEnv: action[0, 0] is NaN: allowed a value in [-1, 1]"
    )
    # integer actions are checked as numbers: 1 passes, 2 does not
    assert checked_actions(np.array([1]), (1, 1)).tolist() == [[1.0]]
    with pytest.raises(ValueError, match=r"action\[0\] = 2.0 is outside"):
        checked_actions(np.array([2]), (1, 1))


def test_the_grasp_env_refuses_each_entry_and_moves_nothing():
    env = gym.make(GRASP).unwrapped
    env.reset(seed=0)
    before = env.unwrapped.gripper_state.theta.copy()
    for bad, j in (([0.0, 1.5], 1), ([-np.inf, 0.0], 0), ([0.5, -1.01], 1)):
        with pytest.raises(ValueError, match=rf"GraspEnv: action\[{j}\] = .* outside"):
            env.step(np.array(bad, np.float32))
    np.testing.assert_array_equal(env.unwrapped.gripper_state.theta, before)
    up = np.nextafter(np.float32(1.0), np.float32(2.0))
    np.testing.assert_array_equal(
        _first_obs(GRASP, np.array([up, -up], np.float32)),
        _first_obs(GRASP, np.array([1.0, -1.0], np.float32)),
    )


def test_the_physical_tier_refuses_out_of_range_actions():
    env = gym.make(CONTROL, config="pneumatic")
    env.reset(seed=0)
    before = env.unwrapped.gripper_state.theta.copy()
    with pytest.raises(ValueError, match=r"GripperControlEnv: action\[0\] = 1.5 is outside"):
        env.step(np.array([1.5], np.float32))
    np.testing.assert_array_equal(env.unwrapped.gripper_state.theta, before)
    wrapped = gym.wrappers.ClipAction(gym.make(CONTROL, config="pneumatic"))
    wrapped.reset(seed=0)
    np.testing.assert_array_equal(
        wrapped.step(np.array([1.5], np.float32))[0], env.step(np.ones(1, np.float32))[0]
    )
    venv = GripperControlVectorEnv(2, config="pneumatic")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action\[1, 0\] = -2.0 is outside"):
        venv.step(np.array([[0.5], [-2.0]], np.float32))
    venv.close()


def test_a_large_batch_is_checked_as_a_whole():
    n = 40  # past the entry-by-entry path: one numpy min and max
    venv = GripperControlVectorEnv(n)
    venv.reset(seed=0)
    before = venv._batch.state.theta.copy()
    for row, value, what in ((31, np.nan, "is NaN"), (17, 1.25, "= 1.25 is outside"),
                             (39, -np.inf, "= -inf is outside")):  # fmt: skip
        acts = np.full((n, 1), 0.5, np.float32)
        acts[row, 0] = value
        with pytest.raises(ValueError, match=rf"action\[{row}, 0\] {what}"):
            venv.step(acts)
    np.testing.assert_array_equal(venv._batch.state.theta, before)
    acts = np.full((n, 1), np.nextafter(np.float32(1.0), np.float32(2.0)))
    obs = venv.step(acts)[0]
    assert np.isfinite(obs).all()
    venv.close()
