"""CLI commands of the learning environments: ``animate``.

``softtwin animate --preset paper --speed 2pi --out grasp.gif`` draws a grasp command of the twin
(the fingers as constant-curvature arcs, targets dashed) as a GIF; ``--policy FILE.zip`` draws an
episode of ``softtwin/GripperControl-v0`` driven by a Stable-Baselines3 PPO policy instead.

Policy files are read without unpickling anything: the network weights come from the zip's
``policy.pth`` through ``torch.load(weights_only=True)``, its settings from the zip's JSON. An
optional sidecar ``FILE.softtwin.json`` (written by ``examples/ppo_gripper_control.py``) gives the
environment's arguments and the observation normalisation the policy was trained with.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from .cli import ConfigOpt, PresetOpt, QuietOpt, app, resolve_config, speed_value, user_errors
from .config import ConfigError

__all__ = ["animate", "load_ppo_policy", "policy_sidecar", "PolicyRunner"]

#: Environment arguments a sidecar may set (the rest come from the command line).
SIDECAR_ENV_KEYS = (
    "control_period", "substeps", "target_range", "target_per", "domain_randomization",
    "sensor_noise", "reward_weights", "omega_limit", "action_deadband",
)  # fmt: skip


@app.command()
def animate(
    out: Path = typer.Option(..., "--out", help="GIF to write (.gif); replaced atomically"),
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    speed: Optional[str] = typer.Option(None, help="grasp motor speed, rad/s (default 2pi)"),
    target: Optional[float] = typer.Option(None, help="target angle, rad (default: config's)"),
    seed: Optional[int] = typer.Option(
        None, help="grasp: sample one trial (default nominal); policy: episode seed (default 0)"
    ),
    duration: Optional[float] = typer.Option(None, help="simulated time, s (default: settled)"),
    fps: float = typer.Option(20.0, help="frames per second of the GIF, (0, 50]"),
    policy: Optional[Path] = typer.Option(None, help="Stable-Baselines3 PPO .zip to drive the env"),
    quiet: bool = QuietOpt,
) -> None:
    """Write a GIF of the fingers over a grasp command or over a policy's episode."""
    with user_errors():
        _check_gif_path(out)
        if not (math.isfinite(fps) and 0 < fps <= 50):
            raise ConfigError(f"fps = {fps}: allowed 0 < fps <= 50")
        cfg = resolve_config(preset, config)
        if policy is not None:
            if speed is not None:
                raise ConfigError("--speed: not used with --policy (the policy sets the speed)")
            frames, fps_used, summary = _policy_frames(cfg, policy, target, seed, duration, fps)
        else:
            v = speed_value(speed if speed is not None else "2pi")
            frames, fps_used, summary = _grasp_frames(cfg, v, target, seed, duration, fps)
        from .envs.render import write_gif

        write_gif(out, frames, fps_used)
    if not quiet:
        typer.echo(f"{summary}; {len(frames)} frames at {fps_used:g} fps -> {out}")


def _check_gif_path(path: Path) -> None:
    if path.suffix.lower() != ".gif":
        raise ConfigError(f"--out {path}: must end in .gif")
    if path.is_dir():
        raise ConfigError(f"--out {path}: is a folder, expected a file path")
    if not path.parent.exists():
        raise ConfigError(f"--out {path}: folder {path.parent} does not exist")


def _grasp_frames(cfg, speed, target, seed, duration, fps):
    from .envs.render import GripperDrawing
    from .sim import simulate

    run = simulate(cfg, target=target, speed=speed, duration=duration, seed=seed)
    dt = float(run.t[1] - run.t[0])
    stride = max(1, int(round(1.0 / (fps * dt))))
    a_pump = [f.pump for f in cfg.fingers]
    drawing = GripperDrawing(cfg.n_fingers, a_pump, [f.theta_max for f in cfg.fingers],
                             [p.max_pressure for p in cfg.pumps], title=cfg.name)  # fmt: skip
    try:
        frames = [
            drawing.draw(run.theta[:, k], run.target, run.pressure[:, k], float(run.t[k]))
            for k in range(0, run.t.size, stride)
        ]
    finally:
        drawing.close()
    what = "nominal" if seed is None else f"trial seed {seed}"
    summary = (f"{cfg.name}: grasp at {speed:.4f} rad/s ({what}), max spread "
               f"{np.degrees(run.max_spread):.2f} deg")  # fmt: skip
    return frames, 1.0 / (stride * dt), summary


def _policy_frames(cfg, policy_path, target, seed, duration, fps):
    from .envs.gripper_control import GripperControlEnv

    sidecar = policy_sidecar(policy_path)
    env_kwargs = {k: v for k, v in sidecar.get("env_kwargs", {}).items() if k in SIDECAR_ENV_KEYS}
    env = GripperControlEnv(config=cfg, render_mode="rgb_array", **env_kwargs)
    try:
        runner = PolicyRunner(policy_path, env.observation_space, env.action_space,
                              sidecar.get("obs_norm"),
                              sidecar.get("action_mode", "continuous"))  # fmt: skip
        period = env.settings.control_period
        n_steps = 200 if duration is None else int(round(duration / period))
        if n_steps < 1:
            raise ConfigError(f"duration = {duration} s: shorter than one control period {period} s")
        options = None if target is None else {"target": target}
        obs, _ = env.reset(seed=0 if seed is None else seed, options=options)
        stride = max(1, int(round(1.0 / (fps * period))))
        frames = [env.render()]
        ret = 0.0
        for k in range(1, n_steps + 1):
            obs, reward, terminated, _, info = env.step(runner(obs))
            ret += reward
            if k % stride == 0:
                frames.append(env.render())
            if terminated:
                break
    finally:
        env.close()
    summary = (f"{cfg.name}: policy {policy_path.name}, episode return {ret:.4f}, final tracking "
               f"error {info['tracking_error']:.4f} rad")  # fmt: skip
    return frames, 1.0 / (stride * period), summary


