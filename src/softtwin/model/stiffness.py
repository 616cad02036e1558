"""Finger stiffness: the restoring curve f(theta) and K = M_eq * wn^2 (paper eqs. 1-2)."""

from __future__ import annotations

import numpy as np

__all__ = ["restoring_curve", "natural_frequency_from_geometry"]


def restoring_curve(theta, k2, k3):
    """f(theta) = theta * (1 + k2*theta + k3*theta^2), rad; linear when k2 = k3 = 0."""
    theta = np.asarray(theta, dtype=float)
    return theta * (1.0 + k2 * theta + k3 * theta * theta)


def natural_frequency_from_geometry(E: float, I: float, L: float, M_eq: float) -> float:  # noqa: E741
    """wn = sqrt(K_n / M_eq) with K_n = 2 E I / L^2 (paper eq. 2), rad/s."""
    return float(np.sqrt(2.0 * E * I / L**2 / M_eq))
