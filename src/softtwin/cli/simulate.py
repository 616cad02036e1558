"""Commands of the twin itself: ``presets``, ``simulate`` (one grasp command) and
``montecarlo`` (a batch of sampled grippers)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from softtwin.checks import output_file, parse_speed
from softtwin.cli.common import (
    ConfigOpt,
    JsonOpt,
    PresetOpt,
    QuietOpt,
    app,
    progress_bar,
    resolve_config,
    show_progress,
    user_errors,
    write_json,
)
from softtwin.config import list_presets, load_config

__all__ = ["montecarlo", "presets", "simulate"]


@app.command()
def presets() -> None:
    """List the presets shipped with softtwin."""
    for name in list_presets():
        cfg = load_config(name)
        typer.echo(f"{name:24s} {cfg.n_fingers} fingers, {cfg.n_pumps} pump(s): {cfg.description}")


@app.command()
def simulate(
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    target: Optional[float] = typer.Option(None, help="grasp target angle, rad"),
    speed: str = typer.Option("2pi", help="motor speed, rad/s: 3.1, 2pi, 5pi/3, pi/12"),
    duration: Optional[float] = typer.Option(None, help="simulated time, s (default: settled)"),
    dt: Optional[float] = typer.Option(None, help="output step, s"),
    seed: Optional[int] = typer.Option(None, help="sample one trial (default: nominal twin)"),
    release: bool = typer.Option(False, help="release after the grasp settles"),
    plot: Optional[Path] = typer.Option(None, help="write a PNG of the run"),
    as_json: bool = JsonOpt,
) -> None:
    """Simulate one grasp command on the nominal (or one sampled) gripper."""
    from softtwin import sim

    with user_errors():
        cfg = resolve_config(preset, config)
        v = parse_speed(speed, "--speed")
        if plot is not None:
            output_file(plot, "--plot", (".png",))
        run = sim.simulate(
            cfg,
            target=target,
            speed=v,
            duration=duration,
            dt=dt,
            seed=seed,
            nominal=seed is None,
            release=release,
        )
        if plot is not None:
            from softtwin.plotting.runs import save_figure

            save_figure(run.plot(), plot)
    ess = run.steady_state_error
    if as_json:
        write_json(
            {
                "config": cfg.name,
                "speed": v,
                "target": run.target.tolist(),
                "final_theta": run.theta[:, -1].tolist(),
                "steady_state_error": ess.tolist(),
                "max_spread_deg": float(np.degrees(run.max_spread)),
                "duration": float(run.t[-1]),
                "cycles": run.cycles.tolist(),
            }
        )
        return
    typer.echo(
        f"{cfg.name}: grasp at {v:.4f} rad/s to {run.target.mean():.4f} rad, "
        f"{run.t[-1]:.2f} s simulated"
    )
    for i in range(cfg.n_fingers):
        typer.echo(f"  finger {i}: final {run.theta[i, -1]:.5f} rad, e_ss {ess[i]:+.5f} rad")
    typer.echo(f"  max finger spread: {np.degrees(run.max_spread):.3f} deg")
    if plot is not None:
        typer.echo(f"  plot: {plot}")


@app.command()
def montecarlo(
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    target: Optional[float] = typer.Option(None, help="grasp target angle, rad"),
    speed: str = typer.Option("2pi", help="motor speed, rad/s: 3.1, 2pi, 5pi/3, pi/12"),
    samples: int = typer.Option(2000, help="number of sampled trials"),
    seed: int = typer.Option(0, help="seed of the draws"),
    duration: Optional[float] = typer.Option(None, help="simulated time, s (default: settled)"),
    as_json: bool = JsonOpt,
    quiet: bool = QuietOpt,
) -> None:
    """Monte Carlo of a grasp command: spread of the steady-state error and of the fingers."""
    from softtwin import sim

    with user_errors():
        cfg = resolve_config(preset, config)
        v = parse_speed(speed, "--speed")
        chunk = max(1, min(65536, samples // 20 or 1))
        with progress_bar("Monte Carlo", show_progress(quiet)) as update:
            mc = sim.monte_carlo(
                cfg,
                target=target,
                speed=v,
                samples=samples,
                seed=seed,
                duration=duration,
                chunk_size=chunk,
                progress=update,
            )
    summary = mc.to_dict()
    if as_json:
        write_json(summary)
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"{cfg.name}: {samples} trials at {v:.4f} rad/s, target "
        f"{mc.target.mean():.3f} rad, seed {seed}"
    )
    table.add_column("finger")
    table.add_column("sigma e_ss (rad)", justify="right")
    table.add_column("mean e_ss (rad)", justify="right")
    for i in range(cfg.n_fingers):
        table.add_row(str(i), f"{mc.sigma_ess[i]:.4f}", f"{mc.mean_ess[i]:+.4f}")
    console = Console()
    console.print(table)
    s = mc.spread_deg()
    console.print(
        f"max finger spread (deg): median {s['median']:.2f}, p90 {s['p90']:.2f}, max {s['max']:.2f}"
    )
