"""Commands of the paper's speed search: ``train-q`` (Q-learning of the motor speed) and
``reproduce`` (every experiment of the paper, figures and ``summary.json``)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from softtwin.checks import (
    MAX_EPISODES,
    MAX_SAMPLES,
    output_file,
    output_folder,
    parse_speed,
    whole_number,
)
from softtwin.cli.common import (
    ConfigOpt,
    JsonOpt,
    PresetOpt,
    QuietOpt,
    app,
    progress,
    resolve_config,
    user_errors,
    write_json,
)
from softtwin.config import ConfigError

__all__ = ["reproduce", "train_q"]

SpeedsOpt = typer.Option(
    None,
    "--speeds",
    help="comma-separated motor speeds, rad/s (default: the config's table), "
    "e.g. pi/3,2pi/3,pi,4pi/3,5pi/3,2pi",
)


def _speeds(text: Optional[str]):
    if text is None:
        return None
    parts = [p for p in text.split(",") if p.strip()]
    if not parts:
        raise ConfigError(f"--speeds {text!r}: give at least one speed")
    return [parse_speed(p, "--speeds") for p in parts]


@app.command("train-q")
def train_q(
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    episodes: int = typer.Option(10, help="Q-learning episodes (paper: 10)"),
    seed: int = typer.Option(0, help="seed of the environment and the exploration"),
    speeds: Optional[str] = SpeedsOpt,
    samples: int = typer.Option(128, help="Monte Carlo trials per step"),
    combine: str = typer.Option("mean", help="combine the fingers' sigma: mean or max"),
    out: Optional[Path] = typer.Option(None, "--out", help="write the Q-table (.npz or .json)"),
    as_json: bool = JsonOpt,
    quiet: bool = QuietOpt,
) -> None:
    """Learn the motor speed of least uncertainty with Q-learning (paper Sec. III-B)."""
    from softtwin.agents.qlearning import train_speed_selection
    from softtwin.plotting.style import speed_label

    with user_errors():
        cfg = resolve_config(preset, config)
        whole_number(episodes, "--episodes", low=1, high=MAX_EPISODES)
        whole_number(samples, "--samples", low=2, high=MAX_SAMPLES)  # a sigma needs two
        whole_number(seed, "--seed")
        if out is not None:
            output_file(out, "--out", (".npz", ".json"))
        with progress("Q-learning episodes", quiet) as update:
            result = train_speed_selection(
                cfg,
                episodes,
                seed,
                speeds=_speeds(speeds),
                samples=samples,
                combine=combine,
                progress=update,
            )
        if out is not None:
            result.save(out)
    if as_json:
        data = result.to_dict()
        data.update({"config": cfg.name, "seed": seed, "samples_per_step": samples})
        if out is not None:
            data["saved"] = str(out)
        write_json(data)
        return
    typer.echo(
        f"{cfg.name}: Q-learning, {episodes} episodes ({result.steps} steps), seed {seed}, "
        f"alpha {result.agent.alpha:g}, gamma {result.agent.gamma:g}, "
        f"q_init {result.agent.q_init:.4f}"
    )
    typer.echo(f"learned speed: {speed_label(result.best_speed)} = {result.best_speed:.4f} rad/s")
    typer.echo(f"{'speed':>8s} {'rad/s':>8s} {'value':>10s} {'visits':>7s}")
    values = result.action_values
    for k, v in enumerate(result.speeds):
        val = "-" if values[k] != values[k] else f"{values[k]:.4f}"
        mark = "  <- learned" if k == result.best_action else ""
        typer.echo(
            f"{speed_label(v):>8s} {v:8.4f} {val:>10s} {int(result.visits_per_action[k]):7d}{mark}"
        )
    typer.echo(
        f"Q-table ({result.agent.n_states} states x {len(result.speeds)} speeds; "
        "rows visited at least once):"
    )
    for s in np.flatnonzero(result.visits.sum(axis=1) > 0):
        levels = np.unravel_index(s, tuple(result.agent.nvec))
        row = " ".join(f"{x:8.4f}" for x in result.q_table[s])
        typer.echo(f"  levels {tuple(int(x) for x in levels)}: {row}")
    if out is not None:
        typer.echo(f"saved: {out}")


@app.command()
def reproduce(
    out: Path = typer.Option(Path("out"), "--out", help="output folder (created if missing)"),
    samples: int = typer.Option(2000, help="Monte Carlo trials per speed"),
    seed: int = typer.Option(0, help="the one seed every draw derives from"),
    episodes: int = typer.Option(10, help="Q-learning episodes (paper: 10)"),
    grasps: int = typer.Option(200, help="repeated grasps of the softening experiment"),
    grasp_samples: int = typer.Option(
        200, help="sampled grippers per speed of the grasp-success experiment (0 skips it)"
    ),
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    speeds: Optional[str] = SpeedsOpt,
    tiers: bool = typer.Option(
        False,
        "--tiers",
        help="also write lag_and_hysteresis.png/.json: the paper tier's loop (viscous lag) "
        "beside the pneumatic preset's (rate-independent hysteresis), fast to quasi-static "
        "speeds (not part of summary.json)",
    ),
    quiet: bool = QuietOpt,
) -> None:
    """Reproduce the paper's results: figures, summary.json and a headline table (and the grasp
    success the paper names as its next step)."""
    from softtwin.reproduce import format_headline, lag_and_hysteresis
    from softtwin.reproduce import reproduce as run_reproduce

    with user_errors():
        cfg = resolve_config(preset, config)
        whole_number(seed, "--seed")
        whole_number(samples, "--samples", low=2, high=MAX_SAMPLES)
        whole_number(episodes, "--episodes", low=1, high=MAX_EPISODES)
        whole_number(grasps, "--grasps", low=1, high=MAX_EPISODES)
        whole_number(grasp_samples, "--grasp-samples", low=0, high=MAX_SAMPLES)
        output_folder(out, "--out", parents=True)
        with progress("reproduce", quiet) as update:
            summary = run_reproduce(
                cfg,
                out,
                samples=samples,
                seed=seed,
                episodes=episodes,
                grasps=grasps,
                grasp_samples=grasp_samples,
                speeds=_speeds(speeds),
                progress=update,
            )
        if tiers:
            with progress("lag and hysteresis", quiet) as update:
                lag_and_hysteresis(out, progress=update)
    typer.echo(
        f"{cfg.name}: seed {seed}, {samples} trials per speed, {episodes} episodes, "
        f"{summary['timing_s']['total']:.1f} s"
    )
    typer.echo(format_headline(summary["headline"]))
    typer.echo(f"figures and summary.json in {out}/")
    if tiers:
        typer.echo(f"lag_and_hysteresis.png and .json in {out}/")
