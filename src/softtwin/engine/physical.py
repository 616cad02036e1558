"""Compiled kernel of the physical tier and its step API (docs/model.md, "Physical tier").

The kernel integrates the same equations as :mod:`softtwin.engine.physical_reference` (RK4,
``n_sub`` substeps per output step, chosen by
:func:`softtwin.model.mechanics.physical_substeps`), one sample at a time, each sample
independent of the others, so a batch may be split over threads
(:func:`softtwin.engine.threads.run_blocks`) with the same numbers bit for bit.

Step API::

    state = PhysicalState.initial(samples, arrays)
    theta, p_chamber, p_line, travel = physical_advance(arrays, xi, state, u, goal, dt, n_sub,
                                                hold=None, record=True)

``u`` and ``goal`` are (1 or S, P, T): motor speed (rad/s) or regulator set point (kPa), and
the travel goal (rad) per step; ``state`` is advanced in place, so consecutive calls continue a
run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from softtwin.engine.threads import BLOCK, run_blocks
from softtwin.model import material as _mat
from softtwin.model import mechanics as _mech
from softtwin.model import pneumatics as _pn
from softtwin.model.mechanics import FINGER_COLUMNS, PUMP_COLUMNS, PhysicalArrays

__all__ = [
    "PUMP_STATE",
    "FINGER_STATE",
    "PhysicalState",
    "physical_run",
    "physical_advance",
]

#: Names of the pump state's last axis.
PUMP_STATE = ("travel", "p_line", "rate_memory")
#: Names of the finger state's last axis.
FINGER_STATE = ("p_chamber", "theta", "omega", "z", "theta_v", "memory", "cyclic")

_local_flow = njit(cache=True)(_pn.local_flow)
_pressure_rate = njit(cache=True)(_pn.pressure_rate)
_motor_speed = njit(cache=True)(_pn.motor_speed)
_regulator_rate = njit(cache=True)(_pn.regulator_rate)
_bouc_wen = njit(cache=True)(_mat.bouc_wen_rate)
_maxwell = njit(cache=True)(_mat.maxwell_rate)
_memory = njit(cache=True)(_mat.memory_rate)
_torque = njit(cache=True)(_mat.material_torque)
_accel = njit(cache=True)(_mech.angular_acceleration)

(_REG, _AL, _VL, _TAU, _RATE, _PMAX, _STROKE, _STALL, _W0, _B) = range(len(PUMP_COLUMNS))
(
    _PUMP, _J, _TP, _KE, _C, _KH, _ZY, _SH, _KV, _TV, _VC, _DV, _G, _GL,
    _D1, _TS, _DC, _TF, _TM, _TR, _TMAX, _SC,
) = range(len(FINGER_COLUMNS))  # fmt: skip


@njit(cache=True)
def _sigma(v, ts, tv):
    """The speed-to-spread table at |v| (as :func:`softtwin.model.uncertainty.sigma_at`)."""
    v = abs(v)
    k = ts.size
    if k >= 2 and v < ts[0]:
        return max(tv[0] + (tv[1] - tv[0]) / (ts[1] - ts[0]) * (v - ts[0]), 0.0)
    if v <= ts[0]:
        return tv[0]
    if v >= ts[k - 1]:
        return tv[k - 1]
    i = 1
    while ts[i] < v:
        i += 1
    return tv[i - 1] + (tv[i] - tv[i - 1]) * (v - ts[i - 1]) / (ts[i] - ts[i - 1])


@njit(cache=True)
def _rhs(pp, fp, glob, ts, tk, tc, xi, ps, fs, u, cap, dps, dfs, st, sk, sc, hold):
    """Rates of one sample's state (pump (P, 3), finger (F, 7)) into dps[st], dfs[st]."""
    n, p_amb, t_mem = glob[0], glob[1], glob[2]
    n_p, n_f = pp.shape[0], fp.shape[0]
    for j in range(n_p):
        out = 0.0
        for i in range(n_f):
            if int(fp[i, _PUMP]) == j:
                out += fp[i, _G] * (ps[j, 1] - fs[i, 0])
        if pp[j, _REG] != 0.0:
            rate = 0.0
            slew = cap[j]
            if pp[j, _TAU] > 0:
                u_j = min(max(u[j], 0.0), pp[j, _PMAX])
                rate = _regulator_rate(u_j, ps[j, 1], pp[j, _TAU], pp[j, _RATE])
                slew = rate
            dps[st, j, 0] = 0.0
            dps[st, j, 1] = rate
            sig = abs(slew) / pp[j, _B]
        else:
            w = _motor_speed(u[j], ps[j, 1], pp[j, _AL], pp[j, _STALL], pp[j, _W0])
            if u[j] > 0:
                w = min(w, max(cap[j], 0.0))
            elif u[j] < 0:
                w = max(w, min(cap[j], 0.0))
            vol = pp[j, _VL] - pp[j, _AL] * ps[j, 0]
            q = _local_flow(out, ps[j, 1] + p_amb, p_amb, n)
            dps[st, j, 0] = w
            dps[st, j, 1] = _pressure_rate(ps[j, 1] + p_amb, vol, -q, -pp[j, _AL] * w, n)
            sig = abs(w)
        dps[st, j, 2] = sig * (sig - ps[j, 2]) / t_mem
        # the spreads at the pump's rate memory, shared by its fingers
        sk[j] = _sigma(ps[j, 2], ts, tk)
        sc[j] = _sigma(ps[j, 2], ts, tc)
    for i in range(n_f):
        j = int(fp[i, _PUMP])
        pc, th, om, z = fs[i, 0], fs[i, 1], fs[i, 2], fs[i, 3]
        thv, m, f = fs[i, 4], fs[i, 5], fs[i, 6]
        # no velocity into a stop the finger rests on (model.mechanics.stop_constraint)
        top = min(fp[i, _TMAX], hold[i])
        if th >= top:
            om = min(om, 0.0)
        if th <= 0.0:
            om = max(om, 0.0)
        kappa = 1.0 + sk[j] * fp[i, _SC] * xi[i, 0]
        c_s = fp[i, _C] * (1.0 + sc[j] * fp[i, _SC] * xi[i, 1])
        q = fp[i, _G] * (ps[j, 1] - pc) - fp[i, _GL] * pc
        q_c = _local_flow(q, pc + p_amb, p_amb, n)
        vol = fp[i, _VC] + fp[i, _DV] * th
        dfs[st, i, 0] = _pressure_rate(pc + p_amb, vol, q_c, fp[i, _DV] * om, n)
        # the Mullins factor and the cyclic part's aim share one exponential (the expressions
        # of model.material.mullins_factor and cyclic_rate, in their order)
        frac = 1.0 - np.exp(-max(m, 0.0) / fp[i, _TS])
        s = 1.0 - fp[i, _D1] * frac - f
        tq = _torque(th, z, thv, s * kappa, fp[i, _KE], fp[i, _KH], fp[i, _KV])
        dfs[st, i, 1] = om
        acc = _accel(pc, tq, om, fp[i, _J], fp[i, _TP], c_s)
        if om == 0.0:  # held on a stop while pushed into it (model.mechanics.held_acceleration)
            if th >= top:
                acc = min(acc, 0.0)
            if th <= 0.0:
                acc = max(acc, 0.0)
        dfs[st, i, 2] = acc
        dfs[st, i, 3] = _bouc_wen(z, om, fp[i, _ZY], fp[i, _SH])
        dfs[st, i, 4] = _maxwell(th, thv, fp[i, _TV])
        dfs[st, i, 5] = _memory(th, m, fp[i, _TM], fp[i, _TR])
        tr = fp[i, _TR]
        rec = f / max(tr, 1e-300) * (tr > 0)
        dfs[st, i, 6] = abs(om) * (fp[i, _DC] * frac - f) / fp[i, _TF] - rec


