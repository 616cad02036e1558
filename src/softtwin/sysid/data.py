"""Logged gripper data: CSV loading and validation.

A dataset is one ``.csv`` file, a folder of them (read in name order), or a folder of session
folders: each subfolder holding ``.csv`` files is one session, named by the folder (files
directly in the top folder then have no session).

==========================  =========================================================
column                      meaning
==========================  =========================================================
``t``                       time, s, strictly increasing within a trial (required)
``motor_speed``             motor speed, rad/s (``motor_speed`` and/or ``pressure``)
``pressure``                measured pump or chamber pressure, kPa
``pressure_command``        optional pressure set point, kPa (a regulator's input); kept
                            on the trial, not yet used by the fit, so ``motor_speed``
                            or ``pressure`` is still required
``theta_0``, ``theta_1``    finger bending angles, rad, one column per logged finger
``trial``                   optional integer: several trials in one file, rows contiguous
``pump``                    optional integer: the pump the trial's motor/pressure belong to
``session``                 optional name (any text): the session a trial was logged in,
                            the same on every row of a trial
==========================  =========================================================

Lines starting with ``#`` are comments, before the header or between data rows (a comment
mentioning "synthetic" labels the file as synthetic data); blank lines are skipped. Other
columns are ignored with one :class:`DataWarning` per file naming them. Every used cell must
be a finite number (``session`` cells any non-empty text). Trials of one file may have
different lengths. Time stamps are used as logged: they need not be evenly spaced, only
strictly increasing within a trial (the fit simulates on its own grid and reads the twin at
the logged times). A ``session`` column and a session folder must agree.

Errors are :class:`DataError` (a ``ValueError``) with one line naming the file, the column
and the first bad line of the file (line 1 is the first line of the file, so the header's
line when there are no comments).

Values must also be plausible (:data:`LIMITS`): ``|t|`` at most 1e6 s, ``|motor_speed|`` 1e4
rad/s, ``|pressure|`` and ``|pressure_command|`` 1e5 kPa, ``|theta_i|`` 100 rad; a trial
lasts at most :data:`MAX_TRIAL_SECONDS` (time logged in milliseconds is refused), and no gap
between two time stamps exceeds both 5 s and 100 times the trial's median interval (a
mistyped stamp); a dataset holds at most :data:`MAX_DATASET_SECONDS` of logged time (which
bounds the work of identify). Files are read as a stream, row by row into typed columns, so
a log needs about its own size in memory, never a copy of its text per cell.
"""

from __future__ import annotations

import csv
import math
import re
import warnings
from array import array
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "LIMITS",
    "MAX_GAP_RATIO",
    "MAX_GAP_SECONDS",
    "MAX_DATASET_SECONDS",
    "MAX_TRIAL_SECONDS",
    "MIN_ROWS",
    "DataError",
    "DataWarning",
    "Dataset",
    "Trial",
    "load_data",
    "read_csv",
]

#: Fewest rows a trial needs to be fitted.
MIN_ROWS = 30

#: Largest magnitude of each column's values, with its unit; ``theta`` stands for every
#: ``theta_<i>``. Beyond them a value is a logging error, not a measurement.
LIMITS = {
    "t": (1e6, "s"),
    "motor_speed": (1e4, "rad/s"),
    "pressure": (1e5, "kPa"),
    "pressure_command": (1e5, "kPa"),
    "theta": (100.0, "rad"),
    "trial": (1e9, ""),
    "pump": (1e3, ""),
}
#: Longest trial, s (an hour; time logged in milliseconds makes a 4 s trial 4000 "s").
MAX_TRIAL_SECONDS = 3600.0
#: Most logged time one dataset may hold, s (about 28 hours): identify simulates every trial
#: many times, so this bounds its work.
MAX_DATASET_SECONDS = 1e5
#: A gap between two time stamps longer than this many median intervals of its trial...
MAX_GAP_RATIO = 100.0
#: ... and longer than this, s, is refused as a mistyped time stamp.
MAX_GAP_SECONDS = 5.0

_THETA = re.compile(r"^theta_(\d+)$")
_KNOWN = ("t", "motor_speed", "pressure", "pressure_command", "trial", "pump", "session")
_TEXT = ("session",)


class DataError(ValueError):
    """Logged data cannot be used; the message names the file, the column and the line."""


class DataWarning(UserWarning):
    """Something in the logged data was ignored (an unknown column, a non-CSV file, ...)."""


