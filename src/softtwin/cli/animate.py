"""Command of the learning environments: ``animate``.

``softtwin animate --preset paper --speed 2pi --out grasp.gif`` draws a grasp command of the twin
(the fingers as constant-curvature arcs, targets dashed) as a GIF; ``--policy FILE.zip`` draws an
episode of ``softtwin/GripperControl-v0`` driven by a Stable-Baselines3 PPO policy instead.

Policy files are read without unpickling anything: the network weights come from the zip's
``policy.pth`` through ``torch.load(weights_only=True)``, its settings from the zip's JSON. An
optional sidecar ``FILE.softtwin.json`` (written by ``examples/ppo_gripper_control.py``) gives the
environment's arguments and the observation normalisation the policy was trained with.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from softtwin.checks import output_file, parse_speed, whole_number
from softtwin.cli.common import (
    SPEED_FLAG,
    ConfigOpt,
    PresetOpt,
    QuietOpt,
    TargetOpt,
    app,
    parse_angles,
    progress,
    resolve_config,
    user_errors,
)
from softtwin.config import ConfigError
from softtwin.policies import SIDECAR_ENV_KEYS, PolicyRunner, policy_sidecar

__all__ = ["animate"]


@app.command()
def animate(
    out: Path = typer.Option(..., "--out", help="GIF to write (.gif); replaced atomically"),
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    speed: Optional[str] = typer.Option(None, help="grasp motor speed, rad/s (default 2pi)"),
    target: Optional[str] = TargetOpt,
    seed: Optional[int] = typer.Option(
        None, help="grasp: sample one trial (default nominal); policy: episode seed (default 0)"
    ),
    duration: Optional[float] = typer.Option(None, help="simulated time, s (default: settled)"),
    fps: float = typer.Option(20.0, help="frames per second of the GIF, (0, 50]"),
    policy: Optional[Path] = typer.Option(None, help="Stable-Baselines3 PPO .zip to drive the env"),
    quiet: bool = QuietOpt,
) -> None:
    """Write a GIF of the fingers over a grasp command or over a policy's episode."""
    with user_errors(SPEED_FLAG):
        output_file(out, "--out", (".gif",))
        if not (math.isfinite(fps) and 0 < fps <= 50):
            raise ConfigError(f"--fps = {fps}: allowed 0 < fps <= 50")
        cfg = resolve_config(preset, config)
        tgt = parse_angles(target, "--target")
        if seed is not None:
            whole_number(seed, "--seed")
        from softtwin.plotting.drawing import write_gif

        with progress("frames", quiet) as update:
            if policy is not None:
                if speed is not None:
                    raise ConfigError("--speed: not used with --policy (the policy sets the speed)")
                frames, fps_used, summary = _policy_frames(
                    cfg, policy, tgt, seed, duration, fps, update
                )
            else:
                v = parse_speed(speed if speed is not None else "2pi", "--speed")
                frames, fps_used, summary = _grasp_frames(cfg, v, tgt, seed, duration, fps, update)
        write_gif(out, frames, fps_used)
    if not quiet:
        typer.echo(f"{summary}; {len(frames)} frames at {fps_used:g} fps -> {out}")


#: Most frames one GIF may hold (a few hundred MB of images at the default size).
MAX_FRAMES = 2000


def _frame_budget(frames: int) -> None:
    if frames > MAX_FRAMES:
        raise ConfigError(
            f"duration: the GIF would hold {frames} frames; allowed at most {MAX_FRAMES} "
            "(a shorter --duration or a lower --fps)"
        )


def _grasp_frames(cfg, speed, target, seed, duration, fps, update):
    from softtwin.plotting.drawing import GripperDrawing
    from softtwin.sim import simulate

    run = simulate(
        cfg, target=target, speed=speed, duration=duration, seed=seed, nominal=seed is None
    )
    dt = float(run.t[1] - run.t[0])
    stride = max(1, int(round(1.0 / (fps * dt))))
    a_pump = [f.pump for f in cfg.fingers]
    drawing = GripperDrawing(
        cfg.n_fingers,
        a_pump,
        [f.theta_max for f in cfg.fingers],
        [p.max_pressure for p in cfg.pumps],
        title=cfg.name,
    )
    steps = range(0, run.t.size, stride)
    _frame_budget(len(steps))
    frames = []
    try:
        for k in steps:
            frames.append(
                drawing.draw(run.theta[:, k], run.target, run.pressure[:, k], float(run.t[k]))
            )
            update(len(frames), len(steps))
    finally:
        drawing.close()
    what = "nominal" if seed is None else f"trial seed {seed}"
    summary = (
        f"{cfg.name}: grasp at {speed:.4f} rad/s ({what}), max spread "
        f"{np.degrees(run.max_spread):.2f} deg"
    )
    return frames, 1.0 / (stride * dt), summary


def _policy_frames(cfg, policy_path, target, seed, duration, fps, update):
    from softtwin.envs.gripper_control import GripperControlEnv

    sidecar = policy_sidecar(policy_path)
    env_kwargs = {k: v for k, v in sidecar.get("env_kwargs", {}).items() if k in SIDECAR_ENV_KEYS}
    env = GripperControlEnv(config=cfg, render_mode="rgb_array", **env_kwargs)
    try:
        runner = PolicyRunner(
            policy_path,
            env.observation_space,
            env.action_space,
            sidecar.get("obs_norm"),
            sidecar.get("action_mode", "continuous"),
        )
        period = env.settings.control_period
        n_steps = 200 if duration is None else int(round(duration / period))
        if n_steps < 1:
            raise ConfigError(
                f"duration = {duration} s: shorter than one control period {period} s"
            )
        _frame_budget(n_steps // max(1, int(round(1.0 / (fps * period)))) + 1)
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
            update(k, n_steps)
            if terminated:
                update(n_steps, n_steps)
                break
    finally:
        env.close()
    summary = (
        f"{cfg.name}: policy {policy_path.name}, episode return {ret:.4f}, final tracking "
        f"error {info['tracking_error']:.4f} rad"
    )
    return frames, 1.0 / (stride * period), summary
