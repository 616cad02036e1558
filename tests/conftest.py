"""Shared fixtures: presets and small config files written to a temporary folder."""

from __future__ import annotations

import tomllib
from importlib import resources

import pytest

import softtwin as st
from softtwin.engine import threads

# The tests that compare a split call with a serial one must split whatever the machine's load:
# the engine's load probe would otherwise run them serially while other processes are busy.
threads.set_load_policy("static")


@pytest.fixture(scope="session")
def paper():
    return st.load_config("paper")


@pytest.fixture()
def paper_dict():
    """The paper preset as a plain dict, to edit and write back as TOML."""
    text = resources.files("softtwin.presets").joinpath("paper.toml").read_text("utf-8")
    return tomllib.loads(text)


def dump_toml(data: dict) -> str:
    """A tiny TOML writer for the tests' config dicts (scalars, lists, tables, arrays of tables)."""

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [
        f"{k} = {value(v)}"
        for k, v in data.items()
        if not isinstance(v, (dict, list))
        or (isinstance(v, list) and not (v and isinstance(v[0], dict)))
    ]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"\n[[{k}]]")
                lines += [f"{kk} = {value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


@pytest.fixture()
def write_config(tmp_path):
    """Write a config dict to a .toml file and return its path."""
    counter = iter(range(10**6))

    def write(data: dict):
        path = tmp_path / f"cfg{next(counter)}.toml"
        path.write_text(dump_toml(data), encoding="utf-8")
        return path

    return write
