"""Action wrappers for the control environments.

:class:`FullSpeedActions` turns ``softtwin/GripperControl-v0``'s continuous motor speeds into one
of three choices per motor: stop, full speed forward, full speed back. The twin's parameter
spread grows when a pump moves slowly (paper eqs. 4-5, applied at the speed of each pump's last
motion), so a controller that corrects at low speed makes the fingers less predictable; through
this wrapper every motion is at full speed, as in the paper's fastest grasp command.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

__all__ = ["FULL_SPEED_LEVELS", "ACTION_MODES", "FullSpeedActions", "full_speed_action"]

#: The normalised motor command of each choice: 0 stop, 1 full speed forward, 2 full speed back.
FULL_SPEED_LEVELS = np.array([0.0, 1.0, -1.0], dtype=np.float32)
#: How a policy's actions map to the environment's: as they are, or through the full-speed choices.
ACTION_MODES = ("continuous", "full-speed")


def full_speed_action(choice) -> np.ndarray:
    """The environment's action (float32, one per motor) for choices in {0, 1, 2}.

    Parameters
    ----------
    choice : array_like of int
        Per motor 0 (stop), 1 (full speed forward) or 2 (full speed back).

    Returns
    -------
    numpy.ndarray
        float32 normalised motor speeds: 0, +1 or -1.

    Raises
    ------
    ValueError
        If a choice is not 0, 1 or 2.

    >>> full_speed_action([0, 1, 2]).tolist()
    [0.0, 1.0, -1.0]
    """
    c = np.asarray(choice)
    if c.dtype.kind not in "iu" or np.any((c < 0) | (c > 2)):
        raise ValueError(
            f"action = {c.tolist()!r}: allowed one of 0 (stop), 1 (forward), 2 (back) per motor"
        )
    return FULL_SPEED_LEVELS[c.astype(np.int64)]


class FullSpeedActions(gym.ActionWrapper):
    """``MultiDiscrete([3] * n_pumps)`` actions: per motor 0 stop, 1 full speed forward, 2 full
    speed back (the wrapped environment's actions 0, +1 and -1).

    Parameters
    ----------
    env : gymnasium.Env
        An environment with a one-axis ``Box`` action space in [-1, 1], such as
        ``softtwin/GripperControl-v0`` (a motor's full speed is its ``max_speed``, rad/s).
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(
                f"env: FullSpeedActions wraps a Box action space of one axis; got {space}"
            )
        self.action_space = gym.spaces.MultiDiscrete([3] * space.shape[0])

    def action(self, action):
        """The wrapped environment's action for the choices ``action``."""
        return full_speed_action(action)
