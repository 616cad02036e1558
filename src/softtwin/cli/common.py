"""The ``softtwin`` command line: parse, validate, one library call, print.

Bad input prints one line to stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer

from softtwin.checks import parse_speed
from softtwin.config import ConfigError, GripperConfig, load_config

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


def _check_out_file(path: Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise ConfigError(f"{path}: output must end in {suffix}")
    if path.exists() and path.is_dir():
        raise ConfigError(f"{path}: is a folder, expected a file path")
    if not path.parent.exists():
        raise ConfigError(f"{path}: folder {path.parent} does not exist")