@njit(cache=True, nogil=True)
def physical_run(
    pp, fp, glob, tab, xi, ps, fs, u, goal, hold, dt, n_sub, record, th_rec, pc_rec, pl_rec,
    x_rec, spread, lo, hi,
):  # fmt: skip
    """Advance samples lo..hi-1 over every step of the command (in place).

    Parameters
    ----------
    pp, fp : ndarray
        Pump (P, 10) and finger (F, 22) parameters (:class:`PhysicalArrays`).
    glob : ndarray, (3,)
        Polytropic index, ambient pressure (kPa), rate-memory travel (rad).
    tab : ndarray, (3, K)
        Speeds (rad/s), relative stiffness and damping spreads.
    xi : ndarray, (S, F, 2)
        Standard normal draws.
    ps, fs : ndarray
        Pump (S, P, 3) and finger (S, F, 7) state.
    u, goal : ndarray, (1 or S, P, T)
        Command (rad/s or kPa) and travel goal (rad).
    hold : ndarray, (S, F)
        Upper stop, rad.
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step.
    record : bool
        Fill the records with the state at the start of every step.
    th_rec, pc_rec, pl_rec, x_rec : ndarray
        theta (S, F, T) rad, chamber (S, F, T) and line (S, P, T) pressure (kPa), motor
        travel (S, P, T) rad.
    spread : ndarray, (S,)
        Largest finger spread, rad, updated.
    lo, hi : int
        Sample range.
    """
    n_p, n_f = pp.shape[0], fp.shape[0]
    n_t = u.shape[2]
    h = dt / n_sub
    shared = u.shape[0] == 1
    k1p = np.empty((4, n_p, 3))
    k1f = np.empty((4, n_f, 7))
    tp = np.empty((n_p, 3))
    tf = np.empty((n_f, 7))
    uk = np.empty(n_p)
    cap = np.empty(n_p)
    ts, tk, tc = tab[0].copy(), tab[1].copy(), tab[2].copy()
    sk = np.empty(n_p)
    sc = np.empty(n_p)
    for s in range(lo, hi):
        row = 0 if shared else s
        p_s, f_s, x_s = ps[s], fs[s], xi[s]
        for k in range(n_t):
            if record:
                for i in range(n_f):
                    th_rec[s, i, k] = f_s[i, 1]
                    pc_rec[s, i, k] = f_s[i, 0]
                for j in range(n_p):
                    pl_rec[s, j, k] = p_s[j, 1]
                    x_rec[s, j, k] = p_s[j, 0]
            for j in range(n_p):
                uk[j] = u[row, j, k]
            for _ in range(n_sub):
                for j in range(n_p):
                    g = min(max(goal[row, j, k], 0.0), pp[j, _STROKE])
                    cap[j] = (g - p_s[j, 0]) / h
                    if pp[j, _REG] != 0.0 and pp[j, _TAU] <= 0:
                        # a regulator without lag: the substep's slew at its start, exact at
                        # the substep's end; cap carries the slew rate to the rate memory
                        aim = min(max(uk[j], 0.0), pp[j, _PMAX]) - p_s[j, 1]
                        if pp[j, _RATE] > 0:
                            aim = min(max(aim, -pp[j, _RATE] * h), pp[j, _RATE] * h)
                        p_s[j, 1] += aim
                        cap[j] = aim / h
                for st in range(4):
                    a = 0.0 if st == 0 else (h if st == 3 else h / 2)
                    for j in range(n_p):
                        for c in range(3):
                            tp[j, c] = p_s[j, c] + (a * k1p[st - 1, j, c] if st > 0 else 0.0)
                    for i in range(n_f):
                        for c in range(7):
                            tf[i, c] = f_s[i, c] + (a * k1f[st - 1, i, c] if st > 0 else 0.0)
                    _rhs(
                        pp, fp, glob, ts, tk, tc, x_s, tp, tf, uk, cap, k1p, k1f, st, sk, sc,
                        hold[s],
                    )  # fmt: skip
                for j in range(n_p):
                    for c in range(3):
                        p_s[j, c] += (
                            h
                            / 6
                            * (k1p[0, j, c] + 2 * k1p[1, j, c] + 2 * k1p[2, j, c] + k1p[3, j, c])
                        )
                    p_s[j, 0] = min(max(p_s[j, 0], 0.0), pp[j, _STROKE])
                lo_th, hi_th = np.inf, -np.inf
                for i in range(n_f):
                    for c in range(7):
                        f_s[i, c] += (
                            h
                            / 6
                            * (k1f[0, i, c] + 2 * k1f[1, i, c] + 2 * k1f[2, i, c] + k1f[3, i, c])
                        )
                    top = min(fp[i, _TMAX], hold[s, i])
                    th, om = f_s[i, 1], f_s[i, 2]
                    if th >= top and om > 0:
                        f_s[i, 2] = 0.0
                    elif th <= 0.0 and om < 0:
                        f_s[i, 2] = 0.0
                    f_s[i, 1] = min(max(th, 0.0), top)
                    lo_th = min(lo_th, f_s[i, 1])
                    hi_th = max(hi_th, f_s[i, 1])
                spread[s] = max(spread[s], hi_th - lo_th)


