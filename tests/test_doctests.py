"""The examples in the package's docstrings run and print what they show."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import softtwin

WITH_EXAMPLES = sorted(
    m.name
    for m in pkgutil.walk_packages(softtwin.__path__, "softtwin.")
    if ">>>" in (inspect.getsource(importlib.import_module(m.name)) if not m.ispkg else "")
) + ["softtwin"]


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"
