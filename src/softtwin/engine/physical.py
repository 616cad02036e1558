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

(_REG, _AL, _VL, _TAU, _RATE, _PMAX, _STROKE, _STALL, _W0, _B) = range(len(PUMP_COLUMNS))
(
    _PUMP, _J, _TP, _KE, _C, _KH, _ZY, _SH, _KV, _TV, _VC, _DV, _G, _GL,
    _D1, _TS, _DC, _TF, _TM, _TR, _TMAX, _SC,
) = range(len(FINGER_COLUMNS))  # fmt: skip


#: Largest relative step from an anchor at which :func:`_inv_root` uses its series.
ROOT_REACH = 0.005
#: Largest step from an anchor (in units of the strain scale) at which :func:`_decay` uses
#: its series.
DECAY_REACH = 0.02
#: Degree of both series: at their reach the first term left out is below 3e-16 of the value
#: (|binomial coefficient| <= 1 for n >= 1: 0.005^7; 0.02^7 / 7!).
SERIES_DEGREE = 6


@njit(cache=True)
def _root_series(n):
    """Coefficients of (1 + d)^(-1/n) in powers of d (binomial series), lowest first."""
    c = np.empty(SERIES_DEGREE + 1)
    c[0] = 1.0
    for k in range(1, SERIES_DEGREE + 1):
        c[k] = c[k - 1] * (-1.0 / n - (k - 1)) / k
    return c


@njit(cache=True)
def _decay_series():
    """Coefficients of exp(-d) in powers of d, lowest first."""
    c = np.empty(SERIES_DEGREE + 1)
    c[0] = 1.0
    for k in range(1, SERIES_DEGREE + 1):
        c[k] = -c[k - 1] / k
    return c


@njit(cache=True, inline="always")
def _horner(c, d):
    s = c[SERIES_DEGREE]
    for m in range(SERIES_DEGREE - 1, -1, -1):
        s = s * d + c[m]
    return s


@njit(cache=True, inline="always")
def _inv_root(p_abs, p_amb, n, coef, anchor, k):
    """(p_amb / p)^(1/n) with p = max(p_abs, ABS_FLOOR), the density factor of
    :func:`softtwin.model.pneumatics.local_flow`.

    Near the anchor pair (p_c, r_c) in ``anchor[k]`` (an exact value of the same expression)
    it is r_c (1 + d)^(-1/n), d = p / p_c - 1, by its binomial series; farther than
    :data:`ROOT_REACH` it is evaluated with exp and log and becomes the anchor. The series
    is exact to about 3e-16 of the value, so the kernel follows the reference's expression
    while calling exp and log only where the pressure has moved (a few times per transient).
    """
    p = max(p_abs, _pn.ABS_FLOOR)
    d = p / anchor[k, 0] - 1.0
    if abs(d) <= ROOT_REACH:
        return anchor[k, 1] * _horner(coef, d)
    r = np.exp(np.log(p_amb / p) / n)
    anchor[k, 0] = p
    anchor[k, 1] = r
    return r


@njit(cache=True, inline="always")
def _decay(m, scale, inv_scale, coef, anchor, k):
    """exp(-max(m, 0) / scale), the strain term of the Mullins factor, as :func:`_inv_root`:
    e_c exp(-(m - m_c) / scale) by its Taylor series within :data:`DECAY_REACH` of the
    anchor (m_c, e_c), else exactly (and m becomes the anchor)."""
    m = max(m, 0.0)
    d = (m - anchor[k, 0]) * inv_scale
    if abs(d) <= DECAY_REACH:
        return anchor[k, 1] * _horner(coef, d)
    e = np.exp(-m / scale)
    anchor[k, 0] = m
    anchor[k, 1] = e
    return e


