"""DQN on ``softtwin/SpeedSelection-v0``: the paper's speed search with function approximation.

The paper (Yang & Lin, Sec. V-A) names DQN as the next step after its tabular Q-learning of
the motor speed. This single-file script in the manner of CleanRL trains Stable-Baselines3's DQN
(``pip install 'softtwin[rl]'``) on the same environment: each step commands one grasp at one
of the six speeds and is rewarded with minus the spread of the fingers' steady-state errors
over a Monte Carlo batch. It logs steps per second and episode returns, then prints the learned
Q-value of every speed at the start state and the greedy speed.

Run::

    python examples/dqn_speed_selection.py --total-timesteps 3000 --seed 0
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import tyro

import softtwin  # noqa: F401  (registers the environments)
from softtwin.io import write_json_atomic

ENV_ID = "softtwin/SpeedSelection-v0"


@dataclass
class Args:
    seed: int = 0
    """seed of the run: Monte Carlo batches, network initialisation, exploration"""
    total_timesteps: int = 3000
    """environment steps (grasps, each measured with `samples` Monte Carlo trials)"""
    samples: int = 128
    """Monte Carlo trials per step"""
    learning_rate: float = 1e-3
    """Adam step size"""
    buffer_size: int = 10_000
    """replay buffer size"""
    learning_starts: int = 200
    """steps of random speeds before learning"""
    batch_size: int = 64
    """minibatch size"""
    gamma: float = 0.95
    """discount factor (the paper's)"""
    target_update_interval: int = 100
    """steps between target-network copies"""
    exploration_fraction: float = 0.5
    """fraction of training over which epsilon falls from 1 to its final value"""
    exploration_final_eps: float = 0.05
    """final epsilon"""
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    """hidden layers of the Q-network"""
    torch_threads: int = 1
    """torch CPU threads"""
    out: str = "runs/dqn_speed"
    """folder of model.zip and results.json"""


def parse_args() -> Args:
    """Command-line flags from the fields of :class:`Args` (``--total-timesteps 500``), each
    field's docstring its help."""
    return tyro.cli(
        Args, description=__doc__.splitlines()[0], config=(tyro.conf.FlagConversionOff,)
    )


def main(args: Args) -> dict:
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(args.seed)  # Python, numpy's global and torch generators (used by SB3)
    torch.set_num_threads(args.torch_threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = Monitor(gym.make(ENV_ID, samples=args.samples))
    env.reset(seed=args.seed)  # seeds the environment's own generator (its Monte Carlo seeds)
    env.action_space.seed(args.seed)  # DQN's random actions while filling the buffer

    class Log(BaseCallback):
        """Steps per second and the last episode's return, every 5 episodes."""

        def _on_training_start(self):
            self.t0 = time.perf_counter()
            self.episodes = 0

        def _on_step(self):
            for info in self.locals.get("infos", []):
                if "episode" in info:
                    self.episodes += 1
                    if self.episodes % 5 == 0:
                        sps = self.num_timesteps / (time.perf_counter() - self.t0)
                        print(
                            f"step {self.num_timesteps:6d}  SPS {sps:6.1f}  episode "
                            f"{self.episodes:4d} return {info['episode']['r']:8.4f}  "
                            f"eps {self.model.exploration_rate:.2f}",
                            flush=True,
                        )
            return True

    model = DQN(
        "MlpPolicy",
        env,
        learning_rate=args.learning_rate,
        buffer_size=args.buffer_size,
        learning_starts=args.learning_starts,
        batch_size=args.batch_size,
        gamma=args.gamma,
        target_update_interval=args.target_update_interval,
        exploration_fraction=args.exploration_fraction,
        exploration_final_eps=args.exploration_final_eps,
        policy_kwargs={"net_arch": list(args.net_arch)},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(args.total_timesteps, callback=Log())
    seconds = time.perf_counter() - t0
    model.save(out / "model.zip")

    speeds = env.unwrapped.speeds
    obs0, _ = env.reset()
    with torch.no_grad():
        q0 = model.q_net(model.q_net.obs_to_tensor(obs0)[0]).numpy()[0]
    greedy = int(np.argmax(q0))
    print(
        f"\nDQN after {args.total_timesteps} steps ({seconds:.1f} s, "
        f"{args.total_timesteps / seconds:.1f} steps/s), Q at the start state:"
    )
    for k, (v, q) in enumerate(zip(speeds, q0)):
        mark = "  <- greedy" if k == greedy else ""
        print(f"  speed {v / math.pi:5.3f}pi rad/s  Q {q:9.4f}{mark}")
    print(f"greedy speed: {speeds[greedy]:.4f} rad/s ({speeds[greedy] / math.pi:.3f}pi)")
    results = {
        "args": dataclasses.asdict(args),
        "seconds": seconds,
        "speeds": [float(v) for v in speeds],
        "q_start": [float(q) for q in q0],
        "greedy_speed": float(speeds[greedy]),
        "episode_returns": [float(r) for r in env.get_episode_rewards()],
    }
    write_json_atomic(out / "results.json", results)
    env.close()
    return results


if __name__ == "__main__":
    main(parse_args())
