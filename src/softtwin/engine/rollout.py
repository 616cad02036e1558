"""Driver around the kernel: state arrays, argument packing and backend choice.

The driver owns no physics: it allocates, packs the parameter arrays in the kernel's order and
calls either the compiled kernel or its numpy reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.params import GripperArrays

__all__ = ["GripperState", "advance", "set_num_threads", "BACKENDS"]

BACKENDS = ("numba", "numpy")


@dataclass
class GripperState:
    """Mutable state of S sampled grippers: finger arrays (S, F), pump arrays (S, P)."""

    theta: np.ndarray
    omega: np.ndarray
    n_eff: np.ndarray
    cycles: np.ndarray
    armed: np.ndarray
    phi: np.ndarray
    pressure: np.ndarray
    direction: np.ndarray
    v_last: np.ndarray
    extra: dict = field(default_factory=dict)

    @classmethod
    def initial(cls, n_samples: int, arrays: GripperArrays, n_eff=None, cycles=None, armed=None):
        """Fingers straight and at rest, pumps empty at zero travel, loading direction."""
        f, p = arrays.n_fingers, arrays.n_pumps

        def fill(value, dtype):
            out = np.zeros((n_samples, f), dtype=dtype)
            if value is not None:
                out[:] = np.asarray(value, dtype=dtype)
            return out

        return cls(
            theta=np.zeros((n_samples, f)),
            omega=np.zeros((n_samples, f)),
            n_eff=fill(n_eff, np.float64),
            cycles=fill(cycles, np.int64),
            armed=fill(armed, np.int8),
            phi=np.zeros((n_samples, p)),
            pressure=np.zeros((n_samples, p)),
            direction=np.ones((n_samples, p), dtype=np.int8),
            v_last=np.zeros((n_samples, p)),
        )

    def reset_where(self, mask: np.ndarray, n_eff=None, cycles=None, armed=None) -> None:
        """Reinitialise the samples selected by ``mask`` (S,) in place."""
        for name in ("theta", "omega", "phi", "pressure", "v_last"):
            getattr(self, name)[mask] = 0.0
        self.direction[mask] = 1
        self.n_eff[mask] = 0.0 if n_eff is None else n_eff
        self.cycles[mask] = 0 if cycles is None else cycles
        self.armed[mask] = 0 if armed is None else armed

    @property
    def spread(self) -> np.ndarray:
        return self.theta.max(axis=1) - self.theta.min(axis=1)


_EMPTY3 = np.empty((0, 0, 0))


def advance(
    arrays: GripperArrays,
    xi: np.ndarray,
    state: GripperState,
    w_cmd: np.ndarray,
    goal: np.ndarray,
    dt: float,
    substeps: int,
    *,
    record: bool = False,
    max_spread: np.ndarray | None = None,
    backend: str = "numba",
):
    """Advance ``state`` in place by ``w_cmd.shape[2]`` steps of ``dt`` seconds.

    ``w_cmd`` and ``goal`` are (1 or S, P, T) float arrays (rad/s and rad). Returns
    ``(theta, pressure, motor_speed, max_spread)``: the first three (S, F, T), (S, P, T),
    (S, P, T) when ``record`` else None; ``max_spread`` (S,) is updated in place if given.
    """
    n_s = state.theta.shape[0]
    n_t = w_cmd.shape[2]
    if max_spread is None:
        max_spread = np.zeros(n_s)
    if record:
        th_out = np.empty((n_s, arrays.n_fingers, n_t))
        p_out = np.empty((n_s, arrays.n_pumps, n_t))
        w_out = np.empty((n_s, arrays.n_pumps, n_t))
    else:
        th_out = p_out = w_out = _EMPTY3
    a = arrays
    args = (
        a.pump_of, a.wn_nom, a.zeta_load, a.zeta_unload, a.gain, a.theta_max, a.k2, a.k3,
        a.spread_scale, a.B, a.max_pressure, a.stroke, a.inv_tau_leak,
        a.table_speed, a.table_sigma_zeta, a.table_sigma_wn,
        a.d_inf, a.n_c, a.inv_tau_rec, a.cycle_threshold,
        np.ascontiguousarray(xi, dtype=np.float64),
        state.theta, state.omega, state.phi, state.pressure, state.direction, state.v_last,
        state.cycles, state.n_eff, state.armed,
        np.ascontiguousarray(w_cmd, dtype=np.float64), np.ascontiguousarray(goal, dtype=np.float64),
        float(dt), int(substeps),
        bool(record), th_out, p_out, w_out, max_spread,
    )  # fmt: skip
    if backend == "numba":
        from .kernel import rollout_kernel

        rollout_kernel(*args)
    elif backend == "numpy":
        from .reference import rollout_reference

        rollout_reference(*args)
    else:
        raise ValueError(f"backend={backend!r}: allowed: {', '.join(BACKENDS)}")
    if record:
        return th_out, p_out, w_out, max_spread
    return None, None, None, max_spread


def set_num_threads(n: int) -> None:
    """Number of threads the compiled kernel runs on (numba's thread pool)."""
    import numba

    if not 1 <= int(n) <= numba.config.NUMBA_NUM_THREADS:
        raise ValueError(f"threads={n}: allowed 1..{numba.config.NUMBA_NUM_THREADS}")
    numba.set_num_threads(int(n))
