"""The physical tier's numba kernel against its numpy reference and against scipy's solve_ivp
of the same equations written out here independently (docs/model.md, "Physical tier")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softtwin.config import load_config
from softtwin.engine.physical import PhysicalState, physical_advance
from softtwin.model.mechanics import PhysicalArrays, physical_substeps
from softtwin.model.pneumatics import air_content
from softtwin.model.source import regulator_pressure


def _cfg(updates=None):
    cfg = load_config("pneumatic")
    return cfg.with_updates(updates) if updates else cfg


def _profile(n_t: int, dt: float) -> np.ndarray:
    """Fast then slow forward, a hold, then backward: (1, T) rad/s."""
    t = dt * np.arange(n_t)
    return np.where(t < 1.0, 6.0, np.where(t < 2.5, 2.0, np.where(t < 3.5, 0.0, -4.0)))[None]


@pytest.mark.parametrize(("regulator", "unbending"), [(None, None), (0.05, None), (0.0, None),
                                                     (None, 2.5e-3)])  # fmt: skip
def test_kernel_matches_reference(regulator, unbending):
    updates = {"physical.pneumatics.leak_conductance": 2e-9, "physical.material.recovery_time": 3.0}
    if unbending is not None:  # a damping while unbending, N m s/rad (4x the bending one)
        updates |= {"physical.mechanics.unbending_damping": unbending}
    if regulator is not None:  # a regulator with this lag, s
        updates |= {"pumps.0.source": "regulator", "pumps.0.tau": regulator,
                    "pumps.0.rate_limit": 400.0}  # fmt: skip
    cfg = _cfg(updates)
    pa = PhysicalArrays.from_config(cfg)
    dt, n_t, n_s = 0.01, 450, 5
    u = _profile(n_t, dt)
    if regulator is not None:
        u = np.minimum(np.cumsum(10.9 * u * dt, axis=1).clip(0), 120.0)
    goal = np.where(u >= 0, 28.0, 0.0)
    xi = np.random.default_rng(3).standard_normal((n_s, 2, 2))
    hold = np.full((n_s, 2), np.inf)
    hold[1, 0] = 0.4  # one sample has a blocked finger
    out = {}
    for backend in ("numba", "numpy"):
        st = PhysicalState.initial(n_s, pa)
        rec = physical_advance(pa, xi, st, u[None], goal[None], dt, 3, hold=hold, record=True,
                               backend=backend)  # fmt: skip
        out[backend] = (st, rec)
    (a, ra), (b, rb) = out["numba"], out["numpy"]
    np.testing.assert_allclose(a.finger, b.finger, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(a.pump, b.pump, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(a.spread, b.spread, atol=1e-12)
    for x, y in zip(ra, rb):
        np.testing.assert_allclose(x, y, rtol=1e-11, atol=1e-11)
    assert ra[0][1, 0].max() <= 0.4 + 1e-15  # the held finger never passes its stop
    assert ra[0][1, 1].max() > 0.41  # its neighbour bends on


def _ivp_rhs(cfg, xi, w_cmd):
    """The tier's equations for one syringe pump, written from docs/model.md."""
    pn, me, ma, un = (cfg.physical.pneumatics, cfg.physical.mechanics, cfg.physical.material,
                      cfg.physical.uncertainty)  # fmt: skip
    n, pa = pn.polytropic_index, pn.ambient_pressure
    a = pn.piston_area * pn.lead
    speeds = np.array(un.speeds)

    def sig(r, table):
        table = np.array(table)
        if r < speeds[0]:
            slope = (table[1] - table[0]) / (speeds[1] - speeds[0])
            return max(table[0] + slope * (r - speeds[0]), 0.0)
        return float(np.interp(r, speeds, table))

    def rhs(t, y):
        x, pl, r = y[0:3]
        w_c = w_cmd(t)
        load = pl * 1e3 * a
        w = (
            math.copysign(
                min(
                    abs(w_c), pn.no_load_speed * max(0.0, 1 - load * np.sign(w_c) / pn.stall_torque)
                ),
                w_c,
            )
            if w_c
            else 0.0
        )  # noqa: E501
        dy = np.zeros_like(y)
        dy[0] = w
        dy[2] = abs(w) * (abs(w) - r) / un.travel_memory
        out = 0.0
        for i in range(2):
            pc, th, om, z, thv, m, f = y[3 + 7 * i : 10 + 7 * i]
            q = pn.conductance * (pl - pc)
            out += q
            pabs = pc + pa
            vol = pn.chamber_volume + pn.chamber_growth * th
            dp = n * pabs / vol * (q * (pa / pabs) ** (1 / n) - pn.chamber_growth * om)
            kappa = 1 + sig(r, un.sigma_stiffness) * xi[i, 0]
            # the damping while unbending (omega < 0), the bending one where it is absent
            c_u = me.damping if me.unbending_damping is None else me.unbending_damping
            c = (c_u if om < 0 else me.damping) * (1 + sig(r, un.sigma_damping) * xi[i, 1])
            s = 1 - ma.mullins_first * (1 - math.exp(-m / ma.mullins_strain)) - f
            torque = s * kappa * (me.stiffness * th + ma.hysteresis_stiffness * z
                                  + ma.viscous_stiffness * (th - thv))  # fmt: skip
            beta = ma.hysteresis_share / ma.yield_angle
            gamma = (1 - ma.hysteresis_share) / ma.yield_angle
            d = dy[3 + 7 * i : 10 + 7 * i]
            d[0] = dp
            d[1] = om
            d[2] = (me.torque_per_kpa * pc - torque - c * om) / me.inertia
            d[3] = om - beta * abs(om) * z - gamma * om * abs(z)
            d[4] = (th - thv) / ma.viscous_time
            d[5] = max(th - m, 0.0) / ma.memory_time
            aim = ma.mullins_cyclic * (1 - math.exp(-m / ma.mullins_strain))
            d[6] = abs(om) * (aim - f) / ma.mullins_travel
        vol_l = pn.syringe_volume + pn.dead_volume - a * x
        dy[1] = n * (pl + pa) / vol_l * (a * w - out * (pa / (pl + pa)) ** (1 / n))
        return dy

    return rhs


