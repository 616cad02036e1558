"""The compiled code of a kernel loop that may leave elements unchanged: no masked stores.

``x[b] = a if c else x[b]`` compiles to a masked store (``vmaskmovpd``), slow on AMD's Zen cores;
the kernels read the old value first and add 0.0 to the stored one (engine/kernel.py's module
docstring). The table lookup ``_sigma_rows`` is compiled afresh here (no cache, so its assembly
is available) and checked for the store form of the instruction.
"""

from __future__ import annotations

import platform

import numpy as np
import pytest
from numba import njit

pytestmark = pytest.mark.skipif(
    platform.machine() not in ("x86_64", "AMD64"), reason="x86 assembly"
)


def _masked_stores(asm: str) -> list[str]:
    # AT&T syntax: the store form has the memory operand last
    return [
        line.strip()
        for line in asm.splitlines()
        if "vmaskmov" in line and line.rstrip().endswith(")")
    ]


def test_the_table_lookup_compiles_without_masked_stores():
    from softtwin.engine.kernel import _sigma_rows, _table_slopes

    fresh = njit(_sigma_rows.py_func)
    tab_v = np.array([0.0, 0.5, 1.0, 2.0, 4.0, 6.3])
    tab_z = np.array([0.3, 0.25, 0.2, 0.15, 0.1, 0.08])
    tab_w = tab_z[::-1].copy()
    sz, sw = np.zeros(5), np.zeros(5)
    _table_slopes(tab_v, tab_z, sz)
    _table_slopes(tab_v, tab_w, sw)
    v = np.linspace(-1.0, 7.0, 128)
    out_z, out_w = np.empty(128), np.empty(128)
    idx = np.zeros(128, np.uint64)
    fresh(v, out_z, out_w, 128, tab_v, tab_z, tab_w, sz, sw, idx)
    want_z, want_w = np.empty(128), np.empty(128)
    _sigma_rows(v, want_z, want_w, 128, tab_v, tab_z, tab_w, sz, sw, idx)
    assert np.array_equal(out_z, want_z) and np.array_equal(out_w, want_w)
    asm = "\n".join(fresh.inspect_asm().values())
    assert "ymm" in asm  # the loops run in 256-bit vector instructions
    assert _masked_stores(asm) == []
