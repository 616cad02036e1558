"""The one table of registrations and the one output layout of a control step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.envs import ENV_IDS, REGISTRATIONS, kernels, settings


def test_every_registration_is_in_gymnasium_as_the_table_says():
    assert len(ENV_IDS) == 3 == len(set(ENV_IDS))
    for r in REGISTRATIONS:
        spec = gym.spec(r.id)
        assert spec.entry_point == r.entry_point
        assert spec.vector_entry_point == r.vector_entry_point
        assert spec.max_episode_steps == r.max_episode_steps


def test_the_row_indices_name_the_rows_of_the_layout():
    rows = kernels.VALUE_ROWS
    for k, t in enumerate(settings.REWARD_TERMS):
        assert rows[k] == f"reward_{t}"
    assert rows[kernels.R_TRACKING] == "reward_tracking"
    assert rows[kernels.R_UNSTABLE] == "reward_unstable"
    assert rows[kernels.V_REWARD] == "reward" and rows[kernels.V_TIME] == "time"
    assert rows[kernels.V_TRACKING_ERROR] == "tracking_error"
    assert rows[kernels.V_SPREAD] == "spread"
    flags = kernels.FLAG_ROWS
    assert flags[kernels.F_TERMINATED] == "terminated"
    assert flags[kernels.F_TRUNCATED] == "truncated"
    assert flags[kernels.F_OVER_PRESSURE] == "over_pressure"
    assert flags[kernels.F_UNSTABLE] == "unstable"


def test_single_and_vector_env_write_the_same_info_layout():
    """Both envs' step info has the keys of STEP_INFO_KEYS in that order, and each value is the
    row of the step's blocks that its name says."""
    env = gym.make("softtwin/GripperControl-v0")
    venv = gym.make_vec(
        "softtwin/GripperControl-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    env.reset(seed=4)
    venv.reset(seed=4)
    for _ in range(3):
        _, r, term, _, info = env.step(np.ones(1, np.float32))
        _, vr, vterm, _, vinfo = venv.step(np.ones((2, 1), np.float32))
    assert tuple(info) == kernels.STEP_INFO_KEYS
    assert tuple(k for k in vinfo if not k.startswith("_")) == kernels.STEP_INFO_KEYS
    for key in kernels.STEP_INFO_KEYS:
        np.testing.assert_array_equal(np.asarray(info[key]), np.asarray(vinfo[key][0]))
    assert r == vr[0] and term == vterm[0]
    assert r == pytest.approx(sum(info[f"reward_{t}"] for t in settings.REWARD_TERMS), abs=1e-12)
    assert info["time"] == 3 * env.unwrapped.settings.control_period


@pytest.mark.parametrize("module", ["gripper_vector", "sb3"])
def test_no_private_attribute_of_another_object_is_read(module):
    """The vector env uses the batch, and the SB3 adapter the vector env, through their
    public methods only."""
    import ast
    import importlib
    import inspect

    tree = ast.parse(inspect.getsource(importlib.import_module(f"softtwin.envs.{module}")))
    private = {
        node.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and node.attr.startswith("_")
        and not node.attr.startswith("__")
        and not (isinstance(node.value, ast.Name) and node.value.id == "self")
    }
    assert private == set()