@njit(cache=True, inline="always")
def _sigma2(v, ts, tk, tc):
    """Both spreads of the speed-to-spread table at |v| (as
    :func:`softtwin.model.uncertainty.sigma_at`): stiffness and damping."""
    v = abs(v)
    k = ts.size
    if k >= 2 and v < ts[0]:
        t = (v - ts[0]) / (ts[1] - ts[0])
        return max(tk[0] + (tk[1] - tk[0]) * t, 0.0), max(tc[0] + (tc[1] - tc[0]) * t, 0.0)
    if v <= ts[0]:
        return tk[0], tc[0]
    if v >= ts[k - 1]:
        return tk[k - 1], tc[k - 1]
    i = 1
    while ts[i] < v:
        i += 1
    t = (v - ts[i - 1]) / (ts[i] - ts[i - 1])
    return tk[i - 1] + (tk[i] - tk[i - 1]) * t, tc[i - 1] + (tc[i] - tc[i - 1]) * t


@njit(cache=True)
def _reciprocals(fp):
    """Per-finger reciprocals of the rates' time and angle scales (divisions hoisted out of
    the steps): 1/J, beta = share/z_y, gamma = (1-share)/z_y, 1/tau_v, 1/tau_m, 1/Theta_f,
    1/tau_rec (0 without recovery), 1/theta_s."""
    n_f = fp.shape[0]
    fd = np.empty((n_f, 8))
    for i in range(n_f):
        zy, share, tr = fp[i, _ZY], fp[i, _SH], fp[i, _TR]
        fd[i, 0] = 1.0 / fp[i, _J]
        fd[i, 1] = share / zy
        fd[i, 2] = (1.0 - share) / zy
        fd[i, 3] = 1.0 / fp[i, _TV]
        fd[i, 4] = 1.0 / fp[i, _TM]
        fd[i, 5] = 1.0 / fp[i, _TF]
        fd[i, 6] = 1.0 / tr if tr > 0 else 0.0
        fd[i, 7] = 1.0 / fp[i, _TS]
    return fd


#: Samples integrated together (interleaved, so that their independent chains overlap).
LANES = 8


