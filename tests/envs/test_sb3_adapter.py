"""The SB3 adapter over the native vector env: DummyVecEnv's numbers, SB3's conventions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.envs.gripper_vector import GripperControlVectorEnv
from softtwin.envs.sb3 import ENV_ID, make_vec_env
from softtwin.envs.wrappers import FullSpeedActions

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv  # noqa: E402

EPISODE = 25  # short episodes, so that several end within the test


class FreshGripperEvery(gym.Wrapper):
    """Every n-th episode starts with a fresh gripper (the reference for new_gripper_every)."""

    def __init__(self, env, every):
        super().__init__(env)
        self.every, self.episodes = every, 0

    def reset(self, *, seed=None, options=None):
        self.episodes += 1
        if self.every and self.episodes % self.every == 0:
            options = {**(options or {}), "new_gripper": True}
        return self.env.reset(seed=seed, options=options)


def dummy(n, seed, action_mode="continuous", every=0, **kwargs):
    def make():
        env = FreshGripperEvery(gym.make(ENV_ID, max_episode_steps=EPISODE, **kwargs), every)
        return FullSpeedActions(env) if action_mode == "full-speed" else env

    venv = DummyVecEnv([make] * n)
    venv.seed(seed)
    return venv


def bang_bang(rng, n, t, action_mode):
    """Bend and release (softening, stops), with random stretches of values in the box."""
    if action_mode == "full-speed":
        base = 1 if t % 40 < 28 else 2
        return np.where(rng.random((n, 1)) < 0.2, rng.integers(0, 3, (n, 1)), base)
    base = 1.0 if t % 40 < 28 else -1.0
    a = np.where(rng.random(n) < 0.15, rng.uniform(-1.0, 1.0, n), base)
    return a[:, None].astype(np.float32)


CASES = [
    ("continuous", 0, {}),
    ("continuous", 2, {"sensor_noise": {"angle": 0.01, "velocity": 0.05, "pressure": 0.3}}),
    ("full-speed", 1, {"action_deadband": 0.1}),
]


@pytest.mark.parametrize(("action_mode", "every", "kwargs"), CASES)
def test_the_adapter_steps_as_dummy_vec_env_of_single_envs(action_mode, every, kwargs):
    """Same seeds and actions: the same observations, rewards, dones and terminal observations
    as SB3's DummyVecEnv, through several episode ends (autoreset converted to SB3's)."""
    n, seed = 3, 11
    native = make_vec_env(
        n,
        seed=seed,
        action_mode=action_mode,
        new_gripper_every=every,
        monitor=False,
        max_episode_steps=EPISODE,
        **kwargs,
    )
    ref = dummy(n, seed, action_mode, every, **kwargs)
    assert isinstance(native, VecEnv) and isinstance(native.vector_env, GripperControlVectorEnv)
    assert native.action_space == ref.action_space
    assert native.observation_space == ref.observation_space
    obs_a, obs_b = native.reset(), ref.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(5)
    n_done = 0
    for t in range(3 * EPISODE + 7):
        actions = bang_bang(rng, n, t, action_mode)
        obs_a, rew_a, done_a, info_a = native.step(actions)
        obs_b, rew_b, done_b, info_b = ref.step(actions)
        assert obs_a.dtype == obs_b.dtype and rew_a.dtype == rew_b.dtype
        np.testing.assert_array_equal(done_a, done_b)
        np.testing.assert_allclose(obs_a, obs_b, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(rew_a, rew_b, rtol=1e-6, atol=1e-7)
        for i in np.flatnonzero(done_b):
            np.testing.assert_allclose(
                info_a[i]["terminal_observation"],
                info_b[i]["terminal_observation"],
                rtol=1e-6,
                atol=1e-6,
            )
            assert info_a[i]["TimeLimit.truncated"] == info_b[i]["TimeLimit.truncated"]
            n_done += 1
        for i in np.flatnonzero(~done_b):
            assert "terminal_observation" not in info_a[i]
    assert n_done >= 3 * n  # every row went through at least three episode ends
    assert native.last_info["tracking_error"].shape == (n,)
    native.close()
    ref.close()


def test_the_monitored_adapter_reports_episodes_and_seeds_rows_as_sb3_does():
    venv = make_vec_env(2, seed=4, max_episode_steps=5)
    ref = dummy(2, 4)
    np.testing.assert_array_equal(venv.reset(), ref.reset())
    actions = np.ones((2, 1), dtype=np.float32)
    total = np.zeros(2)
    for _ in range(5):
        _, rew, done, infos = venv.step(actions)
        total += rew
    assert done.all()
    for i in range(2):
        assert infos[i]["episode"]["l"] == 5
        assert infos[i]["episode"]["r"] == pytest.approx(total[i], rel=1e-5)
        assert infos[i]["TimeLimit.truncated"] is True
    assert venv.get_attr("render_mode") == [None, None]
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
    venv.close()


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="action_mode = 'fast'"):
        make_vec_env(2, action_mode="fast")
    with pytest.raises(ValueError, match="num_envs"):
        make_vec_env(0)
    with pytest.raises(ValueError, match="new_gripper_every"):
        make_vec_env(2, new_gripper_every=-1)
    venv = make_vec_env(1, action_mode="full-speed", monitor=False)
    venv.reset()
    with pytest.raises(ValueError, match="allowed 0"):
        venv.step(np.array([[3]]))


def test_ppo_trains_on_the_adapter_unmodified():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env(4, seed=0, max_episode_steps=40, action_deadband=0.1))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps == 256
    assert len(model.ep_info_buffer) >= 4  # the monitor's episodes reached SB3
    venv.close()


def test_stable_baselines3_is_imported_only_when_an_adapter_is_made(monkeypatch):
    import subprocess
    import sys

    import softtwin.envs.sb3 as sb3

    code = "import sys, softtwin.envs.sb3; print('stable_baselines3' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.stdout.strip() == "False", proc.stderr
    sb3._native_vec_env_class.cache_clear()
    monkeypatch.setitem(sys.modules, "stable_baselines3.common.vec_env", None)
    with pytest.raises(ImportError, match=r"pip install 'softtwin\[rl\]'"):
        make_vec_env(2)
    sb3._native_vec_env_class.cache_clear()
