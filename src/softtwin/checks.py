"""Validators shared by every input boundary: whole numbers, finite and positive values, speeds,
output paths, and the work budget of a request.

Each one takes the value and the ``name`` to put in the message, and raises
:class:`softtwin.config.ConfigError` (a ``ValueError``) naming the field, the value and what is
allowed. Library code passes its parameter's name (``samples``, ``out``); the command line passes
the flag the user typed (``--samples``, ``--out``), so the same check serves both.
"""

from __future__ import annotations

import math
import numbers
import os
import re
from collections.abc import Sequence
from pathlib import Path

from softtwin.config import ConfigError

__all__ = [
    "MAX_EPISODES",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "MAX_WORK",
    "available_memory",
    "finite",
    "memory_budget",
    "step_budget",
    "work_budget",
    "worker_budget",
    "non_negative",
    "output_file",
    "output_folder",
    "parse_speed",
    "positive",
    "whole_number",
]


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def whole_number(value: object, name: str, *, low: int = 0, high: int | None = None) -> int:
    """Return ``value`` as an int if it is a whole number in ``[low, high]``.

    Parameters
    ----------
    value : object
        The value to check; a bool, a float or a string is refused (no coercion).
    name : str
        The field or flag named in the message.
    low, high : int, optional
        The smallest and largest allowed values (``high=None``: no upper bound).

    Returns
    -------
    int

    Raises
    ------
    ConfigError
        If ``value`` is not a whole number in range.

    Examples
    --------
    >>> whole_number(3, "samples", low=1)
    3
    """
    allowed = f"a whole number >= {low}" if high is None else f"a whole number {low}..{high}"
    is_int = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not is_int or value < low or (high is not None and value > high):
        raise ConfigError(f"{name} = {value!r}: allowed {allowed}")
    return int(value)


def finite(value: object, name: str, unit: str = "") -> float:
    """Return ``value`` as a float if it is a finite real number.

    Parameters
    ----------
    value : object
        The value to check; a bool or a string is refused (no coercion).
    name : str
        The field or flag named in the message.
    unit : str, optional
        The unit named in the message (``"rad/s"``).

    Returns
    -------
    float

    Raises
    ------
    ConfigError
        If ``value`` is not a finite real number.

    Examples
    --------
    >>> finite(2, "target", "rad")
    2.0
    """
    return _real(value, name, unit)


def positive(value: object, name: str, unit: str = "") -> float:
    """Return ``value`` as a float if it is a finite real number above zero.

    Parameters
    ----------
    value : object
        The value to check; a bool or a string is refused (no coercion).
    name : str
        The field or flag named in the message.
    unit : str, optional
        The unit named in the message (``"rad/s"``).

    Returns
    -------
    float

    Raises
    ------
    ConfigError
        If ``value`` is not a finite number above zero.
    """
    return _real(value, name, unit, low=0.0, strict=True)


def non_negative(value: object, name: str, unit: str = "") -> float:
    """Return ``value`` as a float if it is a finite real number of at least zero.

    Parameters
    ----------
    value : object
        The value to check; a bool or a string is refused (no coercion).
    name : str
        The field or flag named in the message.
    unit : str, optional
        The unit named in the message (``"rad/s"``).

    Returns
    -------
    float

    Raises
    ------
    ConfigError
        If ``value`` is not a finite number of at least zero.
    """
    return _real(value, name, unit, low=0.0)


def _real(
    value: object, name: str, unit: str, low: float | None = None, strict: bool = False
) -> float:
    """``value`` as a float if it is a finite real number above ``low`` (or equal to it unless
    ``strict``); the message names the field, the value, the bound and the unit."""
    try:
        v = float(value) if _is_real(value) else math.nan
    except OverflowError:  # an int too large for a float
        v = math.inf
    if not math.isfinite(v) or (low is not None and (v < low or (strict and v == low))):
        bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
        raise ConfigError(f"{name} = {value!r}: allowed a finite number{bound}{_in(unit)}")
    return v


def _in(unit: str) -> str:
    return f" {unit}" if unit else ""


_SPEED = re.compile(
    r"^\s*([+-]?\d*\.?\d*(?:[eE][+-]?\d+)?)\s*(\*?\s*pi)?\s*(?:/\s*(\d+\.?\d*))?\s*$"
)


