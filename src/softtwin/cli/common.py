"""What every command of the ``softtwin`` command line shares: the app, its common options, the
error handler, the progress report and the output helpers.

Commands parse, validate, make one library call and print. Bad input prints one line to stderr
and exits with status 2, without a traceback: :func:`user_errors` turns the library's input
errors into that line, naming the flag the user typed where the library names its parameter
(:data:`FLAGS`).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer

from softtwin.checks import output_file, parse_speed
from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.io import atomic_write

__all__ = [
    "FLAGS",
    "PROGRESS_SECONDS",
    "SPEED_FLAG",
    "ConfigOpt",
    "CsvOpt",
    "JsonOpt",
    "PresetOpt",
    "QuietOpt",
    "TargetOpt",
    "app",
    "csv_path",
    "fail",
    "flag_message",
    "parse_angles",
    "print_table",
    "progress",
    "resolve_config",
    "user_errors",
    "write_csv",
    "write_json",
]


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"softtwin {version('softtwin')}")
        raise typer.Exit(0)


app = typer.Typer(
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="softtwin: a digital twin of soft pneumatic grippers on shared pumps.",
)


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_version,
        is_eager=True,
        help="print the installed version and exit",
    ),
) -> None:
    """softtwin: a digital twin of soft pneumatic grippers on shared pumps."""


PresetOpt = typer.Option("paper", "--preset", help="preset name (see `softtwin presets`)")
ConfigOpt = typer.Option(None, "--config", help="path to a gripper .toml (overrides --preset)")
QuietOpt = typer.Option(False, "--quiet", "-q", help="no progress output")
JsonOpt = typer.Option(False, "--json", help="print one JSON object instead of a table")
TargetOpt = typer.Option(
    None,
    "--target",
    help="grasp target angle, rad: one for every finger or one per finger, e.g. pi/3 or 1.0,0.8",
)
CsvOpt = typer.Option(None, "--csv", help="write a table (.csv); replaced atomically")

#: Environment variable that sets the seconds between two progress lines when stderr is not a
#: terminal (a log file, a cluster job); :data:`PROGRESS_SECONDS` when unset.
PROGRESS_ENV = "SOFTTWIN_PROGRESS_SECONDS"
#: Seconds between two progress lines in a log: often enough to see a job move, rarely enough
#: not to flood the log.
PROGRESS_SECONDS = 5.0

#: The speed flag of the commands that have one (simulate, montecarlo, grasp, animate).
SPEED_FLAG = {"speed": "--speed"}

#: The flag of each library parameter whose name begins a library message (``out x.parquet:
#: ...``, ``samples = 0: ...``); every command takes it under that flag. A command adds its own
#: (``speed`` is ``--speed`` where a command has that flag) through :func:`user_errors`.
FLAGS = {
    "dt": "--dt",
    "duration": "--duration",
    "hold": "--hold",
    "out": "--out",
    "samples": "--samples",
    "target": "--target",
    "workers": "--workers",
}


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


def flag_message(text: str, flags: Optional[dict[str, str]] = None) -> str:
    """The first line of a library message, with a parameter that begins it written as its flag.

    Parameters
    ----------
    text : str
        The library's message; only its first line is kept.
    flags : dict of str to str, optional
        The command's parameter-to-flag names; default :data:`FLAGS`.

    Returns
    -------
    str
        The line, beginning with the flag of :data:`FLAGS` where it began with a parameter.

    Examples
    --------
    >>> flag_message("out r.csv: must end in .parquet")
    '--out r.csv: must end in .parquet'
    """
    flags = FLAGS if flags is None else flags
    line = text.splitlines()[0] if text.strip() else ""
    head, space, rest = line.partition(" ")
    name = head.removesuffix(":")
    if not space or name not in flags:
        return line
    return f"{flags[name]}{head[len(name) :]} {rest}"


@contextmanager
def user_errors(flags: Optional[dict[str, str]] = None) -> Iterator[None]:
    """Turn the library's input errors into one line on stderr and exit status 2.

    A :class:`~softtwin.config.ConfigError`, any other ``ValueError``, an ``OSError`` and a
    ``MemoryError`` (an allocation the budget checks did not foresee) raised inside the block
    end the command through :func:`fail`, their message passed through :func:`flag_message`.

    Parameters
    ----------
    flags : dict of str to str, optional
        Parameter-to-flag names of this command, added to :data:`FLAGS`
        (``{"speed": "--speed"}``).

    Raises
    ------
    typer.Exit
        With exit code 2, for an input error raised in the block.
    """
    names = FLAGS if not flags else {**FLAGS, **flags}
    try:
        yield
    except (ConfigError, ValueError, OSError) as err:
        fail(flag_message(str(err), names) or type(err).__name__)
    except MemoryError:
        fail("out of memory: the request is larger than this machine holds; ask for less")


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


def _log_interval() -> float:
    text = os.environ.get(PROGRESS_ENV)
    if text is None:
        return PROGRESS_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"{PROGRESS_ENV} = {text!r}: allowed a number of seconds >= 0")
    return value


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class _LogLines:
    """``update(done, total)`` that prints a plain line (done/total, rate, ETA) to stderr at most
    once per ``interval`` seconds, and once more when the work is done."""

    def __init__(self, description: str, interval: float):
        self.description = description
        self.interval = interval
        self.start = time.monotonic()
        self.last = self.start
        self.finished = False

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        complete = total is not None and total > 0 and done >= total
        if self.finished or not (complete or now - self.last >= self.interval):
            return
        self.last = now
        self.finished = complete
        elapsed = now - self.start
        rate = done / elapsed if elapsed > 0 else float("nan")
        line = f"{self.description}: {done}/{total}"
        if total:
            line += f" ({100.0 * done / total:.0f}%)"
        if not math.isfinite(rate):
            line += ", -/s"
        else:
            line += f", {rate:.0f}/s" if rate >= 100 else f", {rate:.3g}/s"
        line += f", elapsed {_duration(elapsed)}"
        if not complete:
            eta = _duration((total - done) * elapsed / done) if total and done > 0 else "-"
            line += f", ETA {eta}"
        print(line, file=sys.stderr, flush=True)


@contextmanager
def progress(description: str, quiet: bool) -> Iterator[Callable[[int, int], None]]:
    """Report the progress of the block on stderr; yields a ``(done, total)`` callback.

    On a terminal a rich bar with rate and time left, removed when done. Elsewhere (a log file,
    a pipe, a cluster job) plain lines ``description: done/total (pct), rate/s, elapsed m:ss,
    ETA m:ss``, at most one every :data:`PROGRESS_SECONDS` seconds (the environment variable
    ``SOFTTWIN_PROGRESS_SECONDS`` sets another interval) and one when the work is done.

    Parameters
    ----------
    description : str
        Text in front of the bar or at the start of each line.
    quiet : bool
        The command's ``--quiet`` flag: when True the callback does nothing.

    Yields
    ------
    callable
        ``update(done, total)``, to pass as the library call's ``progress``.

    Raises
    ------
    ConfigError
        If ``SOFTTWIN_PROGRESS_SECONDS`` is not a number of seconds >= 0.
    """
    if quiet:
        yield lambda done, total: None
        return
    if not sys.stderr.isatty():
        yield _LogLines(description, _log_interval())
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TaskProgressColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def parse_angles(text: Optional[str], flag: str) -> Optional[float | list[float]]:
    """An angle or speed given on the command line: one value, or one per finger.

    Parameters
    ----------
    text : str, optional
        ``"pi/3"``, ``"1.0"`` or comma-separated values ``"1.0,0.8,pi/4"`` (each in a form
        :func:`softtwin.checks.parse_speed` reads). None passes through.
    flag : str
        The flag named in a message (``"--target"``).

    Returns
    -------
    float, list of float or None
        One value (rad or rad/s) for one item, a list for several, None for None.

    Raises
    ------
    ConfigError
        If an item is no number or the list is empty.

    Examples
    --------
    >>> parse_angles("1.0,0.5", "--target")
    [1.0, 0.5]
    """
    if text is None:
        return None
    parts = [p.strip() for p in str(text).split(",")]
    if not any(parts) or not all(parts):
        raise ConfigError(f"{flag} {text!r}: give one value or one per finger, comma-separated")
    values = [parse_speed(p, flag) for p in parts]
    return values[0] if len(values) == 1 else values


def csv_path(path: Optional[Path], flag: str = "--csv") -> Optional[Path]:
    """Check, before any work, that a CSV table may be written at ``path``.

    Parameters
    ----------
    path : Path, optional
        The table to write; None passes through.
    flag : str, optional
        The flag named in a message.

    Returns
    -------
    Path or None

    Raises
    ------
    ConfigError
        If the path does not end in ``.csv``, its folder is missing or it is a folder.
    """
    return None if path is None else output_file(path, flag, (".csv",))


def write_csv(
    path: Path, columns: Sequence[str], rows: Sequence[Sequence[object]], comment: str = ""
) -> None:
    """Write a CSV table atomically: an optional ``#`` line, the column names, the rows.

    Floats are written with Python's shortest round-trip form, so reading the table back gives
    the same numbers bit for bit.

    Parameters
    ----------
    path : Path
        The ``.csv`` file (checked beforehand by :func:`csv_path`).
    columns : sequence of str
        The column names.
    rows : sequence of sequences
        One sequence per row, in the order of ``columns``.
    comment : str, optional
        Text of a first line starting with ``# `` (units, provenance); none when empty.
    """

    def write(fh) -> None:
        if comment:
            fh.write(f"# {comment}\n")
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows([[repr(float(v)) if isinstance(v, float) else v for v in r] for r in rows])

    atomic_write(path, write, mode="w")


def print_table(table, name_column: int = 0) -> None:
    """Print a rich table on stdout without cutting any cell short.

    On a terminal the cells of ``name_column`` fold onto further lines when the table is wider
    than the terminal; elsewhere (a pipe, a file) the table gets the width it needs, so that
    every name stays on one line for ``grep`` and scripts.

    Parameters
    ----------
    table : rich.table.Table
        The table to print.
    name_column : int, optional
        Index of the column of names that must never be shortened with an ellipsis.
    """
    from rich.console import Console

    console = Console()
    if console.is_terminal:
        table.columns[name_column].overflow = "fold"
    else:
        need = console.measure(table, options=console.options.update_width(10_000)).maximum
        if need > console.width:
            console = Console(width=need)
    console.print(table)


def write_json(obj) -> None:
    """Print ``obj`` as indented JSON on stdout; a NaN or infinity ends the command instead.

    A non-finite number in a result means the run went wrong: it is reported through
    :func:`fail` (one line, exit status 2), never printed.

    Parameters
    ----------
    obj : object
        Anything :func:`json.dumps` takes: dicts, lists, strings, finite numbers.

    Raises
    ------
    typer.Exit
        With exit code 2, if ``obj`` holds a NaN or an infinity.
    """
    try:
        text = json.dumps(obj, indent=2, allow_nan=False)
    except ValueError:
        fail(f"the result holds a non-finite number ({_non_finite(obj)}); nothing printed")
    typer.echo(text)


def _non_finite(obj, where: str = "") -> str:
    """Path of the first NaN or infinity in a JSON-like object (``sigma_ess.0``)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return f"{where or 'value'} = {obj}"
    items = (
        obj.items()
        if isinstance(obj, dict)
        else enumerate(obj)
        if isinstance(obj, (list, tuple))
        else ()
    )
    for key, value in items:
        found = _non_finite(value, f"{where}.{key}" if where else str(key))
        if found:
            return found
    return ""
