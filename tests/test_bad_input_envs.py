"""Bad input to the environments: actions of the wrong type, shape or value, stepping after
termination, and bad reset options give a clear ValueError or gymnasium error, never a numpy
or numba internal error and never a silent NaN state."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import softtwin  # noqa: F401  (registers the environments)
from softtwin.envs.gripper_vector import GripperControlVectorEnv
from softtwin.envs.inputs import ACTION_TOLERANCE

CONTROL = "softtwin/GripperControl-v0"
GRASP = "softtwin/Grasp-v0"
SPEED = "softtwin/SpeedSelection-v0"

BAD_ACTIONS = {
    "NaN": (np.array([np.nan], np.float32), r"action\[0\] is NaN"),
    "string": ("a", "expected numbers"),
    "string array": (np.array(["0.5"]), "expected numbers"),
    "None": (None, "expected numbers"),
    "boolean": ([True], "expected numbers"),
    "complex": (np.array([0.5 + 1j]), "expected numbers"),
    "object": (np.array([object()]), "expected numbers"),
    "ragged": ([[0.5], [0.5, 0.5]], "not an array of numbers|expected numbers"),
    "too many": (np.zeros(2, np.float32), "expected shape"),
    "empty": (np.zeros(0, np.float32), "expected shape"),
}


@pytest.mark.parametrize("case", sorted(BAD_ACTIONS))
def test_control_env_refuses_bad_actions(case):
    action, message = BAD_ACTIONS[case]
    env = gym.make(CONTROL)
    env.reset(seed=0)
    before = env.unwrapped.gripper_state.theta.copy()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    # nothing moved: the state is the one before the refused step
    np.testing.assert_array_equal(env.unwrapped.gripper_state.theta, before)
    obs, *_ = env.step(np.zeros(1, np.float32))
    assert np.isfinite(obs).all()


@pytest.mark.parametrize("case", ["NaN", "string", "boolean", "complex", "too many"])
def test_vector_env_refuses_bad_actions(case):
    action, message = BAD_ACTIONS[case]
    env = GripperControlVectorEnv(3)
    env.reset(seed=0)
    rows = np.broadcast_to(np.asarray(action, dtype=object), (3, *np.shape(action)))
    bad = action if case in ("string", "too many") else rows
    if case == "NaN":
        bad = np.zeros((3, 1), np.float32)
        bad[1, 0] = np.nan
        message = r"action\[1, 0\] is NaN"
    elif case in ("boolean", "complex"):
        bad = np.asarray([action] * 3)
    with pytest.raises(ValueError, match=message):
        env.step(bad)
    env.close()


@pytest.mark.parametrize("case", ["NaN", "string", "None", "boolean", "too many"])
def test_grasp_env_refuses_bad_actions(case):
    action, message = BAD_ACTIONS[case]
    if case == "NaN":
        action, message = np.array([0.0, np.nan]), r"action\[1\] is NaN"
    elif case == "too many":
        action = np.zeros(3)
    elif case == "boolean":
        action = [True, False]
    env = gym.make(GRASP)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


@pytest.mark.parametrize("action", [True, -1, 99, 1.5, "1", None, np.array([1])])
def test_speed_selection_refuses_bad_actions(action):
    env = gym.make(SPEED, samples=8)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_stepping_after_termination_needs_a_reset():
    # a stroke past max_pressure: full speed ends the episode by over-pressure
    cfg = softtwin.load_config("paper").with_updates({"pumps.0.stroke": 20.0})
    env = gym.make(CONTROL, config=cfg)
    env.reset(seed=0)
    for _ in range(500):
        _, _, terminated, truncated, _ = env.step(np.ones(1, np.float32))
        if terminated:
            break
    assert terminated
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        env.step(np.zeros(1, np.float32))
    env.reset(seed=1)
    obs, *_ = env.step(np.zeros(1, np.float32))
    assert np.isfinite(obs).all()


def test_grasp_env_after_termination_needs_a_reset():
    # a light cylinder that crushes at 1.5 N: closing at full speed ends the episode
    obj = dict(kind="cylinder", radius=0.03, mass=0.03, crush_force=1.5)
    env = gym.make(GRASP, object=obj)
    env.reset(seed=0)
    terminated = False
    for _ in range(400):
        _, _, terminated, truncated, _ = env.step(np.array([1.0, 0.0], np.float32))
        if terminated or truncated:
            break
    assert terminated
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2, np.float32))
    assert np.isfinite(obs).all()


BAD_OPTIONS = {
    "a list": ([1], "give a dict"),
    "unknown key": ({"seed": 3}, "unknown key"),
    "target NaN": ({"target": np.nan}, "finite"),
    "target inf": ({"target": [np.inf, 0.5]}, "finite"),
    "target a string": ({"target": "x"}, "expected numbers"),
    "target boolean": ({"target": True}, "expected numbers"),
    "target too many": ({"target": [0.5, 0.5, 0.5]}, "one per finger"),
    "target negative": ({"target": -0.1}, "allowed"),
    "target past the stop": ({"target": 1e9}, "allowed"),
    "new_gripper a string": ({"new_gripper": "yes"}, "True or False"),
    "new_gripper a number": ({"new_gripper": 1}, "True or False"),
}


@pytest.mark.parametrize("case", sorted(BAD_OPTIONS))
def test_bad_reset_options_are_refused(case):
    options, message = BAD_OPTIONS[case]
    with pytest.raises(ValueError, match=message):
        gym.make(CONTROL).reset(seed=0, options=options)
    with pytest.raises(ValueError, match=message):
        GripperControlVectorEnv(2).reset(seed=0, options=options)


@pytest.mark.parametrize("env_id", [GRASP, SPEED])
def test_envs_without_options_refuse_them(env_id):
    kwargs = {"samples": 8} if env_id == SPEED else {}
    with pytest.raises(ValueError, match="takes no reset options"):
        gym.make(env_id, **kwargs).reset(seed=0, options={"target": 1.0})


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=1, max_size=1).map(
        lambda v: np.array(v, np.float32)
    ),
    st.integers(1, 30),
)
def test_any_numeric_action_is_taken_in_the_space_and_refused_outside(action, steps):
    """An action in [-1, 1] gives a finite state and an observation in its space; one outside
    (finite, infinite or NaN) raises ValueError before anything moves, and through
    ``gymnasium.wrappers.ClipAction`` a finite or infinite one steps as its clipped value."""
    env = gym.make(CONTROL)
    obs, _ = env.reset(seed=0)
    if not np.abs(action[0]) <= 1.0 + ACTION_TOLERANCE:
        before = env.unwrapped.gripper_state.theta.copy()
        with pytest.raises(ValueError, match=r"GripperControlEnv: action\[0\]"):
            env.step(action)
        np.testing.assert_array_equal(env.unwrapped.gripper_state.theta, before)
        if np.isnan(action[0]):
            return
        wrapped = gym.wrappers.ClipAction(gym.make(CONTROL))
        wrapped.reset(seed=0)
        got, *_ = wrapped.step(action)
        ref, *_ = env.step(np.clip(action, -1.0, 1.0))
        np.testing.assert_array_equal(got, ref)
        return
    for _ in range(steps):
        obs, reward, terminated, _, _ = env.step(action)
        assert np.isfinite(obs).all() and np.isfinite(reward)
        assert env.observation_space.contains(obs)
        assert np.isfinite(env.unwrapped.gripper_state.theta).all()
        if terminated:
            break
