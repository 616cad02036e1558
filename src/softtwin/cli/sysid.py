"""Command of system identification: ``identify`` (a gripper config from logged trials)."""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from pathlib import Path
from typing import Optional

import typer

from softtwin.checks import output_file, output_folder, parse_speed
from softtwin.cli.common import (
    ConfigOpt,
    JsonOpt,
    QuietOpt,
    app,
    print_table,
    progress,
    resolve_config,
    user_errors,
    write_json,
)
from softtwin.config import ConfigError

__all__ = ["identify"]


@app.command()
def identify(
    data: Path = typer.Argument(..., help="CSV log, or a folder of CSV logs (see docs/sysid.md)"),
    out: Path = typer.Option(..., "--out", help="fitted config to write (.toml)"),
    report: Optional[Path] = typer.Option(
        None, "--report", help="folder for the report (PNG, md, json)"
    ),
    preset: str = typer.Option(
        "paper", "--preset", help="prior config: structure and fallback values"
    ),
    config: Optional[Path] = ConfigOpt,
    holdout: float = typer.Option(0.0, help="fraction of step trials held out for validation"),
    seed: int = typer.Option(0, help="seed of the hold-out choice and of the bootstrap"),
    nonlinear: Optional[bool] = typer.Option(
        None, "--nonlinear/--linear", help="fit k2, k3 (default: when a trial reaches 1.2 rad)"
    ),
    deadband: str = typer.Option(
        "0", help="logged |motor speed| <= this (rad/s: 0.1, pi/60) is taken as 0"
    ),
    sessions: str = typer.Option(
        "auto",
        "--sessions",
        help="sessions: auto (session column or folders, else file-name stems), stem, none",
    ),
    tier: str = typer.Option(
        "paper",
        "--tier",
        help="paper, or physical: also fit the physical tier's finger, elastomer and air path "
        "to logged-pressure trials and write its block (docs/sysid.md)",
    ),
    as_json: bool = JsonOpt,
    quiet: bool = QuietOpt,
) -> None:
    """Identify a gripper config from logged trials (damping, gains, sensors, spreads, softening).

    Warnings (a written config fitting a trial more than 10 points worse than the trial's own
    fit, a parameter at a bound of its search) are printed and listed in --json's "warnings".
    """
    from softtwin.sysid import identify as run_identify

    with user_errors():
        output_file(out, "--out", (".toml",))
        if report is not None:
            output_folder(report, "--report")
        if tier not in ("paper", "physical"):
            raise ConfigError(f"--tier = {tier!r}: allowed 'paper' or 'physical'")
        band = parse_speed(deadband, "--deadband")
        prior = resolve_config(preset, config)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with progress("Identifying", quiet) as update:
                result = run_identify(
                    data,
                    prior,
                    holdout=holdout,
                    seed=seed,
                    nonlinear=nonlinear,
                    deadband=band,
                    progress=update,
                    sessions=sessions,
                )
        if tier == "physical":
            _physical_tier(result, data, quiet)
        for w in caught:
            typer.echo(f"softtwin: warning: {str(w.message).splitlines()[0]}", err=True)
        _write_outputs(result, out, report)
    if as_json:
        where = {"out": str(out), "report": None if report is None else str(report)}
        write_json(result.to_dict() | where)
        return
    from rich.console import Console
    from rich.table import Table

    from softtwin.sysid.report import parameter_rows

    console = Console()
    if result.synthetic:
        console.print("[bold]data labelled SYNTHETIC (simulated, not measured)[/bold]")
    table = Table(title=f"{result.config.name}: identified from {result.source}")
    for col in ("parameter", "value", "95% interval", "unit", "status"):
        table.add_column(
            col,
            justify="right" if col in ("value", "95% interval") else "left",
            no_wrap=col == "parameter",
        )
    for row in parameter_rows(result):
        if row[4] != "undetermined" or not row[0].startswith("uncertainty."):
            table.add_row(*row[:5])
    print_table(table)
    for role, title in (("train", "training"), ("holdout", "held-out"), ("cyclic", "cyclic")):
        s = result.fit_summary(role)
        if s:
            console.print(
                f"{title} fit: mean {s['mean']:.2f}%, worst {s['min']:.2f}% "
                f"({s['n']} finger traces)"
            )
    for sg in result.session_gains:
        console.print(
            f"session {sg.session}: finger {sg.finger} gain {sg.gain:.5g} rad/kPa over "
            f"{len(sg.trials)} trial(s), trials within {sg.spread:.3g}x"
        )
    for note in result.notes:
        console.print(f"note: {note}")
    shown = {str(c.message).splitlines()[0] for c in caught}  # printed on stderr already
    for w in result.warnings:
        if w not in shown:
            console.print(f"[bold]warning:[/bold] {w}")
    console.print(f"config: {out}" + (f"; report: {report}" if report is not None else ""))


def _physical_tier(result, data: Path, quiet: bool) -> None:
    """The physical tier fitted to the logged-pressure trials on top of the paper tier's
    identification: its block goes into the written config, its per-trial scores (both tiers'
    fit %) into the notes."""
    from softtwin.sysid.data import load_data
    from softtwin.sysid.physical_fit import identify_physical

    with progress("Fitting the physical tier", quiet) as update:
        phys = identify_physical(load_data(data).trials, result.config, progress=update)
    result.config = phys.config
    result.notes.extend(phys.notes())


def _write_outputs(result, out: Path, report: Optional[Path]) -> None:
    """The config and the report, both or neither: each is written under a temporary name
    beside its target and moved in place only once both are complete."""
    folder = out.absolute().parent
    fd, name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".toml", dir=folder)
    os.close(fd)
    tmp_out = Path(name)
    tmp_report = None
    try:
        result.write_config(tmp_out)
        if report is not None:
            parent = report.absolute().parent
            tmp_report = Path(tempfile.mkdtemp(prefix=f".{report.name}.", dir=parent))
            result.write_report(tmp_report)
            report.mkdir(exist_ok=True)
            for f in sorted(tmp_report.iterdir()):
                os.replace(f, report / f.name)
        os.replace(tmp_out, out)
    finally:
        tmp_out.unlink(missing_ok=True)
        if tmp_report is not None:
            shutil.rmtree(tmp_report, ignore_errors=True)
