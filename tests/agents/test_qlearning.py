"""Tabular Q-learning: the update by hand, exploration, read-out, persistence, the paper's
result on the real twin, and the ``train-q`` command."""

import json

import gymnasium as gym
import numpy as np
import pytest

import softtwin as st
from softtwin.agents import (
    EpsilonSchedule,
    QLearningAgent,
    load_q_table,
    train_q_learning,
    train_speed_selection,
)
from softtwin.cli import main

FAST = (5 * np.pi / 3, 2 * np.pi)


def tiny(alpha=0.5, gamma=0.9, q_init=0.0, seed=0):
    return QLearningAgent(
        [2], 2, alpha=alpha, gamma=gamma, q_init=q_init, rng=np.random.default_rng(seed)
    )


def test_update_matches_hand_computation():
    agent = tiny()
    agent.q[1] = [2.0, 4.0]
    # target = r + gamma * max Q(s') = 1 + 0.9 * 4 = 4.6; Q(0, 1) = 0 + 0.5 * (4.6 - 0) = 2.3
    td = agent.update([0], 1, 1.0, [1])
    assert td == pytest.approx(4.6)
    assert agent.q[0, 1] == pytest.approx(2.3)
    # again: 2.3 + 0.5 * (4.6 - 2.3) = 3.45 (the paper's printed "+ Q" would give 5.75)
    agent.update([0], 1, 1.0, [1])
    assert agent.q[0, 1] == pytest.approx(3.45)
    assert agent.q[0, 0] == 0.0 and agent.q[1].tolist() == [2.0, 4.0]
    assert agent.visits.tolist() == [[0, 2], [0, 0]]


def test_no_bootstrap_after_termination():
    agent = tiny()
    agent.q[1] = [2.0, 4.0]
    agent.update([0], 0, 1.0, [1], terminated=True)
    assert agent.q[0, 0] == pytest.approx(0.5)


def test_state_index_is_row_major():
    agent = QLearningAgent([3, 4], 2)
    assert agent.n_states == 12
    assert agent.state_index([0, 0]) == 0
    assert agent.state_index([1, 2]) == 6
    assert agent.state_index(np.array([2, 3])) == 11


def test_epsilon_greedy_and_ties():
    agent = tiny(seed=1)
    agent.q[0] = [1.0, 1.0]
    picks = {agent.greedy([0]) for _ in range(50)}
    assert picks == {0, 1}  # ties broken at random
    agent.q[0] = [0.0, 1.0]
    assert {agent.act([0], 0.0) for _ in range(50)} == {1}
    assert {agent.act([0], 1.0) for _ in range(200)} == {0, 1}


def test_epsilon_schedule():
    sched = EpsilonSchedule()
    assert sched(0, 10) == 1.0
    assert sched(9, 10) == pytest.approx(0.05)
    assert sched(3, 10) == pytest.approx(1.0 - 0.95 / 3)
    assert EpsilonSchedule(0.5, 0.1, decay_episodes=3)(7, 10) == pytest.approx(0.1)
    assert EpsilonSchedule()(0, 1) == 1.0
    with pytest.raises(st.ConfigError):
        EpsilonSchedule(start=1.5)


def test_read_out_averages_tried_states_only():
    agent = QLearningAgent([3], 3, q_init=-1.0)
    agent.q[:] = [[-1.0, -0.5, -1.0], [-1.0, -0.9, -2.0], [-1.0, -1.0, -1.0]]
    agent.visits[:] = [[0, 3, 0], [0, 1, 5], [0, 0, 0]]
    values = agent.action_values()
    assert np.isnan(values[0])  # never tried
    assert values[1] == pytest.approx(-0.7)  # mean of -0.5 and -0.9, not visit-weighted
    assert values[2] == pytest.approx(-2.0)
    assert agent.greedy_action() == 1


class Bandit(gym.Env):
    """Deterministic rewards per action; the observation is the last action."""

    def __init__(self, rewards=(-0.3, -0.1, -0.2), horizon=5):
        self.rewards = rewards
        self.horizon = horizon
        self.action_space = gym.spaces.Discrete(len(rewards))
        self.observation_space = gym.spaces.MultiDiscrete([len(rewards) + 1])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([len(self.rewards)]), {}

    def step(self, a):
        self.t += 1
        return np.array([a]), self.rewards[a], False, self.t >= self.horizon, {}


def test_auto_init_is_the_best_first_episode_reward_held_forever():
    res = train_q_learning(Bandit(), episodes=1, rng=np.random.default_rng(0), env_seed=0)
    first = res.agent.visits.sum(axis=0) > 0
    best_seen = max(r for r, tried in zip((-0.3, -0.1, -0.2), first) if tried)
    assert res.agent.q_init == pytest.approx(best_seen / (1 - 0.95))
    assert res.steps == 5 and res.agent.visits.sum() == 5  # the buffered episode was applied