@pytest.mark.parametrize("unbending", [None, 2.5e-3])
def test_kernel_matches_solve_ivp(unbending):
    cfg = _cfg({"physical.mechanics.unbending_damping": unbending} if unbending else None)
    pa = PhysicalArrays.from_config(cfg)
    dt, n_t = 0.01, 600
    t = dt * np.arange(n_t)
    u = np.where(t < 2.5, 6.0, np.where(t < 3.0, 1.5, np.where(t < 3.6, 0.0, -3.0)))[None]
    xi = np.array([[[0.8, -0.5], [-1.2, 0.9]]])
    st = PhysicalState.initial(1, pa)
    goal = np.where(u >= 0, 28.0, 0.0)
    th, pc, pl, _ = physical_advance(pa, xi, st, u[None], goal[None], dt, 40, record=True)
    edges = dt * np.arange(n_t + 1)
    y = np.zeros(17)
    got, want = [], []
    for k in range(n_t):
        sol = solve_ivp(_ivp_rhs(cfg, xi[0], lambda _t, k=k: u[0, k]), (edges[k], edges[k + 1]),
                        y, method="DOP853", rtol=1e-11, atol=1e-12)  # fmt: skip
        y = sol.y[:, -1]
        want.append([y[4], y[11], y[3], y[1]])
        got.append([th[0, 0, k + 1] if k + 1 < n_t else st.theta[0, 0],
                    th[0, 1, k + 1] if k + 1 < n_t else st.theta[0, 1],
                    pc[0, 0, k + 1] if k + 1 < n_t else st.finger[0, 0, 0],
                    pl[0, 0, k + 1] if k + 1 < n_t else st.pump[0, 0, 1]])  # fmt: skip
    got, want = np.array(got), np.array(want)
    # the run bends far and stays off the stops
    assert want[:, 0].max() > 0.7 and want[10:, :2].min() > 0.0
    np.testing.assert_allclose(got[:, :2], want[:, :2], atol=2e-6)
    np.testing.assert_allclose(got[:, 2:], want[:, 2:], atol=2e-4)  # kPa


