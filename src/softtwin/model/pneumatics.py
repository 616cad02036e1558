"""Air in the physical tier: syringe line, chambers, restrictions, leak, motor and regulator.

Pure functions on floats or arrays (numpy), written with arithmetic and numpy ufuncs only so
that the compiled kernel (:mod:`softtwin.engine.physical`) uses the same expressions.
Pressures are gauge kPa unless named ``*_abs``; volumes m^3; flows are mass flows written as
volume of ambient air per second (m^3/s), so that the air in a closed system is conserved
exactly (docs/model.md, "Physical tier").
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ABS_FLOOR",
    "local_flow",
    "pressure_rate",
    "restriction_flow",
    "motor_speed",
    "regulator_rate",
    "air_content",
    "equilibrium_travel",
]

#: Lowest absolute pressure the air equations see, kPa (keeps the powers finite).
ABS_FLOOR = 1.0


def local_flow(q_amb, p_abs, p_amb, n):
    """Volume flow at a volume's own density from a flow of ambient-air volume.

    Parameters
    ----------
    q_amb : float or ndarray
        Mass flow as ambient-air volume, m^3/s.
    p_abs : float or ndarray
        Absolute pressure of the volume, kPa.
    p_amb : float
        Ambient pressure, kPa.
    n : float
        Polytropic index.

    Returns
    -------
    float or ndarray
        q_amb (p_amb / p_abs)^(1/n), m^3/s.
    """
    p = np.maximum(p_abs, ABS_FLOOR)
    return q_amb * np.exp(np.log(p_amb / p) / n)


def pressure_rate(p_abs, volume, q_local, volume_rate, n):
    """Rate of the pressure of polytropic air in a volume, dp/dt = n p_abs (q - V') / V.

    Parameters
    ----------
    p_abs : float or ndarray
        Absolute pressure, kPa.
    volume : float or ndarray
        Volume, m^3.
    q_local : float or ndarray
        Net inflow at the volume's density, m^3/s.
    volume_rate : float or ndarray
        dV/dt, m^3/s.
    n : float
        Polytropic index.

    Returns
    -------
    float or ndarray
        dp/dt, kPa/s.
    """
    return n * np.maximum(p_abs, ABS_FLOOR) * (q_local - volume_rate) / volume


def restriction_flow(p_from, p_to, conductance):
    """Flow through a linear (laminar) restriction, ambient-air volume per second.

    Parameters
    ----------
    p_from, p_to : float or ndarray
        Pressures on both sides, kPa.
    conductance : float or ndarray
        m^3/(s kPa).

    Returns
    -------
    float or ndarray
        conductance (p_from - p_to), m^3/s (negative: flow back).
    """
    return conductance * (p_from - p_to)


def motor_speed(w_cmd, p_line, area_lead, stall_torque, no_load_speed):
    """Motor speed under the air's load (linear torque-speed curve).

    The load torque is p A lead (p in Pa); it opposes a forward (compressing) motion and helps
    a backward one. The motor runs at the command unless the curve w0 (1 - T_load / T_stall)
    is lower.

    Parameters
    ----------
    w_cmd : float or ndarray
        Commanded motor speed, rad/s.
    p_line : float or ndarray
        Line (gauge) pressure, kPa.
    area_lead : float or ndarray
        Piston area times lead, m^3/rad.
    stall_torque : float or ndarray
        Motor torque at zero speed, N m.
    no_load_speed : float or ndarray
        Motor speed at zero load, rad/s.

    Returns
    -------
    float or ndarray
        Actual motor speed, rad/s.
    """
    direction = np.sign(w_cmd)
    load = 1e3 * p_line * area_lead * direction
    limit = no_load_speed * np.maximum(1.0 - load / stall_torque, 0.0)
    return direction * np.minimum(np.abs(w_cmd), limit)


def regulator_rate(setpoint, p_line, tau, rate_limit):
    """Line pressure rate of a regulator: (u - p) / tau, clipped to +-rate_limit.

    Parameters
    ----------
    setpoint : float or ndarray
        Set point u, kPa.
    p_line : float or ndarray
        Line pressure, kPa.
    tau : float
        Lag time constant, s (> 0).
    rate_limit : float
        Slew limit, kPa/s; 0 or less: none.

    Returns
    -------
    float or ndarray
        dp/dt, kPa/s.
    """
    rate = (setpoint - p_line) / tau
    if rate_limit > 0:
        rate = np.minimum(np.maximum(rate, -rate_limit), rate_limit)
    return rate


def air_content(volumes, p_gauge, p_amb, n):
    """Air held by volumes, as ambient-air volume: sum V (p_abs / p_amb)^(1/n), m^3.

    Conserved by the tier's equations in a closed system (no leak, syringe source).

    Parameters
    ----------
    volumes : array_like
        Volumes, m^3 (summed over the last axis).
    p_gauge : array_like
        Their gauge pressures, kPa.
    p_amb : float
        Ambient pressure, kPa.
    n : float
        Polytropic index.

    Returns
    -------
    float or ndarray
    """
    p_abs = np.maximum(np.asarray(p_gauge) + p_amb, ABS_FLOOR)
    return np.sum(np.asarray(volumes) * (p_abs / p_amb) ** (1.0 / n), axis=-1)


def equilibrium_travel(
    p_gauge, theta, syringe_volume, dead_volume, chamber_volume, chamber_growth, area_lead, p_amb, n
):
    """Motor travel at which a closed syringe system rests at one pressure.

    All air starts at ambient with zero travel and straight fingers; at rest every volume has
    the same pressure, so p_abs = p_amb (V_0 / V)^n with V the total volume.

    Parameters
    ----------
    p_gauge : float
        The common gauge pressure, kPa.
    theta : array_like, (F,)
        Angles of the pump's fingers, rad.
    syringe_volume, dead_volume, chamber_volume : float
        Volumes at zero travel and straight fingers, m^3 (chamber: per finger).
    chamber_growth : float
        Chamber volume per rad of bend, m^3/rad.
    area_lead : float
        Piston area times lead, m^3/rad.
    p_amb : float
        Ambient pressure, kPa.
    n : float
        Polytropic index.

    Returns
    -------
    float
        Travel, rad.
    """
    theta = np.asarray(theta, dtype=float)
    v0 = syringe_volume + dead_volume + chamber_volume * theta.size
    v = v0 * (p_amb / (p_amb + p_gauge)) ** (1.0 / n)
    return float((v0 + chamber_growth * theta.sum() - v) / area_lead)
