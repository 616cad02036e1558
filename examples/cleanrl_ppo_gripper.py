"""CleanRL-style PPO (torch) on the native vector form of ``softtwin/GripperControl-v0``.

One readable file in the manner of CleanRL's ``ppo_continuous_action.py``, written for
Gymnasium 1.x (``pip install 'softtwin[rl]'``). The grippers step in one compiled call:
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``.

The native vector env autoresets at the next step (``AutoresetMode.NEXT_STEP``): the step
after a sub-environment terminated or was truncated is a reset step, whose action is ignored
and whose reward (0) and observation (the first of the new episode) belong to no transition.
This script therefore

- adds a step's reward into the running episode return only when the step is not a reset step,
  and logs the return and length when the step ends the episode;
- trains on no reset step (they are masked out of the minibatches and of GAE);
- bootstraps a truncated episode from the value of its last observation (returned by the done
  step itself under NEXT_STEP), and a terminated one from 0.

CleanRL's own scripts target Gymnasium 0.29 (``final_info``, ``final_observation``), which
1.x no longer has.

Run (200k steps)::

    python examples/cleanrl_ppo_gripper.py --seed 0

Outputs in ``--out`` (default ``runs/cleanrl_ppo_gripper``): ``episodes.jsonl`` (one line per
finished episode: env, global step, return, length), ``summary.json`` and, with
``--save-actions True``, ``actions.npy`` (every action sent to the env, (steps, envs, pumps)).
"""

from __future__ import annotations

import dataclasses
import json
import random
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import tyro
from torch import nn
from torch.distributions.normal import Normal

import softtwin  # noqa: F401  (registers the environments)
from softtwin.io import write_json_atomic

ENV_ID = "softtwin/GripperControl-v0"


