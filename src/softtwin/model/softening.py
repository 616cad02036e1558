"""Cycle-by-cycle softening (Mullins effect).

s(N) = 1 - d_inf * (1 - exp(-N / N_c)) multiplies the stiffness term of each finger; N is the
finger's effective count of completed load-unload cycles (it may decay at rest when recovery is
on). The damping coefficient does not soften.
"""

from __future__ import annotations

import numpy as np

__all__ = ["softening_factor"]


def softening_factor(n_cycles, d_inf: float, n_c: float):
    """Stiffness factor s(N) = 1 - d_inf (1 - exp(-N / n_c)), in (1 - d_inf, 1].

    Parameters
    ----------
    n_cycles : array_like
        Effective count of completed load-unload cycles N.
    d_inf : float
        Final loss of stiffness, a fraction in [0, 1).
    n_c : float
        Cycle scale of the softening, cycles (> 0).

    Returns
    -------
    ndarray
        s(N), the factor on the stiffness term.

    Examples
    --------
    >>> float(softening_factor(0, 0.3, 50.0))
    1.0
    """
    n_cycles = np.asarray(n_cycles, dtype=float)
    return 1.0 - d_inf * (1.0 - np.exp(-n_cycles / n_c))