@njit(cache=True, inline="always")
def _rhs(pp, fp, fd, pidx, glob, ts, tk, tc, xi, ps, fs, u, cap, dps, dfs, st, sk, sc, top, gain,
         rc, dc, anc, nl, rr, ee):  # fmt: skip
    """Rates of the first ``nl`` lanes' states (pump (P, 3, L), finger (F, 7, L)) into
    dps[st], dfs[st].

    ``fd`` holds per-finger reciprocals (:func:`_reciprocals`), ``top`` (F, L) each finger's
    upper stop, ``gain`` (L, F) each finger's factor on its torque scale T_p, ``rc``/``dc`` the
    series coefficients and ``anc`` (L, ...) each lane's anchors of the density factors (pumps,
    then fingers) and of the Mullins terms (after them); ``rr``, ``ee`` (L,) are scratch.
    """
    n, p_amb, t_mem = glob[0], glob[1], glob[2]
    n_p, n_f = pp.shape[0], fp.shape[0]
    for j in range(n_p):
        reg = pp[j, _REG] != 0.0
        for ln in range(nl):
            pl = ps[j, 1, ln]
            if reg:
                rate = 0.0
                slew = cap[j, ln]
                if pp[j, _TAU] > 0:
                    u_j = min(max(u[j, ln], 0.0), pp[j, _PMAX])
                    rate = (u_j - pl) / pp[j, _TAU]
                    lim = pp[j, _RATE]
                    if lim > 0:
                        rate = min(max(rate, -lim), lim)
                    slew = rate
                dps[st, j, 0, ln] = 0.0
                dps[st, j, 1, ln] = rate
                sig = abs(slew) / pp[j, _B]
            else:
                out = 0.0
                for i in range(n_f):
                    if pidx[i] == j:
                        out += fp[i, _G] * (pl - fs[i, 0, ln])
                uj = u[j, ln]
                # motor speed under the air's load (model.pneumatics.motor_speed)
                direction = 1.0 if uj > 0 else (-1.0 if uj < 0 else 0.0)
                load = 1e3 * pl * pp[j, _AL] * direction
                limit = pp[j, _W0] * max(1.0 - load / pp[j, _STALL], 0.0)
                w = direction * min(abs(uj), limit)
                if uj > 0:
                    w = min(w, max(cap[j, ln], 0.0))
                elif uj < 0:
                    w = max(w, min(cap[j, ln], 0.0))
                vol = pp[j, _VL] - pp[j, _AL] * ps[j, 0, ln]
                p_abs = pl + p_amb
                q = out * _inv_root(p_abs, p_amb, n, rc, anc[ln], j)
                dps[st, j, 0, ln] = w
                dps[st, j, 1, ln] = n * max(p_abs, _pn.ABS_FLOOR) * (-q + pp[j, _AL] * w) / vol
                sig = abs(w)
            dps[st, j, 2, ln] = sig * (sig - ps[j, 2, ln]) / t_mem
            # the spreads at the pump's rate memory, shared by its fingers
            sk[j, ln], sc[j, ln] = _sigma2(ps[j, 2, ln], ts, tk, tc)
    for i in range(n_f):
        j = pidx[i]
        # the two factors with a series first (exp and log only where a lane is far from its
        # anchor), so that the arithmetic after them runs over the lanes without branches
        for ln in range(nl):
            rr[ln] = _inv_root(fs[i, 0, ln] + p_amb, p_amb, n, rc, anc[ln], n_p + i)
            ee[ln] = _decay(fs[i, 5, ln], fp[i, _TS], fd[i, 7], dc, anc[ln], n_p + n_f + i)
        sci, g_i, gl_i, vc, dv = fp[i, _SC], fp[i, _G], fp[i, _GL], fp[i, _VC], fp[i, _DV]
        c_i, d1, dci, tpk = fp[i, _C], fp[i, _D1], fp[i, _DC], fp[i, _TP]
        ke, kh, kv = fp[i, _KE], fp[i, _KH], fp[i, _KV]
        inv_j, beta, gamma = fd[i, 0], fd[i, 1], fd[i, 2]
        inv_tv, inv_tm, inv_tf, inv_tr = fd[i, 3], fd[i, 4], fd[i, 5], fd[i, 6]
        for ln in range(nl):
            pc, th, om, z = fs[i, 0, ln], fs[i, 1, ln], fs[i, 2, ln], fs[i, 3, ln]
            thv, m, f = fs[i, 4, ln], fs[i, 5, ln], fs[i, 6, ln]
            # no velocity into a stop the finger rests on (model.mechanics.stop_constraint)
            tp_i = top[i, ln]
            up = th >= tp_i
            down = th <= 0.0
            om = min(om, 0.0) if up else om
            om = max(om, 0.0) if down else om
            kappa = 1.0 + sk[j, ln] * sci * xi[ln, i, 0]
            c_s = c_i * (1.0 + sc[j, ln] * sci * xi[ln, i, 1])
            q = g_i * (ps[j, 1, ln] - pc) - gl_i * pc
            p_abs = pc + p_amb
            q_c = q * rr[ln]
            vol = vc + dv * th
            dfs[st, i, 0, ln] = n * max(p_abs, _pn.ABS_FLOOR) * (q_c - dv * om) / vol
            # the Mullins factor and the cyclic part's aim share one exponential (the
            # expressions of model.material.mullins_factor and cyclic_rate, in their order)
            frac = 1.0 - ee[ln]
            s = (1.0 - d1 * frac - f) * kappa
            tq = s * (ke * th + kh * z + kv * (th - thv))
            dfs[st, i, 1, ln] = om
            acc = (tpk * gain[ln, i] * pc - tq - c_s * om) * inv_j
            # held on a stop while pushed into it (model.mechanics.held_acceleration)
            rest = om == 0.0
            acc = min(acc, 0.0) if (rest and up) else acc
            acc = max(acc, 0.0) if (rest and down) else acc
            dfs[st, i, 2, ln] = acc
            dfs[st, i, 3, ln] = om - (beta * abs(om) * z + gamma * om * abs(z))
            dfs[st, i, 4, ln] = (th - thv) * inv_tv
            gap = th - m
            dfs[st, i, 5, ln] = max(gap, 0.0) * inv_tm + min(gap, 0.0) * inv_tr
            dfs[st, i, 6, ln] = abs(om) * (dci * frac - f) * inv_tf - f * inv_tr


