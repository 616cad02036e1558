"""softtwin.policies: the open-loop baseline, policy evaluation and the pickle-free loader."""

from __future__ import annotations

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.config import ConfigError
from softtwin.model.pump import travel_for_target
from softtwin.policies import (
    OpenLoopGrasp,
    PolicyRunner,
    evaluate_policy,
    load_ppo_policy,
    policy_sidecar,
)

ENV_ID = "softtwin/GripperControl-v0"


def make(**kwargs):
    return gym.make(ENV_ID, **kwargs)


# ------------------------------------------------------------------ open-loop baseline
def test_open_loop_grasp_is_the_paper_command_stopped_at_the_nearest_step():
    env = make(domain_randomization=False)
    settings = env.unwrapped.settings
    speed = 5 * np.pi / 3
    policy = OpenLoopGrasp(settings, speed)
    obs, info = env.reset(seed=0, options={"target": 1.0})
    policy.reset(info["target"])
    travel = travel_for_target(settings.arrays, 1.0)[0]
    n = int(round(travel / (speed * 0.05)))
    acts = [float(policy(obs)[0]) for _ in range(n + 5)]
    assert acts[:n] == [pytest.approx(speed / (2 * np.pi))] * n and acts[n:] == [0.0] * 5
    policy.reset(info["target"])
    stats = evaluate_policy(env, policy, [0, 1])
    assert stats.episode_return.shape == (2,) and np.all(stats.episode_return < 0)
    # nominal twin, no draws: the fingers settle near the target (nearest-step stop, softening)
    assert np.all(stats.final_tracking_error < 0.05)
    with pytest.raises(ValueError, match="max_speed"):
        OpenLoopGrasp(settings, 7.0)
    with pytest.raises(ValueError, match="deadband"):
        OpenLoopGrasp(make(action_deadband=0.2).unwrapped.settings, 1.0)


def test_evaluate_policy_fresh_and_aging_protocols():
    env = make()
    settings = env.unwrapped.settings
    policy = OpenLoopGrasp(settings, 2 * np.pi)
    fresh = evaluate_policy(env, policy, range(5), new_gripper_each=True)
    aging = evaluate_policy(env, policy, range(5), new_gripper_each=False)
    assert np.all(fresh.cycles == 0)
    # one grasp per episode; the kernel counts it at the first step after the reset (the release)
    assert aging.cycles[:, 0].tolist() == [0, 0, 1, 2, 3]
    assert fresh.episode_return[0] == aging.episode_return[0]  # same first episode
    assert fresh.to_dict()["episodes"] == 5


# ------------------------------------------------------------------ pickle-free loader
def test_policy_loader_refuses_pickled_settings(tmp_path):
    """A zip whose policy_kwargs only exist as a pickle is refused, not unpickled."""
    pytest.importorskip("stable_baselines3")  # the [rl] extra; CI installs it
    path = tmp_path / "evil.zip"
    data = {
        "policy_class": {"__init__": "<function ActorCriticPolicy.__init__ at 0x0>"},
        "policy_kwargs": {":type:": "<class 'dict'>", ":serialized:": "gAR9lC4="},
    }
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("policy.pth", b"")
    env = gym.make(ENV_ID)
    with pytest.raises(ConfigError, match="pickled"):
        load_ppo_policy(path, env.observation_space, env.action_space)


def test_policy_loader_names_a_missing_or_foreign_file(tmp_path):
    pytest.importorskip("stable_baselines3")
    env = gym.make(ENV_ID)
    with pytest.raises(ConfigError, match="no such file"):
        load_ppo_policy(tmp_path / "none.zip", env.observation_space, env.action_space)
    (tmp_path / "fake.zip").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="not a Stable-Baselines3"):
        load_ppo_policy(tmp_path / "fake.zip", env.observation_space, env.action_space)


def test_policy_sidecar_is_optional_and_must_be_an_object(tmp_path):
    assert policy_sidecar(tmp_path / "model.zip") == {}
    (tmp_path / "model.softtwin.json").write_text(json.dumps({"action_mode": "full-speed"}))
    assert policy_sidecar(tmp_path / "model.zip") == {"action_mode": "full-speed"}
    (tmp_path / "model.softtwin.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match="JSON object"):
        policy_sidecar(tmp_path / "model.zip")
    (tmp_path / "model.softtwin.json").write_text("{not json")
    with pytest.raises(ConfigError, match="not a readable JSON sidecar"):
        policy_sidecar(tmp_path / "model.zip")


def test_policy_runner_refuses_an_unknown_action_mode(tmp_path):
    env = gym.make(ENV_ID)
    with pytest.raises(ConfigError, match="action_mode"):
        PolicyRunner(tmp_path / "m.zip", env.observation_space, env.action_space, None, "fast")
