"""Tabular Q-learning of the paper's speed search (Sec. III-B), for any Discrete-action,
MultiDiscrete-observation environment such as ``softtwin/SpeedSelection-v0``.

The update is the standard one (Watkins and Dayan, 1992)::

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

with no bootstrap after a termination (a truncation still bootstraps). The paper prints the
bracket with ``+ Q(s_t, a_t)``; that is a sign slip (it would make Q grow without bound even
for a constant reward), so the standard rule is implemented. The paper's values are
``alpha = 0.1``, ``gamma = 0.95`` and 10 episodes.

Choices the paper leaves open, made here deliberately:

Exploration
    epsilon-greedy, epsilon falling linearly per episode from ``start = 1.0`` in the first
    episode to ``end = 0.05`` in the last (:class:`EpsilonSchedule`); ties between equal
    Q-values are broken uniformly at random.

Initial Q-values (``q_init="auto"``)
    With alpha = 0.1 and gamma = 0.95 a hundred updates move Q only part of the way from its
    initial value towards the true values, so after ten episodes Q(s, a) still reads roughly
    ``q0 + alpha * n(s, a) * (r(a) - (1 - gamma) * q0)``: visit counts multiply the signal.
    A table starting at 0, far above the achievable return (about -0.06 / 0.05 = -1.2 on the
    paper preset), falls with every visit, so the least tried speed looks best (an independent
    study found zero-initialised tables pick a fast speed on about half the seeds). A table far
    below every return rises with every visit, so the most tried speed looks best. A table
    starting just below the achievable return has the right sign for every speed: the best
    speed rises, every worse speed falls, whatever the visit counts. ``"auto"`` puts it there
    from data: the first episode explores (the table is flat, so every action is equally
    likely) and its transitions are buffered; then ``q0 = r_ref / (1 - gamma)`` with ``r_ref``
    the reward of the best speed seen in that episode (mean over its visits), and the buffered
    transitions are applied with the standard update before learning goes on. A float sets
    ``q0`` directly.

Read-out of the learned speed
    Per speed, the mean of Q(s, a) over the states s in which that speed was tried
    (:meth:`QLearningAgent.action_values`); speeds never tried are not eligible. The learned
    speed is the one with the largest value. Every state's row contributes equally, so a
    state visited often does not dominate.

Randomness: the agent draws from an injected :class:`numpy.random.Generator` only; the
environment is seeded through ``reset(seed=...)``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from softtwin.checks import whole_number
from softtwin.config import ConfigError
from softtwin.io import atomic_write

__all__ = [
    "EpsilonSchedule",
    "QLearningAgent",
    "QLearningResult",
    "load_q_table",
    "train_q_learning",
    "train_speed_selection",
]

ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class EpsilonSchedule:
    """Exploration rate per episode: linear from ``start`` to ``end``, then constant.

    Parameters
    ----------
    start : float
        epsilon of the first episode, in [0, 1].
    end : float
        epsilon once the decay has ended, in [0, 1].
    decay_episodes : int or None
        Episodes over which epsilon falls, >= 1; None: until the last episode of the run.
    """

    start: float = 1.0
    end: float = 0.05
    decay_episodes: int | None = None

    def __post_init__(self):
        for name in ("start", "end"):
            v = getattr(self, name)
            if not np.isfinite(v) or not 0.0 <= v <= 1.0:
                raise ConfigError(f"epsilon {name} = {v!r}: allowed [0, 1]")
        if self.decay_episodes is not None:
            whole_number(self.decay_episodes, "epsilon decay_episodes", low=1)

    def __call__(self, episode: int, episodes: int) -> float:
        n = self.decay_episodes if self.decay_episodes is not None else episodes
        if n <= 1:
            return float(self.end if episode > 0 else self.start)
        frac = min(episode, n - 1) / (n - 1)
        return float(self.start + (self.end - self.start) * frac)


class QLearningAgent:
    """A Q-table over ``MultiDiscrete(nvec)`` states and ``n_actions`` actions.

    Parameters
    ----------
    nvec
        Number of values of each observation component.
    n_actions
        Number of actions.
    alpha, gamma
        Learning rate in (0, 1] and discount factor in [0, 1].
    q_init
        Initial value of every entry.
    rng
        The generator of exploration and tie-breaking draws.

    Examples
    --------
    >>> agent = QLearningAgent([2], 2, alpha=0.5, gamma=0.9, rng=np.random.default_rng(0))
    >>> agent.update([0], 1, reward=1.0, next_obs=[1])
    1.0
    >>> float(agent.q[0, 1])
    0.5
    """

    def __init__(
        self,
        nvec,
        n_actions: int,
        alpha: float = 0.1,
        gamma: float = 0.95,
        q_init: float = 0.0,
        rng: np.random.Generator | None = None,
    ):
        nvec = np.asarray(nvec, dtype=np.int64).reshape(-1)
        if nvec.size < 1 or np.any(nvec < 1):
            raise ConfigError(f"nvec = {nvec.tolist()}: every component needs >= 1 value")
        n_actions = whole_number(n_actions, "n_actions", low=1)
        if not (np.isfinite(alpha) and 0.0 < alpha <= 1.0):
            raise ConfigError(f"alpha = {alpha!r}: allowed 0 < alpha <= 1")
        if not (np.isfinite(gamma) and 0.0 <= gamma <= 1.0):
            raise ConfigError(f"gamma = {gamma!r}: allowed 0 <= gamma <= 1")
        if not np.isfinite(q_init):
            raise ConfigError(f"q_init = {q_init!r}: must be finite")
        self.nvec = nvec
        self.n_actions = int(n_actions)
        self.alpha = float(alpha)
        self.gamma = float(gamma)
        self.q_init = float(q_init)
        self.rng = rng if rng is not None else np.random.default_rng()
        n_states = int(np.prod(nvec))
        self.q = np.full((n_states, self.n_actions), self.q_init)
        self.visits = np.zeros((n_states, self.n_actions), dtype=np.int64)

    @property
    def n_states(self) -> int:
        return int(self.q.shape[0])

    def state_index(self, obs) -> int:
        """Row of the table of an observation (row-major over ``nvec``)."""
        return int(
            np.ravel_multi_index(
                tuple(np.asarray(obs, dtype=np.int64).reshape(-1)), tuple(self.nvec)
            )
        )

    def fill(self, value: float) -> None:
        """Set every entry to ``value`` (the visit counts are kept)."""
        self.q_init = float(value)
        self.q[:] = self.q_init

    def greedy(self, obs) -> int:
        """An action of largest Q in ``obs``; ties broken uniformly at random."""
        row = self.q[self.state_index(obs)]
        best = np.flatnonzero(row == row.max())
        return int(best[0] if best.size == 1 else self.rng.choice(best))

    def act(self, obs, epsilon: float) -> int:
        """epsilon-greedy: a uniformly random action with probability ``epsilon``."""
        if self.rng.random() < epsilon:
            return int(self.rng.integers(self.n_actions))
        return self.greedy(obs)

    def update(self, obs, action: int, reward: float, next_obs, terminated: bool = False) -> float:
        """One Q-learning update; returns the TD error r + gamma max Q(s') - Q(s, a)."""
        s, s2 = self.state_index(obs), self.state_index(next_obs)
        a = int(action)
        target = float(reward) + (0.0 if terminated else self.gamma * float(self.q[s2].max()))
        td = target - float(self.q[s, a])
        self.q[s, a] += self.alpha * td
        self.visits[s, a] += 1
        return td

    def action_values(self) -> np.ndarray:
        """Per action, the mean Q over the states where it was tried; NaN if never tried."""
        tried = self.visits > 0
        n = tried.sum(axis=0)
        total = np.where(tried, self.q, 0.0).sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, total / np.maximum(n, 1), np.nan)

    def greedy_action(self) -> int:
        """The learned action: largest :meth:`action_values` (first if tied; 0 if none tried)."""
        v = self.action_values()
        if np.all(np.isnan(v)):
            return 0
        return int(np.nanargmax(v))

    # --- persistence ----------------------------------------------------------------------
    def to_arrays(self, speeds=None) -> dict[str, np.ndarray]:
        out = {
            "q_table": self.q.copy(),
            "visits": self.visits.copy(),
            "nvec": self.nvec.copy(),
            "alpha": np.float64(self.alpha),
            "gamma": np.float64(self.gamma),
            "q_init": np.float64(self.q_init),
        }
        if speeds is not None:
            out["speeds"] = np.asarray(speeds, dtype=float)
        return out

    def save(self, path: str | Path, speeds=None) -> Path:
        """Write the table atomically: ``.npz`` (no pickled objects) or ``.json``."""
        path = Path(path)
        arrays = self.to_arrays(speeds)
        if path.suffix.lower() == ".npz":
            return atomic_write(path, lambda fh: np.savez(fh, **arrays))
        if path.suffix.lower() == ".json":
            from softtwin.io import write_json_atomic

            return write_json_atomic(path, {k: v.tolist() for k, v in arrays.items()})
        raise ConfigError(f"{path}: a Q-table is saved as .npz or .json")

    @classmethod
    def load(cls, path: str | Path, rng: np.random.Generator | None = None):
        """Read a table written by :meth:`save`; returns ``(agent, speeds or None)``."""
        data = _read_table(Path(path))
        try:
            q = np.asarray(data["q_table"], dtype=float)
            visits = np.asarray(data["visits"], dtype=np.int64)
            nvec = np.asarray(data["nvec"], dtype=np.int64).reshape(-1)
            agent = cls(
                nvec,
                q.shape[1] if q.ndim == 2 else 0,
                float(data["alpha"]),
                float(data["gamma"]),
                float(data["q_init"]),
                rng,
            )
        except KeyError as err:
            raise ConfigError(f"{path}: not a softtwin Q-table (missing {err})") from None
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{path}: not a softtwin Q-table ({err})") from None
        if q.shape != agent.q.shape or visits.shape != q.shape or not np.all(np.isfinite(q)):
            raise ConfigError(
                f"{path}: Q-table shape {q.shape} does not match nvec "
                f"{nvec.tolist()}, or it holds non-finite values"
            )
        agent.q[:] = q
        agent.visits[:] = visits
        speeds = data.get("speeds")
        return agent, None if speeds is None else np.asarray(speeds, dtype=float)


