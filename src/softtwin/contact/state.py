"""Per-sample state of the contact model, advanced in place by the kernel with the fingers.

:class:`ContactState` goes with a :class:`~softtwin.engine.rollout.GripperState` of the same
number of samples S into :func:`~softtwin.engine.rollout.advance` (``contact=``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softtwin.contact.params import ContactArrays

__all__ = ["ContactState", "N_CAP"]

#: Largest number of contact micro-steps per kernel substep.
N_CAP = 4000


@dataclass
class ContactState:
    """Object state and contact statistics of S samples with F fingers.

    - ``obj`` (S, 8): [x, y, vx, vy, z, vz, zb, n_support] (m, m/s, N), see
      :data:`~softtwin.contact.dynamics.OBJ_STATE`;
    - ``force`` (S, F): each finger's normal force at the latest contact micro-step, N (0 away
      from the object);
    - ``force_max`` (S, F): the largest normal force each finger has applied, N;
    - ``work`` (S, F, 2): energy the contact has taken from each finger's bending (column 0)
      and given back to it (column 1), J (integrated with the RK4 stages of the finger);
    - after a recorded :func:`~softtwin.engine.rollout.advance`: ``obj_out`` (S, 4, T), the
      object's [x, y, z] and the base height zb at the start of each step (m), and
      ``force_out`` (S, F, T) the normal forces then (N).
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
        """The object at its start position, at rest on the support; no contact yet."""
        n_f = arrays.layout.shape[0]
        obj = np.zeros((n_samples, 8))
        obj[:, 0], obj[:, 1] = arrays.start
        obj[:, 7] = arrays.field("mass") * arrays.field("gravity")
        return cls(
            arrays,
            obj,
            np.zeros((n_samples, n_f)),
            np.zeros((n_samples, n_f)),
            np.zeros((n_samples, n_f, 2)),
        )

    def reset_where(self, mask: np.ndarray) -> None:
        """Put the samples selected by ``mask`` (S,) back to the start, in place."""
        fresh = ContactState.initial(1, self.arrays)
        self.obj[mask] = fresh.obj[0]
        self.force[mask] = 0.0
        self.force_max[mask] = 0.0
        self.work[mask] = 0.0

    @property
    def n_samples(self) -> int:
        return int(self.obj.shape[0])
