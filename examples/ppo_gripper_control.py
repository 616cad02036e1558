"""PPO on ``softtwin/GripperControl-v0``, against the paper's best constant-speed command.

A single-file training script in the manner of CleanRL, using Stable-Baselines3's PPO
(``pip install 'softtwin[rl]'``). It trains a feedback policy for the motor speed of the paper's
two-finger, one-pump gripper, then evaluates it and the open-loop constant-speed grasp command
at each of the paper's six speeds on the same held-out episodes (same parameter draws, same
targets) and prints mean episode return, settled tracking error and finger spread for each.

Two evaluation protocols, both over ``--eval-episodes`` seeded episodes:

- ``fresh``: a new gripper in every episode;
- ``aging``: one gripper through all episodes, softening as it works (the environment's default
  across resets).

By default PPO chooses, per motor and control period, stop, full speed forward or full speed
back (``--action-mode full-speed``): the twin's parameter spread grows when a pump moves slowly,
so corrections pay only at full speed. ``--action-mode continuous`` gives PPO the environment's
continuous speeds instead (with gSDE exploration). Training grippers are fresh every episode.

The training grippers step together in the native vector environment, through
:func:`softtwin.envs.sb3.make_vec_env` (``--vec native``, the default); ``--vec dummy`` steps
them one by one in Stable-Baselines3's ``DummyVecEnv``, with the same numbers and so the same
policy. The script prints the training steps per second; docs/envs.md gives the gain measured.

Run (300k steps; two to three minutes on this 2-core machine)::

    python examples/ppo_gripper_control.py --seed 0

``--config pneumatic`` trains and evaluates on the physical tier (air in the syringe and the
chambers, hysteresis, creep, Mullins softening; docs/model.md). Beside the constant speeds, a
hand-written feedback baseline is evaluated on the same episodes: the best constant command,
then full-speed bursts of one control period every second while the mean error exceeds
0.03 rad, and the same corrections at a sixth of full speed over six periods
(``results.json``, ``hand_written``), which tells whether full-speed corrections pay on the
tier and whether their speed matters.

Outputs in ``--out`` (default ``runs/ppo_gripper``): ``model.zip`` (Stable-Baselines3),
``model.softtwin.json`` (environment arguments and observation normalisation, read by
``softtwin animate --policy``) and ``results.json`` (all numbers printed).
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
from softtwin.envs.wrappers import ACTION_MODES, FullSpeedActions, full_speed_action
from softtwin.io import write_json_atomic
from softtwin.policies import OpenLoopGrasp, evaluate_policy

ENV_ID = "softtwin/GripperControl-v0"
VEC_KINDS = ("native", "dummy")


@dataclass
class Args:
    seed: int = 0
    """seed of the run: environment draws, network initialisation, exploration"""
    config: str = "paper"
    """preset (or .toml) of the gripper: paper, or pneumatic for the physical tier"""
    total_timesteps: int = 300_000
    """environment steps of training (about two to three minutes on this 2-core machine)"""
    num_envs: int = 8
    """parallel environments"""
    vec: str = "native"
    """native: the grippers step in one compiled call (softtwin.envs.sb3.make_vec_env); dummy:
    Stable-Baselines3's DummyVecEnv of single environments, stepped one by one"""
    n_steps: int = 128
    """steps per environment per PPO rollout"""
    batch_size: int = 256
    """minibatch size of the PPO update"""
    n_epochs: int = 10
    """passes over each rollout"""
    learning_rate: float = 1e-3
    """Adam step size"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    use_sde: bool = True
    """state-dependent exploration (gSDE): smooth exploration noise, resampled every 4 steps"""
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    """hidden layers of the policy and value networks"""
    action_deadband: float = 0.1
    """environment argument: commands below this fraction of max_speed stop the motor"""
    action_mode: str = "full-speed"
    """full-speed: PPO chooses per motor stop, full speed forward or full speed back
    (softtwin.envs.wrappers.FullSpeedActions); continuous: PPO sets each motor speed in [-1, 1]"""
    new_gripper_every: int = 1
    """training only: every n-th episode of an environment starts with a fresh gripper (1: every
    episode; 0 = never: each training gripper ages from new to worn, the environment's default)"""
    eval_episodes: int = 100
    """held-out evaluation episodes per protocol"""
    eval_seed: int = 1_000_000
    """evaluation episode k is reset with seed eval_seed + k (training streams never use these)"""
    torch_threads: int = 1
    """torch CPU threads"""
    out: str = "runs/ppo_gripper"
    """folder of the model, its sidecar and results.json"""


def parse_args() -> Args:
    """Command-line flags from the fields of :class:`Args` (``--total-timesteps 5000``), each
    field's docstring its help; booleans as ``--use-sde True`` or ``False``."""
    return tyro.cli(
        Args, description=__doc__.splitlines()[0], config=(tyro.conf.FlagConversionOff,)
    )


class FreshGripperEvery(gym.Wrapper):
    """Start every n-th episode with a fresh gripper (``reset(options={"new_gripper": True})``)."""

    def __init__(self, env: gym.Env, every: int):
        super().__init__(env)
        self.every = every
        self.episodes = 0

    def reset(self, *, seed=None, options=None):
        self.episodes += 1
        if self.every and self.episodes % self.every == 0:
            options = {**(options or {}), "new_gripper": True}
        return self.env.reset(seed=seed, options=options)


class BurstCorrection:
    """The constant-speed grasp command, then corrections toward the target in bursts.

    After :class:`~softtwin.policies.OpenLoopGrasp` at ``speed`` has stopped, every ``every``
    seconds each pump whose fingers' mean error exceeds ``threshold`` (rad) runs toward the
    target (forward when the fingers are short of it): one control period at full speed, or,
    with ``fraction`` < 1, ``round(1 / fraction)`` periods at that fraction of full speed (the
    same travel, slowly).
    """

    def __init__(
        self,
        settings,
        speed: float,
        threshold: float = 0.03,
        every: float = 1.0,
        fraction: float = 1.0,
    ):
        self.grasp = OpenLoopGrasp(settings, speed)
        self.f, self.p = settings.n_fingers, settings.n_pumps
        self.pump_of = np.asarray(settings.arrays.pump_of)
        self.period = max(1, round(every / settings.control_period))
        self.threshold = threshold
        self.fraction = fraction
        self.length = max(1, round(1.0 / fraction))
        self.k = 0
        self.burst = np.zeros(self.p, dtype=np.float32)

    def reset(self, target) -> None:
        self.grasp.reset(target)
        self.k = 0
        self.burst[:] = 0.0

    def __call__(self, obs):
        a = self.grasp(obs)
        self.k += 1
        after = self.k - int(self.grasp.steps.max())
        if after <= 0:
            return a
        phase = (after - 1) % self.period
        if phase == 0:  # decide this burst's direction per pump
            f, p = self.f, self.p
            err = obs[2 * f + p :] - obs[:f]
            for j in range(p):
                e = float(err[self.pump_of == j].mean())
                self.burst[j] = 0.0 if abs(e) <= self.threshold else np.sign(e) * self.fraction
        return self.burst.copy() if phase < self.length else np.zeros(self.p, dtype=np.float32)


def make_policy_fn(model, vec_normalize, action_mode: str = "continuous"):
    """Deterministic actions of the raw environment for raw observations, normalised as during
    training (and mapped from the full-speed choices when ``action_mode`` is full-speed)."""
    rms, eps, clip = vec_normalize.obs_rms, vec_normalize.epsilon, vec_normalize.clip_obs

    def act(obs):
        x = np.clip((obs - rms.mean) / np.sqrt(rms.var + eps), -clip, clip)
        a = model.predict(x.astype(np.float32), deterministic=True)[0]
        return full_speed_action(a) if action_mode == "full-speed" else a

    return act


def main(args: Args) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from softtwin.envs.sb3 import make_vec_env as make_native_vec_env

    # Python's, numpy's global and torch's generators (SB3 draws minibatch orders and network
    # weights from them); the environments draw from their own seeded generators.
    set_random_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    env_kwargs = {"action_deadband": args.action_deadband}
    if args.config != "paper":  # the environment's default
        env_kwargs["config"] = args.config
    if args.action_mode not in ACTION_MODES:
        raise SystemExit(f"--action-mode {args.action_mode!r}: allowed {', '.join(ACTION_MODES)}")
    if args.vec not in VEC_KINDS:
        raise SystemExit(f"--vec {args.vec!r}: allowed {', '.join(VEC_KINDS)}")
    if args.eval_episodes < 2:  # the comparison reports standard errors over the episodes
        raise SystemExit(f"--eval-episodes {args.eval_episodes}: allowed a whole number >= 2")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def make_env():
        env = FreshGripperEvery(gym.make(ENV_ID, **env_kwargs), args.new_gripper_every)
        return FullSpeedActions(env) if args.action_mode == "full-speed" else env

    if args.vec == "native":
        venv = make_native_vec_env(
            args.num_envs,
            seed=args.seed,
            action_mode=args.action_mode,
            new_gripper_every=args.new_gripper_every,
            **env_kwargs,
        )
    else:
        venv = make_vec_env(make_env, n_envs=args.num_envs, seed=args.seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=args.gamma)

    class Log(BaseCallback):
        """Steps per second and the mean return of the last 20 episodes, once per rollout."""

        def _on_training_start(self):
            self.t0 = time.perf_counter()

        def _on_step(self):
            return True

        def _on_rollout_end(self):
            buf = [e["r"] for e in self.model.ep_info_buffer][-20:]
            sps = self.num_timesteps / (time.perf_counter() - self.t0)
            ret = f"{np.mean(buf):8.4f}" if buf else "     n/a"
            print(
                f"step {self.num_timesteps:7d}  SPS {sps:6.0f}  mean return (20 ep) {ret}",
                flush=True,
            )

    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.learning_rate,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
        use_sde=args.use_sde and args.action_mode == "continuous",
        sde_sample_freq=4,
        policy_kwargs={"net_arch": list(args.net_arch)},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(args.total_timesteps, callback=Log())
    train_s = time.perf_counter() - t0
    print(
        f"trained {args.total_timesteps} steps in {train_s:.1f} s: "
        f"{args.total_timesteps / train_s:.0f} training steps/s ({args.vec} vector env, "
        f"{args.num_envs} envs)",
        flush=True,
    )
    model.save(out / "model.zip")
    rms = venv.obs_rms
    sidecar = {
        "env_id": ENV_ID,
        "env_kwargs": env_kwargs,
        "action_mode": args.action_mode,
        "obs_norm": {
            "mean": rms.mean.tolist(),
            "var": rms.var.tolist(),
            "epsilon": venv.epsilon,
            "clip": venv.clip_obs,
        },
        "args": dataclasses.asdict(args),
    }
    write_json_atomic(out / "model.softtwin.json", sidecar)

    # ---------------------------------------------------------------- evaluation
    env = gym.make(ENV_ID, **env_kwargs)
    seeds = range(args.eval_seed, args.eval_seed + args.eval_episodes)
    ppo = make_policy_fn(model, venv, args.action_mode)
    speeds = [k * math.pi / 3 for k in range(1, 7)]  # the paper's six speeds
    results = {
        "train_seconds": train_s,
        "train_sps": args.total_timesteps / train_s,
        "vec": args.vec,
        "protocols": {},
    }
    for protocol, fresh in (("fresh", True), ("aging", False)):
        stats = {"ppo": evaluate_policy(env, ppo, seeds, new_gripper_each=fresh)}
        for v in speeds:
            grasp = OpenLoopGrasp(env.unwrapped.settings, v)
            stats[f"constant {v / math.pi:.3f}pi"] = evaluate_policy(
                env, grasp, seeds, new_gripper_each=fresh
            )
        rows = {name: st.to_dict() for name, st in stats.items()}
        best = max((k for k in rows if k != "ppo"), key=lambda k: rows[k]["mean_return"])
        best_speed = speeds[list(stats).index(best) - 1]
        hand_written = {}
        for name, fraction in (("best constant + bursts", 1.0), ("best constant + slow", 1 / 6)):
            policy = BurstCorrection(env.unwrapped.settings, best_speed, fraction=fraction)
            st = evaluate_policy(env, policy, seeds, new_gripper_each=fresh)
            d = st.episode_return - stats[best].episode_return
            hand_written[name] = {
                **st.to_dict(),
                "minus_best_return": float(d.mean()),
                "minus_best_sem": float(d.std(ddof=1) / math.sqrt(d.size)),
            }
        # same episodes for both: the paired difference of returns and its standard error
        diff = stats["ppo"].episode_return - stats[best].episode_return
        sem = float(diff.std(ddof=1) / math.sqrt(diff.size)) if diff.size > 1 else float("nan")
        results["protocols"][protocol] = {
            "rows": rows,
            "best_constant": best,
            "ppo_minus_best_return": float(diff.mean()),
            "ppo_minus_best_sem": sem,
            "ppo_beats_best_constant": rows["ppo"]["mean_return"] > rows[best]["mean_return"],
            "hand_written": hand_written,
        }
        print(
            f"\n{protocol} gripper, {args.eval_episodes} held-out episodes "
            f"(seeds {args.eval_seed}..{args.eval_seed + args.eval_episodes - 1}):"
        )
        print(
            f"  {'policy':18s} {'return':>9s} {'+-sem':>7s} {'e_final (rad)':>14s} "
            f"{'max spread (deg)':>17s}"
        )
        for name, r in rows.items():
            mark = "  <- best constant" if name == best else ""
            print(
                f"  {name:18s} {r['mean_return']:9.4f} {r['sem_return']:7.4f} "
                f"{r['final_tracking_error_rad']:14.4f} {r['max_spread_deg']:17.2f}{mark}"
            )
        for name, hw in hand_written.items():
            label = name.replace("best constant", "best")
            print(
                f"  {label:18s} {hw['mean_return']:9.4f} {hw['sem_return']:7.4f} "
                f"{hw['final_tracking_error_rad']:14.4f} {hw['max_spread_deg']:17.2f}"
                f"  (minus best constant {hw['minus_best_return']:+.4f} +- "
                f"{hw['minus_best_sem']:.4f})"
            )
        verdict = (
            "beats"
            if results["protocols"][protocol]["ppo_beats_best_constant"]
            else "does NOT beat"
        )
        print(
            f"  PPO {verdict} the best constant speed ({best}) in mean return: paired "
            f"difference {diff.mean():+.4f} +- {sem:.4f} (sem)"
        )
    write_json_atomic(out / "results.json", {"args": dataclasses.asdict(args), **results})
    env.close()
    venv.close()
    return results


if __name__ == "__main__":
    main(parse_args())
