"""The ``softtwin`` command line: parse, validate, one library call, print.

Each command group lives in its own module and registers on :data:`softtwin.cli.common.app`
when imported here:

- :mod:`.simulate`: ``presets``, ``simulate``, ``montecarlo``;
- :mod:`.grasp`: ``grasp``;
- :mod:`.reproduce`: ``train-q``, ``reproduce``;
- :mod:`.animate`: ``animate``;
- :mod:`.sweep`: ``sweep``, ``sweep-plot``;
- :mod:`.sysid`: ``identify``;
- :mod:`.validate`: ``validate``;
- :mod:`.warmup`: ``warmup``.

``softtwin --version`` prints the installed version, ``--install-completion`` and
``--show-completion`` give shell completion, and ``python -m softtwin`` runs the same program.
Flags, CSV columns and progress output are described in docs/cli.md.

Bad input prints one line to stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import sys
from typing import Optional

import typer

from softtwin.cli import (  # noqa: F401
    animate,
    grasp,
    reproduce,
    simulate,
    sweep,
    sysid,
    validate,
    warmup,
)
from softtwin.cli.common import app

__all__ = ["app", "main", "run"]


def main(argv: Optional[list[str]] = None) -> int:
    """Run the command line on ``argv`` and return its exit status.

    Usage errors (an unknown option, a missing argument) become one line on stderr and exit
    status 2, as input errors do.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``softtwin``; ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        0 on success, 2 for bad input, 1 when aborted.
    """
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


def run() -> None:  # pragma: no cover - console script
    """The ``softtwin`` console script: :func:`main` on ``sys.argv``, its status as the exit."""
    sys.exit(main())