def _read_table(path: Path) -> dict:
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            return json.loads(path.read_text("utf-8"))
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read the Q-table ({err})") from None
    raise ConfigError(f"{path}: a Q-table is read from .npz or .json")


def load_q_table(path: str | Path, rng: np.random.Generator | None = None):
    """Read a saved Q-table (written by :meth:`QLearningAgent.save`).

    Parameters
    ----------
    path : str or Path
        A ``.npz`` or ``.json`` file.
    rng : numpy.random.Generator, optional
        The generator of the agent's exploration and tie-breaking draws.

    Returns
    -------
    tuple
        (QLearningAgent, speeds (A,) rad/s or None).

    Raises
    ------
    ConfigError
        If the file is not a softtwin Q-table.
    """
    return QLearningAgent.load(path, rng)


@dataclass
class QLearningResult:
    """Outcome of :func:`train_q_learning`. E episodes, A actions, S states.

    Attributes
    ----------
    agent : QLearningAgent
        The trained agent (its table (S, A) and visit counts).
    speeds : numpy.ndarray
        (A,) rad/s, the speed of each action (or the action indices).
    episode_reward : numpy.ndarray
        (E,) mean reward per step in each episode (rad, negative).
    episode_return : numpy.ndarray
        (E,) undiscounted sum of rewards of each episode.
    greedy_per_episode : numpy.ndarray
        (E,) int, the learned action after each episode.
    epsilon_per_episode : numpy.ndarray
        (E,) the exploration rate of each episode.
    steps : int
        Environment steps taken.
    extra : dict
        Further entries for :meth:`to_dict`.
    """

    agent: QLearningAgent
    speeds: np.ndarray
    episode_reward: np.ndarray
    episode_return: np.ndarray
    greedy_per_episode: np.ndarray
    epsilon_per_episode: np.ndarray
    steps: int
    extra: dict = field(default_factory=dict)

    @property
    def q_table(self) -> np.ndarray:
        return self.agent.q

    @property
    def visits(self) -> np.ndarray:
        return self.agent.visits

    @property
    def action_values(self) -> np.ndarray:
        """(A,) the read-out value of each action (NaN if never tried)."""
        return self.agent.action_values()

    @property
    def visits_per_action(self) -> np.ndarray:
        return self.agent.visits.sum(axis=0)

    @property
    def best_action(self) -> int:
        return self.agent.greedy_action()

    @property
    def best_speed(self) -> float:
        return float(self.speeds[self.best_action])

    def to_dict(self) -> dict:
        """JSON-ready summary (NaN becomes None)."""

        def clean(a):
            return [None if not np.isfinite(x) else float(x) for x in np.asarray(a, float)]

        return {
            "best_speed": self.best_speed,
            "best_action": self.best_action,
            "speeds": [float(v) for v in self.speeds],
            "action_values": clean(self.action_values),
            "visits_per_speed": self.visits_per_action.tolist(),
            "q_table": [clean(row) for row in self.agent.q],
            "visits": self.agent.visits.tolist(),
            "nvec": self.agent.nvec.tolist(),
            "episode_reward": clean(self.episode_reward),
            "episode_return": clean(self.episode_return),
            "greedy_speed_per_episode": [float(self.speeds[a]) for a in self.greedy_per_episode],
            "epsilon_per_episode": clean(self.epsilon_per_episode),
            "alpha": self.agent.alpha,
            "gamma": self.agent.gamma,
            "q_init": self.agent.q_init,
            "episodes": int(self.episode_reward.size),
            "steps": self.steps,
            **self.extra,
        }

    def save(self, path: str | Path) -> Path:
        """Write the Q-table (with the speeds) atomically as .npz or .json."""
        return self.agent.save(path, speeds=self.speeds)


