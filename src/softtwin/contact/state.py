"""Per-sample state of the contact model, advanced in place by the kernel with the fingers.

:class:`ContactState` goes with a :class:`~softtwin.engine.rollout.GripperState` of the same
number of samples S into :func:`~softtwin.engine.rollout.advance` (``contact=``).

The columns of the object's state row, of its recorded rows and of the contact work are named
here (``OBJ_*``, ``REC_*``, ``WORK_*``); the kernel, its numpy reference and the Python callers
index with these names (numba reads them as compile-time constants). This module imports
neither numba nor the contact parameters, so the engine's driver can read the names cheaply.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from softtwin.contact.params import ContactArrays

__all__ = [
    "ContactState",
    "N_CAP",
    "OBJ_STATE",
    "OBJ_X",
    "OBJ_Y",
    "OBJ_VX",
    "OBJ_VY",
    "OBJ_Z",
    "OBJ_VZ",
    "OBJ_ZB",
    "OBJ_N_SUPPORT",
    "OBJ_RECORDED",
    "REC_X",
    "REC_Y",
    "REC_Z",
    "REC_ZB",
    "WORK_TAKEN",
    "WORK_GIVEN",
]

#: Names of the object state's columns: position in the grasp plane (m), its velocity (m/s),
#: height above the support and its rate (m, m/s), the gripper base's height (m) and the
#: support's normal force (N).
OBJ_STATE = ("x", "y", "vx", "vy", "z", "vz", "zb", "n_support")
OBJ_X, OBJ_Y, OBJ_VX, OBJ_VY, OBJ_Z, OBJ_VZ, OBJ_ZB, OBJ_N_SUPPORT = range(len(OBJ_STATE))
#: The object state's columns a recorded run keeps, in the order of its rows (``obj_out``).
OBJ_RECORDED = (OBJ_X, OBJ_Y, OBJ_Z, OBJ_ZB)
#: Rows of a recorded object trace (``obj_out[:, REC_Z]``: the object's height, m).
REC_X, REC_Y, REC_Z, REC_ZB = range(len(OBJ_RECORDED))
#: Columns of ``work``: energy the contact took from a finger's bending, and gave back, J.
WORK_TAKEN, WORK_GIVEN = 0, 1

#: Largest number of contact micro-steps per kernel substep.
N_CAP = 4000


@dataclass
class ContactState:
    """Object state and contact statistics of S samples with F fingers.

    Attributes
    ----------
    arrays : ContactArrays
        The contact model (:func:`softtwin.contact.params.contact_arrays`).
    obj : ndarray, (S, 8)
        The object's state, columns :data:`OBJ_STATE` (m, m/s, N).
    force : ndarray, (S, F)
        Each finger's normal force at the latest contact micro-step, N (0 away from the object).
    force_max : ndarray, (S, F)
        The largest normal force each finger has applied, N.
    work : ndarray, (S, F, 2)
        Energy the contact has taken from each finger's bending (column :data:`WORK_TAKEN`) and
        given back to it (:data:`WORK_GIVEN`), J, integrated with the finger's RK4 stages.
    n_cap : int
        Most contact micro-steps per kernel substep.
    obj_out : ndarray, (S, 4, T), optional
        After a recorded :func:`~softtwin.engine.rollout.advance`: the object's x, y, z and the
        base height zb (rows ``REC_*``, m) at the start of each step.
    force_out : ndarray, (S, F, T), optional
        After a recorded advance: the normal forces at the start of each step, N.
    """

    arrays: ContactArrays
    obj: np.ndarray
    force: np.ndarray
    force_max: np.ndarray
    work: np.ndarray
    n_cap: int = N_CAP
    obj_out: np.ndarray | None = None
    force_out: np.ndarray | None = None

    @classmethod
    def initial(cls, n_samples: int, arrays: ContactArrays) -> ContactState:
        """The object at its start position, at rest on the support; no contact yet.

        Parameters
        ----------
        n_samples : int
            Number of samples S.
        arrays : ContactArrays
            The contact model.

        Returns
        -------
        ContactState
        """
        n_f = arrays.layout.shape[0]
        obj = np.zeros((n_samples, len(OBJ_STATE)))
        obj[:, OBJ_X], obj[:, OBJ_Y] = arrays.start
        obj[:, OBJ_N_SUPPORT] = arrays.field("mass") * arrays.field("gravity")
        return cls(
            arrays,
            obj,
            np.zeros((n_samples, n_f)),
            np.zeros((n_samples, n_f)),
            np.zeros((n_samples, n_f, 2)),
        )

    def reset_where(self, mask: np.ndarray) -> None:
        """Put the selected samples back to the start, in place.

        Parameters
        ----------
        mask : ndarray, (S,) bool
            The samples to reset.
        """
        fresh = ContactState.initial(1, self.arrays)
        self.obj[mask] = fresh.obj[0]
        self.force[mask] = 0.0
        self.force_max[mask] = 0.0
        self.work[mask] = 0.0

    @property
    def n_samples(self) -> int:
        """Number of samples S."""
        return int(self.obj.shape[0])
