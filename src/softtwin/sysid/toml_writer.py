"""A small TOML writer for gripper configs (the presets' schema), with comments.

The standard library reads TOML (``tomllib``) but does not write it. This writer covers what
a config holds: strings, booleans, integers, finite floats, lists of scalars, tables and
arrays of tables, one level deep. Floats are written with ``repr``, which round-trips exactly.
:func:`write_config` parses its own text back and checks it equals the config before the file
is (atomically) written, so a config that would not load is never written.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import tomllib

from softtwin.config import GripperConfig
from softtwin.io import atomic_write

__all__ = ["dumps", "dumps_config", "write_config"]

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")
_ESCAPES = {
    "\\": "\\\\",
    '"': '\\"',
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _key(k: str) -> str:
    if not isinstance(k, str):
        raise TypeError(f"TOML keys must be strings; got {k!r}")
    return k if _BARE.match(k) else _string(k)


def _string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _scalar(v, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{where} = {v}: a config value must be a finite number")
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        if any(isinstance(x, (dict, list)) for x in v):
            raise TypeError(f"{where}: nested lists are not supported")
        return "[" + ", ".join(_scalar(x, where) for x in v) + "]"
    raise TypeError(f"{where}: cannot write a {type(v).__name__} as TOML")


def _comment_text(text: str) -> str:
    """One comment line: TOML comments may hold no control character but tab."""
    clean = "".join(" " if (ord(c) < 0x20 and c != "\t") or ord(c) == 0x7F else c for c in text)
    return " ".join(clean.split())


def _comment(text: str | None) -> str:
    if not text:
        return ""
    return "  # " + _comment_text(str(text))


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table_body(table: dict, prefix: str, comments: dict[str, str]) -> list[str]:
    lines = []
    for k, v in table.items():
        if v is None:
            continue
        if isinstance(v, dict) or _is_table_array(v):
            raise TypeError(f"{prefix}{k}: tables nested deeper than one level are not supported")
        path = f"{prefix}{k}"
        lines.append(f"{_key(k)} = {_scalar(v, path)}{_comment(comments.get(path))}")
    return lines


def dumps(data: dict, comments: dict[str, str] | None = None, header: str = "") -> str:
    """Return the TOML text of a dict (scalars, lists of scalars, tables one level deep).

    Parameters
    ----------
    data : dict
        The values; None values are left out.
    comments : dict of str to str, optional
        Dotted paths (``fingers.0.wn``) to end-of-line comments.
    header : str, optional
        Leading comment lines.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If a float is not finite.
    TypeError
        If a value cannot be written (nested lists, tables deeper than one level).
    """
    comments = comments or {}
    lines = [f"# {_comment_text(line)}".rstrip() for line in header.splitlines()] if header else []
    top = {k: v for k, v in data.items() if not (isinstance(v, dict) or _is_table_array(v))}
    lines += _table_body(top, "", comments)
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{_key(k)}]"] + _table_body(v, f"{k}.", comments)
        elif _is_table_array(v):
            for n, item in enumerate(v):
                lines += ["", f"[[{_key(k)}]]"] + _table_body(item, f"{k}.{n}.", comments)
    return "\n".join(lines) + "\n"


def dumps_config(
    cfg: GripperConfig, comments: dict[str, str] | None = None, header: str = ""
) -> str:
    """Return the TOML text of a config, in the presets' layout (scalars, pumps, fingers,
    tables).

    Parameters
    ----------
    cfg : GripperConfig
        The config.
    comments, header
        As in :func:`dumps`.

    Returns
    -------
    str
    """
    data = cfg.model_dump()
    order = [
        "name",
        "description",
        "default_target",
        "dt",
        "substeps",
        "pumps",
        "fingers",
        "uncertainty",
        "softening",
    ]
    ordered = {k: data[k] for k in order if k in data}
    ordered.update({k: v for k, v in data.items() if k not in ordered})
    return dumps(ordered, comments, header)


def write_config(
    path: str | Path, cfg: GripperConfig, comments: dict[str, str] | None = None, header: str = ""
) -> Path:
    """Write a config as TOML, atomically, after checking the text loads back to it.

    Parameters
    ----------
    path : str or Path
        The file to write.
    cfg : GripperConfig
        The config.
    comments, header
        As in :func:`dumps`.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If the text does not load back to ``cfg``; nothing is written then.
    """
    path = Path(path)
    text = dumps_config(cfg, comments, header)
    back = GripperConfig.model_validate(tomllib.loads(text))
    if back != cfg:
        raise ValueError(
            f"{path}: the TOML text does not load back to the same config "
            f"(writer bug); nothing written"
        )
    return atomic_write(path, lambda fh: fh.write(text), mode="w")
