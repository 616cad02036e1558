"""Cycle-by-cycle softening (Mullins effect).

s(N) = 1 - d_inf * (1 - exp(-N / N_c)) multiplies the stiffness term of each finger; N is the
finger's effective count of completed load-unload cycles (it may decay at rest when recovery is
on). The damping coefficient does not soften.
"""

from __future__ import annotations

import numpy as np

__all__ = ["softening_factor"]


def softening_factor(n_cycles, d_inf: float, n_c: float):
    """Stiffness factor s(N), in (1 - d_inf, 1]."""
    n_cycles = np.asarray(n_cycles, dtype=float)
    return 1.0 - d_inf * (1.0 - np.exp(-n_cycles / n_c))
