"""Elastomer of the physical tier: Bouc-Wen hysteresis, Maxwell branch, Mullins softening.

Pure functions on floats or arrays (numpy ufuncs only, shared with the compiled kernel).
Angles in rad, times in s, torques in N m (docs/model.md, "Physical tier").
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "bouc_wen_rate",
    "bouc_wen_virgin",
    "maxwell_rate",
    "memory_rate",
    "cyclic_rate",
    "mullins_factor",
    "material_torque",
    "creep_time",
]


def bouc_wen_rate(z, omega, yield_angle, share):
    """Bouc-Wen hysteretic variable rate, z' = w - (beta |w| z + gamma w |z|).

    With beta = share / z_y and gamma = (1 - share) / z_y; z' is proportional to w, so the
    loop it draws in the (theta, z) plane does not depend on the speed.

    Parameters
    ----------
    z : float or ndarray
        Hysteretic variable, rad.
    omega : float or ndarray
        Angular velocity, rad/s.
    yield_angle : float or ndarray
        Saturation value z_y, rad.
    share : float or ndarray
        beta / (beta + gamma), in [0, 1].

    Returns
    -------
    float or ndarray
        dz/dt, rad/s.
    """
    beta = share / yield_angle
    gamma = (1.0 - share) / yield_angle
    return omega - (beta * np.abs(omega) * z + gamma * omega * np.abs(z))


def bouc_wen_virgin(theta, yield_angle):
    """z after a monotonic loading from z = 0, theta = 0: z_y (1 - exp(-theta / z_y)).

    Parameters
    ----------
    theta : float or ndarray
        Angle reached, rad (>= 0).
    yield_angle : float or ndarray
        z_y, rad.

    Returns
    -------
    float or ndarray
        z, rad.
    """
    return yield_angle * (1.0 - np.exp(-theta / yield_angle))


def maxwell_rate(theta, theta_v, viscous_time):
    """Dashpot rate of the Maxwell branch, theta_v' = (theta - theta_v) / tau_v.

    Parameters
    ----------
    theta, theta_v : float or ndarray
        Angle and dashpot position, rad.
    viscous_time : float or ndarray
        tau_v, s.

    Returns
    -------
    float or ndarray
        rad/s.
    """
    return (theta - theta_v) / viscous_time


def memory_rate(theta, memory, memory_time, recovery_time):
    """Strain-memory rate: follows a new maximum with memory_time, recovers with recovery_time.

    m' = (theta - m) / tau_m above the memory; below it (theta - m) / tau_rec, or 0 when
    ``recovery_time`` is 0.

    Parameters
    ----------
    theta, memory : float or ndarray
        Angle and strain memory, rad.
    memory_time : float or ndarray
        tau_m, s.
    recovery_time : float or ndarray
        tau_rec, s (0: no recovery).

    Returns
    -------
    float or ndarray
        dm/dt, rad/s.
    """
    gap = theta - memory
    up = np.maximum(gap, 0.0) / memory_time
    down = np.minimum(gap, 0.0) / np.maximum(recovery_time, 1e-300) * (recovery_time > 0)
    return up + down


def cyclic_rate(f, omega, memory, cyclic, strain_scale, travel, recovery_time):
    """Rate of the cyclic softening f, grown by angle travel towards its value at the memory.

    f' = |w| (d_c (1 - exp(-m / theta_s)) - f) / Theta_f - f / tau_rec.

    Parameters
    ----------
    f : float or ndarray
        Cyclic softening, fraction.
    omega : float or ndarray
        Angular velocity, rad/s.
    memory : float or ndarray
        Strain memory m, rad.
    cyclic : float or ndarray
        d_c, fraction.
    strain_scale : float or ndarray
        theta_s, rad.
    travel : float or ndarray
        Theta_f, rad.
    recovery_time : float or ndarray
        tau_rec, s (0: no recovery).

    Returns
    -------
    float or ndarray
        df/dt, 1/s.
    """
    aim = cyclic * (1.0 - np.exp(-np.maximum(memory, 0.0) / strain_scale))
    rec = f / np.maximum(recovery_time, 1e-300) * (recovery_time > 0)
    return np.abs(omega) * (aim - f) / travel - rec


def mullins_factor(memory, f, first, strain_scale):
    """Stiffness factor s = 1 - d_first (1 - exp(-m / theta_s)) - f.

    Parameters
    ----------
    memory : float or ndarray
        Strain memory m, rad.
    f : float or ndarray
        Cyclic softening, fraction.
    first : float or ndarray
        d_first, fraction.
    strain_scale : float or ndarray
        theta_s, rad.

    Returns
    -------
    float or ndarray
        s, in (0, 1].
    """
    return 1.0 - first * (1.0 - np.exp(-np.maximum(memory, 0.0) / strain_scale)) - f


def material_torque(theta, z, theta_v, scale, stiffness, hysteresis_stiffness, viscous_stiffness):
    """Restoring torque of the elastomer, scale (k_e theta + k_h z + k_v (theta - theta_v)).

    Parameters
    ----------
    theta, z, theta_v : float or ndarray
        Angle, hysteretic variable and dashpot position, rad.
    scale : float or ndarray
        Mullins factor times the sample's stiffness scale.
    stiffness, hysteresis_stiffness, viscous_stiffness : float or ndarray
        k_e, k_h, k_v, N m/rad.

    Returns
    -------
    float or ndarray
        N m.
    """
    return scale * (
        stiffness * theta + hysteresis_stiffness * z + viscous_stiffness * (theta - theta_v)
    )


def creep_time(stiffness, viscous_stiffness, viscous_time):
    """Creep time constant under a constant torque, tau_v (k_e + k_v) / k_e, s.

    Parameters
    ----------
    stiffness, viscous_stiffness : float
        k_e and k_v, N m/rad.
    viscous_time : float
        tau_v, s.

    Returns
    -------
    float
    """
    return viscous_time * (stiffness + viscous_stiffness) / stiffness