def test_a_larger_unbending_damping_slows_the_release_and_not_the_bend():
    """Raising only the unbending damping leaves the bend bit for bit up to the first step the
    finger unbends and then holds the finger higher while it unbends; an unbending damping
    equal to the damping gives the bits of a config without one."""
    dt, n_t = 0.01, 600
    t = dt * np.arange(n_t)
    u = np.where(t < 2.5, 6.0, np.where(t < 3.0, 1.5, np.where(t < 3.6, 0.0, -3.0)))[None]
    goal = np.where(u >= 0, 28.0, 0.0)
    xi = np.array([[[0.8, -0.5], [-1.2, 0.9]]])
    runs = {}
    for key, c_u in (("absent", None), ("equal", 6.0e-4), ("slow", 2.4e-3)):
        cfg = _cfg({"physical.mechanics.unbending_damping": c_u} if c_u else None)
        pa = PhysicalArrays.from_config(cfg)
        st = PhysicalState.initial(1, pa)
        runs[key] = physical_advance(pa, xi, st, u[None], goal[None], dt, 4, record=True)[0][0]
    for a, b in zip(runs["absent"], runs["equal"]):
        np.testing.assert_array_equal(a, b)
    base, slow = runs["absent"], runs["slow"]
    falls = np.diff(base, axis=1) < 0
    first = int(np.argmax(falls.any(axis=0)))  # the first step a finger unbends
    assert first > 100
    np.testing.assert_array_equal(slow[:, :first], base[:, :first])
    late = slice(first + 20, n_t)
    assert np.all(slow[:, late] >= base[:, late]) and (slow - base)[:, late].max() > 0.01


def test_air_is_conserved_without_leak():
    cfg = _cfg()
    pa = PhysicalArrays.from_config(cfg)
    pn = cfg.physical.pneumatics
    st = PhysicalState.initial(3, pa)
    u = _profile(400, 0.01)
    hold = np.full((3, 2), np.inf)
    hold[1, 0] = 0.2  # sample 1: a finger held by an object
    hold[2] = 0.0  # sample 2: both fingers held straight
    physical_advance(pa, np.zeros((3, 2, 2)), st, u[None], np.where(u >= 0, 28.0, 0.0)[None],
                     0.01, 4, hold=hold)  # fmt: skip
    a = pn.piston_area * pn.lead
    vols = np.concatenate(
        [pn.syringe_volume + pn.dead_volume - a * st.pump[:, :, 0],
         pn.chamber_volume + pn.chamber_growth * st.finger[:, :, 1]], axis=1)  # fmt: skip
    press = np.concatenate([st.pump[:, :, 1], st.finger[:, :, 0]], axis=1)
    v0 = pn.syringe_volume + pn.dead_volume + 2 * pn.chamber_volume
    kept = air_content(vols, press, pn.ambient_pressure, pn.polytropic_index)
    np.testing.assert_allclose(kept[[0, 2]], v0, rtol=1e-9)
    # the substep in which a finger reaches its stop integrates a little growth past it (the
    # stop is applied after the substep): 1e-6 of the air here
    np.testing.assert_allclose(kept[1], v0, rtol=1e-5)
    assert st.pump[0, 0, 1] > 5.0  # the air is still compressed


def test_substeps_follow_the_fastest_rate():
    pa = PhysicalArrays.from_config(_cfg())
    fast = PhysicalArrays.from_config(_cfg({"physical.pneumatics.conductance": 2.2e-5}))
    assert physical_substeps(fast, 0.01) > 10 * physical_substeps(pa, 0.01)
    # a large damping on either side raises the mechanical rate c / J
    for name in ("damping", "unbending_damping"):
        heavy = PhysicalArrays.from_config(_cfg({f"physical.mechanics.{name}": 0.5}))
        assert physical_substeps(heavy, 0.01) >= math.ceil(0.01 * 0.5 / 1.17e-4)
    assert physical_substeps(pa, 0.01, least=7) == max(7, physical_substeps(pa, 0.01))