@dataclass(frozen=True)
class Trial:
    """One logged trial; its arrays are read-only.

    Parameters
    ----------
    source : str
        The file it was read from.
    trial_id : int or None
        Its number in the file's ``trial`` column; None when the file has no such column.
    first_line : int
        The file line of its first row (line 1 is the first line of the file).
    t : ndarray
        Times, s, shape (T,), strictly increasing.
    fingers : tuple of int
        The config finger of each row of ``theta``.
    theta : ndarray
        Bending angles, rad, shape (fingers logged, T).
    motor_speed : ndarray or None
        Motor speed, rad/s, shape (T,); None when not logged.
    pressure : ndarray or None
        Pump pressure, kPa, shape (T,); None when not logged.
    pump : int
        The pump whose motor and pressure the trial logs.
    synthetic : bool, optional
        True when the file is labelled synthetic in its comment lines.
    pressure_command : ndarray or None, optional
        Pressure set point, kPa, shape (T,); None when not logged. Kept for pressure-regulated
        rigs; the fit does not use it yet.
    session : str or None, optional
        The session the trial was logged in (its ``session`` column or its session folder);
        None when not given.
    """

    source: str
    trial_id: int | None
    first_line: int
    t: np.ndarray
    fingers: tuple[int, ...]
    theta: np.ndarray
    motor_speed: np.ndarray | None
    pressure: np.ndarray | None
    pump: int
    synthetic: bool = False
    pressure_command: np.ndarray | None = None
    session: str | None = None

    @property
    def label(self) -> str:
        """Human-readable name: the file name, with the trial number when the file has several."""
        name = Path(self.source).name
        return name if self.trial_id is None else f"{name}#trial{self.trial_id}"

    @property
    def n_rows(self) -> int:
        """Number of samples, T."""
        return int(self.t.shape[0])

    @property
    def sample_interval(self) -> float:
        """Median interval between samples, s."""
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """Time from the first to the last sample, s."""
        return float(self.t[-1] - self.t[0])

    def theta_of(self, finger: int) -> np.ndarray:
        """Return the angle trace of one config finger.

        Parameters
        ----------
        finger : int
            The config finger; it must be logged.

        Returns
        -------
        ndarray
            Angles, rad, shape (T,).
        """
        return self.theta[self.fingers.index(finger)]

    def where(self, column: str) -> str:
        """Return where this trial is, for messages: ``file: column 'x', line N``.

        Parameters
        ----------
        column : str
            The column to name.

        Returns
        -------
        str
        """
        return f"{self.source}: column {column!r}, line {self.first_line}"


@dataclass(frozen=True)
class Dataset:
    """All trials read from a file or a folder, with the warnings raised while reading.

    Parameters
    ----------
    source : str
        The file or folder read.
    trials : tuple of Trial
        The trials, files in name order and trials in file order.
    warnings : tuple of str, optional
        What was ignored while reading (unknown columns, files that are not CSV).
    """

    source: str
    trials: tuple[Trial, ...]
    warnings: tuple[str, ...] = ()

    @property
    def synthetic(self) -> bool:
        """True when any file is labelled synthetic in its comment lines."""
        return any(t.synthetic for t in self.trials)

    @property
    def sessions(self) -> tuple[str, ...]:
        """The distinct sessions of the trials, in the order they first appear."""
        return tuple(dict.fromkeys(t.session for t in self.trials if t.session is not None))


def _warn(messages: list[str], text: str) -> None:
    messages.append(text)
    warnings.warn(text, DataWarning, stacklevel=3)


def load_data(path: str | Path) -> Dataset:
    """Read a CSV file, every ``*.csv`` file in a folder, or a folder of session folders.

    Parameters
    ----------
    path : str or Path
        A CSV file, a folder of them, or a folder whose subfolders each hold one session's
        CSV files (the subfolder's name is the session of its trials). Other files are ignored
        with a :class:`DataWarning`.

    Returns
    -------
    Dataset

    Raises
    ------
    DataError
        If the path does not exist, holds no CSV file, or a file breaks the format (see the
        module docstring); the message names the file, the column and the line.
    """
    path = Path(path)
    notes: list[str] = []
    if path.is_dir():
        groups: list[tuple[str | None, list[Path]]] = [(None, _folder_files(path, notes))]
        for sub in sorted(p for p in path.iterdir() if p.is_dir()):
            if sub.name.startswith("."):
                continue
            files = _folder_files(sub, notes)
            for inner in sorted(p for p in sub.iterdir() if p.is_dir()):
                if not inner.name.startswith("."):
                    _warn(notes, f"{inner}: folder inside a session folder, ignored")
            if files:
                groups.append((sub.name, files))
            else:
                _warn(notes, f"{sub}: folder holds no .csv file, ignored")
        if not any(files for _, files in groups):
            raise DataError(f"{path}: folder holds no .csv file")
    elif path.exists():
        groups = [(None, [path])]
    else:
        raise DataError(f"{path}: no such file or folder")
    trials: list[Trial] = []
    total = 0.0
    for session, files in groups:
        for file in files:
            trials.extend(_read(file, notes, session))
            total = sum(t.duration for t in trials)
            if total > MAX_DATASET_SECONDS:
                raise DataError(
                    f"{file}: the trials read so far span {total:g} s of logged time; allowed "
                    f"at most {MAX_DATASET_SECONDS:g} s per dataset (identify simulates each "
                    "trial many times): split the data"
                )
    return Dataset(source=str(path), trials=tuple(trials), warnings=tuple(notes))


