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
import pytest

pytestmark = pytest.mark.slow

pytest.importorskip("stable_baselines3")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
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


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    proc = run_example(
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
        "3",
        "--action-mode",
        "continuous",
        "--new-gripper-every",
        "0",
        "--out",
        str(out),
    )
    return out, proc.stdout


def test_ppo_example_trains_logs_and_compares(ppo_run):
    out, stdout = ppo_run
    assert "SPS" in stdout and "mean return" in stdout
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