@dataclass
class PhysicalState:
    """State of a batch on the physical tier, advanced in place by :func:`physical_advance`.

    Attributes
    ----------
    pump : ndarray, (S, P, 3)
        Travel (rad), line pressure (kPa), rate memory (rad/s) (:data:`PUMP_STATE`).
    finger : ndarray, (S, F, 7)
        Chamber pressure (kPa), theta (rad), omega (rad/s), z (rad), theta_v (rad), strain
        memory (rad), cyclic softening (:data:`FINGER_STATE`).
    spread : ndarray, (S,)
        Largest finger spread so far, rad.
    """

    pump: np.ndarray
    finger: np.ndarray
    spread: np.ndarray

    @classmethod
    def initial(cls, n: int, arrays: PhysicalArrays) -> PhysicalState:
        """A fresh batch at rest: zero travel, ambient air, straight unsoftened fingers.

        Parameters
        ----------
        n : int
            Samples.
        arrays : PhysicalArrays
            The tier's parameters.

        Returns
        -------
        PhysicalState
        """
        return cls(
            np.zeros((n, arrays.n_pumps, 3)), np.zeros((n, arrays.n_fingers, 7)), np.zeros(n)
        )

    @property
    def theta(self) -> np.ndarray:
        """Angles (S, F), rad (a view)."""
        return self.finger[..., 1]


