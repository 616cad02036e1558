"""python-control systems of the nominal twin: per-finger transfer functions and the gripper's
pump-to-fingers state space.

Both are the linear nominal model at full stiffness (no softening, no sampled spread), with
the damping ratio of one motion direction. Inside its limits (pressure in [0, max_pressure],
travel within the stroke, angle off the hard stops, k2 = k3 = 0) the twin is exactly this linear
system driven by a motor speed held constant over each output step, a zero-order hold: to
compare with the twin, discretise with ``control.sample_system(sys, dt, method="zoh")`` (or
pass ``dt`` here). The continuous system under ``control.forced_response`` interpolates its
input linearly between samples, a different input (docs/model.md, "python-control systems and
the hold convention").

python-control is an optional dependency: ``pip install 'softtwin[control]'``.
"""

from __future__ import annotations

import numpy as np

from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.model.params import GripperArrays
from softtwin.sim import Gripper, transfer_function

__all__ = ["to_control"]


def _python_control():
    try:
        import control
    except ImportError as err:
        raise ImportError(
            "python-control systems need the optional extra: pip install 'softtwin[control]' "
            f"({err})"
        ) from err
    return control


def _input_names(n_pumps: int) -> list[str]:
    return ["motor_speed"] if n_pumps == 1 else [f"motor_speed_{j}" for j in range(n_pumps)]


def _state_space(ct, a: GripperArrays, direction: str, name: str):
    """State (pressure_j for every pump, then theta_i, omega_i for every finger)."""
    n_p, n_f = a.n_pumps, a.n_fingers
    n = n_p + 2 * n_f
    amat = np.zeros((n, n))
    bmat = np.zeros((n, n_p))
    cmat = np.zeros((n_f, n))
    for j in range(n_p):
        amat[j, j] = -a.inv_tau_leak[j]
        bmat[j, j] = a.B[j]
    zeta = a.zeta_load if direction == "load" else a.zeta_unload
    for i in range(n_f):
        th, om, wn = n_p + 2 * i, n_p + 2 * i + 1, a.wn_nom[i]
        amat[th, om] = 1.0
        amat[om, a.pump_of[i]] = wn**2 * a.gain[i]
        amat[om, om] = -2.0 * zeta[i] * wn
        amat[om, th] = -(wn**2)
        cmat[i, th] = 1.0
    states = [f"pressure_{j}" for j in range(n_p)]
    for i in range(n_f):
        states += [f"theta_{i}", f"omega_{i}"]
    return ct.ss(
        amat,
        bmat,
        cmat,
        np.zeros((n_f, n_p)),
        inputs=_input_names(n_p),
        outputs=[f"theta_{i}" for i in range(n_f)],
        states=states,
        name=name,
    )


def to_control(
    cfg: str | GripperConfig | Gripper,
    *,
    direction: str = "load",
    finger: int | None = None,
    dt: float | None = None,
):
    """The nominal twin as a python-control system.

    With ``finger`` given: the transfer function theta_i(s) / Omega(s) of that finger (paper
    eq. 7), from motor speed (rad/s) to bending angle (rad), the coefficients of
    :func:`softtwin.transfer_function`; input ``"motor_speed"``, output ``"theta_{i}"``.

    With ``finger=None``: the whole gripper as a state space, one input per pump (motor speed,
    rad/s: ``"motor_speed"`` with one pump, ``"motor_speed_{j}"`` with several), one output per
    finger (``"theta_{i}"``, rad) and the states ``"pressure_{j}"`` (kPa) then ``"theta_{i}"``
    (rad) and ``"omega_{i}"`` (rad/s). Its pressure obeys dp/dt = B Omega - p / tau_leak, the
    twin's pump, so with a leak its channels differ from eq. 7 (which has no leak term); without
    one, channel (theta_i, pump of i) is the transfer function of finger i.

    Both are linear at full stiffness: the twin's limits (pressure clipping, stroke ends, hard
    stops), its nonlinear restoring curve (k2, k3) and softening are left out, as in eq. 7.

    Parameters
    ----------
    cfg
        A preset name, a path to a TOML file, a :class:`~softtwin.config.GripperConfig` or a
        :class:`~softtwin.sim.Gripper` (its softening is ignored).
    direction
        "load" (zeta_load, the default) or "unload" (zeta_unload): the damping of every finger.
    finger
        Index of one finger, 0 .. fingers - 1, for its transfer function; None (default) for the
        gripper's state space.
    dt
        None (default) for a continuous-time system; a step in s, in (0, 0.1], for its
        zero-order-hold discretisation (``control.sample_system(..., method="zoh")``), the hold
        the twin applies to its motor speed: the discrete system's step response at the
        samples is the twin's inside its limits.

    Returns
    -------
    control.TransferFunction or control.StateSpace
        Named after the config (``cfg.name``, with ``"_theta_{i}"`` for one finger).

    Raises
    ------
    ConfigError
        If ``finger``, ``direction`` or ``dt`` is not allowed.
    ImportError
        If python-control is not installed (``pip install 'softtwin[control]'``).

    Examples
    --------
    >>> sys = to_control("paper")
    >>> sys.input_labels, sys.output_labels
    (['motor_speed'], ['theta_0', 'theta_1'])
    >>> to_control("paper", finger=1).output_labels
    ['theta_1']
    """
    if direction not in ("load", "unload"):
        raise ConfigError(f"direction = {direction!r}: allowed 'load' or 'unload'")
    if dt is not None and (
        isinstance(dt, bool)
        or not isinstance(dt, (int, float, np.floating, np.integer))
        or not np.isfinite(dt)
        or not 0 < dt <= 0.1
    ):
        raise ConfigError(f"dt = {dt!r}: allowed None (continuous) or 0 < dt <= 0.1 s")
    config = cfg.config if isinstance(cfg, Gripper) else load_config(cfg)
    ct = _python_control()
    if finger is None:
        sys = _state_space(ct, GripperArrays.from_config(config), direction, config.name)
    else:
        num, den = transfer_function(config, finger=finger, direction=direction)
        sys = ct.tf(
            num,
            den,
            inputs="motor_speed",
            outputs=f"theta_{finger}",
            name=f"{config.name}_theta_{finger}",
        )
    if dt is None:
        return sys
    return ct.sample_system(sys, float(dt), method="zoh", name=f"{sys.name}_zoh")