@njit(cache=True, nogil=True)
def physical_run(
    pp, fp, glob, tab, xi, ps, fs, u, goal, hold, gain, dt, n_sub, record, th_rec, pc_rec,
    pl_rec, x_rec, spread, lo, hi,
):  # fmt: skip
    """Advance samples lo..hi-1 over every step of the command (in place).

    :data:`LANES` samples at a time are integrated side by side, each on its own numbers (the
    lanes only interleave independent work), so a sample's result does not depend on its
    neighbours, the range or the split.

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
    gain : ndarray, (S, F)
        Factor on each finger's torque scale T_p (the between-session gain draw; 1: nominal).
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
    L = LANES
    kp = np.empty((4, n_p, 3, L))
    kf = np.empty((4, n_f, 7, L))
    yp = np.empty((n_p, 3, L))
    yf = np.empty((n_f, 7, L))
    tp = np.empty((n_p, 3, L))
    tf = np.empty((n_f, 7, L))
    uk = np.empty((n_p, L))
    gk = np.empty((n_p, L))
    cap = np.empty((n_p, L))
    top = np.empty((n_f, L))
    xl = np.empty((L, n_f, 2))
    gl = np.empty((L, n_f))
    wide = np.empty(L)
    pidx = np.empty(n_f, dtype=np.int64)
    for i in range(n_f):
        pidx[i] = int(fp[i, _PUMP])
    fd = _reciprocals(fp)
    ts, tk, tc = tab[0].copy(), tab[1].copy(), tab[2].copy()
    sk = np.empty((n_p, L))
    sc = np.empty((n_p, L))
    rc = _root_series(glob[0])
    dc = _decay_series()
    anc = np.empty((L, n_p + 2 * n_f, 2))
    rows = np.empty(L, dtype=np.int64)
    rr = np.empty(L)
    ee = np.empty(L)
    for s0 in range(lo, hi, L):
        nl = min(L, hi - s0)
        # every sample starts without anchors, so its numbers do not depend on the others
        anc[:, :, 0] = -1.0
        anc[:, :, 1] = 0.0
        anc[:, n_p + n_f :, 0] = -np.inf
        for ln in range(nl):
            s = s0 + ln
            rows[ln] = 0 if shared else s
            for i in range(n_f):
                xl[ln, i, 0] = xi[s, i, 0]
                xl[ln, i, 1] = xi[s, i, 1]
                gl[ln, i] = gain[s, i]
                top[i, ln] = min(fp[i, _TMAX], hold[s, i])
                for c in range(7):
                    yf[i, c, ln] = fs[s, i, c]
            for j in range(n_p):
                for c in range(3):
                    yp[j, c, ln] = ps[s, j, c]
            wide[ln] = spread[s]
        for k in range(n_t):
            if record:
                for ln in range(nl):
                    s = s0 + ln
                    for i in range(n_f):
                        th_rec[s, i, k] = yf[i, 1, ln]
                        pc_rec[s, i, k] = yf[i, 0, ln]
                    for j in range(n_p):
                        pl_rec[s, j, k] = yp[j, 1, ln]
                        x_rec[s, j, k] = yp[j, 0, ln]
            for j in range(n_p):
                for ln in range(nl):
                    uk[j, ln] = u[rows[ln], j, k]
                    gk[j, ln] = min(max(goal[rows[ln], j, k], 0.0), pp[j, _STROKE])
            for _ in range(n_sub):
                for j in range(n_p):
                    no_lag = pp[j, _REG] != 0.0 and pp[j, _TAU] <= 0
                    for ln in range(nl):
                        cap[j, ln] = (gk[j, ln] - yp[j, 0, ln]) / h
                        if no_lag:
                            # a regulator without lag: the substep's slew at its start, exact
                            # at the substep's end; cap carries the slew rate to the rate memory
                            aim = min(max(uk[j, ln], 0.0), pp[j, _PMAX]) - yp[j, 1, ln]
                            if pp[j, _RATE] > 0:
                                aim = min(max(aim, -pp[j, _RATE] * h), pp[j, _RATE] * h)
                            yp[j, 1, ln] += aim
                            cap[j, ln] = aim / h
                for st in range(4):
                    if st == 0:
                        _rhs(
                            pp, fp, fd, pidx, glob, ts, tk, tc, xl, yp, yf, uk, cap, kp, kf, st,
                            sk, sc, top, gl, rc, dc, anc, nl, rr, ee,
                        )  # fmt: skip
                        continue
                    a = h if st == 3 else h / 2
                    for j in range(n_p):
                        for c in range(3):
                            for ln in range(nl):
                                tp[j, c, ln] = yp[j, c, ln] + a * kp[st - 1, j, c, ln]
                    for i in range(n_f):
                        for c in range(7):
                            for ln in range(nl):
                                tf[i, c, ln] = yf[i, c, ln] + a * kf[st - 1, i, c, ln]
                    _rhs(
                        pp, fp, fd, pidx, glob, ts, tk, tc, xl, tp, tf, uk, cap, kp, kf, st, sk,
                        sc, top, gl, rc, dc, anc, nl, rr, ee,
                    )  # fmt: skip
                for j in range(n_p):
                    for c in range(3):
                        for ln in range(nl):
                            yp[j, c, ln] += h / 6 * (
                                kp[0, j, c, ln] + 2 * kp[1, j, c, ln] + 2 * kp[2, j, c, ln]
                                + kp[3, j, c, ln]
                            )  # fmt: skip
                    for ln in range(nl):
                        yp[j, 0, ln] = min(max(yp[j, 0, ln], 0.0), pp[j, _STROKE])
                for ln in range(nl):
                    lo_th, hi_th = np.inf, -np.inf
                    for i in range(n_f):
                        for c in range(7):
                            yf[i, c, ln] += h / 6 * (
                                kf[0, i, c, ln] + 2 * kf[1, i, c, ln] + 2 * kf[2, i, c, ln]
                                + kf[3, i, c, ln]
                            )  # fmt: skip
                        th, om = yf[i, 1, ln], yf[i, 2, ln]
                        if th >= top[i, ln] and om > 0:
                            yf[i, 2, ln] = 0.0
                        elif th <= 0.0 and om < 0:
                            yf[i, 2, ln] = 0.0
                        yf[i, 1, ln] = min(max(th, 0.0), top[i, ln])
                        lo_th = min(lo_th, yf[i, 1, ln])
                        hi_th = max(hi_th, yf[i, 1, ln])
                    wide[ln] = max(wide[ln], hi_th - lo_th)
        for ln in range(nl):
            s = s0 + ln
            spread[s] = wide[ln]
            for j in range(n_p):
                for c in range(3):
                    ps[s, j, c] = yp[j, c, ln]
            for i in range(n_f):
                for c in range(7):
                    fs[s, i, c] = yf[i, c, ln]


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
    gain: np.ndarray | None = None,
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
    gain : ndarray, (S, F), optional
        Factor on each finger's torque scale T_p per sample (the between-session gain draw of
        ``uncertainty.sigma_gain``); default 1.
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
    if gain is None:
        gain = np.ones((n_s, arrays.n_fingers))
    gain = np.ascontiguousarray(np.broadcast_to(gain, (n_s, arrays.n_fingers)), dtype=float)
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
            pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold, gain, float(dt),
            int(n_sub), bool(record), rec, state.spread,
        )  # fmt: skip
    elif backend == "numba":

        def job(blk_lo: int, blk_hi: int) -> None:
            physical_run(
                pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold, gain,
                float(dt), int(n_sub), bool(record), *rec, state.spread, blk_lo * BLOCK,
                min(blk_hi * BLOCK, n_s),
            )  # fmt: skip

        run_blocks(n_s, n_t, job)
    else:
        raise ValueError(f"backend={backend!r}: allowed: numba, numpy")
    return rec if record else (None, None, None, None)
