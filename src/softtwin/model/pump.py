"""The syringe pump (paper eq. 3): dp/dt = B w (- p / tau_leak when the leak is on).

Also the grasp command's travel goal: the motor runs until its travel gives the target angle on
the pump's nominal finger(s) at steady state, where the static law of the finger equation is
f(theta*) = G B phi with f(theta) = theta (1 + k2 theta + k3 theta^2) (theta* = G B phi for the
linear finger). When the fingers on a pump differ, the travel balances their means:
mean f_i(theta*_i) = mean G_i B phi.
"""

from __future__ import annotations

import numpy as np

from softtwin.model.params import GripperArrays
from softtwin.model.stiffness import restoring_curve

__all__ = ["travel_for_target"]


def travel_for_target(arrays: GripperArrays, target) -> np.ndarray:
    """Motor travel per pump that brings the nominal fingers to ``target`` at steady state.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    target : float or array_like, (F,)
        Target angle, rad: one value or one per finger.

    Returns
    -------
    ndarray, (P,)
        Travel per pump, rad: the mean of f(target) over the mean gain of the pump's fingers,
        over B (f(target) = target for linear fingers).
    """
    tgt = np.broadcast_to(np.asarray(target, dtype=float), (arrays.n_fingers,))
    if not arrays.is_linear:
        # the static balance of the finger equation at nominal stiffness: f(theta*) = G p
        tgt = restoring_curve(tgt, arrays.k2, arrays.k3)
    out = np.empty(arrays.n_pumps)
    for j in range(arrays.n_pumps):
        mine = arrays.pump_of == j
        out[j] = tgt[mine].mean() / (arrays.gain[mine].mean() * arrays.B[j])
    return out
