"""Checks shared by several test modules (imported by name: pytest puts tests/ on sys.path)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def assert_vector_env_matches_singles(env_id, cfg, *, n=3, seed=5, horizon=23, steps=60):
    """A native vector env of ``n`` copies steps exactly like ``n`` single envs seeded
    ``seed``, ``seed + 1``, ...: the same observations, bit for bit, through the autoresets
    that the ``horizon`` forces (at least one per copy)."""
    venv = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=horizon,
        config=cfg,
    )
    singles = [gym.make(env_id, max_episode_steps=horizon, config=cfg) for _ in range(n)]
    vo, _ = venv.reset(seed=seed)
    so = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(vo, np.stack(so))
    rng = np.random.default_rng(1)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(steps):
        acts = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        vo = venv.step(acts)[0]
        for i, e in enumerate(singles):
            if done[i]:
                o, _ = e.reset()
                resets += 1
                term = trunc = False
            else:
                o, _, term, trunc, _ = e.step(acts[i])
            np.testing.assert_array_equal(o, vo[i])
            done[i] = term or trunc
    assert resets >= n