@dataclass
class Args:
    seed: int = 0
    """seed of the run: environment draws, network initialisation, action sampling"""
    torch_deterministic: bool = True
    """torch.backends.cudnn.deterministic (for runs on a GPU)"""
    total_timesteps: int = 200_000
    """environment steps of training (reset steps included)"""
    num_envs: int = 64
    """grippers stepped together by the native vector env"""
    num_steps: int = 128
    """steps per environment per rollout"""
    learning_rate: float = 3e-4
    """Adam step size"""
    anneal_lr: bool = True
    """anneal the learning rate linearly to 0"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    num_minibatches: int = 4
    """minibatches per epoch"""
    update_epochs: int = 10
    """passes over each rollout"""
    norm_adv: bool = True
    """normalise advantages per minibatch"""
    clip_coef: float = 0.2
    """PPO surrogate clipping coefficient"""
    clip_vloss: bool = True
    """clip the value loss as in the PPO paper"""
    ent_coef: float = 0.0
    """entropy bonus coefficient"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """gradient clipping norm"""
    action_deadband: float = 0.1
    """environment argument: commands below this fraction of max_speed stop the motor"""
    max_episode_steps: int = 200
    """environment argument: steps per episode before truncation (200: 10 s)"""
    torch_threads: int = 1
    """torch CPU threads"""
    save_actions: bool = False
    """write every action sent to the env into actions.npy (for replaying the run)"""
    out: str = "runs/cleanrl_ppo_gripper"
    """folder of episodes.jsonl, summary.json and actions.npy"""


def layer_init(layer: nn.Linear, std: float = np.sqrt(2), bias_const: float = 0.0) -> nn.Linear:
    """Orthogonal weights, constant bias (CleanRL's initialisation)."""
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    """Gaussian policy and value function; observations scaled to [-1, 1] by their bounds."""

    def __init__(self, envs: gym.vector.VectorEnv):
        super().__init__()
        space = envs.single_observation_space
        self.register_buffer("obs_mid", torch.tensor((space.high + space.low) / 2))
        self.register_buffer("obs_half", torch.tensor((space.high - space.low) / 2))
        n_obs = int(np.prod(space.shape))
        n_act = int(np.prod(envs.single_action_space.shape))
        self.critic = nn.Sequential(
            layer_init(nn.Linear(n_obs, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(n_obs, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, n_act), std=0.01),
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, n_act))

    def scale(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.obs_mid) / self.obs_half

    def get_value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(self.scale(x))

    def get_action_and_value(self, x: torch.Tensor, action: torch.Tensor | None = None):
        x = self.scale(x)
        mean = self.actor_mean(x)
        probs = Normal(mean, torch.exp(self.actor_logstd.expand_as(mean)))
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def main(args: Args) -> dict:
    batch_size = args.num_envs * args.num_steps
    minibatch_size = batch_size // args.num_minibatches
    num_iterations = max(1, args.total_timesteps // batch_size)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(args.torch_threads)

    envs = gym.make_vec(
        ENV_ID,
        num_envs=args.num_envs,
        vectorization_mode="vector_entry_point",
        action_deadband=args.action_deadband,
        max_episode_steps=args.max_episode_steps,
    )
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    agent = Agent(envs)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    shape = (args.num_steps, args.num_envs)
    obs = torch.zeros(shape + envs.single_observation_space.shape)
    actions = torch.zeros(shape + envs.single_action_space.shape)
    logprobs = torch.zeros(shape)
    rewards = torch.zeros(shape)
    terminations = torch.zeros(shape)
    dones = torch.zeros(shape)
    values = torch.zeros(shape)
    valid = torch.zeros(shape, dtype=torch.bool)  # False on reset steps

    global_step = 0
    start_time = time.time()
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs = torch.tensor(next_obs)
    # rows whose next step is a reset step (they ended an episode at the last step)
    autoreset = np.zeros(args.num_envs, dtype=bool)
    episode_return = np.zeros(args.num_envs)
    episode_length = np.zeros(args.num_envs, dtype=np.int64)
    episodes = []
    sent = []
    trained = 0
    log = (out / "episodes.jsonl").open("w")

    for iteration in range(1, num_iterations + 1):
        if args.anneal_lr:
            frac = 1.0 - (iteration - 1.0) / num_iterations
            optimizer.param_groups[0]["lr"] = frac * args.learning_rate

        for step in range(args.num_steps):
            global_step += args.num_envs
            obs[step] = next_obs
            valid[step] = torch.tensor(~autoreset)
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
                values[step] = value.flatten()
            actions[step] = action
            logprobs[step] = logprob
            act = action.numpy().clip(-1.0, 1.0)
            if args.save_actions:
                sent.append(act.copy())
            next_obs_np, reward, terminated, truncated, _ = envs.step(act)
            done = terminated | truncated
            rewards[step] = torch.tensor(reward, dtype=torch.float32)
            terminations[step] = torch.tensor(terminated, dtype=torch.float32)
            dones[step] = torch.tensor(done, dtype=torch.float32)
            next_obs = torch.tensor(next_obs_np)

            # a reset step belongs to no episode: its reward is not counted
            counted = ~autoreset
            episode_return[counted] += reward[counted]
            episode_length[counted] += 1
            for i in np.flatnonzero(done & counted):
                row = {
                    "env": int(i),
                    "global_step": global_step,
                    "return": float(episode_return[i]),
                    "length": int(episode_length[i]),
                }
                episodes.append(row)
                log.write(json.dumps(row) + "\n")
            episode_return[done] = 0.0
            episode_length[done] = 0
            autoreset = done

        # GAE over the valid steps. At a done step the next observation is the last one of the
        # episode (NEXT_STEP), so truncation bootstraps from its value; termination from 0.
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            lastgaelam = torch.zeros(args.num_envs)
            for t in reversed(range(args.num_steps)):
                nextvalues = next_value if t == args.num_steps - 1 else values[t + 1]
                delta = rewards[t] + args.gamma * nextvalues * (1 - terminations[t]) - values[t]
                lastgaelam = delta + args.gamma * args.gae_lambda * (1 - dones[t]) * lastgaelam
                lastgaelam = torch.where(valid[t], lastgaelam, torch.zeros_like(lastgaelam))
                advantages[t] = lastgaelam.flatten()
            returns = advantages + values

        keep = valid.reshape(-1)
        b_obs = obs.reshape((-1,) + envs.single_observation_space.shape)[keep]
        b_logprobs = logprobs.reshape(-1)[keep]
        b_actions = actions.reshape((-1,) + envs.single_action_space.shape)[keep]
        b_advantages = advantages.reshape(-1)[keep]
        b_returns = returns.reshape(-1)[keep]
        b_values = values.reshape(-1)[keep]
        n_valid = int(keep.sum())
        trained += n_valid

        b_inds = np.arange(n_valid)
        clipfracs = []
        for _ in range(args.update_epochs):
            np.random.shuffle(b_inds)
            for start in range(0, n_valid, minibatch_size):
                mb_inds = b_inds[start : start + minibatch_size]
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(
                    b_obs[mb_inds], b_actions[mb_inds]
                )
                logratio = newlogprob - b_logprobs[mb_inds]
                ratio = logratio.exp()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs.append(((ratio - 1.0).abs() > args.clip_coef).float().mean().item())
                mb_advantages = b_advantages[mb_inds]
                if args.norm_adv and mb_advantages.numel() > 1:
                    mb_advantages = (mb_advantages - mb_advantages.mean()) / (
                        mb_advantages.std() + 1e-8
                    )
                pg_loss1 = -mb_advantages * ratio
                pg_loss2 = -mb_advantages * torch.clamp(
                    ratio, 1 - args.clip_coef, 1 + args.clip_coef
                )
                pg_loss = torch.max(pg_loss1, pg_loss2).mean()
                newvalue = newvalue.view(-1)
                if args.clip_vloss:
                    v_loss_unclipped = (newvalue - b_returns[mb_inds]) ** 2
                    v_clipped = b_values[mb_inds] + torch.clamp(
                        newvalue - b_values[mb_inds], -args.clip_coef, args.clip_coef
                    )
                    v_loss_clipped = (v_clipped - b_returns[mb_inds]) ** 2
                    v_loss = 0.5 * torch.max(v_loss_unclipped, v_loss_clipped).mean()
                else:
                    v_loss = 0.5 * ((newvalue - b_returns[mb_inds]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + v_loss * args.vf_coef
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()

        recent = [e["return"] for e in episodes[-20:]]
        mean_ret = f"{np.mean(recent):8.4f}" if recent else "     n/a"
        sps = int(global_step / (time.time() - start_time))
        print(
            f"iteration {iteration:4d}  step {global_step:8d}  SPS {sps:6d}  "
            f"mean return (20 ep) {mean_ret}  approx_kl {approx_kl.item():.4f}  "
            f"clipfrac {np.mean(clipfracs):.3f}",
            flush=True,
        )

    log.close()
    envs.close()
    if args.save_actions:
        np.save(out / "actions.npy", np.stack(sent))
    summary = {
        "args": dataclasses.asdict(args),
        "global_steps": global_step,
        "trained_transitions": trained,
        "episodes": len(episodes),
        "sps": global_step / (time.time() - start_time),
    }
    write_json_atomic(out / "summary.json", summary)
    return summary


if __name__ == "__main__":
    main(tyro.cli(Args, description=__doc__.splitlines()[0], config=(tyro.conf.FlagConversionOff,)))
