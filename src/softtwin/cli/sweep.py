"""Commands of sweeps: ``sweep`` (a grid of points, run locally or on Dask) and
``sweep-plot``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from softtwin.checks import output_file
from softtwin.cli.common import QuietOpt, app, progress, user_errors
from softtwin.config import ConfigError

__all__ = ["sweep", "sweep_plot"]


@app.command()
def sweep(
    spec: Path = typer.Argument(..., help="sweep spec (.toml)"),
    out: Path = typer.Option(..., "--out", help="results table (.parquet)"),
    workers: Optional[int] = typer.Option(
        None,
        help="local worker processes, at most the machine's cores (0: in-process; default: 2, "
        "or in-process if tiny)",
    ),
    scheduler: Optional[str] = typer.Option(None, help="address of a running Dask scheduler"),
    quiet: bool = QuietOpt,
) -> None:
    """Run a design, speed or grasp sweep; resumes an interrupted one with the same output."""
    from softtwin.sweep import load_spec, run_sweep

    with user_errors():
        if not spec.is_file():
            raise ConfigError(f"sweep spec {spec}: no such file")
        sw = load_spec(spec)
        output_file(out, "--out", (".parquet",))
        with progress("sweep points", quiet) as bar:
            df = run_sweep(
                sw,
                out,
                workers=workers,
                scheduler=scheduler,
                progress=lambda done, running, failed, total: bar(done, total),
            )
    failed = int((df["status"] == "failed").sum())
    typer.echo(f"{len(df)} points ({failed} failed) in {out}")
    if failed:
        for _, row in df[df["status"] == "failed"].head(5).iterrows():
            typer.echo(f"  point {row['point']}: {row['error']}")


@app.command("sweep-plot")
def sweep_plot(
    results: Path = typer.Argument(..., help="results table written by `softtwin sweep`"),
    x: str = typer.Option(..., help="varied parameter on the x axis"),
    y: str = typer.Option(..., help="summary column, e.g. sigma_ess_0 or success_rate"),
    x2: Optional[str] = typer.Option(None, help="second varied parameter: draws a heat map"),
    out: Path = typer.Option(..., "--out", help="PNG to write"),
) -> None:
    """Plot a sweep: a summary against one varied parameter, or a heat map over two."""
    with user_errors():
        from softtwin.plotting.runs import save_figure
        from softtwin.plotting.sweep import plot_sweep
        from softtwin.sweep.store import read_table

        if not results.is_file():
            raise ConfigError(f"{results}: no such file")
        output_file(out, "--out", (".png",))
        df = read_table(results, "results")
        save_figure(plot_sweep(df, x, y, x2), out)
    typer.echo(f"plot: {out}")