def train_q_learning(
    env,
    episodes: int = 10,
    *,
    alpha: float = 0.1,
    gamma: float = 0.95,
    epsilon: EpsilonSchedule | None = None,
    q_init: float | str = "auto",
    rng: np.random.Generator | None = None,
    env_seed: int | None = None,
    max_steps: int | None = None,
    progress: ProgressFn | None = None,
) -> QLearningResult:
    """Train a tabular Q-learning agent on ``env`` for ``episodes`` episodes.

    Parameters
    ----------
    env
        A Gymnasium environment with a ``Discrete`` action space and a ``MultiDiscrete``
        observation space that ends its episodes (a time limit, as
        ``gymnasium.make("softtwin/SpeedSelection-v0")`` has).
    episodes
        Number of episodes (>= 1); the paper uses 10.
    alpha, gamma
        Learning rate and discount factor (paper: 0.1, 0.95).
    epsilon
        Exploration schedule per episode; default :class:`EpsilonSchedule()` (1.0 to 0.05).
    q_init
        "auto" (see the module docstring) or the initial value of every entry.
    rng
        Generator of the agent's draws; default ``numpy.random.default_rng()``.
    env_seed
        Seed of the first ``env.reset``; later episodes continue the environment's stream.
    max_steps
        Safety bound on the steps of one episode, for environments without a time limit;
        default 10000.
    progress
        Called as ``progress(episodes_done, episodes)`` after each episode.
    """
    from gymnasium import spaces

    episodes = whole_number(episodes, "episodes", low=1)
    if not isinstance(env.action_space, spaces.Discrete):
        raise ConfigError("env: Q-learning needs a Discrete action space")
    if not isinstance(env.observation_space, spaces.MultiDiscrete):
        raise ConfigError("env: Q-learning needs a MultiDiscrete observation space")
    auto = isinstance(q_init, str)
    if auto and q_init != "auto":
        raise ConfigError(f"q_init = {q_init!r}: allowed 'auto' or a number")
    epsilon = EpsilonSchedule() if epsilon is None else epsilon
    n_actions = int(env.action_space.n)
    agent = QLearningAgent(
        env.observation_space.nvec, n_actions, alpha, gamma, 0.0 if auto else float(q_init), rng
    )
    speeds = getattr(env.unwrapped, "speeds", None)
    speeds = np.arange(n_actions, dtype=float) if speeds is None else np.asarray(speeds, float)
    limit = 10000 if max_steps is None else int(max_steps)

    ep_reward = np.empty(episodes)
    ep_return = np.empty(episodes)
    greedy = np.empty(episodes, dtype=np.int64)
    eps_used = np.empty(episodes)
    buffered: list[tuple] | None = [] if auto else None
    steps = 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=env_seed if ep == 0 else None)
        eps = epsilon(ep, episodes)
        eps_used[ep] = eps
        rewards = []
        for _ in range(limit):
            action = agent.act(obs, eps)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            transition = (obs, action, float(reward), next_obs, bool(terminated))
            if buffered is not None:
                buffered.append(transition)
            else:
                agent.update(*transition)
            rewards.append(float(reward))
            steps += 1
            obs = next_obs
            if terminated or truncated:
                break
        if buffered is not None:
            agent.fill(_reference_return(buffered, agent.gamma))
            for transition in buffered:
                agent.update(*transition)
            buffered = None
        ep_reward[ep] = np.mean(rewards)
        ep_return[ep] = np.sum(rewards)
        greedy[ep] = agent.greedy_action()
        if progress is not None:
            progress(ep + 1, episodes)
    return QLearningResult(agent, speeds, ep_reward, ep_return, greedy, eps_used, steps)