def test_bandit_is_solved_and_result_is_reproducible():
    runs = [train_q_learning(Bandit(), episodes=10, rng=np.random.default_rng(3)) for _ in range(2)]
    assert runs[0].best_action == 1
    np.testing.assert_array_equal(runs[0].q_table, runs[1].q_table)
    assert runs[0].greedy_per_episode.shape == (10,)
    assert runs[0].epsilon_per_episode[0] == 1.0
    d = runs[0].to_dict()
    assert d["best_speed"] == 1.0 and d["speeds"] == [0.0, 1.0, 2.0]
    json.dumps(d, allow_nan=False)


def test_fixed_q_init_and_bad_arguments():
    res = train_q_learning(Bandit(), episodes=2, q_init=-5.0, rng=np.random.default_rng(0))
    assert res.agent.q_init == -5.0
    with pytest.raises(st.ConfigError, match="episodes"):
        train_q_learning(Bandit(), episodes=0)
    with pytest.raises(st.ConfigError, match="q_init"):
        train_q_learning(Bandit(), q_init="zero")
    with pytest.raises(st.ConfigError, match="alpha"):
        QLearningAgent([2], 2, alpha=0.0)


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_save_and_load_round_trip(tmp_path, suffix):
    agent = tiny(q_init=-1.0)
    agent.update([0], 1, 1.0, [1])
    path = agent.save(tmp_path / f"q{suffix}", speeds=[1.0, 2.0])
    loaded, speeds = load_q_table(path)
    np.testing.assert_array_equal(loaded.q, agent.q)
    np.testing.assert_array_equal(loaded.visits, agent.visits)
    assert (loaded.alpha, loaded.gamma, loaded.q_init) == (0.5, 0.9, -1.0)
    assert speeds.tolist() == [1.0, 2.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"q{suffix}"]  # no temporary left
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as npz:  # plain arrays, nothing pickled
            assert all(npz[k].dtype != object for k in npz.files)


def test_load_refuses_bad_files(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(st.ConfigError, match="cannot read"):
        load_q_table(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(2))
    with pytest.raises(st.ConfigError, match="not a softtwin Q-table"):
        load_q_table(other)
    with pytest.raises(st.ConfigError, match=".npz or .json"):
        tiny().save(tmp_path / "q.pkl")


def test_speed_selection_training_is_seeded():
    a = train_speed_selection("paper", episodes=2, seed=4, samples=16)
    b = train_speed_selection("paper", episodes=2, seed=4, samples=16)
    np.testing.assert_array_equal(a.q_table, b.q_table)
    np.testing.assert_array_equal(a.episode_reward, b.episode_reward)
    assert a.steps == 20


def test_twenty_seeds_learn_a_fast_speed():
    """The paper's result on the real twin: 10 episodes, 128 trials per step."""
    best = [train_speed_selection("paper", episodes=10, seed=s).best_speed for s in range(20)]
    fast = [any(np.isclose(v, f) for f in FAST) for v in best]
    assert sum(fast) >= 18, best


# --- the train-q command -----------------------------------------------------------------


def test_train_q_json_and_save(tmp_path, capsys):
    path = tmp_path / "q.npz"
    code = main(
        [
            "train-q",
            "--preset",
            "paper",
            "--episodes",
            "2",
            "--seed",
            "0",
            "--samples",
            "16",
            "--json",
            "--out",
            str(path),
        ]
    )
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert {"best_speed", "speeds", "q_table", "visits"} <= out.keys()
    assert len(out["speeds"]) == 6 and out["best_speed"] in out["speeds"]
    agent, speeds = load_q_table(path)
    np.testing.assert_allclose(agent.q, np.array(out["q_table"], dtype=float))
    np.testing.assert_allclose(speeds, out["speeds"])


def test_train_q_table_output(capsys):
    assert main(["train-q", "--episodes", "1", "--samples", "16", "--speeds", "pi/3,2pi"]) == 0
    out = capsys.readouterr().out
    assert "learned speed:" in out and "visits" in out and "Q-table" in out


@pytest.mark.parametrize(
    "args, match",
    [
        (["--preset", "nope"], "not a preset"),
        (["--config", "missing.toml"], "cannot be read"),
        (["--speeds", "pi/3,3pi"], "allowed 0 <"),
        (["--speeds", "fast"], "not a number"),
        (["--episodes", "0"], "episodes"),
        (["--episodes", "-3"], "episodes"),
        (["--out", "q.txt"], ".npz or .json"),
    ],
)
def test_train_q_bad_input(args, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["train-q", "--samples", "16", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("softtwin: error:")
    assert match in err
