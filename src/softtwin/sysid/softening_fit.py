"""Softening (Mullins effect) from a long cyclic run: stiffness per cycle, then d_inf, N_c.

A trial with at least :data:`CYCLIC_MIN_CYCLES` inflations is a cyclic run. It must start on
a fresh gripper (no softening yet), the state the step trials are assumed to be logged in.

1. Stiffness per cycle, from the end of each hold (the last :data:`HOLD_TAIL` of it, where the
   finger has settled): the model's static balance s f(theta) = G p gives
   s_n = G p / f(theta) (:func:`softtwin.model.transfer.final_angle_linear` and
   :func:`softtwin.model.stiffness.restoring_curve`), p being the engine's pressure.
2. A first fit of s_n = K_i s(n) with s(N) = 1 - d_inf (1 - exp(-N / N_c)) on the cycle count
   of the cycles before the first long rest (K_i, the run's stiffness relative to the step
   trials' nominal finger, starts the nuisance wn below).
3. The final fit runs the whole cyclic run through the engine with the fingers' fitted
   parameters and fits d_inf, N_c (and the recovery rate 1 / tau_rec when the run holds a rest
   of at least :data:`REST_MIN` s) to the measured angles: the model that is simulated. A run
   is one sampled trial of the gripper, with its own draw of wn (paper eq. 5), so each finger's
   wn in the run (``wn_run_<i>``) and its shift of both damping ratios (``dzeta_run_<i>``) are
   fitted alongside, as nuisance parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from softtwin.engine.rollout import GripperState, advance
from softtwin.model.command import profile_inputs
from softtwin.model.params import GripperArrays
from softtwin.model.softening import softening_factor
from softtwin.model.stiffness import restoring_curve
from softtwin.model.transfer import final_angle_linear
from softtwin.sysid.fit import (
    LsqResult,
    TrialInput,
    batched_least_squares,
    candidate_arrays,
    delayed,
)

__all__ = ["CYCLIC_MIN_CYCLES", "REST_MIN", "SofteningFit", "fit_softening", "longest_rest"]

#: Inflations that make a trial a cyclic run.
CYCLIC_MIN_CYCLES = 5
#: Shortest rest (pump idle) that informs the recovery time constant, s.
REST_MIN = 20.0
#: Fraction of each hold averaged for the per-cycle stiffness.
HOLD_TAIL = 0.4


@dataclass
class SofteningFit:
    """Fitted softening law, the per-cycle stiffness and the engine fit's predictions.

    Parameters
    ----------
    lsq : LsqResult
        The engine fit: ``d_inf``, ``N_c`` (cycles), ``recovery_rate`` (1/s, when fitted), then
        each finger's ``wn_run_<f>`` (rad/s) and ``dzeta_run_<f>``.
    static : LsqResult or None
        The per-cycle fit: ``K_<f>`` per finger, ``d_inf``, ``N_c``; None with fewer than 5
        holds.
    cycles : list of dict
        Per hold and finger: ``trial``, ``finger``, ``cycle`` (cycles done), ``t`` (s),
        ``theta_hold`` (rad), ``pressure_hold`` (kPa), ``stiffness`` (relative) and its
        ``stiffness_se``, ``settled``, and from the engine fit ``n_eff``, ``model`` (the law's
        s(N_eff)) and ``model_run`` (times (wn_run / wn)^2).
    recovery_fitted : bool
        Whether the recovery rate was fitted (a rest of at least :data:`REST_MIN` s).
    longest_rest : float
        Longest stretch with the pump idle, s.
    predictions : list of tuple, optional
        Per cyclic run: its :class:`TrialInput`, the fingers fitted and their predicted
        angles (rad, shape (fingers, T)).
    notes : list of str, optional
        What the fit noticed (holds that had not settled).
    """

    lsq: LsqResult
    static: LsqResult | None
    cycles: list[dict]
    recovery_fitted: bool
    longest_rest: float
    predictions: list[tuple[TrialInput, tuple[int, ...], np.ndarray]] = field(
        repr=False, default_factory=list
    )
    notes: list[str] = field(default_factory=list)

    @property
    def d_inf(self) -> float:
        """Fitted stiffness lost after many cycles, a fraction."""
        return self.lsq.value("d_inf")

    @property
    def n_c(self) -> float:
        """Fitted cycle constant of the softening, cycles."""
        return self.lsq.value("N_c")

    @property
    def n_cycles(self) -> int:
        """Most load-unload cycles completed before a hold of the run(s)."""
        return max((c["cycle"] for c in self.cycles), default=0)

    def loss(self) -> tuple[float, float]:
        """Stiffness lost by the fitted law over the run, 1 - s(n_cycles), and its standard
        error (delta method on the fit's covariance; defined even when d_inf and N_c are not
        separately determined)."""
        d, nc, n = self.d_inf, self.n_c, float(self.n_cycles)
        e = np.exp(-n / nc)
        grad = np.zeros(self.lsq.x.size)
        grad[0] = 1.0 - e
        grad[1] = -d * e * n / nc**2
        var = float(grad @ self.lsq.cov @ grad)
        return float(d * (1.0 - e)), float(np.sqrt(max(var, 0.0)))

    def to_dict(self) -> dict:
        """Return the fit as a JSON-ready dict (names, values, 95% intervals, cycles)."""
        out = {
            "names": self.lsq.names,
            "values": self.lsq.x.tolist(),
            "ci95": [[float(a), float(b)] for a, b in zip(self.lsq.low, self.lsq.high)],
            "longest_rest_s": self.longest_rest,
            "recovery_fitted": self.recovery_fitted,
            "cycles": self.cycles,
        }
        if self.static is not None:
            out["per_cycle_fit"] = {
                "names": self.static.names,
                "values": self.static.x.tolist(),
                "ci95": [[float(a), float(b)] for a, b in zip(self.static.low, self.static.high)],
            }
        return out


def longest_rest(inp: TrialInput) -> float:
    """Return the longest stretch with the pump idle.

    Parameters
    ----------
    inp : TrialInput
        The trial.

    Returns
    -------
    float
        Seconds.
    """
    idle = inp.w_samples == 0
    best = run = 0
    for flag in idle:
        run = run + 1 if flag else 0
        best = max(best, run)
    return best * inp.trial.sample_interval


def _first_long_rest(inp: TrialInput) -> float:
    """Start time (s) of the first idle stretch of at least :data:`REST_MIN` s, or inf."""
    need = int(np.ceil(REST_MIN / inp.trial.sample_interval))
    run = 0
    for k, flag in enumerate(inp.w_samples == 0):
        run = run + 1 if flag else 0
        if run >= need:
            return float(inp.t[k - run + 1])
    return float("inf")


def _holds(inp: TrialInput) -> list[tuple[int, int]]:
    """Sample ranges of the settled end of each hold (after an inflation, before the next
    motion)."""
    w = inp.w_samples
    out = []
    k, n = 0, w.size
    while k < n:
        if w[k] > 0:
            e = k
            while e < n and w[e] > 0:
                e += 1
            s = e
            while s < n and w[s] == 0:
                s += 1
            if s - e >= 4:
                lo = e + int((1 - HOLD_TAIL) * (s - e))
                out.append((lo, s))
            k = s
        else:
            k += 1
    return out


def _arrays(
    base: GripperArrays, fingers, finger_values, law, wn_run=None, dzeta=None
) -> GripperArrays:
    """Engine arrays of ``fingers`` under the softening ``law`` (d_inf, N_c, 1/tau_rec).

    ``wn_run`` and ``dzeta`` (one per finger) are the run's own draw, as in a sampled trial of
    the twin: stiffness and damping use wn_run while the pressure input keeps wn_nom^2 G, and
    both damping ratios are shifted by dzeta (one draw serves loading and unloading).
    """
    vals = [finger_values[f] for f in fingers]
    wn_nom = np.array([v["wn"] for v in vals])
    wn = wn_nom if wn_run is None else np.asarray(wn_run, dtype=float)
    dz = np.zeros(len(vals)) if dzeta is None else np.asarray(dzeta, dtype=float)
    cand = {
        "wn": wn,
        "zeta_load": np.maximum(np.array([v["zeta_load"] for v in vals]) + dz, 1e-3),
        "zeta_unload": np.maximum(np.array([v["zeta_unload"] for v in vals]) + dz, 1e-3),
        "gain": np.array([v["G"] for v in vals]) * wn_nom**2 / wn**2,
        "k2": np.array([v["k2"] for v in vals]),
        "k3": np.array([v["k3"] for v in vals]),
    }
    a = candidate_arrays(base, cand)
    d_inf, n_c, rate = law
    return replace(a, d_inf=float(d_inf), n_c=float(n_c), inv_tau_rec=float(rate))


def _run(inp: TrialInput, arrays: GripperArrays, stops=()):
    """Engine run: angles (F, n+1), pressure (n+1,), and (cycles, n_eff) at the grid steps
    ``stops`` (increasing)."""
    w, goal = profile_inputs(arrays, inp.w[None, :])
    n = arrays.n_fingers
    state = GripperState.initial(1, arrays)
    xi = np.zeros((1, n, 2))
    edges = [0] + [int(s) for s in stops] + [inp.n_steps]
    th_parts, p_parts, marks = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            th, p, _, _ = advance(
                arrays,
                xi,
                state,
                w[None, :, a:b],
                goal[None, :, a:b],
                inp.dt,
                inp.substeps,
                record=True,
            )
            th_parts.append(th[0])
            p_parts.append(p[0, 0])
        marks.append((state.cycles[0].copy(), state.n_eff[0].copy()))
    theta = np.concatenate(th_parts + [state.theta[0][:, None]], axis=1)
    pressure = np.concatenate(p_parts + [state.pressure[0]])
    return theta, pressure, marks[:-1]


def fit_softening(
    inputs: list[TrialInput],
    bases: list[GripperArrays],
    finger_values: dict[int, dict],
    prior_law: tuple[float, float, float],
) -> SofteningFit | None:
    """Fit the softening law to cyclic runs (the steps of the module docstring).

    Parameters
    ----------
    inputs : list of TrialInput
        The cyclic runs, each starting on a fresh gripper.
    bases : list of GripperArrays
        The engine arrays of each run's pump (:func:`.fit.pump_arrays`).
    finger_values : dict of int to dict
        Per fitted finger: ``wn`` (rad/s), ``zeta_load``, ``zeta_unload``, ``G`` (rad/kPa, for
        the B of ``bases``), ``k2`` (1/rad), ``k3`` (1/rad^2) and ``delay`` (s).
    prior_law : tuple of float
        The prior's (d_inf, N_c in cycles, 1 / tau_rec in 1/s): the start, and the law of the
        runs that find the cycle counts.

    Returns
    -------
    SofteningFit or None
        None when no logged finger has fitted values.
    """
    runs = []
    for inp, base in zip(inputs, bases):
        fingers = tuple(f for f in inp.trial.fingers if f in finger_values)
        if fingers:
            runs.append((inp, base, fingers))
    if not runs:
        return None
    # 1. per-cycle stiffness
    cycles: list[dict] = []
    rows = []  # (cycle count, finger position, stiffness)
    finger_list = sorted({f for _, _, fs in runs for f in fs})
    for inp, base, fingers in runs:
        holds = _holds(inp)
        first_rest = _first_long_rest(inp)
        arrays = _arrays(base, fingers, finger_values, prior_law)
        stops = [min(int(round(inp.t[lo] / inp.dt)), inp.n_steps) for lo, _ in holds]
        _, pressure, marks = _run(inp, arrays, sorted(set(stops)))
        mark_at = dict(zip(sorted(set(stops)), marks))
        for (lo, hi), stop in zip(holds, stops):
            p_hold = float(np.mean(np.interp(inp.t[lo:hi], inp.grid, pressure)))
            count = mark_at[stop][0]
            for a, f in enumerate(fingers):
                window = np.asarray(inp.trial.theta_of(f)[lo:hi])
                th = float(np.mean(window))
                if th <= 0:
                    continue
                half = window.size // 2
                drift = abs(float(window[half:].mean() - window[:half].mean()))
                noise = _noise(np.asarray(inp.trial.theta_of(f)))
                settled = drift <= 3.0 * noise + 1e-3 * th
                static = final_angle_linear(arrays, p_hold, arrays.wn_nom)[a]
                s_hat = float(static / restoring_curve(th, arrays.k2[a], arrays.k3[a]))
                if inp.t[lo] < first_rest:  # the count is the effective N before any rest
                    rows.append((int(count[a]), finger_list.index(f), s_hat))
                # standard error from the sensor noise of the averaged angle (slope of f near 1)
                se = s_hat * noise / math.sqrt(window.size) / th
                cycles.append(
                    {
                        "trial": inp.trial.label,
                        "finger": f,
                        "cycle": int(count[a]),
                        "t": float(inp.t[lo]),
                        "theta_hold": th,
                        "pressure_hold": p_hold,
                        "stiffness": s_hat,
                        "stiffness_se": se,
                        "settled": bool(settled),
                    }
                )
    static = _static_fit(rows, len(finger_list), finger_list) if len(rows) >= 5 else None
    # 2. engine fit
    rest = max(longest_rest(inp) for inp, _, _ in runs)
    recovery = rest >= REST_MIN
    if static is not None:
        d0, nc0 = static.value("d_inf"), static.value("N_c")
    else:
        d0, nc0 = max(prior_law[0], 0.05), prior_law[1]
    n_law = 3 if recovery else 2
    names = ["d_inf", "N_c"] + (["recovery_rate"] if recovery else [])
    n_f = len(finger_list)
    names += [f"wn_run_{f}" for f in finger_list] + [f"dzeta_run_{f}" for f in finger_list]
    wn0 = [finger_values[f]["wn"] for f in finger_list]
    if static is not None:  # a run's stiffness K_i = (wn_run / wn_nom)^2 at N = 0
        wn0 = [w * float(np.sqrt(static.value(f"K_{f}"))) for w, f in zip(wn0, finger_list)]
    z_lo = [
        -min(finger_values[f]["zeta_load"], finger_values[f]["zeta_unload"]) * 0.9
        for f in finger_list
    ]
    x0 = [min(max(d0, 0.01), 0.9), min(max(nc0, 0.5), 1e3)] + ([1.0 / rest] if recovery else [])
    x0 += wn0 + [0.0] * n_f
    lb = np.array([0.0, 0.1] + ([0.0] if recovery else []) + [w / 3 for w in wn0] + z_lo)
    ub = np.array([0.95, 1e4] + ([1.0] if recovery else []) + [w * 3 for w in wn0] + [2.0] * n_f)
    scale = np.array([0.1, max(x0[1], 1.0)] + ([x0[2]] if recovery else []) + wn0 + [0.1] * n_f)
    y = np.concatenate([inp.trial.theta_of(f) for inp, _, fs in runs for f in fs])
    delays = {f: finger_values[f]["delay"] for f in finger_list}

    def law_of(row):
        return (row[0], row[1], row[2] if recovery else 0.0)

    def wn_of(row, fingers):
        return [row[n_law + finger_list.index(f)] for f in fingers]

    def dz_of(row, fingers):
        return [row[n_law + n_f + finger_list.index(f)] for f in fingers]

    def model(X):
        out = np.empty((X.shape[0], y.size))
        for r, row in enumerate(X):
            parts = []
            for inp, base, fingers in runs:
                arrays = _arrays(
                    base,
                    fingers,
                    finger_values,
                    law_of(row),
                    wn_of(row, fingers),
                    dz_of(row, fingers),
                )
                theta, _, _ = _run(inp, arrays)
                parts.append(delayed(inp, theta, [delays[f] for f in fingers]).ravel())
            out[r] = np.concatenate(parts)
        return out

    noise = float(np.median([_noise(inp.trial.theta_of(f)) for inp, _, fs in runs for f in fs]))
    lsq = batched_least_squares(
        model, y, np.array(x0), lb, ub, names, x_scale=scale, f_scale=max(3 * noise, 1e-4)
    )
    law = law_of(lsq.x)
    preds = []
    for inp, base, fingers in runs:
        arrays = _arrays(
            base, fingers, finger_values, law, wn_of(lsq.x, fingers), dz_of(lsq.x, fingers)
        )
        holds = _holds(inp)
        stops = sorted({min(int(round(inp.t[lo] / inp.dt)), inp.n_steps) for lo, _ in holds})
        theta, _, marks = _run(inp, arrays, stops)
        preds.append((inp, fingers, delayed(inp, theta, [delays[f] for f in fingers])))
        n_eff_at = {s: m[1] for s, m in zip(stops, marks)}
        for c in cycles:
            if c["trial"] != inp.trial.label:
                continue
            stop = min(int(round(c["t"] / inp.dt)), inp.n_steps)
            a = fingers.index(c["finger"])
            n_eff = float(n_eff_at[stop][a])
            c["n_eff"] = n_eff
            c["model"] = float(softening_factor(n_eff, law[0], law[1]))
            k_run = (wn_of(lsq.x, [c["finger"]])[0] / finger_values[c["finger"]]["wn"]) ** 2
            c["model_run"] = c["model"] * k_run  # what the hold estimate measures
    notes = []
    unsettled = sum(1 for c in cycles if not c["settled"])
    if cycles and unsettled > len(cycles) // 2:
        notes.append(
            f"{unsettled} of {len(cycles)} holds of the cyclic run had not settled: the "
            f"per-cycle stiffness from the holds is approximate (the law itself comes "
            f"from the engine fit of the whole run)"
        )
    return SofteningFit(lsq, static, cycles, recovery, rest, preds, notes)


def _noise(y: np.ndarray) -> float:
    from softtwin.sysid.fit import noise_level

    return noise_level(y)


def _static_fit(rows, n_f: int, finger_list) -> LsqResult | None:
    counts = np.array([r[0] for r in rows], dtype=float)
    pos = np.array([r[1] for r in rows])
    s_hat = np.array([r[2] for r in rows])
    if np.ptp(counts) < 3:
        return None
    k0 = np.array(
        [
            np.mean(s_hat[(pos == a) & (counts == counts[pos == a].min())])
            if np.any(pos == a)
            else 1.0
            for a in range(n_f)
        ]
    )
    rel = s_hat / k0[pos]
    d0 = float(np.clip(1.0 - rel.min(), 0.01, 0.9))
    nc0 = float(max(np.ptp(counts) / 3.0, 0.5))
    names = [f"K_{f}" for f in finger_list] + ["d_inf", "N_c"]

    def model(X):
        K = X[:, :n_f]
        d, nc = X[:, n_f], X[:, n_f + 1]
        return K[:, pos] * softening_factor(counts[None, :], d[:, None], nc[:, None])

    x0 = np.concatenate([k0, [d0, nc0]])
    lb = np.concatenate([np.full(n_f, 0.2), [0.0, 0.1]])
    ub = np.concatenate([np.full(n_f, 5.0), [0.95, 1e4]])
    scale = np.concatenate([np.ones(n_f), [0.1, nc0]])
    noise = float(np.std(np.diff(s_hat))) / np.sqrt(2) if s_hat.size > 2 else 0.01
    return batched_least_squares(
        model, s_hat, x0, lb, ub, names, x_scale=scale, f_scale=max(3 * noise, 1e-4)
    )
