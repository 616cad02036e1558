"""Atomic file output: write to a temporary file in the same folder, then rename over.

A reader never sees a half-written file, and a failed write leaves the old file as it was.
Every file softtwin writes (figures, tables, configs, JSON) goes through :func:`atomic_write`.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "write_json_atomic"]


def atomic_write(path: str | Path, write: Callable[[object], None], mode: str = "wb") -> Path:
    """Call ``write(fileobj)`` on a temporary file beside ``path`` and move it into place.

    A reader never sees a half-written file, and on error the old file is left untouched and
    the temporary file removed. The file gets the usual permissions (0o666 less the umask).

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    write : callable
        ``write(fileobj)`` writes the whole content into the open temporary file.
    mode : str, optional
        The mode the temporary file is opened in: ``"wb"`` for bytes, ``"w"`` for text.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    umask = os.umask(0)
    os.umask(umask)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json_atomic(path: str | Path, obj) -> Path:
    """Write ``obj`` as indented JSON, atomically (see :func:`atomic_write`).

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    obj : object
        Anything :func:`json.dumps` takes; NaN and infinity are refused (``ValueError``)
        before anything is written, since they are not JSON.

    Returns
    -------
    Path
        ``path``.
    """
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda fh: fh.write(text), mode="w")
