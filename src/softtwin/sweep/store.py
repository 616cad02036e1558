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

from softtwin.config import ConfigError
from softtwin.io import atomic_write

__all__ = ["ResultStore"]


class ResultStore:
    """The output table of one sweep and its parts folder."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        if self.out.suffix != ".parquet":
            raise ConfigError(f"--out {self.out}: the results file must end in .parquet")
        if not self.out.parent.exists():
            raise ConfigError(f"--out {self.out}: folder {self.out.parent} does not exist")
        if self.out.is_dir():
            raise ConfigError(f"--out {self.out}: is a folder, expected a file path")
        self.parts = self.out.with_name(self.out.name + ".parts")

    def read(self):
        """All rows present so far (table and parts), one per point id, as a DataFrame."""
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
        df = self.read()
        if df.empty:
            return set()
        have = set(df["point_id"])
        foreign = have - wanted
        if foreign:
            raise ConfigError(
                f"--out {self.out}: holds {len(foreign)} rows of a different sweep; "
                "choose another output file or remove it"
            )
        return have

    def write_part(self, rows: list[dict]) -> Path:
        import pandas as pd

        self.parts.mkdir(exist_ok=True)
        key = hashlib.sha256("".join(r["point_id"] for r in rows).encode()).hexdigest()[:16]
        path = self.parts / f"part-{key}.parquet"
        frame = pd.DataFrame(rows)
        return atomic_write(path, lambda fh: frame.to_parquet(fh, index=False))

    def consolidate(self, order: list[str]):
        """Write the full table sorted by point index and drop the parts; returns it."""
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
