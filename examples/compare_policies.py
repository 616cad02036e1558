"""Compare a learned PPO policy with the best constant speed found by the paper's Q-learning.

1. Runs the paper's speed search (tabular Q-learning on ``softtwin/SpeedSelection-v0``,
   :func:`softtwin.agents.train_speed_selection`) and takes its best speed.
2. Loads the PPO policy written by ``examples/ppo_gripper_control.py`` (``model.zip`` and its
   ``model.softtwin.json`` sidecar), without unpickling anything.
3. Runs both on ``softtwin/GripperControl-v0`` over the same held-out seeded episodes (same
   parameter draws, same targets), with a fresh gripper per episode and with one gripper aging
   over all of them, and prints mean episode return, settled tracking error and finger spread.

Run (after the PPO example)::

    python examples/compare_policies.py --policy runs/ppo_gripper/model.zip
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import tyro

import softtwin  # noqa: F401  (registers the environments)
from softtwin.agents import train_speed_selection
from softtwin.io import write_json_atomic
from softtwin.policies import OpenLoopGrasp, PolicyRunner, evaluate_policy, policy_sidecar

ENV_ID = "softtwin/GripperControl-v0"


@dataclass
class Args:
    policy: str = "runs/ppo_gripper/model.zip"
    """PPO model written by examples/ppo_gripper_control.py"""
    q_episodes: int = 10
    """episodes of the paper's Q-learning speed search (the paper uses 10)"""
    q_samples: int = 128
    """Monte Carlo trials per Q-learning step"""
    seed: int = 0
    """seed of the Q-learning run"""
    eval_episodes: int = 100
    """held-out evaluation episodes per protocol"""
    eval_seed: int = 2_000_000
    """evaluation episode k is reset with seed eval_seed + k"""
    out: str = "runs/compare.json"
    """where to write the numbers (JSON)"""


def parse_args() -> Args:
    """Command-line flags from the fields of :class:`Args`, each field's docstring its
    help."""
    return tyro.cli(
        Args, description=__doc__.splitlines()[0], config=(tyro.conf.FlagConversionOff,)
    )


def main(args: Args) -> dict:
    policy_path = Path(args.policy)
    if not policy_path.exists():
        raise SystemExit(
            f"{policy_path}: no such policy; train one first with examples/ppo_gripper_control.py"
        )
    q = train_speed_selection(
        "paper", episodes=args.q_episodes, seed=args.seed, samples=args.q_samples
    )
    speed = q.best_speed
    print(
        f"Q-learning ({args.q_episodes} episodes, seed {args.seed}): best constant speed "
        f"{speed:.4f} rad/s ({speed / math.pi:.3f}pi)"
    )

    sidecar = policy_sidecar(policy_path)
    env = gym.make(ENV_ID, **sidecar.get("env_kwargs", {}))
    ppo = PolicyRunner(
        policy_path,
        env.observation_space,
        env.action_space,
        sidecar.get("obs_norm"),
        sidecar.get("action_mode", "continuous"),
    )
    grasp = OpenLoopGrasp(env.unwrapped.settings, speed)
    seeds = range(args.eval_seed, args.eval_seed + args.eval_episodes)
    results = {"args": dataclasses.asdict(args), "q_best_speed": speed, "protocols": {}}
    for protocol, fresh in (("fresh", True), ("aging", False)):
        rows = {
            "ppo": evaluate_policy(env, ppo, seeds, new_gripper_each=fresh).to_dict(),
            "q-learning speed": evaluate_policy(
                env, grasp, seeds, new_gripper_each=fresh
            ).to_dict(),
        }
        results["protocols"][protocol] = rows
        print(f"\n{protocol} gripper, {args.eval_episodes} held-out episodes:")
        print(
            f"  {'policy':18s} {'return':>9s} {'+-sem':>7s} {'e_final (rad)':>14s} "
            f"{'max spread (deg)':>17s}"
        )
        for name, r in rows.items():
            print(
                f"  {name:18s} {r['mean_return']:9.4f} {r['sem_return']:7.4f} "
                f"{r['final_tracking_error_rad']:14.4f} {r['max_spread_deg']:17.2f}"
            )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, results)
    env.close()
    return results


if __name__ == "__main__":
    main(parse_args())
