"""Command of grasp prediction: ``grasp`` (Monte Carlo prediction of grasp success)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from softtwin.checks import MAX_SAMPLES, output_file, parse_speed, whole_number
from softtwin.cli.common import (
    SPEED_FLAG,
    ConfigOpt,
    CsvOpt,
    JsonOpt,
    PresetOpt,
    QuietOpt,
    app,
    csv_path,
    parse_angles,
    progress,
    resolve_config,
    user_errors,
    write_csv,
    write_json,
)
from softtwin.config import ConfigError

__all__ = ["grasp"]

#: The flag of each field of the object and the task, for messages that name the field.
_FIELD_FLAGS = {
    "object.kind": "--object",
    "object.radius": "--radius",
    "object.width": "--width",
    "object.depth": "--depth",
    "object.angle": "--angle",
    "object.mass": "--mass",
    "object.mu": "--mu",
    "object.position": "--position",
    "object.crush_force": "--crush-force",
    "task.target": "--target",
    "task.lift_height": "--lift-height",
    "task.hold_time": "--hold",
}


def _flagged(err: ConfigError) -> ConfigError:
    """``err`` with a leading object or task field written as the flag that sets it."""
    text = str(err)
    for name, flag in _FIELD_FLAGS.items():
        if text.startswith(name) and text[len(name) : len(name) + 1] in (":", " ", "="):
            return ConfigError(flag + text[len(name) :])
    return err


def _position(text: Optional[str]):
    if text is None:
        return None
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"--position {text!r}: give two numbers 'x,y' in m") from None


@app.command()
def grasp(
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    object_kind: str = typer.Option("cylinder", "--object", help="cylinder or box"),
    radius: Optional[float] = typer.Option(None, help="cylinder radius, m"),
    width: Optional[float] = typer.Option(None, help="box size along its x axis, m"),
    depth: Optional[float] = typer.Option(None, help="box size along its y axis, m"),
    angle: str = typer.Option("0", help="box turn, rad: 0.3, pi/6"),
    mass: float = typer.Option(..., help="object mass, kg"),
    mu: float = typer.Option(0.5, help="friction coefficient finger-object"),
    position: Optional[str] = typer.Option(
        None, help="object centre 'x,y' in m (default: between the fingers)"
    ),
    crush_force: float = typer.Option(30.0, help="largest normal force per finger, N"),
    speed: str = typer.Option("2pi", help="closing motor speed, rad/s: 3.1, 2pi, 5pi/3"),
    target: Optional[str] = typer.Option(
        None, help="grasp target angle, rad: 1.0, pi/3 (default: the config's)"
    ),
    lift_height: float = typer.Option(0.05, help="lift height, m"),
    hold: float = typer.Option(2.0, help="hold time, s"),
    samples: int = typer.Option(500, help="number of sampled grippers"),
    seed: int = typer.Option(0, help="seed of the parameter draws"),
    plot: Optional[Path] = typer.Option(None, help="write a PNG of the nominal grasp at its hold"),
    csv: Optional[Path] = CsvOpt,
    as_json: bool = JsonOpt,
    quiet: bool = QuietOpt,
) -> None:
    """Predict the success rate of a grasp before executing it (Monte Carlo over the fingers).

    ``--csv`` writes one row per sampled gripper: its zeta_load_i, zeta_unload_i (1) and wn_i
    (rad/s) at the closing speed (on the physical tier its standard normal draws
    xi_stiffness_i, xi_damping_i), then its outcome, force_max_i (N), lift_z, final_x and
    final_y (m).
    """
    from softtwin.contact.objects import make_object, make_task
    from softtwin.grasp import grasp_run, grasp_success

    with user_errors(SPEED_FLAG):
        try:
            cfg = resolve_config(preset, config)
            v = parse_speed(speed, "--speed")
            tgt = parse_angles(target, "--target")
            if isinstance(tgt, list):
                raise ConfigError(f"--target {target!r}: grasp takes one angle for every finger")
            whole_number(seed, "--seed")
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
                if radius is None:
                    raise ConfigError("--radius: required for a cylinder")
                fields["radius"] = radius
            elif object_kind == "box":
                if radius is not None:
                    raise ConfigError("--radius: only for --object cylinder")
                for flag, value in (("--width", width), ("--depth", depth)):
                    if value is None:
                        raise ConfigError(f"{flag}: required for a box")
                fields.update(width=width, depth=depth, angle=parse_speed(angle, "--angle"))
            obj = make_object({k: val for k, val in fields.items() if val is not None})
            task = make_task(target=tgt, lift_height=lift_height, hold_time=hold)
            if plot is not None:
                output_file(plot, "--plot", (".png",))
            csv_path(csv)
            whole_number(samples, "--samples", low=1, high=MAX_SAMPLES)
            chunk = max(1, min(4096, samples // 20 or 1))
            with progress("grasp", quiet) as update:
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
            if csv is not None:
                _samples_csv(csv, cfg, res)
        except ConfigError as err:
            raise _flagged(err) from None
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
    if csv is not None:
        typer.echo(f"  samples: {csv}")


def _samples_csv(path: Path, cfg, res) -> None:
    import numpy as np

    from softtwin.grasp import OUTCOMES
    from softtwin.model.params import GripperArrays
    from softtwin.model.uncertainty import sampled_parameters, standard_draws

    n_f = res.force_max.shape[1]
    # the draws grasp_success made: sample k of a seed is the same gripper everywhere
    xi = standard_draws(res.seed, 0, res.samples, n_f)
    if cfg.physical is None:
        zl, zu, wn = sampled_parameters(GripperArrays.from_config(cfg), xi, res.speed)
        blocks = {"zeta_load": zl, "zeta_unload": zu, "wn": wn}
        units = "zeta 1, wn rad/s"
    else:  # the tier scales these by the spread at each pump's rate memory, a state
        blocks = {"xi_stiffness": xi[..., 0], "xi_damping": xi[..., 1]}
        units = "xi standard normal"
    columns = (
        ["sample"]
        + [f"{name}_{i}" for name in blocks for i in range(n_f)]
        + ["outcome"]
        + [f"force_max_{i}" for i in range(n_f)]
        + ["lift_z", "final_x", "final_y"]
    )
    params = np.hstack([np.broadcast_to(b, (res.samples, n_f)) for b in blocks.values()])
    rows = [
        [
            k,
            *params[k].tolist(),
            OUTCOMES[int(res.outcome[k])],
            *res.force_max[k].tolist(),
            float(res.lift_z[k]),
            *res.final_xy[k].tolist(),
        ]
        for k in range(res.samples)
    ]
    comment = (
        f"softtwin grasp {res.config_name}: speed {res.speed!r} rad/s, seed {res.seed}; "
        f"{units}, force_max N, lift_z, final_x and final_y m"
    )
    write_csv(path, columns, rows, comment)
