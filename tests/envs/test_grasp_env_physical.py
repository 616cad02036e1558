"""Grasp-v0 on the physical tier: the env's steps are the physical grasp kernel's."""

import gymnasium as gym
import numpy as np

import softtwin  # noqa: F401  (registers the environments)
from softtwin.contact.state import ContactState
from softtwin.engine.physical import PhysicalState
from softtwin.engine.physical_contact import physical_contact_advance


def test_steps_are_the_physical_grasp_kernel():
    env = gym.make("softtwin/Grasp-v0", config="pneumatic", domain_randomization=False)
    obs, _ = env.reset(seed=0)
    s = env.unwrapped.settings
    n = 50  # 2.5 s at full speed: the fingers reach the cylinder and press on it
    for _ in range(n):
        obs, _r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        assert env.observation_space.contains(obs) and not term
    p_state = PhysicalState.initial(1, s.physical)
    c_state = ContactState.initial(1, s.contact)
    speed = s.arrays.max_speed[0]
    physical_contact_advance(
        s.physical,
        np.zeros((1, 2, 2)),
        p_state,
        c_state,
        np.full((1, 1, n), speed),
        np.full((1, 1, n), s.arrays.stroke[0]),
        np.zeros((1, n)),
        s.control_period,
        s.substeps,
    )
    g = env.unwrapped.gripper_state
    np.testing.assert_array_equal(g.finger, p_state.finger)
    np.testing.assert_array_equal(env.unwrapped.contact_state.obj, c_state.obj)
    assert info["forces"].min() > 0.2
    np.testing.assert_allclose(obs[4], g.pump[0, 0, 1], rtol=1e-6)  # the line pressure, kPa


def test_a_closed_then_lifted_grasp_succeeds():
    env = gym.make("softtwin/Grasp-v0", config="pneumatic")
    env.reset(seed=1)
    info = {}
    for k in range(400):
        close = 1.0 if k < 60 else 0.0
        lift = 1.0 if k >= 100 else 0.0
        _o, _r, term, trunc, info = env.step(np.array([close, lift], np.float32))
        if term or trunc:
            break
    assert info["success"]