def policy_sidecar(policy_path: Path) -> dict:
    """The JSON sidecar of a policy file (``FILE.softtwin.json``), or {} when there is none."""
    side = policy_path.with_suffix(".softtwin.json")
    if not side.exists():
        return {}
    try:
        data = json.loads(side.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"{side}: not a readable JSON sidecar ({err})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{side}: expected a JSON object")
    return data


def load_ppo_policy(path: Path, observation_space, action_space):
    """The actor-critic network of a Stable-Baselines3 PPO zip, without unpickling.

    Reads the zip's JSON ``data`` for the policy class, ``use_sde`` and the policy's keyword
    arguments (which must be plain JSON) and loads ``policy.pth`` with ``torch.load(weights_only=True)``.

    Raises
    ------
    ConfigError
        If the file is not such a zip, needs pickled settings, or does not fit the spaces.
    ImportError
        If Stable-Baselines3 / torch are not installed (``pip install softtwin[rl]``).
    """
    import io
    import zipfile

    try:
        import torch
        from stable_baselines3.common.policies import ActorCriticPolicy
    except ImportError as err:
        raise ImportError(f"--policy needs Stable-Baselines3 and torch: pip install 'softtwin[rl]' ({err})") from None
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"policy {path}: no such file")
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
            weights = z.read("policy.pth")
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"policy {path}: not a Stable-Baselines3 model zip ({err})") from None
    cls = data.get("policy_class", {})
    if not (isinstance(cls, dict) and "ActorCriticPolicy.__init__" in str(cls.get("__init__", ""))):
        raise ConfigError(f"policy {path}: not a PPO MlpPolicy (ActorCriticPolicy)")
    kwargs = data.get("policy_kwargs", {})
    if not isinstance(kwargs, dict) or ":serialized:" in kwargs:
        raise ConfigError(f"policy {path}: policy_kwargs are pickled, refusing to load them; "
                          "train with plain JSON policy_kwargs (e.g. net_arch, log_std_init)")  # fmt: skip
    shape = data.get("observation_space", {}).get("_shape")
    if shape is not None and tuple(shape) != observation_space.shape:
        raise ConfigError(f"policy {path}: observations of shape {tuple(shape)}, the environment "
                          f"gives {observation_space.shape}")  # fmt: skip
    use_sde = data.get("use_sde", False)
    if not isinstance(use_sde, bool):
        raise ConfigError(f"policy {path}: use_sde = {use_sde!r} is not a bool")
    net = ActorCriticPolicy(observation_space, action_space, lr_schedule=lambda _: 0.0,
                            use_sde=use_sde, **kwargs)  # fmt: skip
    state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    try:
        net.load_state_dict(state)
    except RuntimeError as err:
        first = " ".join(line.strip() for line in str(err).splitlines()[:2])
        raise ConfigError(f"policy {path}: weights do not fit the environment ({first})") from None
    net.set_training_mode(False)
    return net


class PolicyRunner:
    """Deterministic actions of a PPO policy file for raw observations of the environment.

    ``obs_norm`` (from the sidecar) holds ``mean``, ``var``, ``epsilon`` and ``clip`` of
    Stable-Baselines3's ``VecNormalize``; observations are normalised the same way first.
    ``action_mode`` (from the sidecar): "continuous", or "full-speed" for a policy trained
    through :class:`softtwin.envs.wrappers.FullSpeedActions` (its choices are mapped back).
    """

    def __init__(self, path, observation_space, action_space, obs_norm: dict | None = None,
                 action_mode: str = "continuous"):  # fmt: skip
        from .envs.wrappers import ACTION_MODES

        if action_mode not in ACTION_MODES:
            raise ConfigError(f"policy sidecar action_mode = {action_mode!r}: allowed "
                              f"{', '.join(ACTION_MODES)}")  # fmt: skip
        self.full_speed = action_mode == "full-speed"
        if self.full_speed:
            import gymnasium as gym

            action_space = gym.spaces.MultiDiscrete([3] * action_space.shape[0])
        self.net = load_ppo_policy(path, observation_space, action_space)
        self.norm = None
        if obs_norm:
            try:
                mean = np.asarray(obs_norm["mean"], dtype=np.float64)
                var = np.asarray(obs_norm["var"], dtype=np.float64)
                eps, clip = float(obs_norm["epsilon"]), float(obs_norm["clip"])
            except (KeyError, TypeError, ValueError) as err:
                raise ConfigError(f"policy sidecar obs_norm: incomplete ({err})") from None
            if mean.shape != observation_space.shape or var.shape != observation_space.shape:
                raise ConfigError("policy sidecar obs_norm: mean/var do not fit the observations")
            self.norm = (mean, np.sqrt(var + eps), clip)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if self.norm is not None:
            mean, scale, clip = self.norm
            x = np.clip((x - mean) / scale, -clip, clip)
        action, _ = self.net.predict(x.astype(np.float32), deterministic=True)
        if self.full_speed:
            from .envs.wrappers import full_speed_action

            return full_speed_action(action)
        return action
