"""The syringe pump (paper eq. 3): dp/dt = B w (- p / tau_leak when the leak is on).

Also the grasp command's travel goal: the motor runs until its travel gives the target angle on
the pump's nominal finger(s), theta* = G B phi at steady state (mean gain and mean target over
the fingers on a pump when they differ).
"""

from __future__ import annotations

import numpy as np

from softtwin.model.params import GripperArrays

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
        Travel per pump, rad (mean target over mean gain of the pump's fingers, over B).
    """
    tgt = np.broadcast_to(np.asarray(target, dtype=float), (arrays.n_fingers,))
    out = np.empty(arrays.n_pumps)
    for j in range(arrays.n_pumps):
        mine = arrays.pump_of == j
        out[j] = tgt[mine].mean() / (arrays.gain[mine].mean() * arrays.B[j])
    return out