def _folder_files(folder: Path, notes: list[str]) -> list[Path]:
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".csv")
    for other in sorted(p for p in folder.iterdir() if p.is_file() and p not in files):
        if not other.name.startswith("."):
            _warn(notes, f"{other}: not a .csv file, ignored")
    return files


def read_csv(path: str | Path, notes: list[str] | None = None) -> list[Trial]:
    """Read and validate one CSV file.

    Parameters
    ----------
    path : str or Path
        The ``.csv`` file.
    notes : list of str, optional
        Collects the warnings raised while reading (each is also issued as a
        :class:`DataWarning`).

    Returns
    -------
    list of Trial
        The file's trials in file order.

    Raises
    ------
    DataError
        If the file cannot be read or breaks the format; the message names the file, the
        column and the line.
    """
    return _read(Path(path), [] if notes is None else notes, None)


def _read(path: Path, notes: list[str], folder_session: str | None) -> list[Trial]:
    src = str(path)
    if path.suffix.lower() != ".csv":
        raise DataError(f"{src}: not a CSV file (expected a .csv file or a folder of them)")
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            parsed = _parse(fh, src, notes)
    except UnicodeDecodeError:
        raise DataError(f"{src}: not a CSV file (not UTF-8 text)") from None
    except OSError as err:
        raise DataError(f"{src}: cannot be read ({err.strerror or err})") from None
    values, lines, columns, synthetic = parsed
    _plausible(values, lines, src)
    return _split_trials(values, lines, columns, src, synthetic, folder_session)


def _header(header: list[str], line: int, src: str, notes: list[str]) -> dict[str, int]:
    names = [h.strip() for h in header]
    columns: dict[str, int] = {}
    for k, name in enumerate(names):
        if not name:
            raise DataError(
                f"{src}: line {line}: header cell {k + 1} is empty; every column needs a name"
            )
        if name in columns:
            raise DataError(f"{src}: column {name!r}, line {line}: appears twice in the header")
        columns[name] = k
    allowed = (
        "t, motor_speed and/or pressure, theta_0, theta_1, ... "
        "(optional pressure_command, trial, pump, session)"
    )
    if "t" not in columns:
        if len(names) == 1 or not any(_THETA.match(n) or n in _KNOWN for n in names):
            raise DataError(
                f"{src}: column 't' is missing (line {line} is not a header of known "
                f"columns: {allowed}); is this a CSV log?"
            )
        raise DataError(f"{src}: column 't' is missing (header line {line}); required: {allowed}")
    if not any(_THETA.match(n) for n in names):
        raise DataError(
            f"{src}: column 'theta_0' is missing: no theta_<i> column in header line "
            f"{line}; required: {allowed}"
        )
    if not {"motor_speed", "pressure", "pressure_command"} & set(columns):
        raise DataError(
            f"{src}: column 'motor_speed' is missing: no input column (motor_speed, pressure "
            f"or pressure_command) in header line {line}; at least one is required"
        )
    used = {n: k for n, k in columns.items() if n in _KNOWN or _THETA.match(n)}
    unknown = [n for n in columns if n not in used]
    if len(unknown) == 1:
        _warn(notes, f"{src}: column {unknown[0]!r} is not part of the format, ignored")
    elif unknown:
        names = ", ".join(repr(n) for n in unknown)
        _warn(notes, f"{src}: columns {names} are not part of the format, ignored")
    return used


def _text_lines(fh, src: str):
    """The file's lines, refusing binary content (a NUL character) where it appears."""
    for text in fh:
        if "\x00" in text:
            raise DataError(f"{src}: not a CSV file (binary content)")
        yield text


