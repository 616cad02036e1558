"""The physical tier's elastomer: a loop that survives quasi-static rates (Bouc-Wen), creep with
the Maxwell branch's closed form, and Mullins softening set by the largest strain reached."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

import softtwin.sim as st
from softtwin.config import load_config
from softtwin.engine.physical import PhysicalState, physical_advance
from softtwin.model.material import (
    bouc_wen_rate,
    bouc_wen_virgin,
    creep_time,
    memory_rate,
    mullins_factor,
)
from softtwin.model.mechanics import PhysicalArrays, physical_substeps

DT = 0.01


def _regulator(updates=None):
    base = {"pumps.0.source": "regulator", "pumps.0.tau": 0.01}
    return load_config("pneumatic").with_updates(base | (updates or {}))


def _run(cfg, setpoint, record=True):
    pa = PhysicalArrays.from_config(cfg)
    state = PhysicalState.initial(1, pa)
    u = np.asarray(setpoint, dtype=float)[None, None]
    rec = physical_advance(pa, np.zeros((1, 2, 2)), state, u, np.zeros_like(u), DT,
                           physical_substeps(pa, DT), record=record)  # fmt: skip
    return state, rec


def _triangle(period: float, top: float, cycles: int) -> np.ndarray:
    t = DT * np.arange(int(round(cycles * period / DT)))
    return top * (1 - np.abs(2 * ((t % period) / period) - 1))


def _area(p, th) -> float:
    """Area of the closed (theta, p) loop, rad kPa (shoelace)."""
    return 0.5 * abs(float(np.sum(th * np.roll(p, -1) - np.roll(th, -1) * p)))


def _second_cycle_area(period: float) -> float:
    u = _triangle(period, 80.0, 2)
    _, (th, pc, _, _) = _run(_regulator(), u)
    half = u.size // 2
    return _area(pc[0, 0, half:], th[0, 0, half:])


def _paper_area(period: float) -> float:
    n = int(round(period / 2 / DT))
    v = 7.3 / (period / 2)  # 7.3 rad of travel: about 80 kPa
    prof = np.tile(np.concatenate([np.full(n, v), np.full(n, -v)]), 2)
    run = st.simulate("paper", motor_speed=prof[None], nominal=True)
    half = prof.size // 2
    return _area(run.pressure[0, half:-1], run.theta[0, half:-1])


def test_bouc_wen_is_rate_independent_and_saturates():
    z = np.linspace(-0.1, 0.1, 5)
    for w in (0.01, 1.0, 50.0):
        np.testing.assert_allclose(
            bouc_wen_rate(z, w, 0.15, 0.5) / w, bouc_wen_rate(z, 1.0, 0.15, 0.5)
        )
    assert bouc_wen_rate(0.15, 3.0, 0.15, 0.5) == pytest.approx(0.0, abs=1e-15)
    # the virgin curve solves dz/dtheta = 1 - z / z_y from z = 0
    th = np.linspace(0, 1, 2001)
    z = bouc_wen_virgin(th, 0.15)
    np.testing.assert_allclose(np.gradient(z, th)[1:-1], (1 - z / 0.15)[1:-1], atol=2e-5)


def test_quasi_static_loop_keeps_a_positive_area():
    areas = {p: _second_cycle_area(p) for p in (40.0, 80.0, 160.0)}
    # the Maxwell branch's share falls as 1 / period: extrapolate A(T) = A_inf + c / T
    lim_a = 2 * areas[160.0] - areas[80.0]
    lim_b = 2 * areas[80.0] - areas[40.0]
    assert areas[40.0] > areas[80.0] > areas[160.0] > lim_a > 0.6 * areas[160.0]
    assert lim_a == pytest.approx(lim_b, rel=0.1)
    paper = {p: _paper_area(p) for p in (20.0, 40.0, 80.0)}
    # the paper tier's loop is viscous lag: it halves with every doubling and closes
    assert paper[80.0] / paper[40.0] == pytest.approx(0.5, abs=0.05)
    assert abs(2 * paper[80.0] - paper[40.0]) < 0.05 * paper[40.0]


def test_creep_follows_the_linear_branch_closed_form():
    k_e, k_v, tau_v, t_p, p0 = 0.022, 0.006, 1.0, 2.6e-4, 60.0
    j, c = 1.17e-4, 4.0e-3
    cfg = _regulator(
        {
            "pumps.0.tau": 0.0,
            "physical.pneumatics.conductance": 2.2e-5,
            "physical.pneumatics.chamber_growth": 0.0,
            "physical.material.hysteresis_stiffness": 0.0,
            "physical.material.mullins_first": 0.0,
            "physical.material.mullins_cyclic": 0.0,
            "physical.mechanics.damping": c,
        }
    )
    n = 1000
    _, (th, _, _, _) = _run(cfg, np.full(n, p0))
    t = DT * np.arange(n)
    torque = t_p * p0
    # exact solution of J th'' + c th' + (k_e + k_v) th - k_v th_v = T, th_v' = (th - th_v) / tau_v
    a = np.array([[0, 1, 0], [-(k_e + k_v) / j, -c / j, k_v / j], [1 / tau_v, 0, -1 / tau_v]])
    b = np.array([0, torque / j, 0])
    x_inf = np.linalg.solve(a, -b)
    exact = np.array([(x_inf + expm(a * tk) @ (-x_inf))[0] for tk in t])
    # the chamber fills through its restriction in about 0.5 ms, a lag whose trace dies out: the
    # same curve once it has
    settled = t > 1.0
    np.testing.assert_allclose(th[0, 0, settled], exact[settled], atol=5e-5)
    np.testing.assert_allclose(th[0, 0], exact, atol=2e-3)
    # after the transient: an exponential rise with tau_v (k_e + k_v) / k_e to T / k_e
    late = t > 1.5
    gap = torque / k_e - th[0, 0, late]
    slope = np.polyfit(t[late], np.log(gap), 1)[0]
    slowest = -1 / np.max(np.linalg.eigvals(a).real)
    assert -1 / slope == pytest.approx(slowest, rel=0.005)
    # the quasi-static creep time (the damping's c / k adds about 0.1 s to it)
    assert -1 / slope == pytest.approx(creep_time(k_e, k_v, tau_v), rel=0.05)
    assert th[0, 0, -1] > th[0, 0, 150] + 0.05  # the angle keeps rising during the hold


def _cycle_softening(top_kpa: float, cycles: int = 10):
    """Softening (1 - s) after each of ``cycles`` slow cycles to the same pressure."""
    cfg = _regulator()
    pa = PhysicalArrays.from_config(cfg)
    state = PhysicalState.initial(1, pa)
    out, peaks = [], []
    one = _triangle(8.0, top_kpa, 1)[None, None]
    for _ in range(cycles):
        th, _, _, _ = physical_advance(pa, np.zeros((1, 2, 2)), state, one, np.zeros_like(one),
                                       DT, physical_substeps(pa, DT), record=True)  # fmt: skip
        m, f = state.finger[0, 0, 5], state.finger[0, 0, 6]
        out.append(1 - float(mullins_factor(m, f, 0.15, 1.0)))
        peaks.append(float(th[0, 0].max()))
    return np.array(out), np.array(peaks)


def test_mullins_softening_comes_mostly_from_the_first_loading():
    big, peaks_big = _cycle_softening(130.0)
    small, peaks_small = _cycle_softening(24.5)
    assert 1.45 < peaks_big.max() < 1.6  # ten cycles to about 1.5 rad
    assert 0.22 < peaks_small.max() < 0.28  # and ten to about 0.25 rad
    assert big[0] / big[-1] > 0.8  # the first loading takes most of the softening
    assert np.all(np.diff(big) >= -1e-12)
    assert small[-1] < 0.4 * big[-1]  # a small strain softens less
    assert peaks_big[1] > peaks_big[0]  # the softened finger bends further at the same pressure


def test_memory_follows_new_maxima_and_recovers_only_when_asked():
    assert memory_rate(1.0, 0.5, 0.02, 0.0) == pytest.approx(25.0)
    assert memory_rate(0.2, 0.5, 0.02, 0.0) == 0.0
    assert memory_rate(0.2, 0.5, 0.02, 10.0) == pytest.approx(-0.03)


def test_release_leaves_a_residual_bend_that_creeps_back():
    run = st.simulate("pneumatic", speed=2 * np.pi, nominal=True, release=True)
    t_rel = run.t[np.flatnonzero(run.motor_speed[0] < 0)[0]]
    after = run.t > t_rel + 3.0
    assert run.theta[0, after][0] > 0.05  # still bent 3 s after the motor returned
    assert run.theta[0, -1] > 0.01  # Bouc-Wen keeps a residual bend at rest
    assert run.theta[0, -1] < run.theta[0, after][0]  # and the Maxwell branch creeps back
