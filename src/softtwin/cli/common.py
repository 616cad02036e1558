"""What every command of the ``softtwin`` command line shares: the app, its common options, the
error handler and the output helpers.

Commands parse, validate, make one library call and print. Bad input prints one line to stderr
and exits with status 2, without a traceback: :func:`user_errors` turns the library's input
errors into that line, naming the flag the user typed where the library names its parameter
(:data:`FLAGS`).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer

from softtwin.config import ConfigError, GripperConfig, load_config

__all__ = [
    "FLAGS",
    "ConfigOpt",
    "JsonOpt",
    "PresetOpt",
    "QuietOpt",
    "app",
    "fail",
    "flag_message",
    "progress_bar",
    "resolve_config",
    "show_progress",
    "user_errors",
    "write_json",
]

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

#: The flag of each library parameter whose name begins a library message (``out x.parquet:
#: ...``, ``samples = 0: ...``); every command takes it under that flag.
FLAGS = {"out": "--out", "samples": "--samples", "workers": "--workers"}


def fail(message: str) -> None:
    """Print one line to stderr and exit with status 2.

    Parameters
    ----------
    message : str
        The line, printed after ``softtwin: error:``.

    Raises
    ------
    typer.Exit
        Always, with exit code 2.
    """
    typer.echo(f"softtwin: error: {message}", err=True)
    raise typer.Exit(2)


def flag_message(text: str) -> str:
    """The first line of a library message, with a parameter that begins it written as its flag.

    Parameters
    ----------
    text : str
        The library's message; only its first line is kept.

    Returns
    -------
    str
        The line, beginning with the flag of :data:`FLAGS` where it began with a parameter.

    Examples
    --------
    >>> flag_message("out r.csv: must end in .parquet")
    '--out r.csv: must end in .parquet'
    """
    line = text.splitlines()[0] if text.strip() else ""
    head, space, rest = line.partition(" ")
    return f"{FLAGS[head]} {rest}" if space and head in FLAGS else line


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn the library's input errors into one line on stderr and exit status 2.

    A :class:`~softtwin.config.ConfigError`, any other ``ValueError`` and an ``OSError`` raised
    inside the block end the command through :func:`fail`, their message passed through
    :func:`flag_message`.

    Raises
    ------
    typer.Exit
        With exit code 2, for an input error raised in the block.
    """
    try:
        yield
    except (ConfigError, ValueError, OSError) as err:
        fail(flag_message(str(err)) or type(err).__name__)


def resolve_config(preset: str, config: Optional[Path]) -> GripperConfig:
    """The gripper a command runs: the ``--config`` file if given, else the ``--preset``.

    Parameters
    ----------
    preset : str
        A preset name (see :func:`softtwin.config.list_presets`).
    config : Path, optional
        A gripper ``.toml``; it overrides ``preset`` when given.

    Returns
    -------
    GripperConfig

    Raises
    ------
    ConfigError
        If the preset is unknown or the file cannot be read or is invalid.
    """
    return load_config(config if config is not None else preset)


def show_progress(quiet: bool) -> bool:
    """Whether to draw a progress bar: not ``--quiet``, and stderr is a terminal.

    Parameters
    ----------
    quiet : bool
        The command's ``--quiet`` flag.

    Returns
    -------
    bool
    """
    return not quiet and sys.stderr.isatty()


@contextmanager
def progress_bar(description: str, enabled: bool) -> Iterator[Callable[[int, int], None]]:
    """A rich progress bar on stderr while the block runs; yields a ``(done, total)`` callback.

    Parameters
    ----------
    description : str
        Text in front of the bar.
    enabled : bool
        Whether to draw it (see :func:`show_progress`); when False the callback does nothing.

    Yields
    ------
    callable
        ``update(done, total)``, to pass as the library call's ``progress``.
    """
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
    """Print ``obj`` as indented JSON on stdout (NaN and infinity refused).

    Parameters
    ----------
    obj : object
        Anything :func:`json.dumps` takes: dicts, lists, strings, finite numbers.
    """
    typer.echo(json.dumps(obj, indent=2, allow_nan=False))
