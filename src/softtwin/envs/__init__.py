"""Gymnasium environments of the twin, registered on ``import softtwin``.

Entry points are strings, so registering imports nothing heavy; each environment module is
imported when it is first made.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["register_envs", "ENV_IDS"]

ENV_IDS = ("softtwin/SpeedSelection-v0", "softtwin/GripperControl-v0")


def register_envs() -> None:
    """Register the softtwin environments with Gymnasium (idempotent)."""
    registry = gym.envs.registry
    if "softtwin/SpeedSelection-v0" not in registry:
        gym.register(
            id="softtwin/SpeedSelection-v0",
            entry_point="softtwin.envs.speed_selection:SpeedSelectionEnv",
            max_episode_steps=10,
        )
    if "softtwin/GripperControl-v0" not in registry:
        gym.register(
            id="softtwin/GripperControl-v0",
            entry_point="softtwin.envs.gripper_control:GripperControlEnv",
            vector_entry_point="softtwin.envs.gripper_vector:GripperControlVectorEnv",
            max_episode_steps=200,
        )
    if "softtwin/Grasp-v0" not in registry:
        gym.register(
            id="softtwin/Grasp-v0",
            entry_point="softtwin.envs.grasp:GraspEnv",
            max_episode_steps=400,
        )
