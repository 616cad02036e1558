"""A Stable-Baselines3 ``VecEnv`` over the native vector form of ``softtwin/GripperControl-v0``.

SB3's algorithms step a ``VecEnv``; its ``DummyVecEnv`` steps N single environments one by one
in Python. :func:`make_vec_env` gives them
:class:`~softtwin.envs.gripper_vector.GripperControlVectorEnv` instead, N grippers in one
compiled call per step, under SB3's conventions:

- ``step_wait`` returns ``(obs, rewards, dones, infos)`` with ``dones = terminated |
  truncated``. A done row's observation is already the first one of its next episode; the last
  one of the finished episode is in ``infos[i]["terminal_observation"]`` and
  ``infos[i]["TimeLimit.truncated"]`` says whether time ran out (and it did not terminate).
  The native environment autoresets at the next step (``AutoresetMode.NEXT_STEP``), so the
  adapter starts the done rows' new episodes at once, with the draws the native environment
  would make for them at its next step; the other rows are left untouched. With the same seeds
  and actions the adapter matches SB3's ``DummyVecEnv`` of single environments step for step.
- ``infos[i]`` holds only those two keys (and ``"episode"`` when monitored), so that a step
  of thousands of grippers does not build thousands of dicts; the native environment's info
  of the last step, arrays with a leading axis of N, is :attr:`last_info` of the adapter
  (``venv.unwrapped.last_info`` under wrappers such as ``VecNormalize``).
- ``seed(s)`` (or ``make_vec_env(seed=s)``) seeds row i with ``s + i``, SB3's rule.

Stable-Baselines3 is imported when an adapter is first made (``pip install 'softtwin[rl]'``).
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np

from softtwin.checks import whole_number
from softtwin.envs.wrappers import ACTION_MODES, FULL_SPEED_LEVELS

__all__ = ["ENV_ID", "make_vec_env"]

#: The registered id of the environment the adapter steps.
ENV_ID = "softtwin/GripperControl-v0"


def make_vec_env(
    num_envs: int,
    seed: int | None = None,
    *,
    action_mode: str = "continuous",
    new_gripper_every: int = 0,
    monitor: bool = True,
    **env_kwargs: Any,
):
    """An SB3 ``VecEnv`` of ``num_envs`` grippers stepped in one call (the native vector env).

    Parameters
    ----------
    num_envs : int
        Number of grippers, >= 1.
    seed : int, optional
        Row i's first episode is seeded with ``seed + i`` (SB3's ``make_vec_env`` rule); None
        draws fresh entropy.
    action_mode : str, optional
        ``"continuous"``: the environment's motor speeds in [-1, 1], one per pump;
        ``"full-speed"``: ``MultiDiscrete([3] * n_pumps)``, per motor 0 stop, 1 full speed
        forward, 2 full speed back (as :class:`~softtwin.envs.wrappers.FullSpeedActions`).
    new_gripper_every : int, optional
        Every n-th episode of a row starts with a fresh gripper (1: every episode; 0: never,
        each gripper softens from episode to episode, the environment's default).
    monitor : bool, optional
        Wrap the adapter in SB3's ``VecMonitor``, which puts ``"episode"`` (return, length,
        time) into the done rows' infos, as the ``Monitor`` of SB3's ``make_vec_env`` does.
    **env_kwargs
        Arguments of the environment (see ``GripperControlEnv``'s ``## Arguments``), such as
        ``action_deadband`` (fraction of max_speed) or ``max_episode_steps``.

    Returns
    -------
    stable_baselines3.common.vec_env.VecEnv
        The adapter, in a ``VecMonitor`` when ``monitor``.

    Raises
    ------
    ImportError
        Without Stable-Baselines3 (the ``rl`` extra).
    ValueError
        On a bad ``num_envs``, ``action_mode`` or ``new_gripper_every``.
    """
    num_envs = whole_number(num_envs, "num_envs", low=1)
    if action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode = {action_mode!r}: allowed {', '.join(ACTION_MODES)}")
    new_gripper_every = whole_number(new_gripper_every, "new_gripper_every", low=0)
    cls = _native_vec_env_class()
    native = gym.make_vec(
        ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs
    )
    venv = cls(native, action_mode, new_gripper_every)
    if seed is not None:
        venv.seed(whole_number(seed, "seed", low=0))
    if monitor:
        from stable_baselines3.common.vec_env import VecMonitor

        venv = VecMonitor(venv)
    return venv


@functools.cache
def _native_vec_env_class():
    """The adapter class, defined once Stable-Baselines3 is importable."""
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as err:
        raise ImportError(
            "softtwin.envs.sb3 needs Stable-Baselines3: pip install 'softtwin[rl]'"
        ) from err

    class NativeVecEnv(VecEnv):
        """SB3's ``VecEnv`` over a :class:`GripperControlVectorEnv` (see the module docstring).

        Parameters
        ----------
        native : gymnasium.vector.VectorEnv
            ``gymnasium.make_vec(ENV_ID, vectorization_mode="vector_entry_point", ...)``.
        action_mode : str
            ``"continuous"`` or ``"full-speed"``.
        new_gripper_every : int
            Every n-th episode of a row starts with a fresh gripper (0: never).
        """

        def __init__(self, native, action_mode: str, new_gripper_every: int):
            self.native = native
            self.vector_env = native.unwrapped
            n = native.num_envs
            space = native.single_action_space
            if action_mode == "full-speed":
                space = gym.spaces.MultiDiscrete([3] * space.shape[0])
            self.action_mode = action_mode
            self.new_gripper_every = new_gripper_every
            self.episodes = np.zeros(n, dtype=np.int64)  # episodes begun per row
            self.last_info: dict[str, Any] = {}
            self._actions = None
            super().__init__(n, native.single_observation_space, space)

        # ---------------------------------------------------------- episodes
        def _fresh(self, rows: np.ndarray) -> np.ndarray:
            """Count a new episode for ``rows``; which of them start with a fresh gripper."""
            self.episodes[rows] += 1
            if self.new_gripper_every == 0:
                return np.zeros(len(rows), dtype=bool)
            return self.episodes[rows] % self.new_gripper_every == 0

        def reset(self):
            seeds = self._seeds
            options = self._options
            if any(o != options[0] for o in options):
                raise ValueError(
                    "options: the native vector env takes one options dict for all rows; "
                    f"got {options!r}"
                )
            opts = dict(options[0])
            fresh = self._fresh(np.arange(self.num_envs))
            if fresh[0]:
                opts["new_gripper"] = True
            seed = None if all(s is None for s in seeds) else list(seeds)
            obs, info = self.native.reset(seed=seed, options=opts or None)
            self.last_info = info
            self.reset_infos = [{} for _ in range(self.num_envs)]
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            actions = np.asarray(self._actions)
            if self.action_mode == "full-speed":
                if actions.dtype.kind not in "iu" or np.any((actions < 0) | (actions > 2)):
                    raise ValueError(
                        f"actions = {actions.tolist()!r}: allowed 0 (stop), 1 (forward), "
                        "2 (back) per motor"
                    )
                actions = FULL_SPEED_LEVELS[actions.astype(np.int64)]
            obs, rewards, terminated, truncated, info = self.native.step(actions)
            self.last_info = info
            dones = terminated | truncated
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            rows = np.flatnonzero(dones)
            if rows.size:
                for i in rows:
                    infos[i]["terminal_observation"] = obs[i].copy()
                    infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                obs[rows] = self._restart(rows)
            return obs, rewards.astype(np.float32), dones, infos

        def _restart(self, rows: np.ndarray) -> np.ndarray:
            """Start the done ``rows``' next episodes now, as the native env's next step would
            (the same draws from each row's generator), and return their first observations.

            The native env holds the reset for its next step; it is cancelled here, so that
            step advances every row."""
            return self.vector_env.restart_rows(rows, self._fresh(rows))

        # ------------------------------------------------------------ plumbing
        def close(self) -> None:
            self.native.close()

        def get_images(self):
            frames = self.native.render()
            return list(frames) if frames is not None else [None] * self.num_envs

        def get_attr(self, attr_name: str, indices=None) -> list[Any]:
            value = getattr(self.vector_env, attr_name)
            return [value for _ in self._get_indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            if indices is not None and len(list(self._get_indices(indices))) != self.num_envs:
                raise ValueError(
                    f"indices = {indices!r}: the native vector env's attributes are shared by "
                    "all rows; allowed None"
                )
            setattr(self.vector_env, attr_name, value)

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
            result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
            return [result for _ in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return [False for _ in self._get_indices(indices)]

    return NativeVecEnv
