"""Command of grasp prediction: ``grasp`` (Monte Carlo prediction of grasp success)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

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
from softtwin.config import ConfigError

__all__ = ["grasp"]


def _position(text: Optional[str]):
    if text is None:
        return None
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"object.position = {text!r}: give two numbers 'x,y' in m") from None


@app.command()
def grasp(
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    object_kind: str = typer.Option("cylinder", "--object", help="cylinder or box"),
    radius: Optional[float] = typer.Option(None, help="cylinder radius, m"),
    width: Optional[float] = typer.Option(None, help="box size along its x axis, m"),
    depth: Optional[float] = typer.Option(None, help="box size along its y axis, m"),
    angle: float = typer.Option(0.0, help="box turn, rad"),
    mass: float = typer.Option(..., help="object mass, kg"),
    mu: float = typer.Option(0.5, help="friction coefficient finger-object"),
    position: Optional[str] = typer.Option(
        None, help="object centre 'x,y' in m (default: between the fingers)"
    ),
    crush_force: float = typer.Option(30.0, help="largest normal force per finger, N"),
    speed: str = typer.Option("2pi", help="closing motor speed, rad/s: 3.1, 2pi, 5pi/3"),
    target: Optional[float] = typer.Option(
        None, help="grasp target angle, rad (default: the config's)"
    ),
    lift_height: float = typer.Option(0.05, help="lift height, m"),
    hold: float = typer.Option(2.0, help="hold time, s"),
    samples: int = typer.Option(500, help="number of sampled grippers"),
    seed: int = typer.Option(0, help="seed of the parameter draws"),
    plot: Optional[Path] = typer.Option(None, help="write a PNG of the nominal grasp at its hold"),
    as_json: bool = JsonOpt,
    quiet: bool = QuietOpt,
) -> None:
    """Predict the success rate of a grasp before executing it (Monte Carlo over the fingers)."""
    from softtwin.contact.objects import make_object, make_task
    from softtwin.grasp import grasp_run, grasp_success

    with user_errors():
        cfg = resolve_config(preset, config)
        v = parse_speed(speed, "--speed")
        fields = dict(
            kind=object_kind,
            mass=mass,
            mu=mu,
            crush_force=crush_force,
            position=_position(position),
        )
        if object_kind == "cylinder":
            if width is not None or depth is not None:
                raise ConfigError("--width/--depth: only for --object box")
            fields["radius"] = radius
        elif object_kind == "box":
            if radius is not None:
                raise ConfigError("--radius: only for --object cylinder")
            fields.update(width=width, depth=depth, angle=angle)
        obj = make_object({k: val for k, val in fields.items() if val is not None})
        task = make_task(target=target, lift_height=lift_height, hold_time=hold)
        if plot is not None:
            output_file(plot, "--plot", (".png",))
        chunk = max(1, min(4096, samples // 20 or 1))
        with progress_bar("grasp", show_progress(quiet)) as update:
            res = grasp_success(
                cfg,
                obj=obj,
                speed=v,
                samples=samples,
                seed=seed,
                task=task,
                chunk_size=chunk,
                progress=update,
            )
        if plot is not None:
            from softtwin.plotting.runs import save_figure

            save_figure(grasp_run(cfg, obj=obj, speed=v, task=task, nominal=True).plot(), plot)
    if as_json:
        write_json(res.to_dict())
        return
    lo, hi = res.ci
    typer.echo(
        f"{cfg.name}: {obj.kind} of {1e3 * obj.mass:.4g} g, mu = {obj.mu:.3g}, closing at "
        f"{v:.4f} rad/s to {res.target.mean():.3f} rad, {samples} samples, seed {seed}"
    )
    typer.echo(
        f"  success rate: {res.success_rate:.3f}  (95% Wilson interval {lo:.3f} .. {hi:.3f})"
    )
    for mode, count in res.failures.items():
        typer.echo(f"  {mode:8s} {count:6d}  ({count / samples:.1%})")
    typer.echo(f"  median peak normal force: {res.to_dict()['force_max_median']:.3f} N")
    if plot is not None:
        typer.echo(f"  plot: {plot}")
