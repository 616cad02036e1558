"""Transfer function from motor speed to finger angle (paper eq. 7) and closed-form steady states.

theta_i(s) / Omega(s) = G B wn_nom^2 / (s (s^2 + 2 zeta wn s + wn^2))

The paper writes C / (M_eq s^3 + C_n s^2 + K_n s) with C = A B; dividing by M_eq and writing
A = G K_nom gives the form above, which is what data can identify.
"""

from __future__ import annotations

import numpy as np

from softtwin.model.params import GripperArrays

__all__ = ["transfer_coefficients", "final_angle_linear"]


def transfer_coefficients(arrays: GripperArrays, finger: int, zeta: float, wn: float):
    """Coefficients of theta_i(s) / Omega(s) = G B wn_nom^2 / (s (s^2 + 2 zeta wn s + wn^2)).

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    finger : int
        Index of the finger.
    zeta : float
        Damping ratio (dimensionless).
    wn : float
        Natural frequency, rad/s.

    Returns
    -------
    num, den : ndarray
        Descending powers of s, ``den[0] == 1``; from motor speed (rad/s) to angle (rad).
    """
    wn_nom = arrays.wn_nom[finger]
    b = arrays.B[arrays.pump_of[finger]]
    num = np.array([arrays.gain[finger] * b * wn_nom**2])
    den = np.array([1.0, 2.0 * zeta * wn, wn**2, 0.0])
    return num, den


def final_angle_linear(arrays: GripperArrays, pressure, wn, softening=1.0):
    """Steady angle of a linear finger held at a pressure (final value theorem).

    theta_ss = wn_nom^2 G p / (s(N) wn^2).

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    pressure : array_like
        Pressure on each finger, kPa; broadcasts against (fingers,).
    wn : array_like
        Natural frequency of each finger, rad/s.
    softening : float or array_like, optional
        Stiffness factor s(N) (default 1: no softening).

    Returns
    -------
    ndarray
        The steady angle, rad.
    """
    return arrays.wn_nom**2 * arrays.gain * np.asarray(pressure) / (softening * np.asarray(wn) ** 2)
