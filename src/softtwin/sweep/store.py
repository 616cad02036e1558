"""Sweep results on disk: one Parquet part per finished task, consolidated into one table.

``OUT`` (e.g. ``results.parquet``) is the tidy table. Rows are matched by point id, never by
position: a resumed sweep may add points (a superset of the spec), and the consolidated table
numbers every point as the current spec does. A Parquet file that is not a sweep table (no
``point``, ``point_id``, ``seed``, ``status`` and ``error`` columns) is refused, never
overwritten. While a sweep runs, each finished task is
written atomically as ``OUT.parts/part-<hash>.parquet``; a rerun reads ``OUT`` and the parts, skips
the points already present and, once every point has a row, writes ``OUT`` atomically and removes
the parts. Nothing else is written.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

from softtwin.checks import output_file
from softtwin.config import ConfigError
from softtwin.io import atomic_write

__all__ = ["REQUIRED_COLUMNS", "ResultStore", "read_table"]

#: The columns every sweep table has.
REQUIRED_COLUMNS = ("point", "point_id", "seed", "status", "error")


def read_table(path: Path, name: str = "out"):
    """Read a sweep table (or part) written by ``softtwin sweep``.

    Parameters
    ----------
    path : Path
        The ``.parquet`` file.
    name : str, optional
        The parameter or flag named in a message.

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    ConfigError
        If the file is no Parquet table, lacks a column of :data:`REQUIRED_COLUMNS` or has
        point ids that are not unique.
    """
    import pandas as pd

    try:
        df = pd.read_parquet(path)
    except Exception as err:  # noqa: BLE001 - pyarrow raises several kinds
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConfigError(f"{name} {path}: not a Parquet table ({first})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise ConfigError(
            f"{name} {path}: not a softtwin sweep table (no column {', '.join(missing)}); "
            "choose another file"
        )
    if not df["point_id"].is_unique:
        raise ConfigError(f"{name} {path}: a point id appears twice; not a sweep table")
    return df


class ResultStore:
    """The output table of one sweep and its parts folder.

    Parameters
    ----------
    out : str or Path
        The results table, a ``.parquet`` file in an existing folder. Its parts are kept in the
        folder ``OUT.parts`` beside it until every point has a row.

    Attributes
    ----------
    out : Path
        The results table.
    parts : Path
        The folder of the finished tasks' parts.

    Raises
    ------
    ConfigError
        If ``out`` does not end in ``.parquet``, is a folder, or its folder does not exist.
    """

    def __init__(self, out: str | Path):
        self.out = output_file(out, "out", (".parquet",))
        self.parts = self.out.with_name(self.out.name + ".parts")

    def read(self):
        """Return every row present so far (table and parts), one per point id.

        Returns
        -------
        pandas.DataFrame
            The rows, the table's first where a point id is in both; empty when nothing has
            been written.
        """
        import pandas as pd

        frames = []
        if self.out.exists():
            frames.append(read_table(self.out))
        if self.parts.exists():
            frames += [read_table(p) for p in sorted(self.parts.glob("part-*.parquet"))]
        if not frames:
            return pd.DataFrame()
        df = pd.concat(frames, ignore_index=True)
        return df.drop_duplicates("point_id", keep="first")

    def done_ids(self, wanted: set[str]) -> set[str]:
        """Return the point ids that already have a row.

        Parameters
        ----------
        wanted : set of str
            The point ids of the sweep being run.

        Returns
        -------
        set of str

        Raises
        ------
        ConfigError
            If the store holds a row of a point not in ``wanted`` (a different sweep).
        """
        df = self.read()
        if df.empty:
            return set()
        have = set(df["point_id"])
        foreign = have - wanted
        if foreign:
            raise ConfigError(
                f"out {self.out}: holds {len(foreign)} rows of a different sweep; "
                "choose another output file or remove it"
            )
        return have

    def write_part(self, rows: list[dict]) -> Path:
        """Write the rows of one finished task atomically as a part; return its path.

        Parameters
        ----------
        rows : list of dict
            The task's rows, each with its ``point_id``.

        Returns
        -------
        Path
        """
        import pandas as pd

        self.parts.mkdir(exist_ok=True)
        key = hashlib.sha256("".join(r["point_id"] for r in rows).encode()).hexdigest()[:16]
        path = self.parts / f"part-{key}.parquet"
        frame = pd.DataFrame(rows)
        return atomic_write(path, lambda fh: frame.to_parquet(fh, index=False))

    def consolidate(self, order: list[str]):
        """Write the full table sorted by point index, remove the parts and return the table.

        Parameters
        ----------
        order : list of str
            The point ids of the sweep; each must have a row.

        Returns
        -------
        pandas.DataFrame
            One row per point, columns ``point``, ``point_id``, ``seed`` first; ``point`` is
            each id's position in ``order`` (rows of an earlier, smaller spec renumbered).
        """
        df = self.read()
        df = df.set_index("point_id").loc[order].reset_index()
        df["point"] = range(len(order))
        cols = ["point", "point_id", "seed"] + [
            c for c in df.columns if c not in ("point", "point_id", "seed")
        ]
        df = df[cols].sort_values("point").reset_index(drop=True)
        atomic_write(self.out, lambda fh: df.to_parquet(fh, index=False))
        if self.parts.exists():
            shutil.rmtree(self.parts)
        return df
