"""Native vector form of ``softtwin/GripperControl-v0``: N grippers in one compiled call per step
(one per thread).

Made through ``gymnasium.make_vec("softtwin/GripperControl-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` after ``import softtwin``, or with the module prefix
``"softtwin:softtwin/GripperControl-v0"``, which imports softtwin first.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from softtwin.checks import whole_number
from softtwin.config import GripperConfig
from softtwin.envs.batch import RowGenerators
from softtwin.envs.gripper_control import (
    RENDER_FPS,
    check_render_mode,
    check_render_size,
    new_drawing,
)
from softtwin.envs.inputs import checked_actions, checked_target_option
from softtwin.envs.kernels import (
    F_TERMINATED,
    F_TRUNCATED,
    STEP_INFO_KEYS,
    V_REWARD,
    StepArrayPool,
    step_info,
)
from softtwin.envs.physical import make_batch
from softtwin.envs.settings import make_settings, reset_options

__all__ = ["GripperControlVectorEnv"]

#: Sub-environments drawn by :meth:`GripperControlVectorEnv.render`.
RENDER_MAX_ENVS = 4


class GripperControlVectorEnv(VectorEnv):
    """N copies of :class:`~softtwin.envs.gripper_control.GripperControlEnv` stepped together.

    Made by ``gymnasium.make_vec("softtwin/GripperControl-v0", num_envs=N,
    vectorization_mode="vector_entry_point", **env_kwargs)``. The spaces, dynamics, rewards,
    starting state and arguments are those of the single environment (see its docstring). A
    step is one compiled call for all N grippers (the motor commands, one control period of the
    twin's kernel, rewards and observations; :meth:`GripperBatch.vector_step
    <softtwin.envs.batch.GripperBatch.vector_step>`), split into block ranges over the
    engine's threads for large N, so a step costs one call, not N.

    Differences from a list of single environments:

    - **Truncation** is done here: a sub-environment is truncated after ``max_episode_steps``
      steps (200 from the registration), as Gymnasium's ``TimeLimit`` does for the single one.
    - **Autoreset** is ``AutoresetMode.NEXT_STEP``: the step after a sub-environment terminated
      or was truncated resets it (its action is ignored) and returns its first observation with
      reward 0 and ``terminated = truncated = False``. Softening carries over, as in the single
      environment.
    - **Actions** outside the space are refused as in the single environment, the message
      naming ``action[row, j]`` and pointing to ``gymnasium.wrappers.vector.ClipAction``; a row
      being reset must give an action in the space too, although it is ignored.
    - **Seeding**: ``reset(seed=s)`` gives sub-environment i the generator that
      ``GripperControlEnv.reset(seed=s + i)`` would create (``gymnasium.utils.seeding.np_random(s
      + i)``), the rule of Gymnasium's ``SyncVectorEnv``; a list of N seeds sets them one by one.
      With the same seeds and actions the vector environment matches N single environments step
      for step. The draws of a reset go through one compiled call for all the rows being reset
      (numba's implementation of numpy's generators, the same numbers); to make that possible a
      seeded reset also hands the N generators to numba once, about 20 us each.
    - **info** is a dict of arrays with a leading axis of N: ``reward_<term>``,
      ``tracking_error``, ``spread``, ``over_pressure``, ``unstable``, ``motor_speed`` (N, P),
      ``time``, ``cycles`` (N, F) after a step (each with its ``_<key>`` mask, all True; the
      reward terms of a sub-environment being reset are 0), and ``target``, ``cycles``,
      ``softening`` after a reset. ``reset(options=...)`` takes the single environment's options;
      ``"target"`` may also be an (N, F) array, one row per sub-environment. No array a step
      returns is written by a later step while anything still refers to it; the memory of
      arrays the caller has let go of is used again
      (:class:`~softtwin.envs.kernels.StepArrayPool`). The per-env scalars of a step (rewards,
      their terms, errors, time; the bool flags) are rows of one 2-D block each.
    - **render** (``render_mode="rgb_array"``) returns a tuple of frames of the first
      ``RENDER_MAX_ENVS`` (4) sub-environments, each ``render_height`` x ``render_width``.
    - ``dt`` is the control period, s per step; ``metadata["render_fps"]`` is 1 / dt.

    Parameters
    ----------
    num_envs : int
        Number of grippers, >= 1.
    max_episode_steps : int
        Steps per episode before truncation, >= 1 (200 at registration: 10 s at the default
        control period).
    config, control_period, substeps, target_range, target_per
        As in the single environment (its ``## Arguments``): preset, s per step, RK4 substeps,
        (low, high) rad, "pump" or "finger".
    domain_randomization, sensor_noise, reward_weights, omega_limit, action_deadband
        As in the single environment: bool, std devs (rad, rad/s, kPa), weights, rad/s, [0, 1).
    render_mode : str, optional
        None or "rgb_array".
    render_width : int, optional
        Width of each frame, pixels, 1..4096 (default 400).
    render_height : int, optional
        Height of each frame, pixels, 1..4096 (default 400).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 200,
        config: str | GripperConfig = "paper",
        control_period: float = 0.05,
        substeps: int = 2,
        target_range: Sequence[float] | None = None,
        target_per: str = "pump",
        domain_randomization: bool = True,
        sensor_noise: Mapping[str, float] | None = None,
        reward_weights: Mapping[str, float] | None = None,
        omega_limit: float | None = None,
        action_deadband: float = 0.0,
        render_mode: str | None = None,
        render_width: int = 400,
        render_height: int = 400,
    ):
        self.num_envs = whole_number(num_envs, "num_envs", low=1)
        self.max_episode_steps = whole_number(max_episode_steps, "max_episode_steps", low=1)
        self.settings = make_settings(
            config,
            control_period,
            substeps,
            target_range,
            target_per,
            domain_randomization,
            sensor_noise,
            reward_weights,
            omega_limit,
            action_deadband,
        )
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_size = check_render_size(render_width, render_height)
        s = self.settings
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / s.control_period}
        n = self.num_envs
        self.single_action_space = spaces.Box(-1.0, 1.0, (s.n_pumps,), dtype=np.float32)
        self.single_observation_space = spaces.Box(s.obs_low, s.obs_high, dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._batch = make_batch(s, n)
        self._rngs = RowGenerators([seeding.np_random()[0] for _ in range(n)])
        self._all = np.arange(n)
        self._ones = np.ones(n, dtype=bool)
        self._ones.setflags(write=False)  # the one "_key" mask of every info key
        self._masks = {f"_{k}": self._ones for k in STEP_INFO_KEYS}
        self._autoreset = np.zeros(n, dtype=bool)  # rows the next step resets
        self._done = np.zeros(n, dtype=bool)  # written by a step, then swapped with _autoreset
        self._n_autoreset = 0
        self._action_shape = (n, s.n_pumps)
        self._out = StepArrayPool(n, s.obs_size, s.n_pumps, s.n_fingers)
        self._started = False
        self._drawings: list = []

    # ------------------------------------------------------------------ API
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ):
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] | None = None
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(
                    f"seed: give one int or {n} seeds (one per sub-env); got {len(seeds)}"
                )
        if seeds is not None:
            self._rngs = RowGenerators([seeding.np_random(s)[0] for s in seeds])
        targets, new_gripper = reset_options(checked_target_option(options), self.settings, n)
        b = self._batch
        b.reset(self._all, self._rngs, targets, new_gripper)
        self._autoreset[:] = False
        self._n_autoreset = 0
        self._started = True
        obs = b.observe(self._rows_rngs).copy()
        return obs, self._with_masks(b.reset_info())

    def restart_rows(self, rows, new_gripper=None) -> np.ndarray:
        """Start new episodes for ``rows`` now rather than at their next step.

        For adapters to libraries whose vector envs reset a done sub-env within the step that
        ended it (Stable-Baselines3): the rows draw exactly what this env's next step would have
        drawn for them, the pending autoreset of those rows is cancelled, and their first
        observations are returned.

        Parameters
        ----------
        rows : array_like of int
            The sub-envs to restart (typically those done at the last step).
        new_gripper : array_like of bool, optional
            Per row, whether the new episode starts with a fresh gripper (default: none does).

        Returns
        -------
        numpy.ndarray
            (len(rows), D) float32, the rows' first observations.
        """
        rows = np.asarray(rows, dtype=np.int64)
        fresh = (
            np.zeros(rows.size, dtype=bool)
            if new_gripper is None
            else np.broadcast_to(np.asarray(new_gripper, dtype=bool), rows.shape)
        )
        for group, new in ((rows[fresh], True), (rows[~fresh], False)):
            if group.size:
                self._batch.reset(group, self._rngs, None, new)
        self._autoreset[rows] = False
        self._n_autoreset = int(np.count_nonzero(self._autoreset))
        return self._batch.observe_rows(rows)

    def step(self, actions):
        if not self._started:
            raise RuntimeError("GripperControlVectorEnv: call reset() before step()")
        acts = checked_actions(actions, self._action_shape, "GripperControlVectorEnv", vector=True)
        # arrays no caller holds (a caller may keep those of earlier steps)
        out = self._out.take()
        if self._n_autoreset == 0:
            n_done = self._batch.step(
                acts, self._rows_rngs, out, self._done, self.max_episode_steps
            )
        else:
            # the rows done at the last step start new episodes now
            n_done = self._batch.step_resetting(
                acts,
                self._autoreset,
                self._rngs,
                self._rows_rngs,
                out,
                self._done,
                self.max_episode_steps,
            )
        self._autoreset, self._done = self._done, self._autoreset
        self._n_autoreset = n_done
        info = step_info(out.values, out.flags, out.motor, out.cycles)
        info.update(self._masks)
        return out.obs, out.values[V_REWARD], out.flags[F_TERMINATED], out.flags[F_TRUNCATED], info

    def render(self):
        if self.render_mode is None:
            return None
        b = self._batch
        k = min(self.num_envs, RENDER_MAX_ENVS)
        while len(self._drawings) < k:
            self._drawings.append(new_drawing(self.settings, *self.render_size))
        t = b.elapsed * self.settings.control_period
        return tuple(
            d.draw(b.state.theta[i], b.target[i], b.state.pressure[i], float(t[i]))
            for i, d in enumerate(self._drawings[:k])
        )

    def close_extras(self, **kwargs):
        # getattr: gymnasium closes a vector env when it is collected, also one whose
        # constructor refused its arguments before the drawings existed
        for d in getattr(self, "_drawings", ()):
            d.close()
        self._drawings = []

    # --------------------------------------------------------------- helpers
    @property
    def dt(self) -> float:
        """Simulated time of one step, s (the control period)."""
        return self.settings.control_period

    def _rows_rngs(self, rows):
        return [self._rngs[i] for i in rows]

    def _with_masks(self, info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        for key in list(info):
            info[f"_{key}"] = self._ones
        return info

    @property
    def gripper_state(self):
        """The kernel state of the N grippers (read it, do not write it)."""
        return self._batch.state

    @property
    def target(self) -> np.ndarray:
        """Target angles (N, F) of the current episodes, rad (copy)."""
        return self._batch.target.copy()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_drawings"] = []
        return state
