"""Sweep results on disk: one Parquet part per finished task, consolidated into one table.

``OUT`` (e.g. ``results.parquet``) is the tidy table. While a sweep runs, each finished task is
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

__all__ = ["ResultStore"]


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
            frames.append(pd.read_parquet(self.out))
        if self.parts.exists():
            frames += [pd.read_parquet(p) for p in sorted(self.parts.glob("part-*.parquet"))]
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
            One row per point, columns ``point``, ``point_id``, ``seed`` first.
        """
        df = self.read()
        df = df.set_index("point_id").loc[order].reset_index()
        cols = ["point", "point_id", "seed"] + [
            c for c in df.columns if c not in ("point", "point_id", "seed")
        ]
        df = df[cols].sort_values("point").reset_index(drop=True)
        atomic_write(self.out, lambda fh: df.to_parquet(fh, index=False))
        if self.parts.exists():
            shutil.rmtree(self.parts)
        return df
