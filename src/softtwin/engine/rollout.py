"""Driver around the kernel: state arrays, argument packing and backend choice.

The driver owns no physics: it allocates, packs the parameter arrays in the kernel's order and
calls either the compiled kernel or its numpy reference.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from softtwin.contact.state import OBJ_RECORDED, OBJ_STATE
from softtwin.engine.threads import BLOCK, run_blocks
from softtwin.model.params import GripperArrays

__all__ = [
    "GripperState",
    "KernelArgs",
    "ContactArgs",
    "advance",
    "BACKENDS",
    "INTEGRATORS",
    "kernel_arguments",
]

BACKENDS = ("numba", "numpy")
#: Integrators of :func:`advance`: classical RK4 substeps, or the exact zero-order-hold steps of
#: :mod:`softtwin.engine.zoh` where the gripper is linear between events (RK4 otherwise).
INTEGRATORS = ("rk4", "exact")


@dataclass
class GripperState:
    """Mutable state of S sampled grippers: finger arrays (S, F), pump arrays (S, P).

    Attributes
    ----------
    theta : ndarray, (S, F)
        Bending angle, rad.
    omega : ndarray, (S, F)
        Bending speed, rad/s.
    n_eff : ndarray, (S, F)
        Effective count of completed cycles (the softening's N).
    cycles : ndarray, (S, F) int64
        Completed load-unload cycles.
    armed : ndarray, (S, F) int8
        1 while a finger is above the cycle threshold in a cycle.
    phi : ndarray, (S, P)
        Motor travel, rad.
    pressure : ndarray, (S, P)
        Pump pressure, kPa.
    direction : ndarray, (S, P) int8
        +1 loading, -1 unloading (the last motion's sign).
    v_last : ndarray, (S, P)
        Speed of the last motion, rad/s (sets the sampled spread).
    extra : dict
        Bookkeeping of the driver (the softening law the cache belongs to).
    soft_key, soft : ndarray, (S, F), optional
        A cache the kernel keeps: the softening factor and the effective cycle count it was
        computed at. Filled on first use, never in need of a reset (an entry whose key differs
        from ``n_eff`` is recomputed) and not part of the physics.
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
        """Fingers straight and at rest, pumps empty at zero travel, loading direction.

        Parameters
        ----------
        n_samples : int
            Number of samples S.
        arrays : GripperArrays
            The gripper's parameters.
        n_eff, cycles, armed : array_like, (F,) or (S, F), optional
            Starting softening count, completed cycles and armed flags (default 0).

        Returns
        -------
        GripperState
        """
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
        """Reinitialise the selected samples in place.

        Parameters
        ----------
        mask : ndarray, (S,) bool
            The samples to reset.
        n_eff, cycles, armed : array_like, optional
            Their new softening count, completed cycles and armed flags (default 0).
        """
        for name in ("theta", "omega", "phi", "pressure", "v_last"):
            getattr(self, name)[mask] = 0.0
        self.direction[mask] = 1
        self.n_eff[mask] = 0.0 if n_eff is None else n_eff
        self.cycles[mask] = 0 if cycles is None else cycles
        self.armed[mask] = 0 if armed is None else armed

    @property
    def spread(self) -> np.ndarray:
        """Finger spread of each sample (max minus min angle), rad, (S,)."""
        return self.theta.max(axis=1) - self.theta.min(axis=1)


_EMPTY3 = np.empty((0, 0, 0))


class KernelArgs(NamedTuple):
    """The arguments of :func:`softtwin.engine.kernel.rollout_kernel`, in its order, by name.

    A tuple: ``rollout_kernel(*args)`` and ``rollout_blocks(lo, hi, *args)`` take it unpacked
    (the compiled signature sees the same arrays), and so does
    :func:`softtwin.engine.reference.rollout_reference`. Shapes: S samples, F fingers, P pumps,
    T steps, K rows of the speed-to-spread table.

    Attributes
    ----------
    pump_of : ndarray, (F,) int64
        Pump index of each finger.
    fpar : ndarray, (8, F)
        Per-finger parameters, rows :data:`softtwin.model.params.FINGER_ROWS`.
    ppar : ndarray, (4, P)
        Per-pump parameters, rows :data:`softtwin.model.params.PUMP_ROWS`.
    table : ndarray, (3, K)
        Speed-to-spread table, rows :data:`softtwin.model.params.TABLE_ROWS`.
    spar : ndarray, (4,)
        Scalars, entries :data:`softtwin.model.params.SCALAR_ROWS`.
    xi : ndarray, (S, F, 2)
        Standard normal draws, columns :data:`softtwin.model.uncertainty.XI_ZETA` and
        :data:`~softtwin.model.uncertainty.XI_WN`.
    theta, omega, n_eff : ndarray, (S, F) float64
        Bending angle (rad), bending speed (rad/s), effective cycle count.
    phi, pressure, v_last : ndarray, (S, P) float64
        Motor travel (rad), pressure (kPa), speed of the last motion (rad/s).
    direction : ndarray, (S, P) int8
        +1 loading, -1 unloading.
    cycles : ndarray, (S, F) int64
        Completed load-unload cycles.
    armed : ndarray, (S, F) int8
        1 while a finger is above the cycle threshold in a cycle.
    w_cmd, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step.
    dt : float
        Output step, s.
    substeps : int
        Integration substeps per output step.
    record : bool
        Whether ``theta_out``, ``p_out`` and ``w_out`` are written.
    theta_out : ndarray, (S, F, T) or empty
        Angles at the start of each step, rad.
    p_out, w_out : ndarray, (S, P, T) or empty
        Pressure at the start of each step (kPa), mean motor speed over it (rad/s).
    max_spread : ndarray, (S,) or empty
        Largest finger spread seen, rad, raised in place; empty: not tracked.
    soft_key, soft : ndarray, (S, F)
        The kernel's softening cache (the effective cycle count and the factor at it).
    """

    pump_of: np.ndarray
    fpar: np.ndarray
    ppar: np.ndarray
    table: np.ndarray
    spar: np.ndarray
    xi: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    phi: np.ndarray
    pressure: np.ndarray
    direction: np.ndarray
    v_last: np.ndarray
    cycles: np.ndarray
    n_eff: np.ndarray
    armed: np.ndarray
    w_cmd: np.ndarray
    goal: np.ndarray
    dt: float
    substeps: int
    record: bool
    theta_out: np.ndarray
    p_out: np.ndarray
    w_out: np.ndarray
    max_spread: np.ndarray
    soft_key: np.ndarray
    soft: np.ndarray

    def rows(self, lo: int, hi: int) -> KernelArgs:
        """The arguments for samples ``lo`` .. ``hi - 1`` only (views, no copies).

        Parameters
        ----------
        lo, hi : int
            First sample and one past the last.

        Returns
        -------
        KernelArgs
            Per-sample arrays sliced; parameters, a shared command (leading size 1) and empty
            outputs as they are.
        """
        cut = slice(lo, hi)
        shared = self.w_cmd.shape[0] == 1
        return self._replace(
            **{name: getattr(self, name)[cut] for name in _PER_SAMPLE},
            **{name: getattr(self, name)[cut] for name in _OUTPUTS if getattr(self, name).shape[0]},
            w_cmd=self.w_cmd if shared else self.w_cmd[cut],
            goal=self.goal if shared else self.goal[cut],
        )


_PER_SAMPLE = (
    "xi",
    "theta",
    "omega",
    "phi",
    "pressure",
    "direction",
    "v_last",
    "cycles",
    "n_eff",
    "armed",
    "soft_key",
    "soft",
)
_OUTPUTS = ("theta_out", "p_out", "w_out", "max_spread")


class ContactArgs(NamedTuple):
    """The arguments :func:`softtwin.engine.kernel.rollout_kernel_contact` takes after those of
    :class:`KernelArgs`, in its order, by name.

    Attributes
    ----------
    lay : ndarray, (F, 9)
        Finger layout, columns :data:`softtwin.contact.params.LAYOUT_COLUMNS`.
    inv_j : ndarray, (F,)
        Inverse bending inertia of each finger, 1/(kg m^2).
    obj_par : ndarray, (16,)
        The object, entries :data:`softtwin.contact.params.OBJECT_FIELDS`.
    n_cap : int
        Most contact micro-steps per substep.
    obj : ndarray, (S, 8)
        Object state, columns :data:`softtwin.contact.state.OBJ_STATE`.
    cforce, cmax : ndarray, (S, F)
        Normal force of each finger now and at most, N.
    cwork : ndarray, (S, F, 2)
        Contact work taken from and given back to each finger, J.
    base_vz : ndarray, (1 or S, T)
        Lift speed of the gripper's base per step, m/s.
    obj_out : ndarray, (S, 4, T) or empty
        Recorded object rows, :data:`softtwin.contact.state.OBJ_RECORDED`.
    force_out : ndarray, (S, F, T) or empty
        Recorded normal forces, N.
    """

    lay: np.ndarray
    inv_j: np.ndarray
    obj_par: np.ndarray
    n_cap: int
    obj: np.ndarray
    cforce: np.ndarray
    cmax: np.ndarray
    cwork: np.ndarray
    base_vz: np.ndarray
    obj_out: np.ndarray
    force_out: np.ndarray

    def rows(self, lo: int, hi: int) -> ContactArgs:
        """The arguments for samples ``lo`` .. ``hi - 1`` only (views, no copies).

        Parameters
        ----------
        lo, hi : int
            First sample and one past the last.

        Returns
        -------
        ContactArgs
        """
        cut = slice(lo, hi)
        return self._replace(
            obj=self.obj[cut],
            cforce=self.cforce[cut],
            cmax=self.cmax[cut],
            cwork=self.cwork[cut],
            base_vz=self.base_vz if self.base_vz.shape[0] == 1 else self.base_vz[cut],
            obj_out=self.obj_out[cut] if self.obj_out.shape[0] else self.obj_out,
            force_out=self.force_out[cut] if self.force_out.shape[0] else self.force_out,
        )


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


# The kernel's parameter arguments of each GripperArrays in use, packed once per object (a call
# then costs a dict look-up, and numba checks five arguments instead of twenty). Entries go with
# their object.
_PARAMS: dict[int, tuple] = {}


def _params(a: GripperArrays) -> tuple:
    entry = _PARAMS.get(id(a))
    if entry is not None and entry[0]() is a:
        return entry[1]
    params = a.packed()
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
) -> KernelArgs:
    """The arguments of :func:`softtwin.engine.kernel.rollout_kernel` (and of
    :func:`~softtwin.engine.kernel.rollout_blocks` after the block range) that advance
    ``state`` without recording, as :func:`advance` passes them, for compiled callers that
    advance their rows themselves (the vector environment's step).

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    xi : ndarray, (S, F, 2)
        Standard normal draws, C-contiguous writable float64.
    state : GripperState
        The state to advance, as made by :class:`GripperState`.
    w_cmd, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step, C-contiguous writable float64.
    dt : float
        Output step, s.
    substeps : int
        Integration substeps per output step.
    max_spread : ndarray, (S,) or (0,)
        Raised in place to the largest finger spread, rad; empty (``np.zeros(0)``): the spread
        is not tracked.

    Returns
    -------
    KernelArgs
        A tuple in the kernel's order.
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
    """The arguments of the kernel and of its numpy reference."""
    pump_of, fpar, ppar, table, spar = params
    theta_out, p_out, w_out = outs
    return KernelArgs(
        pump_of=pump_of,
        fpar=fpar,
        ppar=ppar,
        table=table,
        spar=spar,
        xi=xi,
        theta=st.theta,
        omega=st.omega,
        phi=st.phi,
        pressure=st.pressure,
        direction=st.direction,
        v_last=st.v_last,
        cycles=st.cycles,
        n_eff=st.n_eff,
        armed=st.armed,
        w_cmd=w_cmd,
        goal=goal,
        dt=dt,
        substeps=substeps,
        record=record,
        theta_out=theta_out,
        p_out=p_out,
        w_out=w_out,
        max_spread=max_spread,
        soft_key=soft_key,
        soft=soft,
    )


def _compiled():
    """The compiled kernel, imported on first use (importing numba takes a while)."""
    global _kernel
    if _kernel is None:
        from softtwin.engine import kernel

        if kernel.BLOCK != BLOCK:  # pragma: no cover - a maintenance slip, not a user error
            raise RuntimeError(f"kernel.BLOCK = {kernel.BLOCK} but threads.BLOCK = {BLOCK}")
        _kernel = kernel.rollout_kernel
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
    integrator: str = "rk4",
):
    """Advance ``state`` in place by ``w_cmd.shape[2]`` steps of ``dt`` seconds.

    Shapes: S samples, F fingers, P pumps, T steps.

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    xi : ndarray, (S, F, 2)
        Standard normal parameter draws (zeros: the nominal twin).
    state : GripperState
        The state of the S samples, advanced in place.
    w_cmd, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step; leading size 1: one command for
        every sample.
    dt : float
        Output step, s.
    substeps : int
        Integration substeps per output step.
    record : bool, optional
        Record the trajectories (see Returns).
    contact : ContactState, optional
        A :class:`softtwin.contact.state.ContactState` of the same S samples, to grasp an
        object; advanced in place and, with ``record``, given ``obj_out`` (S, 4, T) and
        ``force_out`` (S, F, T). None (the default): no object, exactly the call without it.
    lift : ndarray, (1 or S, T), optional
        The gripper base's lift speed per step, m/s (default 0); only with ``contact``.
    max_spread : ndarray, (S,), optional
        Raised in place to the largest finger spread (max minus min angle) at the start of
        each step, rad.
    backend : {"numba", "numpy"}
        The compiled kernel or its numpy reference (same numbers, for tests).
    integrator : {"rk4", "exact"}
        ``"rk4"`` (the default): ``substeps`` classical RK4 steps per output step. ``"exact"``:
        for a gripper without an object that :func:`softtwin.engine.zoh.exact_supported`
        accepts (linear fingers, no leak, no recovery), one exact zero-order-hold step per
        output step (:mod:`softtwin.engine.zoh`; no truncation error, hard stops and cycles
        checked once per output step, ``substeps`` unused); any other gripper takes RK4.

    Returns
    -------
    theta, pressure, motor_speed : ndarray or None
        With ``record``, (S, F, T) angles (rad) and (S, P, T) pressures (kPa) at the start of
        each step and (S, P, T) mean motor speeds over it (rad/s); None otherwise.
    max_spread : ndarray, (S,)
        The largest spread, rad (``max_spread`` itself when given).

    Notes
    -----
    :func:`softtwin.engine.threads.run_blocks` decides whether the batch runs on the calling
    thread or in slices on several threads; the results are the same either way, bit for bit.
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
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: allowed: {', '.join(BACKENDS)}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator={integrator!r}: allowed: {', '.join(INTEGRATORS)}")
    params, law = _params(arrays)
    soft_key, soft = _softening_cache(state, law)
    xi, w_cmd, goal = _as_float(xi), _as_float(w_cmd), _as_float(goal)
    args = _pack(
        params,
        xi,
        state,
        w_cmd,
        goal,
        float(dt),
        int(substeps),
        bool(record),
        (th_out, p_out, w_out),
        max_spread,
        soft_key,
        soft,
    )
    exact = integrator == "exact" and contact is None and lift is None and _exact_supported(params)
    if contact is not None or lift is not None:
        _advance_contact(arrays, args, contact, lift, backend)
    elif exact and backend == "numba":
        from softtwin.engine.zoh import rollout_exact

        def exact_job(lo: int, hi: int) -> None:
            rollout_exact(lo * BLOCK, min(hi * BLOCK, n_s), *args)

        run_blocks(n_s, n_t, exact_job)
    elif exact:
        from softtwin.engine.reference import rollout_exact_reference

        rollout_exact_reference(*args)
    elif backend == "numba":
        n_blocks = -(-n_s // BLOCK)

        def job(lo: int, hi: int) -> None:
            # disjoint block ranges may run on several threads (the kernel releases the GIL); a
            # sample's result does not depend on the range it falls in
            if lo == 0 and hi == n_blocks:
                _compiled()(*args)
            else:
                _blocks_kernel()(lo, hi, *args)

        run_blocks(n_s, n_t, job)
    else:
        from softtwin.engine.reference import rollout_reference

        rollout_reference(*args)
    if record:
        return th_out, p_out, w_out, max_spread
    return None, None, None, max_spread


def _exact_supported(params) -> bool:
    from softtwin.engine.zoh import exact_supported

    _, fpar, ppar, _, spar = params
    return exact_supported(fpar, ppar, spar)


def _contact_args(arrays: GripperArrays, contact, lift, n_s: int, n_t: int, record: bool):
    """The kernel's contact arguments, checked against the gripper state's shape."""
    if contact is None:
        raise ValueError("lift: given without an object (contact=None)")
    n_f = arrays.n_fingers
    if contact.obj.shape != (n_s, len(OBJ_STATE)) or contact.force.shape != (n_s, n_f):
        raise ValueError(
            f"contact: a state of {contact.obj.shape[0]} samples x {contact.force.shape[1]} "
            f"fingers for a gripper state of {n_s} x {n_f}"
        )
    lift = np.zeros((1, n_t)) if lift is None else np.ascontiguousarray(lift, dtype=np.float64)
    if lift.ndim != 2 or lift.shape[1] != n_t or lift.shape[0] not in (1, n_s):
        raise ValueError(f"lift: expected shape (1 or {n_s}, {n_t}); got {lift.shape}")
    if record:
        contact.obj_out = np.empty((n_s, len(OBJ_RECORDED), n_t))
        contact.force_out = np.empty((n_s, n_f, n_t))
    c = contact.arrays
    # writable copies: the kernel is compiled for writable arrays (one signature for all callers)
    return ContactArgs(
        lay=np.array(c.layout),
        inv_j=np.array(c.inv_inertia),
        obj_par=np.array(c.obj),
        n_cap=int(contact.n_cap),
        obj=contact.obj,
        cforce=contact.force,
        cmax=contact.force_max,
        cwork=contact.work,
        base_vz=lift,
        obj_out=contact.obj_out if record else _EMPTY3,
        force_out=contact.force_out if record else _EMPTY3,
    )


def _advance_contact(arrays, args: KernelArgs, contact, lift, backend):
    """:func:`advance` with an object: the contact kernel (or its reference), split over
    threads the same way."""
    n_s, n_t = args.theta.shape[0], args.w_cmd.shape[2]
    cargs = _contact_args(arrays, contact, lift, n_s, n_t, args.record)
    if backend == "numpy":
        from softtwin.engine.reference import rollout_reference

        rollout_reference(*args, True, *cargs)
        return
    from softtwin.engine.kernel import rollout_kernel_contact as kernel

    def job(lo: int, hi: int) -> None:
        rows = (lo * BLOCK, min(hi * BLOCK, n_s))
        kernel(*args.rows(*rows), *cargs.rows(*rows))

    run_blocks(n_s, n_t, job)