def _reference_return(transitions: list[tuple], gamma: float) -> float:
    """q0 of ``q_init="auto"``: the best per-action mean reward, held forever, discounted."""
    by_action: dict[int, list[float]] = {}
    for _, action, reward, _, _ in transitions:
        by_action.setdefault(int(action), []).append(reward)
    r_ref = max(float(np.mean(v)) for v in by_action.values())
    return r_ref / (1.0 - gamma) if gamma < 1.0 else r_ref * len(transitions)


def train_speed_selection(
    config="paper",
    episodes: int = 10,
    seed: int | None = 0,
    *,
    speeds=None,
    samples: int = 128,
    sigma_edges=None,
    combine: str = "mean",
    alpha: float = 0.1,
    gamma: float = 0.95,
    epsilon: EpsilonSchedule | None = None,
    q_init: float | str = "auto",
    progress: ProgressFn | None = None,
) -> QLearningResult:
    """The paper's speed search: Q-learning on ``softtwin/SpeedSelection-v0``.

    Parameters
    ----------
    config : str, Path or GripperConfig, optional
        The gripper (preset name, .toml path or config).
    episodes : int, optional
        Number of episodes (>= 1); the paper uses 10.
    seed : int or None, optional
        Goes through :class:`numpy.random.SeedSequence` and spawns two streams: the first seeds
        the environment (its Monte Carlo batches), the second the agent's exploration. None:
        fresh entropy.
    speeds, samples, sigma_edges, combine
        The environment's arguments: motor speeds of the actions (rad/s), Monte Carlo trials
        per step, bin edges of sigma(e_ss) (rad), "mean" or "max" over fingers.
    alpha, gamma, epsilon, q_init, progress
        As in :func:`train_q_learning`.

    Returns
    -------
    QLearningResult

    >>> result = train_speed_selection("paper", episodes=10, seed=0)  # doctest: +SKIP
    >>> result.best_speed  # doctest: +SKIP
    6.283185307179586
    """
    import gymnasium as gym

    env = gym.make(
        "softtwin/SpeedSelection-v0",
        config=config,
        speeds=speeds,
        samples=samples,
        sigma_edges=sigma_edges,
        combine=combine,
    )
    try:
        env_stream, agent_stream = np.random.SeedSequence(seed).spawn(2)
        env_seed = int(env_stream.generate_state(1, np.uint64)[0])
        return train_q_learning(
            env,
            episodes,
            alpha=alpha,
            gamma=gamma,
            epsilon=epsilon,
            q_init=q_init,
            rng=np.random.default_rng(agent_stream),
            env_seed=env_seed,
            progress=progress,
        )
    finally:
        env.close()
