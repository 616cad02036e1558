"""Finger stiffness: the restoring curve f(theta) of the finger equation (paper eqs. 1-2)."""

from __future__ import annotations

import numpy as np

__all__ = ["restoring_curve", "static_angle"]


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


def static_angle(value, k2, k3, theta_max):
    """The angle theta in [0, theta_max] with f(theta) = ``value``: the inverse restoring curve.

    f is increasing on [0, theta_max] (the config refuses curves that are not), so the root is
    unique; it is found by bisection to the last bit, then values beyond f(theta_max) give
    theta_max. For k2 = k3 = 0 it returns ``value`` clipped to [0, theta_max] exactly.

    Parameters
    ----------
    value : array_like
        Target value of the restoring curve, rad (the static balance is f(theta) = G p at the
        nominal stiffness).
    k2 : float or array_like
        Quadratic coefficient, 1/rad.
    k3 : float or array_like
        Cubic coefficient, 1/rad^2.
    theta_max : float or array_like
        Upper end of the bending range, rad.

    Returns
    -------
    ndarray
        The angle, rad.

    Examples
    --------
    >>> round(float(static_angle(1.15, 0.05, 0.1, 2.8)), 12)
    1.0
    """
    value, k2, k3, theta_max = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (value, k2, k3, theta_max))
    )
    linear = (k2 == 0.0) & (k3 == 0.0)
    lo = np.zeros(value.shape)
    hi = theta_max.copy()
    # 80 halvings shrink any bracket below one ulp of theta_max
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        below = restoring_curve(mid, k2, k3) < value
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    out = np.where(linear, np.clip(value, 0.0, theta_max), 0.5 * (lo + hi))
    return out[()] if out.ndim == 0 else out
