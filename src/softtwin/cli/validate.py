"""Command ``validate``: replay logged trials through a config and write measured against
simulated angles (:func:`softtwin.sysid.validate.validate`)."""

from __future__ import annotations

import warnings
from pathlib import Path

import typer

from softtwin.checks import output_file
from softtwin.cli.common import JsonOpt, app, print_table, user_errors, write_json

__all__ = ["validate"]


@app.command()
def validate(
    data: Path = typer.Argument(..., help="CSV log, or a folder of CSV logs (see docs/sysid.md)"),
    config: str = typer.Option(..., "--config", help="config to replay: a .toml or a preset name"),
    out: Path = typer.Option(
        ..., "--out", help="CSV of trial,t,theta_<i>,theta_<i>_sim (replaced atomically)"
    ),
    as_json: bool = JsonOpt,
) -> None:
    """Replay every trial's logged input (pressure, set point or motor speed) through a config."""
    from softtwin.sysid.validate import validate as run_validate

    with user_errors():
        output_file(out, "--out", (".csv",))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = run_validate(config, data)
        for w in caught:
            typer.echo(f"softtwin: warning: {str(w.message).splitlines()[0]}", err=True)
        result.write_csv(out)
    if as_json:
        write_json(result.to_dict() | {"out": str(out)})
        return
    from rich.table import Table

    fingers = sorted({f for r in result.trials for f in r.fingers})
    table = Table(title=f"{result.config.name} replayed on {result.source}")
    table.add_column("trial", no_wrap=True)
    table.add_column("input")
    for f in fingers:
        table.add_column(f"fit finger {f} (%)", justify="right")
    for r in result.trials:
        fit = dict(zip(r.fingers, r.fit))
        table.add_row(r.label, r.input, *[f"{fit[f]:.2f}" if f in fit else "" for f in fingers])
    print_table(table)
    typer.echo(f"median fit {result.fit_median:.2f}%; replay: {out}")
