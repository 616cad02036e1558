"""Gymnasium environments of the twin, registered on ``import softtwin``.

:data:`REGISTRATIONS` is the one table of the environments: id, entry point, native vector entry
point and episode length of each. Entry points are strings, so registering imports nothing
heavy; each environment module is imported when it is first made.

Without ``import softtwin``, an id with the module prefix, such as
``gymnasium.make("softtwin:softtwin/GripperControl-v0")``, makes Gymnasium import softtwin
(which registers the ids) before it makes the environment; rl-zoo's ``--gym-packages softtwin``
does the same. Every environment takes ``render_mode`` ("rgb_array"), ``render_width`` and
``render_height`` (pixels, default 400), has ``env.unwrapped.dt`` (s per step) and sets
``metadata["render_fps"]`` to 1 / dt.

The modules of this package, lowest first: ``settings`` (arguments, checked and frozen),
``kernels`` (the compiled loops of a step and the layout of its outputs), ``batch`` (the N
grippers a step advances), then the environments ``gripper_control``, ``gripper_vector``,
``speed_selection`` and ``grasp``, and the action ``wrappers``.
"""

from __future__ import annotations

from typing import NamedTuple

import gymnasium as gym

__all__ = ["Registration", "REGISTRATIONS", "ENV_IDS", "register_envs"]


class Registration(NamedTuple):
    """How one environment is registered with Gymnasium.

    Attributes
    ----------
    id : str
        The id given to ``gymnasium.make``.
    entry_point : str
        ``"module:Class"`` of the environment.
    vector_entry_point : str or None
        ``"module:Class"`` of its native vector form, if it has one.
    max_episode_steps : int
        Steps after which Gymnasium's ``TimeLimit`` truncates an episode.
    """

    id: str
    entry_point: str
    vector_entry_point: str | None
    max_episode_steps: int


#: The environments of softtwin.
REGISTRATIONS = (
    Registration(
        "softtwin/SpeedSelection-v0",
        "softtwin.envs.speed_selection:SpeedSelectionEnv",
        None,
        10,
    ),
    Registration(
        "softtwin/GripperControl-v0",
        "softtwin.envs.gripper_control:GripperControlEnv",
        "softtwin.envs.gripper_vector:GripperControlVectorEnv",
        200,
    ),
    Registration(
        "softtwin/Grasp-v0",
        "softtwin.envs.grasp:GraspEnv",
        None,
        400,
    ),
)

#: The ids of :data:`REGISTRATIONS`, in order.
ENV_IDS = tuple(r.id for r in REGISTRATIONS)


def register_envs() -> None:
    """Register every environment of :data:`REGISTRATIONS` with Gymnasium (idempotent)."""
    registry = gym.envs.registry
    for r in REGISTRATIONS:
        if r.id in registry:
            continue
        extra = {} if r.vector_entry_point is None else {"vector_entry_point": r.vector_entry_point}
        gym.register(
            id=r.id, entry_point=r.entry_point, max_episode_steps=r.max_episode_steps, **extra
        )
