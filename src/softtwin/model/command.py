"""Motor commands: grasp commands and speed profiles, turned into the kernel's inputs.

A command becomes two arrays of shape (pumps, steps): the motor speed w (rad/s) held over each
step, and the travel goal (rad) at which the motor stops. A grasp command at speed v runs every
pump at +v until its travel gives the target on the pump's nominal finger(s) through the static
law f(theta*) = G B phi (:func:`softtwin.model.pump.travel_for_target`), then stops; a
release runs at -v back to zero travel. A speed profile runs as given, the stroke ends being the
only goals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softtwin.checks import memory_budget, step_budget
from softtwin.config import ConfigError
from softtwin.model.params import GripperArrays
from softtwin.model.pump import travel_for_target
from softtwin.model.stiffness import restoring_curve
from softtwin.model.uncertainty import sigma_at

__all__ = [
    "check_speed",
    "check_target",
    "GraspPlan",
    "plan_grasp",
    "profile_inputs",
    "reachable_target",
    "settle_time",
]


def check_speed(arrays: GripperArrays, speed: float, name: str = "speed") -> float:
    """Return ``speed`` if it lies in (0, max_speed] of every pump.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    speed : float
        Motor speed, rad/s.
    name : str, optional
        The parameter named in the message.

    Returns
    -------
    float

    Raises
    ------
    ConfigError
        If the speed is not finite or outside (0, max_speed].
    """
    vmax = float(arrays.max_speed.min())
    if not np.isfinite(speed) or speed <= 0 or speed > vmax * (1 + 1e-12):
        raise ConfigError(
            f"{name} = {speed:.6g} rad/s: allowed 0 < {name} <= max_speed = {vmax:.6g}"
        )
    return float(speed)


def reachable_target(arrays: GripperArrays) -> np.ndarray:
    """The highest target each pump can give all its fingers at once, at steady state.

    The travel is limited by the stroke and by ``max_pressure / B``; the highest common target t
    of a pump's fingers solves mean_i f_i(t) = mean_i G_i B phi_max (t = mean G B phi_max for
    linear fingers), capped at the smallest theta_max among them.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.

    Returns
    -------
    ndarray, (P,)
        Highest reachable common target of each pump's fingers, rad.
    """
    out = np.empty(arrays.n_pumps)
    for j in range(arrays.n_pumps):
        mine = arrays.pump_of == j
        b = arrays.B[j]
        reach = min(arrays.stroke[j], arrays.max_pressure[j] / b)
        best = reach * b * arrays.gain[mine].mean()
        if not arrays.is_linear:
            k2, k3, tmax = arrays.k2[mine], arrays.k3[mine], float(arrays.theta_max[mine].min())
            lo, hi = 0.0, tmax
            if restoring_curve(tmax, k2, k3).mean() <= best:
                lo = hi
            # the mean of increasing curves increases: bisection to the last bit
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                if restoring_curve(mid, k2, k3).mean() <= best:
                    lo = mid
                else:
                    hi = mid
            best = lo
        out[j] = best
    return out


def check_target(arrays: GripperArrays, target) -> np.ndarray:
    """Return the target per finger if each lies in [0, theta_max] and its pump can reach it.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    target : float or array_like, (F,)
        Target angle, rad: one value or one per finger.

    Returns
    -------
    ndarray, (F,)
        The target of each finger, rad.

    Raises
    ------
    ConfigError
        If a target is outside [0, theta_max] or needs more travel than the pump's stroke or
        pressure allows.
    """
    tgt = np.asarray(target, dtype=float)
    if tgt.ndim > 1 or (tgt.ndim == 1 and tgt.shape[0] != arrays.n_fingers):
        raise ConfigError(
            f"target: give one angle or one per finger ({arrays.n_fingers}); got shape {tgt.shape}"
        )
    tgt = np.broadcast_to(tgt, (arrays.n_fingers,)).copy()
    for i, (t, tmax) in enumerate(zip(tgt, arrays.theta_max)):
        if not np.isfinite(t) or t < 0 or t > tmax:
            raise ConfigError(
                f"target = {t:.6g} rad (finger {i}): allowed [0, theta_max = {tmax:.6g}]"
            )
    travel = travel_for_target(arrays, tgt)
    for j, (phi, stroke, b, pmax) in enumerate(
        zip(travel, arrays.stroke, arrays.B, arrays.max_pressure)
    ):
        reach = min(stroke, pmax / b)
        if phi > reach * (1 + 1e-12):
            mine = arrays.pump_of == j
            best = reachable_target(arrays)[j]
            raise ConfigError(
                f"target = {tgt[mine].mean():.6g} rad needs {phi:.4g} rad of travel on pump {j}, "
                f"beyond its stroke or max_pressure; reachable targets: [0, {best:.4g}] rad"
            )
    return tgt


def settle_time(arrays: GripperArrays, speed: float, softening=None, n_sigma: float = 4.0) -> float:
    """Time after the motor stops within which every plausible sampled finger has settled.

    The slowest decay rate of a finger whose zeta and wn lie within ``n_sigma`` spreads of
    nominal (at that motion speed), loading or unloading; the window is ten time constants of
    it, so the remaining transient is below exp(-10) of its start. It depends on the config and
    speed only, never on the draws, so every sample of a batch gets the same window.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    speed : float
        Motion speed, rad/s (sets the spread).
    softening : array_like, (F,), optional
        Stiffness factor of each finger (default 1).
    n_sigma : float, optional
        How many spreads from nominal a plausible finger may lie (0: the nominal finger).

    Returns
    -------
    float
        The settling window, s.
    """
    sz = sigma_at(speed, arrays.table_speed, arrays.table_sigma_zeta) * arrays.spread_scale
    sw = sigma_at(speed, arrays.table_speed, arrays.table_sigma_wn) * arrays.spread_scale
    wn_lo = np.maximum(arrays.wn_nom - n_sigma * sw, 0.05 * arrays.wn_nom)
    s = np.ones(arrays.n_fingers) if softening is None else np.asarray(softening)
    rates = []
    for z_nom in (arrays.zeta_load, arrays.zeta_unload):
        for z in (np.maximum(z_nom - n_sigma * sz, 0.05 * z_nom), z_nom + n_sigma * sz):
            # poles of s^2 + 2 z wn s + s_N wn^2: slowest real part
            disc = (z * wn_lo) ** 2 - s * wn_lo**2
            slow = np.where(disc > 0, z * wn_lo - np.sqrt(np.maximum(disc, 0)), z * wn_lo)
            rates.append(slow)
    return float(10.0 / np.min(rates))


@dataclass(frozen=True)
class GraspPlan:
    """A grasp (and optional release) command, ready for the kernel.

    Attributes
    ----------
    w_cmd : ndarray, (P, T)
        Motor speed per step, rad/s.
    goal : ndarray, (P, T)
        Travel goal per step, rad.
    travel : ndarray, (P,)
        The grasp travel of each pump, rad.
    target : ndarray, (F,)
        The target of each finger, rad.
    speed : float
        The command's motor speed, rad/s.
    t_stop : float
        When the motors reach the grasp travel, s.
    t_release : float or None
        When the release starts, s (None: no release).
    """

    w_cmd: np.ndarray
    goal: np.ndarray
    travel: np.ndarray
    target: np.ndarray
    speed: float
    t_stop: float
    t_release: float | None


def plan_grasp(
    arrays: GripperArrays,
    target,
    speed: float,
    dt: float,
    duration: float | None = None,
    release: bool = False,
    softening=None,
) -> GraspPlan:
    """Build a grasp command: every pump at ``speed`` until its travel gives the target.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    target : float or array_like, (F,)
        Target angle, rad: one value or one per finger.
    speed : float
        Motor speed, rad/s, in (0, max_speed].
    dt : float
        Output step, s.
    duration : float, optional
        Length of the command, s; None: until settled (and settled again after a release).
    release : bool, optional
        After the grasp has settled, run back to zero travel at ``-speed``.
    softening : array_like, (F,), optional
        Stiffness factor of each finger, for the settling window (default 1).

    Returns
    -------
    GraspPlan

    Raises
    ------
    ConfigError
        If the speed, target or duration is not allowed.
    """
    speed = check_speed(arrays, speed)
    tgt = check_target(arrays, target)
    travel = travel_for_target(arrays, tgt)
    t_stop = float(travel.max() / speed)
    settle = settle_time(arrays, speed, softening)
    t_release = t_stop + settle if release else None
    cause = "speed" if duration is None else "duration"
    if duration is None:
        duration = t_stop + settle if not release else 2 * (t_stop + settle)
    elif not np.isfinite(duration) or duration <= 0:
        raise ConfigError(f"duration = {duration}: allowed > 0 s")
    detail = f"speed = {speed:.6g} rad/s, duration = {duration:.6g} s, dt = {dt:.6g} s"
    step_budget(duration / dt, cause, detail)
    n_steps = int(round(duration / dt))
    memory_budget(cause, 16.0 * arrays.n_pumps * n_steps)
    if n_steps < 1:
        raise ConfigError(f"duration = {duration} s is shorter than one step dt = {dt} s")
    w = np.full((arrays.n_pumps, n_steps), speed)
    goal = np.broadcast_to(travel[:, None], w.shape).copy()
    if release:
        k0 = int(round(t_release / dt))
        w[:, k0:] = -speed
        goal[:, k0:] = 0.0
    return GraspPlan(w, goal, travel, tgt, speed, t_stop, t_release)


def profile_inputs(arrays: GripperArrays, motor_speed) -> tuple[np.ndarray, np.ndarray]:
    """Kernel inputs of a motor-speed profile: the speeds and the stroke ends as goals.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    motor_speed : array_like, (P, T) or (T,) with one pump
        Motor speed per step, rad/s, ``|w| <= max_speed``.

    Returns
    -------
    w_cmd, goal : ndarray, (P, T)
        Motor speed (rad/s) and travel goal (rad) per step.

    Raises
    ------
    ConfigError
        If the shape is wrong or a speed is not finite or too fast.
    """
    w = np.asarray(motor_speed, dtype=float)
    if w.ndim == 1 and arrays.n_pumps == 1:
        w = w[None, :]
    if w.ndim != 2 or w.shape[0] != arrays.n_pumps or w.shape[1] < 1:
        raise ConfigError(
            f"motor_speed: expected shape ({arrays.n_pumps}, steps); got {np.shape(motor_speed)}"
        )
    if not np.all(np.isfinite(w)):
        raise ConfigError("motor_speed: contains NaN or infinite values")
    vmax = arrays.max_speed[:, None]
    bad = np.abs(w) > vmax * (1 + 1e-12)
    if bad.any():
        j, k = np.argwhere(bad)[0]
        raise ConfigError(
            f"motor_speed[{j}, {k}] = {w[j, k]:.6g} rad/s: allowed |w| <= max_speed = "
            f"{arrays.max_speed[j]:.6g}"
        )
    goal = np.where(w > 0, arrays.stroke[:, None], 0.0)
    return w, goal
