"""The physical tier's air: fingers on one pump interact through it, a blocked finger's chamber
pressure rises faster, the motor slows under the air's load, and the static law's travel."""

from __future__ import annotations

import numpy as np
import pytest

import softtwin.sim as st
from softtwin.config import load_config
from softtwin.engine.physical import PhysicalState, physical_advance
from softtwin.model.mechanics import (
    PhysicalArrays,
    physical_substeps,
    static_angle,
    static_pressure,
)
from softtwin.model.pneumatics import air_content, equilibrium_travel, motor_speed

DT = 0.01


def test_a_blocked_finger_pressure_rises_faster_and_its_neighbour_bends_more():
    pa = PhysicalArrays.from_config(load_config("pneumatic"))
    n_t = 300
    u = np.full((1, 1, n_t), 4.0)
    goal = np.full_like(u, 28.0)
    state = PhysicalState.initial(2, pa)
    hold = np.array([[np.inf, np.inf], [0.15, np.inf]])  # sample 1: an object stops finger 0
    th, pc, pl, _ = physical_advance(pa, np.zeros((2, 2, 2)), state, u, goal, DT,
                                     physical_substeps(pa, DT), hold=hold, record=True)  # fmt: skip
    held = th[1, 0] >= 0.15 - 1e-12
    k0 = np.flatnonzero(held)[0]
    after = np.arange(k0 + 2, k0 + 32)
    # its chamber no longer grows, so the same inflow raises its pressure faster
    rate_free = pc[0, 0, after] - pc[0, 0, after - 1]
    rate_held = pc[1, 0, after] - pc[1, 0, after - 1]
    assert np.all(rate_held > rate_free)
    # the restriction's drop falls to the held finger's small inflow: its pressure runs up to
    # the line's, ahead of the bending finger (by about 4 kPa here)
    gap = pc[1, 0] - pc[0, 0]
    assert gap[k0 : k0 + 100].max() > 3.0 and np.all(gap[k0 + 1 :] > 0)
    # less air goes into the held finger: the line and the other finger get more
    assert pl[1, 0, -1] > pl[0, 0, -1]
    assert th[1, 1, -1] > th[0, 1, -1] + 0.03


def test_the_motor_slows_as_the_air_loads_it():
    cfg = load_config("pneumatic")
    pn = cfg.physical.pneumatics
    run = st.simulate(cfg, motor_speed=np.full((1, 400), 2 * np.pi), nominal=True)
    a = pn.piston_area * pn.lead
    w, p = run.motor_speed[0, :-1], run.pressure[0, :-1]
    curve = pn.no_load_speed * (1 - 1e3 * p * a / pn.stall_torque)
    slowed = curve < 2 * np.pi - 0.05
    assert slowed.sum() > 100 and w[slowed][-1] < 0.8 * 2 * np.pi
    # the step's mean speed lies within the curve's change over the step
    np.testing.assert_allclose(w[slowed], curve[slowed], atol=0.02)
    free = curve > 2 * np.pi + 0.05  # below that load the motor runs at the command
    assert free.sum() > 100 and np.all(np.abs(w[free] - 2 * np.pi) < 1e-9)
    # backwards the air helps: no slowing
    assert motor_speed(-3.0, 100.0, a, pn.stall_torque, pn.no_load_speed) == -3.0
    assert motor_speed(3.0, 1e4, a, pn.stall_torque, pn.no_load_speed) == 0.0


def test_static_law_and_equilibrium_travel():
    cfg = load_config("pneumatic")
    pa = PhysicalArrays.from_config(cfg)
    pn = cfg.physical.pneumatics
    for theta in (0.25, 1.0, 1.8):
        p = static_pressure(pa, 0, theta)
        assert static_angle(pa, 0, p) == pytest.approx(theta, abs=1e-9)
    x = equilibrium_travel(80.0, [1.0, 1.0], pn.syringe_volume, pn.dead_volume,
                           pn.chamber_volume, pn.chamber_growth, pn.piston_area * pn.lead,
                           pn.ambient_pressure, pn.polytropic_index)  # fmt: skip
    vols = [
        pn.syringe_volume + pn.dead_volume - pn.piston_area * pn.lead * x,
        pn.chamber_volume + pn.chamber_growth,
        pn.chamber_volume + pn.chamber_growth,
    ]
    v0 = pn.syringe_volume + pn.dead_volume + 2 * pn.chamber_volume
    # the air at 80 kPa in the volumes of that travel is the air the system started with
    assert air_content(vols, [80.0] * 3, pn.ambient_pressure, pn.polytropic_index) == (
        pytest.approx(v0, rel=1e-12)
    )


def test_leak_empties_a_closed_isothermal_system_at_the_closed_form_rate():
    cfg = load_config("pneumatic").with_updates(
        {"physical.pneumatics.polytropic_index": 1.0, "physical.pneumatics.leak_conductance": 2e-9}
    )
    pn = cfg.physical.pneumatics
    pa = PhysicalArrays.from_config(cfg)
    state = PhysicalState.initial(1, pa)
    state.pump[0, 0, 1] = 50.0  # line and chambers at 50 kPa, the fingers held straight
    state.finger[0, :, 0] = 50.0
    n_t = 2000
    u = np.zeros((1, 1, n_t))
    _, pc, pl, _ = physical_advance(pa, np.zeros((1, 2, 2)), state, u, u, DT, 1,
                                    hold=np.zeros((1, 2)), record=True)  # fmt: skip
    # n = 1 and equal pressures: (V_line + 2 V_c) p' = -p_a 2 C_leak p, an exponential
    v_tot = pn.syringe_volume + pn.dead_volume + 2 * pn.chamber_volume
    tau = v_tot / (2 * pn.ambient_pressure * pn.leak_conductance)
    t = DT * np.arange(n_t)
    slope = np.polyfit(t[100:], np.log(pl[0, 0, 100:]), 1)[0]
    # the restriction's drop (C_leak / C of the pressure) moves the rate by about 1e-2
    assert -1 / slope == pytest.approx(tau, rel=0.02)
    assert pl[0, 0, -1] == pytest.approx(50.0 * np.exp(-t[-1] / tau), rel=0.02)
    assert np.all(pc[0, :, 50:] < pl[0, 0, 50:])  # the chambers leak, the line feeds them
