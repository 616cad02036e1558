"""Commands of the twin itself: ``presets``, ``simulate`` (one grasp command) and
``montecarlo`` (a batch of sampled grippers)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from softtwin.checks import output_file, parse_speed, whole_number
from softtwin.cli.common import (
    SPEED_FLAG,
    ConfigOpt,
    CsvOpt,
    JsonOpt,
    PresetOpt,
    QuietOpt,
    TargetOpt,
    app,
    csv_path,
    parse_angles,
    print_table,
    progress,
    resolve_config,
    user_errors,
    write_csv,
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
    target: Optional[str] = TargetOpt,
    speed: str = typer.Option("2pi", help="motor speed, rad/s: 3.1, 2pi, 5pi/3, pi/12"),
    duration: Optional[float] = typer.Option(None, help="simulated time, s (default: settled)"),
    dt: Optional[float] = typer.Option(None, help="output step, s"),
    seed: Optional[int] = typer.Option(None, help="sample one trial (default: nominal twin)"),
    release: bool = typer.Option(False, help="release after the grasp settles"),
    plot: Optional[Path] = typer.Option(None, help="write a PNG of the run"),
    csv: Optional[Path] = CsvOpt,
    as_json: bool = JsonOpt,
) -> None:
    """Simulate one grasp command on the nominal (or one sampled) gripper.

    ``--csv`` writes the trajectory: columns t (s), theta_i (rad), pressure_j (kPa) and
    motor_speed_j (rad/s, the mean over [t, t + dt)), one row per output step; then
    setpoint_j (kPa) when a pump is a regulator, and theta_i_measured (rad) and
    pressure_j_measured (kPa) when the config's sensors are not ideal.

    With sensors that are not ideal the text also shows what they read at the end, and
    ``--json`` adds ``sensors`` (the model), ``final_theta_measured`` and
    ``steady_state_error_measured`` (rad, per finger), ``final_pressure`` and
    ``final_pressure_measured`` (kPa, per pump); the state's values keep their keys.
    """
    from softtwin import sim

    with user_errors(SPEED_FLAG):
        cfg = resolve_config(preset, config)
        v = parse_speed(speed, "--speed")
        tgt = parse_angles(target, "--target")
        if seed is not None:
            whole_number(seed, "--seed")
        if plot is not None:
            output_file(plot, "--plot", (".png",))
        csv_path(csv)
        run = sim.simulate(
            cfg,
            target=tgt,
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
        if csv is not None:
            _trajectory_csv(csv, run)
    ess = run.steady_state_error
    sensed = _sensed_summary(run)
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
                **sensed,
            }
        )
        return
    typer.echo(
        f"{cfg.name}: grasp at {v:.4f} rad/s to {run.target.mean():.4f} rad, "
        f"{run.t[-1]:.2f} s simulated"
    )
    for i in range(cfg.n_fingers):
        line = f"  finger {i}: final {run.theta[i, -1]:.5f} rad, e_ss {ess[i]:+.5f} rad"
        if sensed:
            line += f", sensor reads {sensed['final_theta_measured'][i]:.5f} rad"
        typer.echo(line)
    if sensed:
        for j, (p, m) in enumerate(
            zip(sensed["final_pressure"], sensed["final_pressure_measured"])
        ):
            typer.echo(f"  pump {j}: final pressure {p:.3f} kPa, sensor reads {m:.3f} kPa")
    typer.echo(f"  max finger spread: {np.degrees(run.max_spread):.3f} deg")
    if plot is not None:
        typer.echo(f"  plot: {plot}")
    if csv is not None:
        typer.echo(f"  trajectory: {csv}")


def _sensed_summary(run) -> dict:
    """What non-ideal sensors read at the run's end, JSON-ready; empty with ideal sensors
    (the summary keeps its keys)."""
    if run.sensors is None:
        return {}
    return {
        "sensors": dict(run.sensors),
        "final_theta_measured": run.theta_measured[:, -1].tolist(),
        "steady_state_error_measured": (run.target - run.theta_measured[:, -1]).tolist(),
        "final_pressure": run.pressure[:, -1].tolist(),
        "final_pressure_measured": run.pressure_measured[:, -1].tolist(),
    }


def _trajectory_csv(path: Path, run) -> None:
    n_f, n_p = run.theta.shape[0], run.pressure.shape[0]
    columns = (
        ["t"]
        + [f"theta_{i}" for i in range(n_f)]
        + [f"pressure_{j}" for j in range(n_p)]
        + [f"motor_speed_{j}" for j in range(n_p)]
    )
    parts = [run.t[None, :], run.theta, run.pressure, run.motor_speed]
    comment = (
        f"softtwin simulate {run.config_name}: t s, theta_i rad, pressure_j kPa, "
        "motor_speed_j rad/s (mean over [t, t + dt))"
    )
    # regulator set points and non-ideal sensors' readings only when the config has them
    if run.setpoint is not None:
        columns += [f"setpoint_{j}" for j in range(n_p)]
        parts.append(run.setpoint)
        comment += ", setpoint_j kPa"
    if run.sensors is not None:
        columns += [f"theta_{i}_measured" for i in range(n_f)]
        columns += [f"pressure_{j}_measured" for j in range(n_p)]
        parts += [run.theta_measured, run.pressure_measured]
        comment += ", theta_i_measured rad and pressure_j_measured kPa (what the sensors report)"
    table = np.vstack(parts).T
    write_csv(path, columns, table.tolist(), comment)


@app.command()
def montecarlo(
    preset: str = PresetOpt,
    config: Optional[Path] = ConfigOpt,
    target: Optional[str] = TargetOpt,
    speed: str = typer.Option("2pi", help="motor speed, rad/s: 3.1, 2pi, 5pi/3, pi/12"),
    samples: int = typer.Option(2000, help="number of sampled trials, at least 2"),
    seed: int = typer.Option(0, help="seed of the draws"),
    duration: Optional[float] = typer.Option(None, help="simulated time, s (default: settled)"),
    csv: Optional[Path] = CsvOpt,
    as_json: bool = JsonOpt,
    quiet: bool = QuietOpt,
) -> None:
    """Monte Carlo of a grasp command: spread of the steady-state error and of the fingers.

    ``--csv`` writes one row per trial: its sampled zeta_load_i, zeta_unload_i (1) and wn_i
    (rad/s) and its final_theta_i, steady_state_error_i and max_spread (rad).

    The final angles and e_ss are those the angle sensors read ([sensors]: delay, noise). With
    sensors that are not ideal the text adds the state's sigma and mean e_ss, and ``--json``
    adds ``sensors`` (the model), ``sigma_ess_true`` and ``mean_ess_true`` (rad, per finger).
    """
    from softtwin import sim

    with user_errors(SPEED_FLAG):
        cfg = resolve_config(preset, config)
        v = parse_speed(speed, "--speed")
        tgt = parse_angles(target, "--target")
        whole_number(seed, "--seed")
        whole_number(samples, "--samples", low=2)  # a spread needs two trials
        csv_path(csv)
        chunk = max(1, min(65536, samples // 20 or 1))
        with progress("Monte Carlo", quiet) as update:
            mc = sim.monte_carlo(
                cfg,
                target=tgt,
                speed=v,
                samples=samples,
                seed=seed,
                duration=duration,
                chunk_size=chunk,
                progress=update,
            )
        if csv is not None:
            _samples_csv(csv, mc)
    summary = mc.to_dict()
    if mc.final_theta_true is not None:  # e_ss above are the sensors' readings
        true_ess = mc.target - mc.final_theta_true
        summary["sensors"] = cfg.sensors.model_dump()
        summary["sigma_ess_true"] = true_ess.std(axis=0, ddof=1).tolist()
        summary["mean_ess_true"] = true_ess.mean(axis=0).tolist()
    if as_json:
        write_json(summary)
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"{cfg.name}: {samples} trials at {v:.4f} rad/s, target "
        f"{mc.target.mean():.3f} rad, seed {seed}"
    )
    table.add_column("finger", no_wrap=True)
    table.add_column("sigma e_ss (rad)", justify="right")
    table.add_column("mean e_ss (rad)", justify="right")
    for i in range(cfg.n_fingers):
        table.add_row(str(i), f"{mc.sigma_ess[i]:.4f}", f"{mc.mean_ess[i]:+.4f}")
    print_table(table)
    if "sensors" in summary:
        typer.echo(
            "e_ss as the sensors read the final angles; the state's: sigma "
            + ", ".join(f"{x:.4f}" for x in summary["sigma_ess_true"])
            + " rad, mean "
            + ", ".join(f"{x:+.4f}" for x in summary["mean_ess_true"])
            + " rad"
        )
    s = mc.spread_deg()
    console = Console()
    console.print(
        f"max finger spread (deg): median {s['median']:.2f}, p90 {s['p90']:.2f}, max {s['max']:.2f}"
    )
    if csv is not None:
        console.print(f"samples: {csv}")


def _samples_csv(path: Path, mc) -> None:
    n_f = mc.final_theta.shape[1]
    blocks = {
        "zeta_load": mc.zeta_load,
        "zeta_unload": mc.zeta_unload,
        "wn": mc.wn,
        "final_theta": mc.final_theta,
        "steady_state_error": mc.steady_state_error,
    }
    columns = ["sample"] + [f"{name}_{i}" for name in blocks for i in range(n_f)] + ["max_spread"]
    values = np.hstack([np.broadcast_to(b, (mc.samples, n_f)) for b in blocks.values()])
    rows = [[k, *values[k].tolist(), float(mc.max_spread[k])] for k in range(mc.samples)]
    comment = (
        f"softtwin montecarlo {mc.config_name}: speed {mc.speed!r} rad/s, seed {mc.seed}; "
        "zeta 1, wn rad/s, final_theta, steady_state_error and max_spread rad"
    )
    write_csv(path, columns, rows, comment)
