"""Plain numpy reference of the physical tier's rollout (the compiled kernel's oracle).

Vectorised over samples; the same equations, substeps, caps and stops as
:func:`softtwin.engine.physical.physical_run` (docs/model.md, "Physical tier").
State layout: pump (S, P, 3) = travel (rad), line pressure (kPa), rate memory (rad/s);
finger (S, F, 7) = chamber pressure (kPa), theta (rad), omega (rad/s), Bouc-Wen z (rad),
dashpot theta_v (rad), strain memory m (rad), cyclic softening f.
"""

from __future__ import annotations

import numpy as np

from softtwin.model.material import (
    bouc_wen_rate,
    cyclic_rate,
    material_torque,
    maxwell_rate,
    memory_rate,
    mullins_factor,
)
from softtwin.model.mechanics import (
    FINGER_COLUMNS,
    PUMP_COLUMNS,
    angular_acceleration,
    finger_damping,
    held_acceleration,
    stop_constraint,
)
from softtwin.model.pneumatics import local_flow, motor_speed, pressure_rate, regulator_rate
from softtwin.model.uncertainty import sigma_at

__all__ = ["physical_rhs", "physical_rollout_reference"]

_P = {name: k for k, name in enumerate(PUMP_COLUMNS)}
_F = {name: k for k, name in enumerate(FINGER_COLUMNS)}


def physical_rhs(pump_p, finger_p, glob, tables, xi, ps, fs, u, cap, top, gain=1.0):
    """Time derivatives of the physical tier's state, vectorised over samples.

    Parameters
    ----------
    pump_p : ndarray, (P, len(PUMP_COLUMNS))
        Pump parameters (:class:`softtwin.model.mechanics.PhysicalArrays`).
    finger_p : ndarray, (F, len(FINGER_COLUMNS))
        Finger parameters.
    glob : ndarray, (3,)
        Polytropic index, ambient pressure (kPa), rate-memory travel (rad).
    tables : ndarray, (3, K)
        Speeds (rad/s), relative stiffness and damping spreads.
    xi : ndarray, (S, F, 2)
        Standard normal draws of the samples.
    ps : ndarray, (S, P, 3)
        Pump state.
    fs : ndarray, (S, F, 7)
        Finger state.
    u : ndarray, (S, P)
        Command: motor speed, rad/s (syringe) or set point, kPa (regulator).
    cap : ndarray, (S, P)
        Travel to the goal over the substep, rad/s (bounds a syringe's speed); for a
        regulator without lag, its slew over the substep, kPa/s (drives the rate memory).
    top : ndarray, (S, F)
        Upper stop of each finger, rad.
    gain : float or ndarray, (S, F), optional
        Factor on each finger's torque scale T_p (the between-session gain draw).

    Returns
    -------
    dps, dfs : ndarray
        Rates of ``ps`` and ``fs``.
    """
    n, p_amb, t_mem = glob
    dps = np.zeros_like(ps)
    dfs = np.zeros_like(fs)
    pump_of = finger_p[:, _F["pump"]].astype(np.int64)
    x, pl, r = ps[..., 0], ps[..., 1], ps[..., 2]
    pc, th, om, z, thv, m, f = (fs[..., k] for k in range(7))
    om = stop_constraint(th, om, top)
    fp = {k: finger_p[:, v] for k, v in _F.items()}
    q = fp["conductance"] * (pl[:, pump_of] - pc)
    q_leak = fp["leak_conductance"] * pc
    for j in range(pump_p.shape[0]):
        row = pump_p[j]
        mine = pump_of == j
        if row[_P["regulator"]]:
            if row[_P["tau"]] > 0:
                u_j = np.clip(u[:, j], 0.0, row[_P["max_pressure"]])
                rate = regulator_rate(u_j, pl[:, j], row[_P["tau"]], row[_P["rate_limit"]])
                slew = rate
            else:  # no lag: the line was set at the substep's start, at the slew in cap
                rate = np.zeros(ps.shape[0])
                slew = cap[:, j]
            dps[:, j, 1] = rate
            sig = np.abs(slew) / row[_P["B"]]
        else:
            w = motor_speed(
                u[:, j],
                pl[:, j],
                row[_P["area_lead"]],
                row[_P["stall_torque"]],
                row[_P["no_load_speed"]],
            )
            w = np.where(u[:, j] > 0, np.minimum(w, np.maximum(cap[:, j], 0.0)), w)
            w = np.where(u[:, j] < 0, np.maximum(w, np.minimum(cap[:, j], 0.0)), w)
            a = row[_P["area_lead"]]
            vol = row[_P["line_volume"]] - a * x[:, j]
            out = local_flow(q[:, mine].sum(axis=1), pl[:, j] + p_amb, p_amb, n)
            dps[:, j, 0] = w
            dps[:, j, 1] = pressure_rate(pl[:, j] + p_amb, vol, -out, -a * w, n)
            sig = np.abs(w)
        dps[:, j, 2] = sig * (sig - r[:, j]) / t_mem
    rf = r[:, pump_of]
    scale = fp["spread_scale"]
    kappa = 1.0 + sigma_at(rf, tables[0], tables[1]) * scale * xi[..., 0]
    c_om = finger_damping(om, fp["damping"], fp["unbending_damping"])
    c_s = c_om * (1.0 + sigma_at(rf, tables[0], tables[2]) * scale * xi[..., 1])
    vol_c = fp["chamber_volume"] + fp["chamber_growth"] * th
    q_c = local_flow(q - q_leak, pc + p_amb, p_amb, n)
    dfs[..., 0] = pressure_rate(pc + p_amb, vol_c, q_c, fp["chamber_growth"] * om, n)
    s = mullins_factor(m, f, fp["mullins_first"], fp["mullins_strain"])
    torque = material_torque(
        th,
        z,
        thv,
        s * kappa,
        fp["stiffness"],
        fp["hysteresis_stiffness"],
        fp["viscous_stiffness"],
    )
    dfs[..., 1] = om
    acc = angular_acceleration(pc, torque, om, fp["inertia"], fp["torque_per_kpa"] * gain, c_s)
    dfs[..., 2] = held_acceleration(th, om, acc, top)
    dfs[..., 3] = bouc_wen_rate(z, om, fp["yield_angle"], fp["hysteresis_share"])
    dfs[..., 4] = maxwell_rate(th, thv, fp["viscous_time"])
    dfs[..., 5] = memory_rate(th, m, fp["memory_time"], fp["recovery_time"])
    dfs[..., 6] = cyclic_rate(
        f,
        om,
        m,
        fp["mullins_cyclic"],
        fp["mullins_strain"],
        fp["mullins_travel"],
        fp["recovery_time"],
    )
    return dps, dfs


