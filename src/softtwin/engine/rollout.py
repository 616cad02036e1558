"""Driver around the kernel: state arrays, argument packing and backend choice.

The driver owns no physics: it allocates, packs the parameter arrays in the kernel's order and
calls either the compiled kernel or its numpy reference.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..model.params import GripperArrays

__all__ = [
    "GripperState",
    "advance",
    "set_num_threads",
    "get_num_threads",
    "BACKENDS",
    "PARALLEL_MIN_WORK",
]

BACKENDS = ("numba", "numpy")

#: A call is split over threads only when it has at least this many sample-steps and two blocks
#: of samples per thread; smaller ones run on the calling thread, where handing work to other
#: threads would cost more than it saves.
PARALLEL_MIN_WORK = 2048


@dataclass
class GripperState:
    """Mutable state of S sampled grippers: finger arrays (S, F), pump arrays (S, P).

    ``soft`` and ``soft_key`` (S, F) are a cache the kernel keeps: the softening factor and the
    effective cycle count it was computed at. They are filled on first use, never need resetting
    (an entry whose key differs from ``n_eff`` is recomputed) and are not part of the physics.
    """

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
    soft_key: np.ndarray | None = None
    soft: np.ndarray | None = None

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


def _softening_cache(state: GripperState, arrays: GripperArrays):
    """The state's softening cache, (re)made when missing, resized or for another softening."""
    shape = state.theta.shape
    law = (arrays.d_inf, arrays.n_c)
    if (state.soft is None or state.soft_key is None or state.soft.shape != shape
            or state.soft_key.shape != shape or state.extra.get("_soft_law") != law):  # fmt: skip
        state.soft_key = np.full(shape, np.nan)
        state.soft = np.ones(shape)
        state.extra["_soft_law"] = law
    return state.soft_key, state.soft


def _as_float(a: np.ndarray) -> np.ndarray:
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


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

    Large batches (at least :data:`PARALLEL_MIN_WORK` sample-steps and two blocks of samples per
    thread) are split into slices run on :func:`get_num_threads` threads, smaller ones run on the
    calling thread; the results are the same either way, bit for bit.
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
    soft_key, soft = _softening_cache(state, arrays)
    a = arrays
    params = (
        a.pump_of, a.wn_nom, a.zeta_load, a.zeta_unload, a.gain, a.theta_max, a.k2, a.k3,
        a.spread_scale, a.B, a.max_pressure, a.stroke, a.inv_tau_leak,
        a.table_speed, a.table_sigma_zeta, a.table_sigma_wn,
        a.d_inf, a.n_c, a.inv_tau_rec, a.cycle_threshold,
    )  # fmt: skip
    xi, w_cmd, goal = _as_float(xi), _as_float(w_cmd), _as_float(goal)
    per_sample = (
        xi, state.theta, state.omega, state.phi, state.pressure, state.direction, state.v_last,
        state.cycles, state.n_eff, state.armed,
    )  # fmt: skip
    outputs = (th_out, p_out, w_out, max_spread, soft_key, soft)

    def args(lo=None, hi=None):
        if lo is None:
            return (*params, *per_sample, w_cmd, goal, float(dt), int(substeps), bool(record),
                    *outputs)  # fmt: skip
        cut = slice(lo, hi)
        inputs = (w_cmd[cut], goal[cut]) if w_cmd.shape[0] > 1 else (w_cmd, goal)
        outs = tuple(o[cut] if o.shape[0] else o for o in outputs)
        return (*params, *(x[cut] for x in per_sample), *inputs, float(dt), int(substeps),
                bool(record), *outs)  # fmt: skip

    if backend == "numba":
        from .kernel import BLOCK, rollout_kernel

        bounds = _split(n_s, n_t, BLOCK)
        if len(bounds) == 2:
            rollout_kernel(*args())
        else:
            # disjoint slices of samples on several threads (the kernel releases the GIL); a
            # sample's result does not depend on the slice it falls in
            pool = _pool()
            jobs = [pool.submit(rollout_kernel, *args(lo, hi))
                    for lo, hi in zip(bounds[1:-1], bounds[2:])]  # fmt: skip
            rollout_kernel(*args(bounds[0], bounds[1]))
            for job in jobs:
                job.result()
    elif backend == "numpy":
        from .reference import rollout_reference

        rollout_reference(*args())
    else:
        raise ValueError(f"backend={backend!r}: allowed: {', '.join(BACKENDS)}")
    if record:
        return th_out, p_out, w_out, max_spread
    return None, None, None, max_spread


def _default_threads() -> int:
    env = os.environ.get("NUMBA_NUM_THREADS")
    if env is not None and env.strip().isdigit() and int(env) >= 1:
        return int(env)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


_threads = _default_threads()
_pool_lock = threading.Lock()
_pool_obj: ThreadPoolExecutor | None = None
_pool_key = (0, 0)  # (process id, workers): a forked child or a new thread count makes a new pool


def _split(n_s: int, n_t: int, block: int) -> list[int]:
    """Sample boundaries of the slices a call is split into (whole blocks, one per thread)."""
    n_slices = min(_threads, n_s // (2 * block))
    if n_slices < 2 or n_s * n_t < PARALLEL_MIN_WORK:
        return [0, n_s]
    n_blocks = -(-n_s // block)
    return [min(n_s, (q * n_blocks // n_slices) * block) for q in range(n_slices)] + [n_s]


def _pool() -> ThreadPoolExecutor:
    global _pool_obj, _pool_key
    key = (os.getpid(), _threads - 1)
    with _pool_lock:
        if _pool_obj is None or _pool_key != key:
            if _pool_obj is not None and _pool_key[0] == key[0]:
                _pool_obj.shutdown(wait=False)
            _pool_obj = ThreadPoolExecutor(max_workers=key[1], thread_name_prefix="softtwin")
            _pool_key = key
        return _pool_obj


def set_num_threads(n: int) -> None:
    """Number of threads a large batch is split over (and numba's thread-pool size).

    The default is the number of CPUs this process may run on, or ``NUMBA_NUM_THREADS`` when
    that is set. Results do not depend on it.
    """
    global _threads
    import numba

    limit = numba.config.NUMBA_NUM_THREADS
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= limit:
        raise ValueError(f"threads = {n!r}: allowed a whole number 1..{limit}")
    numba.set_num_threads(int(n))
    _threads = int(n)


def get_num_threads() -> int:
    """Number of threads a large batch is split over (see :func:`set_num_threads`)."""
    return _threads
