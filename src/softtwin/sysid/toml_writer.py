"""The TOML writer of gripper configs (the presets' schema), with comments, through tomlkit.

tomlkit writes TOML and edits a parsed document in place: given a ``base`` text (a preset, the
config a fit started from) the written file keeps its comments, order and layout, and only the
values change; without one, the presets' layout is written from scratch. What a config holds
is covered: strings, booleans, integers, finite floats (written with ``repr``, which
round-trips exactly), lists of scalars, tables and arrays of tables, one level deep.
:func:`write_config` parses its own text back and checks it equals the config before the file
is (atomically) written, so a config that would not load is never written.
"""

from __future__ import annotations

import math
from pathlib import Path

import tomlkit
from tomlkit.items import AoT, Table

from softtwin.config import GripperConfig
from softtwin.io import atomic_write

__all__ = ["dumps", "dumps_config", "write_config"]

#: Order of a config's top-level keys in a file written from scratch (the presets' layout).
CONFIG_ORDER = (
    "name",
    "description",
    "default_target",
    "dt",
    "substeps",
    "pumps",
    "fingers",
    "uncertainty",
    "softening",
)


def _check_scalar(v, where: str) -> None:
    if isinstance(v, bool | int | str):
        return
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{where} = {v}: a config value must be a finite number")
        return
    if isinstance(v, list):
        if any(isinstance(x, dict | list) for x in v):
            raise TypeError(f"{where}: nested lists are not supported")
        for x in v:
            _check_scalar(x, where)
        return
    raise TypeError(f"{where}: cannot write a {type(v).__name__} as TOML")


def _comment_text(text: str) -> str:
    """One comment line: TOML comments may hold no control character but tab."""
    clean = "".join(" " if (ord(c) < 0x20 and c != "\t") or ord(c) == 0x7F else c for c in text)
    return " ".join(clean.split())


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _set(container, key: str, v, path: str, comments: dict[str, str]) -> None:
    """Set one scalar (or list of scalars), keeping the comment it had unless given one."""
    _check_scalar(v, path)
    container[key] = v
    text = _comment_text(str(comments.get(path) or ""))
    if text:
        item = container.item(key)
        item.comment(text)
        item.trivia.comment_ws = "  "


def _fill(container, table: dict, prefix: str, comments: dict[str, str]) -> None:
    """Make a tomlkit table hold exactly a dict's scalars, keeping what it says about them."""
    for k in [k for k in container if table.get(k) is None]:
        del container[k]
    for k, v in table.items():
        if v is None:
            continue
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            # a sub-table (the physical tier's blocks): filled the same way, comments kept
            old = container.item(k) if k in container else None
            sub = old if isinstance(old, Table) else tomlkit.table()
            _fill(sub, v, f"{path}.", comments)
            if sub is not old:
                container[k] = sub
            continue
        if _is_table_array(v):
            raise TypeError(f"{path}: arrays of tables inside a table are not supported")
        _set(container, k, v, path, comments)


def _table_array(container, key: str, items: list[dict], comments: dict[str, str]) -> None:
    old = container.item(key) if key in container else None
    aot = old if isinstance(old, AoT) else AoT([])
    while len(aot) > len(items):
        del aot[len(aot) - 1]
    for n, item in enumerate(items):
        if n == len(aot):
            aot.append(tomlkit.table())
        _fill(aot[n], item, f"{key}.{n}.", comments)
    if aot is not old:
        container[key] = aot


def dumps(
    data: dict, comments: dict[str, str] | None = None, header: str = "", base: str | None = None
) -> str:
    """Return the TOML text of a dict (scalars, lists of scalars, tables one level deep).

    Parameters
    ----------
    data : dict
        The values; None values are left out.
    comments : dict of str to str, optional
        Dotted paths (``fingers.0.wn``) to end-of-line comments; a path with a comment in
        ``base`` keeps that one unless given here.
    header : str, optional
        Leading comment lines, written above everything else.
    base : str, optional
        TOML text to update: its comments, order and layout are kept, its values replaced by
        ``data``'s, keys missing from ``data`` (or None there) removed, new ones appended.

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
    doc = tomlkit.parse(base) if base is not None else tomlkit.document()
    for k in [k for k in doc if data.get(k) is None]:
        del doc[k]
    for k, v in data.items():
        if v is not None and not (isinstance(v, dict) or _is_table_array(v)):
            _set(doc, k, v, k, comments)
    for k, v in data.items():
        if isinstance(v, dict):
            old = doc.item(k) if k in doc else None
            table = old if isinstance(old, Table) else tomlkit.table()
            _fill(table, v, f"{k}.", comments)
            if table is not old:
                doc[k] = table
        elif _is_table_array(v):
            _table_array(doc, k, v, comments)
    text = tomlkit.dumps(doc)
    if header:
        lines = [f"# {_comment_text(line)}".rstrip() for line in header.splitlines()]
        text = "\n".join(lines) + "\n" + text
    return text


def dumps_config(
    cfg: GripperConfig,
    comments: dict[str, str] | None = None,
    header: str = "",
    base: str | None = None,
) -> str:
    """Return the TOML text of a config: in the presets' layout (scalars, pumps, fingers,
    tables), or in the layout and with the comments of ``base``.

    Parameters
    ----------
    cfg : GripperConfig
        The config.
    comments, header, base
        As in :func:`dumps`.

    Returns
    -------
    str
    """
    data = cfg.model_dump()
    ordered = {k: data[k] for k in CONFIG_ORDER if k in data}
    ordered.update({k: v for k, v in data.items() if k not in ordered})
    return dumps(ordered, comments, header, base)


def write_config(
    path: str | Path,
    cfg: GripperConfig,
    comments: dict[str, str] | None = None,
    header: str = "",
    base: str | Path | None = None,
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
    base : Path or str, optional
        A TOML file (a Path) or TOML text (a str) whose comments, order and layout the written
        file keeps (:func:`dumps`).

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If the text does not load back to ``cfg``; nothing is written then.
    """
    path = Path(path)
    if isinstance(base, Path):
        base = base.read_text(encoding="utf-8")
    text = dumps_config(cfg, comments, header, base)
    back = GripperConfig.model_validate(tomlkit.parse(text).unwrap())
    if back != cfg:
        raise ValueError(
            f"{path}: the TOML text does not load back to the same config "
            f"(writer bug); nothing written"
        )
    return atomic_write(path, lambda fh: fh.write(text), mode="w")
