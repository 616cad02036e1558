"""The examples run end to end with tiny budgets, each in its own process.

They need the ``[rl]`` extra (Stable-Baselines3, torch); ``make test`` installs it, so in CI
these run rather than skip.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytestmark = pytest.mark.slow

pytest.importorskip("stable_baselines3")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ENV_ID = "softtwin/GripperControl-v0"
ENV = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "ignore::DeprecationWarning"}


def run_example(name: str, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


#: A tiny PPO run of the example (continuous actions, aging training grippers).
PPO_TINY = (
    "--total-timesteps",
    "512",
    "--num-envs",
    "2",
    "--n-steps",
    "128",
    "--batch-size",
    "64",
    "--n-epochs",
    "2",
    "--eval-episodes",
    "2",
    "--seed",
    "3",
    "--action-mode",
    "continuous",
    "--new-gripper-every",
    "0",
)


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    proc = run_example("ppo_gripper_control.py", *PPO_TINY, "--out", str(out))
    return out, proc.stdout


def test_ppo_example_trains_logs_and_compares(ppo_run):
    out, stdout = ppo_run
    assert "SPS" in stdout and "mean return" in stdout
    assert "training steps/s (native vector env, 2 envs)" in stdout
    for protocol in ("fresh", "aging"):
        assert f"{protocol} gripper, 2 held-out episodes" in stdout
    assert "best constant" in stdout and "paired difference" in stdout
    results = json.loads((out / "results.json").read_text())
    rows = results["protocols"]["fresh"]["rows"]
    assert set(rows) == {"ppo"} | {f"constant {k / 3:.3f}pi" for k in range(1, 7)}
    best = results["protocols"]["fresh"]["best_constant"]
    assert rows[best]["mean_return"] == max(r["mean_return"] for k, r in rows.items() if k != "ppo")
    fresh = results["protocols"]["fresh"]
    assert fresh["ppo_minus_best_return"] == pytest.approx(
        rows["ppo"]["mean_return"] - rows[best]["mean_return"], abs=1e-9
    )
    side = json.loads((out / "model.softtwin.json").read_text())
    assert side["env_kwargs"] == {"action_deadband": 0.1}
    assert len(side["obs_norm"]["mean"]) == 7


def test_ppo_example_trains_the_same_policy_on_dummy_vec_env(ppo_run, tmp_path):
    """The native adapter (the default) and SB3's DummyVecEnv feed PPO the same numbers, so
    the same seed trains the same policy and scores it the same."""
    out, _ = ppo_run
    args = json.loads((out / "results.json").read_text())["args"]
    proc = run_example(
        "ppo_gripper_control.py",
        *PPO_TINY,
        "--vec",
        "dummy",
        "--out",
        str(tmp_path),
    )
    assert "training steps/s (dummy vector env, 2 envs)" in proc.stdout
    native = json.loads((out / "results.json").read_text())
    dummy = json.loads((tmp_path / "results.json").read_text())
    assert dummy["vec"] == "dummy" and native["vec"] == args["vec"] == "native"
    for protocol in ("fresh", "aging"):
        assert dummy["protocols"][protocol]["rows"]["ppo"] == pytest.approx(
            native["protocols"][protocol]["rows"]["ppo"], rel=1e-6
        )


def test_saved_policy_reloads_safely_and_reproduces_the_evaluation(ppo_run):
    """The sidecar and the pickle-free loader give back exactly the policy the example scored."""
    from softtwin.policies import PolicyRunner, evaluate_policy, policy_sidecar

    out, _ = ppo_run
    results = json.loads((out / "results.json").read_text())
    side = policy_sidecar(out / "model.zip")
    env = gym.make("softtwin/GripperControl-v0", **side["env_kwargs"])
    runner = PolicyRunner(
        out / "model.zip",
        env.observation_space,
        env.action_space,
        side["obs_norm"],
        side["action_mode"],
    )
    seed0 = results["args"]["eval_seed"]
    stats = evaluate_policy(env, runner, range(seed0, seed0 + 2))
    expected = results["protocols"]["fresh"]["rows"]["ppo"]["mean_return"]
    assert stats.to_dict()["mean_return"] == pytest.approx(expected, rel=1e-5)


def test_full_speed_policy_trains_reloads_and_reproduces_its_evaluation(tmp_path):
    """The full-speed action mode: PPO over MultiDiscrete choices, saved with its mode in the
    sidecar, reloaded without unpickling and scored exactly as the example scored it."""
    from softtwin.policies import PolicyRunner, evaluate_policy, policy_sidecar

    run_example(
        "ppo_gripper_control.py",
        "--total-timesteps",
        "512",
        "--num-envs",
        "2",
        "--n-steps",
        "128",
        "--batch-size",
        "64",
        "--n-epochs",
        "2",
        "--eval-episodes",
        "2",
        "--seed",
        "4",
        "--action-mode",
        "full-speed",
        "--new-gripper-every",
        "1",
        "--out",
        str(tmp_path),
    )
    side = policy_sidecar(tmp_path / "model.zip")
    assert side["action_mode"] == "full-speed" and side["args"]["new_gripper_every"] == 1
    env = gym.make("softtwin/GripperControl-v0", **side["env_kwargs"])
    runner = PolicyRunner(
        tmp_path / "model.zip",
        env.observation_space,
        env.action_space,
        side["obs_norm"],
        side["action_mode"],
    )
    obs, _ = env.reset(seed=0)
    assert set(runner(obs).tolist()) <= {0.0, 1.0, -1.0}  # every motion at full speed or none
    results = json.loads((tmp_path / "results.json").read_text())
    seed0 = results["args"]["eval_seed"]
    stats = evaluate_policy(env, runner, range(seed0, seed0 + 2))
    expected = results["protocols"]["fresh"]["rows"]["ppo"]["mean_return"]
    assert stats.to_dict()["mean_return"] == pytest.approx(expected, rel=1e-5)


def test_an_unknown_action_mode_is_refused(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            str(EXAMPLES / "ppo_gripper_control.py"),
            "--action-mode",
            "fast",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert proc.returncode != 0 and "allowed continuous, full-speed" in proc.stderr


def test_one_evaluation_episode_is_refused_before_any_work(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            str(EXAMPLES / "ppo_gripper_control.py"),
            "--eval-episodes",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert proc.returncode != 0 and "--eval-episodes 1: allowed a whole number >= 2" in proc.stderr
    assert not out.exists()


def test_compare_example_uses_q_learning_speed_and_the_ppo_policy(ppo_run, tmp_path):
    out, _ = ppo_run
    dest = tmp_path / "compare.json"
    proc = run_example(
        "compare_policies.py",
        "--policy",
        str(out / "model.zip"),
        "--q-episodes",
        "1",
        "--q-samples",
        "8",
        "--eval-episodes",
        "2",
        "--out",
        str(dest),
    )
    assert "Q-learning (1 episodes, seed 0): best constant speed" in proc.stdout
    results = json.loads(dest.read_text())
    assert set(results["protocols"]) == {"fresh", "aging"}
    for rows in results["protocols"].values():
        assert set(rows) == {"ppo", "q-learning speed"}
        assert all(r["episodes"] == 2 for r in rows.values())
    speeds = [k * 3.141592653589793 / 3 for k in range(1, 7)]
    assert min(abs(results["q_best_speed"] - v) for v in speeds) < 1e-9


def test_compare_example_without_a_policy_says_what_to_do(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            str(EXAMPLES / "compare_policies.py"),
            "--policy",
            str(tmp_path / "none.zip"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert proc.returncode != 0 and "ppo_gripper_control.py" in proc.stderr


def test_dqn_example_learns_q_values_for_every_speed(tmp_path):
    proc = run_example(
        "dqn_speed_selection.py",
        "--total-timesteps",
        "60",
        "--learning-starts",
        "20",
        "--samples",
        "8",
        "--target-update-interval",
        "20",
        "--out",
        str(tmp_path),
    )
    assert "SPS" in proc.stdout and "greedy speed" in proc.stdout
    results = json.loads((tmp_path / "results.json").read_text())
    assert len(results["q_start"]) == len(results["speeds"]) == 6
    assert results["greedy_speed"] in results["speeds"]
    assert len(results["episode_returns"]) == 6  # 60 steps of 10-step episodes
    assert (tmp_path / "model.zip").exists()


def test_cleanrl_ppo_logs_each_episode_return_once_under_next_step_autoreset(tmp_path):
    """Replaying the actions the script sent on single environments (reset by hand at each
    episode end, so no step belongs to two episodes) gives back every logged return and length;
    counting a reset step into the next episode, or missing the NEXT_STEP ends, fails here."""
    n, steps, horizon, seed = 3, 32, 20, 7
    run_example(
        "cleanrl_ppo_gripper.py",
        "--num-envs",
        str(n),
        "--num-steps",
        str(steps),
        "--total-timesteps",
        str(2 * n * steps),
        "--max-episode-steps",
        str(horizon),
        "--update-epochs",
        "1",
        "--seed",
        str(seed),
        "--save-actions",
        "True",
        "--out",
        str(tmp_path),
    )
    sent = np.load(tmp_path / "actions.npy")
    assert sent.shape == (2 * steps, n, 1)
    logged = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    expected, reset_steps = [], 0
    for i in range(n):
        env = gym.make(ENV_ID, action_deadband=0.1, max_episode_steps=horizon)
        env.reset(seed=seed + i)
        ret, length, resetting = 0.0, 0, False
        for t in range(sent.shape[0]):
            if resetting:  # the vector env ignored this action: it started the next episode
                env.reset()
                reset_steps += 1
                resetting = False
                continue
            _, reward, terminated, truncated, _ = env.step(sent[t, i])
            ret += reward
            length += 1
            if terminated or truncated:
                expected.append(((t + 1) * n, i, ret, length))
                ret, length, resetting = 0.0, 0, True
    got = sorted((e["global_step"], e["env"], e["return"], e["length"]) for e in logged)
    expected.sort()
    assert len(got) == len(expected) >= 2 * n
    for g, e in zip(got, expected):
        assert g[:2] == e[:2] and g[3] == e[3]
        assert g[2] == pytest.approx(e[2], rel=1e-6, abs=1e-9)
    summary = json.loads((tmp_path / "summary.json").read_text())
    # the reset steps are not trained on
    assert summary["trained_transitions"] == 2 * n * steps - reset_steps


def test_the_rl_zoo_hyperparameters_build_the_env_and_the_model():
    """What rl_zoo3 reads from examples/hyperparams/ppo.yml: env_kwargs into gym.make, each
    env_wrapper around the env, normalize into VecNormalize, the rest into PPO."""
    import importlib

    yaml = pytest.importorskip("yaml")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    hp = yaml.safe_load((EXAMPLES / "hyperparams" / "ppo.yml").read_text())[ENV_ID]
    hp = dict(hp)
    env_kwargs = hp.pop("env_kwargs")
    wrappers = hp.pop("env_wrapper")

    def wrap(env):
        for entry in wrappers:
            name, kwargs = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
            module, cls = name.rsplit(".", 1)
            env = getattr(importlib.import_module(module), cls)(env, **(kwargs or {}))
        return env

    env = wrap(gym.make(ENV_ID, **env_kwargs))
    assert isinstance(env.action_space, gym.spaces.MultiDiscrete)
    assert env.unwrapped.settings.action_deadband == env_kwargs["action_deadband"] == 0.1
    n_envs, n_timesteps = hp.pop("n_envs"), hp.pop("n_timesteps")
    assert n_envs >= 1 and n_timesteps > 0
    normalize = eval(hp.pop("normalize"))  # as rl_zoo3 reads a string
    venv = make_vec_env(ENV_ID, n_envs=2, wrapper_class=wrap, env_kwargs=env_kwargs, seed=0)
    venv = VecNormalize(venv, gamma=hp["gamma"], **normalize)
    hp["policy_kwargs"] = eval(hp["policy_kwargs"])
    model = PPO(env=venv, device="cpu", **hp)
    assert model.n_steps == 128 and model.policy.net_arch == [64, 64]
    venv.close()


@pytest.mark.parametrize(
    ("name", "flag", "doc"),
    [
        ("ppo_gripper_control.py", "--use-sde", "state-dependent exploration (gSDE)"),
        ("cleanrl_ppo_gripper.py", "--anneal-lr", "anneal the learning rate linearly"),
        ("dqn_speed_selection.py", None, "steps between target-network copies"),
        ("compare_policies.py", None, "Monte Carlo trials per Q-learning step"),
    ],
)
def test_example_flags_show_their_docs_and_refuse_unknown_booleans(name, flag, doc):
    """tyro reads the dataclass: --help carries each field's docstring, and a boolean flag
    takes True or False only (a hand-written parser read "maybe" as False)."""
    wide = {**ENV, "COLUMNS": "400"}  # one line per flag: no wrapped words in the box
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        env=wide,
    )
    assert proc.returncode == 0 and doc in proc.stdout
    if flag is not None:
        bad = subprocess.run(
            [sys.executable, str(EXAMPLES / name), flag, "maybe"],
            capture_output=True,
            text=True,
            timeout=120,
            env=ENV,
        )
        assert bad.returncode != 0 and "maybe" in bad.stderr + bad.stdout