def _project(pump_p, finger_p, ps, fs, hold):
    """Stops after a substep: travel in [0, stroke], theta in [0, min(theta_max, hold)]."""
    np.clip(ps[..., 0], 0.0, pump_p[:, _P["stroke"]], out=ps[..., 0])
    top = np.minimum(finger_p[:, _F["theta_max"]], hold)
    th, om = fs[..., 1], fs[..., 2]
    high = th >= top
    low = th <= 0.0
    fs[..., 1] = np.minimum(np.maximum(th, 0.0), top)
    fs[..., 2] = np.where(high & (om > 0), 0.0, np.where(low & (om < 0), 0.0, om))


def physical_rollout_reference(
    pump_p, finger_p, glob, tables, xi, ps, fs, u, goal, hold, gain, dt, n_sub, record, rec,
    spread,
):  # fmt: skip
    """Advance every sample over the command's steps (numpy reference of the kernel).

    Parameters
    ----------
    pump_p, finger_p, glob, tables
        Parameters, as :func:`physical_rhs`.
    xi : ndarray, (S, F, 2)
        Standard normal draws.
    ps, fs : ndarray
        Pump (S, P, 3) and finger (S, F, 7) state, advanced in place.
    u, goal : ndarray, (1 or S, P, T)
        Command (rad/s or kPa) and travel goal (rad) per step.
    hold : ndarray, (S, F)
        Upper stop per sample and finger, rad (a blocked finger; inf: none).
    gain : ndarray, (S, F)
        Factor on each finger's torque scale T_p (the between-session gain draw; 1: nominal).
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step.
    record : bool
        Fill ``rec`` with the state at the start of every step.
    rec : tuple of ndarray
        theta (S, F, T) rad, chamber pressure (S, F, T) kPa, line pressure (S, P, T) kPa,
        travel (S, P, T) rad.
    spread : ndarray, (S,)
        Largest finger spread so far, rad, updated in place.
    """
    n_s = ps.shape[0]
    n_t = u.shape[2]
    h = dt / n_sub
    stroke = pump_p[:, _P["stroke"]]
    top = np.minimum(finger_p[:, _F["theta_max"]], hold)
    for k in range(n_t):
        if record:
            rec[0][:, :, k] = fs[..., 1]
            rec[1][:, :, k] = fs[..., 0]
            rec[2][:, :, k] = ps[..., 1]
            rec[3][:, :, k] = ps[..., 0]
        u_k = np.broadcast_to(u[:, :, k], (n_s, u.shape[1]))
        g_k = np.broadcast_to(goal[:, :, k], (n_s, goal.shape[1]))
        for _ in range(n_sub):
            cap = (np.clip(g_k, 0.0, stroke) - ps[..., 0]) / h
            for j in range(pump_p.shape[0]):
                if pump_p[j, _P["regulator"]] and pump_p[j, _P["tau"]] <= 0:
                    # no lag: the substep's slew applied at its start; cap carries its rate
                    aim = np.clip(u_k[:, j], 0.0, pump_p[j, _P["max_pressure"]]) - ps[:, j, 1]
                    rate_limit = pump_p[j, _P["rate_limit"]]
                    if rate_limit > 0:
                        aim = np.clip(aim, -rate_limit * h, rate_limit * h)
                    ps[:, j, 1] += aim
                    cap[:, j] = aim / h
            args = (pump_p, finger_p, glob, tables, xi)
            k1p, k1f = physical_rhs(*args, ps, fs, u_k, cap, top, gain)
            k2p, k2f = physical_rhs(*args, ps + h / 2 * k1p, fs + h / 2 * k1f, u_k, cap, top, gain)
            k3p, k3f = physical_rhs(*args, ps + h / 2 * k2p, fs + h / 2 * k2f, u_k, cap, top, gain)
            k4p, k4f = physical_rhs(*args, ps + h * k3p, fs + h * k3f, u_k, cap, top, gain)
            ps += h / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
            fs += h / 6 * (k1f + 2 * k2f + 2 * k3f + k4f)
            _project(pump_p, finger_p, ps, fs, hold)
            th = fs[..., 1]
            np.maximum(spread, th.max(axis=1) - th.min(axis=1), out=spread)
