"""The ``softtwin`` command line: parse, validate, one library call, print.

Bad input prints one line to stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Optional

import numpy as np
import typer

from .commands import parse_speed
from .config import ConfigError, GripperConfig, load_config

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="softtwin: a digital twin of soft pneumatic grippers on shared pumps.",
)

PresetOpt = typer.Option("paper", "--preset", help="preset name (see `softtwin presets`)")
ConfigOpt = typer.Option(None, "--config", help="path to a gripper .toml (overrides --preset)")
QuietOpt = typer.Option(False, "--quiet", "-q", help="no progress output")
JsonOpt = typer.Option(False, "--json", help="print one JSON object instead of a table")


def fail(message: str) -> None:
    """Print one line to stderr and exit with status 2."""
    typer.echo(f"softtwin: error: {message}", err=True)
    raise typer.Exit(2)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn the library's input errors into one line and exit status 2."""
    try:
        yield
    except (ConfigError, ValueError, OSError) as err:
        fail(str(err).splitlines()[0] if str(err) else type(err).__name__)


def resolve_config(preset: str, config: Optional[Path]) -> GripperConfig:
    return load_config(config if config is not None else preset)


def speed_value(text: str, name: str = "speed") -> float:
    try:
        return parse_speed(text)
    except ConfigError as err:
        raise ConfigError(str(err).replace("speed", name, 1)) from None


def show_progress(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty()


@contextmanager
def progress_bar(description: str, enabled: bool) -> Iterator[Callable[[int, int], None]]:
    """A rich progress bar on stderr when enabled; yields a ``(done, total)`` callback."""
    if not enabled:
        yield lambda done, total: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def write_json(obj) -> None:
    typer.echo(json.dumps(obj, indent=2, allow_nan=False))


@app.command()
def presets() -> None:
    """List the presets shipped with softtwin."""
    from .config import list_presets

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
    from . import sim

    with user_errors():
        cfg = resolve_config(preset, config)
        v = speed_value(speed)
        if plot is not None:
            _check_out_file(plot, ".png")
        run = sim.simulate(cfg, target=target, speed=v, duration=duration, dt=dt, seed=seed,
                           release=release)  # fmt: skip
        if plot is not None:
            from .plots import save_figure

            save_figure(run.plot(), plot)
    ess = run.steady_state_error
    if as_json:
        write_json({
            "config": cfg.name, "speed": v, "target": run.target.tolist(),
            "final_theta": run.theta[:, -1].tolist(), "steady_state_error": ess.tolist(),
            "max_spread_deg": float(np.degrees(run.max_spread)), "duration": float(run.t[-1]),
            "cycles": run.cycles.tolist(),
        })  # fmt: skip
        return
    typer.echo(f"{cfg.name}: grasp at {v:.4f} rad/s to {run.target.mean():.4f} rad, "
               f"{run.t[-1]:.2f} s simulated")  # fmt: skip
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
    from . import sim

    with user_errors():
        cfg = resolve_config(preset, config)
        v = speed_value(speed)
        chunk = max(1, min(65536, samples // 20 or 1))
        with progress_bar("Monte Carlo", show_progress(quiet)) as update:
            mc = sim.monte_carlo(cfg, target=target, speed=v, samples=samples, seed=seed,
                                 duration=duration, chunk_size=chunk, progress=update)  # fmt: skip
    summary = mc.summary()
    if as_json:
        write_json(summary)
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{cfg.name}: {samples} trials at {v:.4f} rad/s, target "
                        f"{mc.target.mean():.3f} rad, seed {seed}")  # fmt: skip
    table.add_column("finger")
    table.add_column("sigma e_ss (rad)", justify="right")
    table.add_column("mean e_ss (rad)", justify="right")
    for i in range(cfg.n_fingers):
        table.add_row(str(i), f"{mc.sigma_ess[i]:.4f}", f"{mc.mean_ess[i]:+.4f}")
    console = Console()
    console.print(table)
    s = mc.spread_deg()
    console.print(f"max finger spread (deg): median {s['median']:.2f}, p90 {s['p90']:.2f}, "
                  f"max {s['max']:.2f}")  # fmt: skip


def _check_out_file(path: Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise ConfigError(f"{path}: output must end in {suffix}")
    if path.exists() and path.is_dir():
        raise ConfigError(f"{path}: is a folder, expected a file path")
    if not path.parent.exists():
        raise ConfigError(f"{path}: folder {path.parent} does not exist")


# Commands defined in their own modules register on `app` when imported here.
from . import cli_envs, cli_grasp, cli_reproduce, cli_sweep, cli_sysid  # noqa: E402,F401


def main(argv: Optional[list[str]] = None) -> int:
    """Console entry point: usage errors become one line and exit status 2 too."""
    command = typer.main.get_command(app)
    try:
        rv = command.main(args=argv, prog_name="softtwin", standalone_mode=False)
    except typer.Exit as done:
        return int(done.exit_code or 0)
    except typer.Abort:
        typer.echo("softtwin: aborted", err=True)
        return 1
    except typer.TyperException as err:  # click's UsageError, BadParameter, ...
        if type(err).__name__ == "NoArgsIsHelpError":  # help was printed already
            return 2
        line = err.format_message().splitlines()[0] if err.format_message() else type(err).__name__
        typer.echo(f"softtwin: error: {line}", err=True)
        return 2 if getattr(err, "exit_code", 1) in (1, 2) else int(err.exit_code)
    return int(rv) if isinstance(rv, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


def run() -> None:  # pragma: no cover - console script
    sys.exit(main())
