"""Finger stiffness: the restoring curve f(theta) of the finger equation (paper eqs. 1-2)."""

from __future__ import annotations

import numpy as np

__all__ = ["restoring_curve"]


def restoring_curve(theta, k2, k3):
    """The restoring curve f(theta) = theta (1 + k2 theta + k3 theta^2); linear for k2 = k3 = 0.

    Parameters
    ----------
    theta : array_like
        Bending angle, rad.
    k2 : float or array_like
        Quadratic coefficient, 1/rad.
    k3 : float or array_like
        Cubic coefficient, 1/rad^2.

    Returns
    -------
    ndarray
        f(theta), rad (the stiffness term is s wn^2 f(theta)).

    Examples
    --------
    >>> float(restoring_curve(0.5, 0.0, 0.0))
    0.5
    """
    theta = np.asarray(theta, dtype=float)
    return theta * (1.0 + k2 * theta + k3 * theta * theta)
