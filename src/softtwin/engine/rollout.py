"""Driver around the kernel: state arrays, argument packing and backend choice.

The driver owns no physics: it allocates, packs the parameter arrays in the kernel's order and
calls either the compiled kernel or its numpy reference.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from softtwin.engine.threads import BLOCK, run_blocks
from softtwin.model.params import GripperArrays

__all__ = [
    "GripperState",
    "advance",
    "BACKENDS",
    "kernel_arguments",
]

BACKENDS = ("numba", "numpy")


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


def _softening_cache(state: GripperState, law: tuple):
    """The state's softening cache, (re)made when missing, resized or for another softening."""
    soft, key = state.soft, state.soft_key
    shape = state.theta.shape
    if (
        soft is None
        or key is None
        or soft.shape != shape
        or key.shape != shape
        or state.extra.get("_soft_law") != law
    ):
        state.soft_key = key = np.full(shape, np.nan)
        state.soft = soft = np.ones(shape)
        state.extra["_soft_law"] = law
    return key, soft


# The kernel's parameter arguments of each GripperArrays in use, packed into five arrays once
# per object (a call then costs a dict look-up, and numba checks five arguments instead of
# twenty). Entries go with their object.
_PARAMS: dict[int, tuple] = {}


def _params(a: GripperArrays) -> tuple:
    entry = _PARAMS.get(id(a))
    if entry is not None and entry[0]() is a:
        return entry[1]
    params = (
        np.array(a.pump_of, dtype=np.int64),  # a writable copy: one compiled signature
        np.ascontiguousarray(
            np.stack(
                [
                    a.wn_nom,
                    a.zeta_load,
                    a.zeta_unload,
                    a.gain,
                    a.theta_max,
                    a.k2,
                    a.k3,
                    a.spread_scale,
                ]
            ),
            dtype=np.float64,
        ),
        np.ascontiguousarray(
            np.stack([a.B, a.max_pressure, a.stroke, a.inv_tau_leak]), dtype=np.float64
        ),
        np.ascontiguousarray(
            np.stack([a.table_speed, a.table_sigma_zeta, a.table_sigma_wn]), dtype=np.float64
        ),
        np.array([a.d_inf, a.n_c, a.inv_tau_rec, a.cycle_threshold], dtype=np.float64),
    )
    law = (float(a.d_inf), float(a.n_c))
    try:
        key = id(a)
        ref = weakref.ref(a, lambda _, key=key: _PARAMS.pop(key, None))
    except TypeError:  # not weak-referenceable: no caching
        return params, law
    _PARAMS[id(a)] = (ref, (params, law))
    return params, law


def _as_float(a: np.ndarray) -> np.ndarray:
    """A C-contiguous, writable float64 array (numba compiles one version of the kernel per
    layout and per read-only flag, so inputs are normalised rather than compiled for)."""
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


_kernel = None
_blocks = None


def _blocks_kernel():
    """The compiled :func:`softtwin.engine.kernel.rollout_blocks` (a block range of a batch)."""
    global _blocks
    if _blocks is None:
        _compiled()  # checks the block size
        from softtwin.engine.kernel import rollout_blocks

        _blocks = rollout_blocks
    return _blocks


def kernel_arguments(
    arrays: GripperArrays,
    xi: np.ndarray,
    state: GripperState,
    w_cmd: np.ndarray,
    goal: np.ndarray,
    dt: float,
    substeps: int,
    max_spread: np.ndarray,
) -> tuple:
    """The arguments of :func:`softtwin.engine.kernel.rollout_blocks` after the block range,
    for advancing ``state`` without recording (what :func:`advance` passes), for compiled
    callers that advance their rows themselves (the vector environment's step).

    The arrays must be the kernel's types: ``xi``, ``w_cmd``, ``goal`` and ``max_spread``
    C-contiguous writable float64 (as :func:`advance` would make them), the state as made by
    :class:`GripperState`. ``max_spread`` may be empty (``np.zeros(0)``): the spread is then not
    tracked.
    """
    params, law = _params(arrays)
    soft_key, soft = _softening_cache(state, law)
    return _pack(
        params,
        xi,
        state,
        w_cmd,
        goal,
        float(dt),
        int(substeps),
        False,
        (_EMPTY3, _EMPTY3, _EMPTY3),
        max_spread,
        soft_key,
        soft,
    )


def _pack(params, xi, st, w_cmd, goal, dt, substeps, record, outs, max_spread, soft_key, soft):
    """The arguments of the kernel and of its numpy reference, in their order."""
    return (
        *params,
        xi,
        st.theta,
        st.omega,
        st.phi,
        st.pressure,
        st.direction,
        st.v_last,
        st.cycles,
        st.n_eff,
        st.armed,
        w_cmd,
        goal,
        dt,
        substeps,
        record,
        *outs,
        max_spread,
        soft_key,
        soft,
    )