def parse_speed(text: str | float, name: str = "speed") -> float:
    """Parse a speed or angle such as ``2pi``, ``5pi/3``, ``pi/12``, ``0.5*pi`` or ``3.1``.

    Parameters
    ----------
    text : str or float
        A number, or a number followed by ``pi`` and optionally divided by a number. No
        ``eval`` is used.
    name : str, optional
        The field or flag named in the message.

    Returns
    -------
    float
        The value (rad/s for a speed, rad for an angle). Its range is checked where it is used.

    Raises
    ------
    ConfigError
        If ``text`` has none of these forms, divides by zero, or is not finite.

    Examples
    --------
    >>> round(parse_speed("5pi/3"), 6)
    5.235988
    """
    if _is_real(text):
        return finite(text, name)
    m = _SPEED.match(str(text).lower())
    coef = _number(m.group(1)) if m else None
    if coef is None or (not m.group(1) and not m.group(2)):
        raise ConfigError(f"{name} {text!r}: not a number; allowed forms: {_FORMS}")
    value = coef * (math.pi if m.group(2) else 1.0)
    if m.group(3) is not None:
        den = float(m.group(3))
        if den == 0:
            raise ConfigError(f"{name} {text!r}: division by zero")
        value /= den
    if not math.isfinite(value):
        raise ConfigError(f"{name} {text!r}: not a finite number; allowed forms: {_FORMS}")
    return value


_FORMS = "3.1, 2pi, 5pi/3, pi/12"


def _number(text: str) -> float | None:
    """The coefficient in front of ``pi`` (1 when there is none), or None if it is no number."""
    if not text:
        return 1.0
    try:
        return float(text)
    except ValueError:  # "+", "-", ".", "e5", "+.": the pattern lets them through
        return None