class _Columns:
    """Typed columns filled row by row: floats in ``array('d')``, a text column as indices
    into its distinct values, the file line of each row in ``array('q')``."""

    def __init__(self, columns: dict[str, int]):
        self.numbers = {name: array("d") for name in columns if name not in _TEXT}
        self.texts = {name: array("q") for name in columns if name in _TEXT}
        self.names: dict[str, dict[str, int]] = {name: {} for name in self.texts}
        self.lines = array("q")

    def arrays(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        out: dict[str, np.ndarray] = {
            name: np.frombuffer(col, dtype=np.float64) for name, col in self.numbers.items()
        }
        for name, col in self.texts.items():
            distinct = np.empty(len(self.names[name]), dtype=object)
            distinct[:] = list(self.names[name])
            out[name] = distinct[np.frombuffer(col, dtype=np.int64)]
        return out, np.frombuffer(self.lines, dtype=np.int64)


def _parse(fh, src: str, notes: list[str]):
    """Read the rows one at a time into typed columns; the first bad cell ends the read."""
    reader = csv.reader(_text_lines(fh, src))
    line = 0
    synthetic = False
    header: list[str] | None = None
    store: _Columns | None = None
    try:
        for row in reader:
            start = line + 1
            line = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if row[0].lstrip().startswith("#"):
                synthetic = synthetic or "synthetic" in ",".join(row).lower()
                continue
            if header is None:
                header_line, header = start, row
                columns = _header(header, header_line, src, notes)
                order = sorted(columns.items(), key=lambda kv: kv[1])
                store = _Columns(columns)
                continue
            assert store is not None
            _row(row, start, header, order, store, src)
    except csv.Error as err:
        raise DataError(f"{src}: line {reader.line_num}: not valid CSV ({err})") from None
    if header is None or store is None:
        raise DataError(f"{src}: no header line (the file is empty)")
    if not store.lines:
        raise DataError(f"{src}: column 't', line {header_line}: no data rows after the header")
    values, lines = store.arrays()
    return values, lines, columns, synthetic


def _row(row: list[str], line: int, header: list[str], order, store: _Columns, src: str) -> None:
    n_cols = len(header)
    if len(row) < n_cols:
        missing = header[len(row)].strip()
        raise DataError(
            f"{src}: column {missing!r}, line {line}: row has {len(row)} cells, "
            f"the header has {n_cols}"
        )
    if len(row) > n_cols:
        raise DataError(
            f"{src}: column {n_cols + 1} (no name), line {line}: row has "
            f"{len(row)} cells, the header has {n_cols}"
        )
    for name, k in order:
        cell = row[k].strip()
        if not cell:
            need = "a name" if name in _TEXT else "a number"
            raise DataError(
                f"{src}: column {name!r}, line {line}: empty cell; every cell must be {need}"
            )
        if name in _TEXT:
            distinct = store.names[name]
            store.texts[name].append(distinct.setdefault(cell, len(distinct)))
            continue
        try:
            v = float(cell)
        except ValueError:
            raise DataError(
                f"{src}: column {name!r}, line {line}: {cell!r} is not a number"
            ) from None
        if not math.isfinite(v):
            raise DataError(
                f"{src}: column {name!r}, line {line}: {cell!r} is not a finite "
                f"number (NaN or infinite)"
            )
        if name in ("trial", "pump") and (v != round(v) or v < 0):
            raise DataError(
                f"{src}: column {name!r}, line {line}: {cell!r} is not a whole number >= 0"
            )
        store.numbers[name].append(v)
    store.lines.append(line)


def _plausible(values: dict[str, np.ndarray], lines: np.ndarray, src: str) -> None:
    """Refuse values beyond :data:`LIMITS`, naming the first one's column and line."""
    for name, col in values.items():
        if name in _TEXT:
            continue
        limit, unit = LIMITS["theta" if _THETA.match(name) else name]
        bad = np.flatnonzero(np.abs(col) > limit)
        if bad.size:
            k = int(bad[0])
            raise DataError(
                f"{src}: column {name!r}, line {lines[k]}: {col[k]:g} is not plausible; "
                f"allowed |{name}| <= {limit:g}{' ' + unit if unit else ''}"
            )


def _split_trials(
    values, lines, columns, src: str, synthetic: bool, folder_session: str | None
) -> list[Trial]:
    n = len(lines)
    if "trial" in values:
        ids = values["trial"].astype(np.int64)
        starts = [0] + [k for k in range(1, n) if ids[k] != ids[k - 1]]
    else:
        ids = None
        starts = [0]
    bounds = list(zip(starts, starts[1:] + [n]))
    seen: dict[int, int] = {}
    if ids is not None:
        for lo, _ in bounds:
            tid = int(ids[lo])
            if tid in seen:
                raise DataError(
                    f"{src}: column 'trial', line {lines[lo]}: trial {tid} appears "
                    f"again (it started at line {seen[tid]}); the rows of a trial "
                    f"must be contiguous"
                )
            seen[tid] = int(lines[lo])
    thetas = sorted(
        ((int(_THETA.match(name).group(1)), name) for name in columns if _THETA.match(name)),
    )
    trials = []
    for lo, hi in bounds:
        tid = None if ids is None else int(ids[lo])
        where = f"trial {tid}, " if tid is not None else ""
        t = values["t"][lo:hi]
        if hi - lo < MIN_ROWS:
            raise DataError(
                f"{src}: column 't', line {lines[lo]}: {where}trial has {hi - lo} "
                f"rows; at least {MIN_ROWS} are needed to fit"
            )
        step = np.diff(t)
        bad = np.flatnonzero(step <= 0)
        if bad.size:
            k = lo + int(bad[0]) + 1
            raise DataError(
                f"{src}: column 't', line {lines[k]}: {where}time {values['t'][k]:g} s "
                f"does not increase (previous {values['t'][k - 1]:g} s); t must be "
                f"strictly increasing within a trial"
            )
        _time_span(t, step, lines[lo:hi], src, where)
        pump = 0
        if "pump" in values:
            p = values["pump"][lo:hi]
            change = np.flatnonzero(p != p[0])
            if change.size:
                k = lo + int(change[0])
                raise DataError(
                    f"{src}: column 'pump', line {lines[k]}: {where}pump changes "
                    f"within a trial (from {p[0]:g} to {values['pump'][k]:g})"
                )
            pump = int(p[0])
        session = _session(values, lines, lo, hi, src, where, folder_session)
        trials.append(
            Trial(
                source=src,
                trial_id=tid,
                first_line=int(lines[lo]),
                t=_frozen(t),
                fingers=tuple(i for i, _ in thetas),
                theta=_frozen(np.stack([values[name][lo:hi] for _, name in thetas])),
                motor_speed=_column(values, "motor_speed", lo, hi),
                pressure=_column(values, "pressure", lo, hi),
                pump=pump,
                synthetic=synthetic,
                pressure_command=_column(values, "pressure_command", lo, hi),
                session=session,
            )
        )
    return trials


def _time_span(t: np.ndarray, step: np.ndarray, lines: np.ndarray, src: str, where: str) -> None:
    """Refuse a trial longer than an hour or with a gap that can only be a mistyped stamp."""
    span = float(t[-1] - t[0])
    if span > MAX_TRIAL_SECONDS:
        raise DataError(
            f"{src}: column 't', line {lines[-1]}: {where}the trial spans {span:g} s; allowed "
            f"at most {MAX_TRIAL_SECONDS:g} s (time logged in milliseconds? t is in seconds)"
        )
    median = float(np.median(step))
    gap = np.flatnonzero((step > MAX_GAP_RATIO * median) & (step > MAX_GAP_SECONDS))
    if gap.size:
        k = int(gap[0]) + 1
        raise DataError(
            f"{src}: column 't', line {lines[k]}: {where}time {t[k]:g} s comes {step[k - 1]:g} s "
            f"after the previous stamp, {step[k - 1] / median:.0f} times the median interval "
            f"{median:g} s; a mistyped time stamp? (allowed gaps up to {MAX_GAP_SECONDS:g} s "
            f"or {MAX_GAP_RATIO:g} median intervals)"
        )


def _session(values, lines, lo: int, hi: int, src: str, where: str, folder: str | None):
    if "session" not in values:
        return folder
    names = values["session"][lo:hi]
    change = np.flatnonzero(names != names[0])
    if change.size:
        k = lo + int(change[0])
        raise DataError(
            f"{src}: column 'session', line {lines[k]}: {where}session changes within a "
            f"trial (from {names[0]!r} to {names[change[0]]!r}); give each session its own "
            f"trial numbers"
        )
    name = str(names[0])
    if folder is not None and name != folder:
        raise DataError(
            f"{src}: column 'session', line {lines[lo]}: {where}session {name!r} differs "
            f"from its session folder {folder!r}; give the session one way or make them agree"
        )
    return name


def _column(values, name: str, lo: int, hi: int) -> np.ndarray | None:
    return _frozen(values[name][lo:hi]) if name in values else None


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a