def _compiled():
    """The compiled kernel, imported on first use (importing numba takes a while)."""
    global _kernel
    if _kernel is None:
        from softtwin.engine import kernel

        if kernel.BLOCK != BLOCK:  # pragma: no cover - a maintenance slip, not a user error
            raise RuntimeError(f"kernel.BLOCK = {kernel.BLOCK} but threads.BLOCK = {BLOCK}")
        rollout_kernel = kernel.rollout_kernel
        _kernel = rollout_kernel
    return _kernel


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
    contact=None,
    lift: np.ndarray | None = None,
    max_spread: np.ndarray | None = None,
    backend: str = "numba",
):
    """Advance ``state`` in place by ``w_cmd.shape[2]`` steps of ``dt`` seconds.

    ``w_cmd`` and ``goal`` are (1 or S, P, T) float arrays (rad/s and rad). Returns
    ``(theta, pressure, motor_speed, max_spread)``: the first three (S, F, T), (S, P, T),
    ``contact``: a :class:`softtwin.contact.state.ContactState` of the same S samples, to grasp
    an object (None, the default: no object, and exactly the call without the argument). It is
    advanced in place and, with ``record``, gets ``obj_out`` (S, 4, T) and ``force_out``
    (S, F, T). ``lift``: the gripper base's lift speed per step, (1 or S, T) m/s (default 0).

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
    params, law = _params(arrays)
    soft_key, soft = _softening_cache(state, law)
    xi, w_cmd, goal = _as_float(xi), _as_float(w_cmd), _as_float(goal)
    dt, substeps, record = float(dt), int(substeps), bool(record)
    st = state
    if contact is not None or lift is not None:
        _advance_contact(
            arrays,
            params,
            xi,
            st,
            w_cmd,
            goal,
            dt,
            substeps,
            record,
            (th_out, p_out, w_out, max_spread, soft_key, soft),
            contact,
            lift,
            backend,
        )
    elif backend == "numba":
        args = _pack(
            params,
            xi,
            st,
            w_cmd,
            goal,
            dt,
            substeps,
            record,
            (th_out, p_out, w_out),
            max_spread,
            soft_key,
            soft,
        )
        n_blocks = -(-n_s // BLOCK)

        def job(lo: int, hi: int) -> None:
            # disjoint block ranges may run on several threads (the kernel releases the GIL); a
            # sample's result does not depend on the range it falls in
            if lo == 0 and hi == n_blocks:
                _compiled()(*args)
            else:
                _blocks_kernel()(lo, hi, *args)

        run_blocks(n_s, n_t, job)
    elif backend == "numpy":
        from softtwin.engine.reference import rollout_reference

        rollout_reference(
            *_pack(
                params,
                xi,
                st,
                w_cmd,
                goal,
                dt,
                substeps,
                record,
                (th_out, p_out, w_out),
                max_spread,
                soft_key,
                soft,
            )
        )
    else:
        raise ValueError(f"backend={backend!r}: allowed: {', '.join(BACKENDS)}")
    if record:
        return th_out, p_out, w_out, max_spread
    return None, None, None, max_spread


def _contact_args(arrays: GripperArrays, contact, lift, n_s: int, n_t: int, record: bool):
    """The kernel's contact arguments: (parameters, per-sample state, lift, outputs)."""
    if contact is None:
        raise ValueError("lift: given without an object (contact=None)")
    n_f = arrays.n_fingers
    if contact.obj.shape != (n_s, 8) or contact.force.shape != (n_s, n_f):
        raise ValueError(
            f"contact: a state of {contact.obj.shape[0]} samples x {contact.force.shape[1]} "
            f"fingers for a gripper state of {n_s} x {n_f}"
        )
    lift = np.zeros((1, n_t)) if lift is None else np.ascontiguousarray(lift, dtype=np.float64)
    if lift.ndim != 2 or lift.shape[1] != n_t or lift.shape[0] not in (1, n_s):
        raise ValueError(f"lift: expected shape (1 or {n_s}, {n_t}); got {lift.shape}")
    if record:
        contact.obj_out = np.empty((n_s, 4, n_t))
        contact.force_out = np.empty((n_s, n_f, n_t))
    c = contact.arrays
    # writable copies: the kernel is compiled for writable arrays (one signature for all callers)
    params = (np.array(c.layout), np.array(c.inv_inertia), np.array(c.obj), int(contact.n_cap))
    outs = (contact.obj_out, contact.force_out) if record else (_EMPTY3, _EMPTY3)
    return params, (contact.obj, contact.force, contact.force_max, contact.work), lift, outs


def _advance_contact(
    arrays, params, xi, st, w_cmd, goal, dt, substeps, record, outputs, contact, lift, backend
):
    """:func:`advance` with an object: the contact kernel (or its reference), split over
    threads the same way."""
    n_s, n_t = st.theta.shape[0], w_cmd.shape[2]
    c_par, c_state, c_lift, c_outs = _contact_args(arrays, contact, lift, n_s, n_t, record)
    per_sample = (
        xi,
        st.theta,
        st.omega,
        st.phi,
        st.pressure,
        st.direction,
        st.v_last,
        st.cycles,
        st.n_eff,
        st.armed,
    )
    if backend == "numpy":
        from softtwin.engine.reference import rollout_reference

        rollout_reference(
            *params,
            *per_sample,
            w_cmd,
            goal,
            dt,
            substeps,
            record,
            *outputs,
            True,
            *c_par,
            *c_state,
            c_lift,
            *c_outs,
        )
        return
    if backend != "numba":
        raise ValueError(f"backend={backend!r}: allowed: {', '.join(BACKENDS)}")
    from softtwin.engine.kernel import rollout_kernel_contact as kernel

    shared = w_cmd.shape[0] == 1

    def piece(lo, hi):
        cut = slice(lo, hi)
        return (
            *params,
            *(x[cut] for x in per_sample),
            w_cmd if shared else w_cmd[cut],
            goal if shared else goal[cut],
            dt,
            substeps,
            record,
            *(o[cut] if o.shape[0] else o for o in outputs),
            *c_par,
            *(x[cut] for x in c_state),
            c_lift if c_lift.shape[0] == 1 else c_lift[cut],
            *(o[cut] if o.shape[0] else o for o in c_outs),
        )

    run_blocks(n_s, n_t, lambda lo, hi: kernel(*piece(lo * BLOCK, min(hi * BLOCK, n_s))))