def output_file(path: str | Path, name: str, suffixes: Sequence[str] | None = None) -> Path:
    """Return ``path`` as a Path if a file may be written there.

    Parameters
    ----------
    path : str or Path
        Where the file will be written.
    name : str
        The parameter or flag named in the message (``"out"``, ``"--out"``).
    suffixes : sequence of str, optional
        Allowed endings, such as ``(".gif",)``; any ending when None.

    Returns
    -------
    Path

    Raises
    ------
    ConfigError
        If the ending is not allowed, the path is a folder, or its folder does not exist.
    """
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ConfigError(f"{name} {path}: must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise ConfigError(f"{name} {path}: is a folder, expected a file path")
    if not path.parent.is_dir():
        raise ConfigError(f"{name} {path}: folder {path.parent} does not exist")
    return path


def output_folder(path: str | Path, name: str, *, parents: bool = False) -> Path:
    """Return ``path`` as a Path if it is, or can be made as, a folder for outputs.

    Nothing is created here; the caller makes the folder when it writes.

    Parameters
    ----------
    path : str or Path
        The folder outputs will be written to.
    name : str
        The parameter or flag named in the message (``"out"``, ``"--out"``).
    parents : bool, optional
        Whether missing parent folders will be made too (as ``Path.mkdir(parents=True)``
        does); then the nearest existing parent must be a folder, else the parent itself.

    Returns
    -------
    Path

    Raises
    ------
    ConfigError
        If ``path`` is an existing file, or its parent folder does not exist (with
        ``parents``: the nearest existing parent is a file).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{name} {path}: is an existing file, expected a folder")
    if parents:
        parent = next(p for p in path.absolute().parents if p.exists())
        if not parent.is_dir():
            raise ConfigError(f"{name} {path}: {parent} is a file, not a folder")
    elif not path.parent.is_dir():
        raise ConfigError(f"{name} {path}: parent folder {path.parent} does not exist")
    return path


#: Largest number of time steps of one run or command (1e8 steps: 11.6 days at dt = 0.01 s).
MAX_STEPS = 10**8
#: Largest number of finger-steps (steps x samples x fingers) one call may integrate: about
#: half an hour of the compiled kernel on one core.
MAX_WORK = 10**11
#: Largest count a command-line flag of trials may ask for (``--samples``, ``--grasps``,
#: ``--grasp-samples``); each call's work is also held to :data:`MAX_WORK`.
MAX_SAMPLES = 10**7
#: Largest number of Q-learning episodes one command may ask for.
MAX_EPISODES = 10**5
#: Share of the available memory one request may claim for its arrays.
MEMORY_SHARE = 0.5


def available_memory() -> int:
    """Bytes of memory available to new allocations on this machine.

    Linux's ``MemAvailable`` (free memory plus what the page cache can give back); elsewhere
    the free physical pages (``os.sysconf``); 2**62 when neither can be read.

    Returns
    -------
    int
        Bytes.
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return 2**62


def step_budget(steps: float, name: str, detail: str = "") -> int:
    """Return ``steps`` as an int if one run of that many time steps is allowed.

    Parameters
    ----------
    steps : float
        Number of time steps the request needs (computed before any array is made).
    name : str
        The parameter or flag that sets it, first word of the message (``"speed"``,
        ``"duration"``).
    detail : str, optional
        What gives that many steps (``"speed = 1e-12 rad/s, dt = 0.01 s"``), put in the message.

    Returns
    -------
    int

    Raises
    ------
    ConfigError
        If ``steps`` is not finite or exceeds :data:`MAX_STEPS`.

    Examples
    --------
    >>> step_budget(1000.0, "duration")
    1000
    """
    if not math.isfinite(steps) or steps > MAX_STEPS:
        why = f" ({detail})" if detail else ""
        raise ConfigError(
            f"{name}: the request needs {steps:.3g} time steps{why}; allowed at most "
            f"{MAX_STEPS:.0e} steps per run"
        )
    return int(steps)


def work_budget(
    name: str, *, steps: int, samples: int = 1, fingers: int = 1, stored_bytes: float = 0
) -> None:
    """Refuse a request whose work or memory exceeds the budget, before any work.

    Parameters
    ----------
    name : str
        The parameter or flag that sets the size, first word of the message (``"samples"``).
    steps : int
        Time steps of each trial.
    samples : int, optional
        Trials integrated.
    fingers : int, optional
        Fingers of each trial.
    stored_bytes : float, optional
        Bytes of the arrays the request keeps, B; checked by :func:`memory_budget`.

    Raises
    ------
    ConfigError
        If steps x samples x fingers exceeds :data:`MAX_WORK`, or the arrays do not fit.

    Examples
    --------
    >>> work_budget("samples", steps=500, samples=2000, fingers=2)
    """
    work = float(steps) * float(samples) * float(fingers)
    if not math.isfinite(work) or work > MAX_WORK:
        raise ConfigError(
            f"{name}: the request needs {steps} steps x {samples} samples x {fingers} fingers "
            f"= {work:.3g} finger-steps; allowed at most {MAX_WORK:.0e}"
        )
    memory_budget(name, stored_bytes)


def memory_budget(name: str, stored_bytes: float) -> None:
    """Refuse a request whose arrays would take more than half the available memory.

    Parameters
    ----------
    name : str
        The parameter or flag that sets the size, first word of the message.
    stored_bytes : float
        Bytes the request allocates, B.

    Raises
    ------
    ConfigError
        If ``stored_bytes`` exceeds :data:`MEMORY_SHARE` of :func:`available_memory`.

    Examples
    --------
    >>> memory_budget("samples", 1e6)
    """
    limit = MEMORY_SHARE * available_memory()
    if not math.isfinite(stored_bytes) or stored_bytes > limit:
        raise ConfigError(
            f"{name}: the request needs {stored_bytes / 2**20:.4g} MiB of arrays; allowed at "
            f"most {limit / 2**20:.4g} MiB (half the memory available now)"
        )


def worker_budget(workers: object, name: str = "workers") -> int:
    """Return ``workers`` as an int if it is 1..os.cpu_count().

    More processes than cores only add memory and switching, never speed.

    Parameters
    ----------
    workers : object
        The requested number of worker processes.
    name : str, optional
        The parameter or flag named in the message.

    Returns
    -------
    int

    Raises
    ------
    ConfigError
        If ``workers`` is not a whole number in 1..os.cpu_count().

    Examples
    --------
    >>> worker_budget(1)
    1
    """
    return whole_number(workers, name, low=1, high=os.cpu_count() or 1)