def _args(arrays: PhysicalArrays):
    glob = np.array([arrays.n, arrays.p_amb, arrays.travel_memory])
    tab = np.ascontiguousarray(
        np.stack([arrays.table_speed, arrays.table_sigma_k, arrays.table_sigma_c])
    )
    return np.ascontiguousarray(arrays.pump), np.ascontiguousarray(arrays.finger), glob, tab


def physical_advance(
    arrays: PhysicalArrays,
    xi: np.ndarray,
    state: PhysicalState,
    u: np.ndarray,
    goal: np.ndarray,
    dt: float,
    n_sub: int,
    *,
    hold: np.ndarray | None = None,
    record: bool = False,
    backend: str = "numba",
):
    """Advance a batch over T steps of a command (the physical tier's step API).

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters.
    xi : ndarray, (S, F, 2)
        Standard normal draws of the samples (zeros: the nominal twin).
    state : PhysicalState
        Advanced in place.
    u : ndarray, (1 or S, P, T)
        Motor speed, rad/s (syringe pumps) or set point, kPa (regulators), per step.
    goal : ndarray, (1 or S, P, T)
        Travel goal, rad: a syringe stops there.
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step (:func:`softtwin.model.mechanics.physical_substeps`).
    hold : ndarray, (S, F), optional
        Upper stop per sample and finger, rad (an object holding the finger); default none.
    record : bool, optional
        Return the records.
    backend : str, optional
        "numba" (compiled kernel) or "numpy" (reference).

    Returns
    -------
    theta, p_chamber, p_line, travel : ndarray or None
        With ``record``: (S, F, T) rad, (S, F, T) kPa, (S, P, T) kPa and (S, P, T) rad at the
        start of each step; else None.
    """
    n_s = state.pump.shape[0]
    u = np.asarray(u, dtype=float)
    goal = np.asarray(goal, dtype=float)
    lead = max(u.shape[0], goal.shape[0])
    u = np.ascontiguousarray(np.broadcast_to(u, (lead, *u.shape[1:])))
    goal = np.ascontiguousarray(np.broadcast_to(goal, (lead, *goal.shape[1:])))
    n_t = u.shape[2]
    if hold is None:
        hold = np.full((n_s, arrays.n_fingers), np.inf)
    hold = np.ascontiguousarray(np.broadcast_to(hold, (n_s, arrays.n_fingers)), dtype=float)
    xi = np.ascontiguousarray(xi, dtype=float)
    shape_t = n_t if record else 0
    rec = (
        np.zeros((n_s, arrays.n_fingers, shape_t)),
        np.zeros((n_s, arrays.n_fingers, shape_t)),
        np.zeros((n_s, arrays.n_pumps, shape_t)),
        np.zeros((n_s, arrays.n_pumps, shape_t)),
    )
    pp, fp, glob, tab = _args(arrays)
    if backend == "numpy":
        from softtwin.engine.physical_reference import physical_rollout_reference

        physical_rollout_reference(
            pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold, float(dt),
            int(n_sub), bool(record), rec, state.spread,
        )  # fmt: skip
    elif backend == "numba":

        def job(blk_lo: int, blk_hi: int) -> None:
            physical_run(
                pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold, float(dt),
                int(n_sub), bool(record), *rec, state.spread, blk_lo * BLOCK,
                min(blk_hi * BLOCK, n_s),
            )  # fmt: skip

        run_blocks(n_s, n_t, job)
    else:
        raise ValueError(f"backend={backend!r}: allowed: numba, numpy")
    return rec if record else (None, None, None, None)