@pytest.mark.parametrize("tau", [0.0, 0.1])
def test_regulator_line_follows_the_exact_lag_and_rate_limit(tau):
    cfg = _cfg({"pumps.0.source": "regulator", "pumps.0.tau": tau, "pumps.0.rate_limit": 150.0})
    pa = PhysicalArrays.from_config(cfg)
    dt, n_t = 0.01, 400
    t = dt * np.arange(n_t)
    u = np.where(t < 1.0, 90.0, np.where(t < 2.0, 40.0, np.where(t < 3.0, 200.0, -20.0)))
    state = PhysicalState.initial(1, pa)
    _, _, pl, _ = physical_advance(pa, np.zeros((1, 2, 2)), state, u[None, None],
                                   np.zeros((1, 1, n_t)), dt, 4, record=True)  # fmt: skip
    # the regulator source's own exact solution (set point held over each step, kept in
    # [0, max_pressure])
    want = regulator_pressure(t, u, tau=tau, rate_limit=150.0, max_pressure=150.0)
    np.testing.assert_allclose(pl[0, 0], want, atol=1e-9 if tau == 0 else 2e-3)
    assert state.pump[0, 0, 2] > 0  # the slew drives the rate memory


def test_thread_split_and_block_ranges_match_one_call():
    from softtwin.engine import threads as engine_threads
    from softtwin.engine.physical import LANES, _args, physical_run
    from softtwin.engine.threads import BLOCK

    pa = PhysicalArrays.from_config(_cfg())
    n, n_t = 8 * BLOCK + 3, 12
    u = np.full((1, 1, n_t), 5.0)
    goal = np.full_like(u, 28.0)
    xi = np.random.default_rng(4).standard_normal((n, 2, 2))
    before = engine_threads.get_num_threads()
    out = []
    try:
        for threads in (1, 2):
            engine_threads.set_num_threads(threads)
            assert (engine_threads.split_bounds(n, n_t) is None) == (threads == 1)
            state = PhysicalState.initial(n, pa)
            rec = physical_advance(pa, xi, state, u, goal, 0.01, 2, record=True)
            out.append((state, rec))
    finally:
        engine_threads.set_num_threads(before)
    (s1, r1), (s2, r2) = out
    np.testing.assert_array_equal(s1.finger, s2.finger)
    np.testing.assert_array_equal(s1.pump, s2.pump)
    for x, y in zip(r1, r2):
        np.testing.assert_array_equal(x, y)
    # two sample ranges of the kernel give the same numbers as the whole batch
    state = PhysicalState.initial(n, pa)
    pp, fp, glob, tab = _args(pa)
    recs = [np.zeros((n, 2, 0)), np.zeros((n, 2, 0)), np.zeros((n, 1, 0)), np.zeros((n, 1, 0))]
    hold = np.full((n, 2), np.inf)
    for lo, hi in ((BLOCK, n), (0, BLOCK)):
        physical_run(pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold,
                     np.ones((n, 2)), 0.01, 2, False, *recs, state.spread, lo, hi,
                     LANES)  # fmt: skip
    np.testing.assert_array_equal(state.finger, s1.finger)


@pytest.mark.parametrize("n", [1.0, 1.2, 1.4])
def test_anchored_series_match_exp_and_log(n):
    from softtwin.engine.physical import (
        DECAY_REACH,
        ROOT_REACH,
        _decay,
        _decay_series,
        _inv_root,
        _root_series,
    )

    rng = np.random.default_rng(5)
    rc, dc = _root_series(n), _decay_series()
    used = 0
    for p_c in (1.0, 101.325, 180.0, 260.0):
        anc = np.array([[p_c, math.exp(math.log(101.325 / p_c) / n)]])
        for p in p_c * (1.0 + ROOT_REACH * rng.uniform(-1.5, 1.5, 200)):
            want = math.exp(math.log(101.325 / max(p, 1.0)) / n)
            got = _inv_root(p, 101.325, n, rc, anc, 0)
            assert abs(got - want) <= 2e-15 * want  # exp(log(.)/n) itself rounds to ~1e-15
            used += anc[0, 0] == p_c
            anc[0] = p_c, math.exp(math.log(101.325 / p_c) / n)
    assert used > 400  # most points took the series
    for m_c in (0.0, 0.3, 1.4):
        anc = np.array([[m_c, math.exp(-m_c / 0.7)]])
        for m in m_c + 0.7 * DECAY_REACH * rng.uniform(-1.5, 1.5, 200):
            want = math.exp(-max(m, 0.0) / 0.7)
            got = _decay(m, 0.7, 1 / 0.7, dc, anc, 0)
            assert abs(got - want) <= 1e-15
            anc[0] = m_c, math.exp(-m_c / 0.7)
