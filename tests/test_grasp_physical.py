"""Grasps on the physical tier: the impact comes from the finger's real inertia and the air,
and a finger blocked by the object raises its own chamber pressure (issue 15)."""

import math

import numpy as np
import pytest

from softtwin.config import GripperConfig, load_config
from softtwin.contact.objects import make_object
from softtwin.contact.params import contact_arrays
from softtwin.grasp import grasp_run, grasp_success, success_vs_speed

CYL = {"kind": "cylinder", "radius": 0.03, "mass": 0.03}
FAST = 2 * math.pi
J_REAL = load_config("pneumatic").physical.mechanics.inertia


def _with_inertia(inertia):
    d = load_config("pneumatic").model_dump()
    d["physical"]["mechanics"]["inertia"] = inertia
    return GripperConfig.model_validate(d)


def _impact(cfg):
    """(impact peak, held force, approach speed rad/s): the largest normal force in the 0.5 s
    after the first touch, the force at the end of the close, the bending speed before touch."""
    r = grasp_run(cfg, obj=CYL, speed=FAST, nominal=True)
    dt = r.t[1] - r.t[0]
    f = r.force.max(axis=0)
    k0 = int(np.argmax(f > 0))
    n_close = int(round(r.t_close / dt))
    omega = (r.theta[0, k0] - r.theta[0, k0 - 1]) / dt
    return float(f[k0 : k0 + int(0.5 / dt)].max()), float(f[n_close - 1]), omega, r, n_close


def _hertz_peak(cfg, inertia, omega):
    """Peak force of a finger of inertia J hitting at omega: its kinetic energy J omega^2 / 2
    stored in the Hertz spring, (2/5) k d^2.5 (no pressure, no damping), F = k d^1.5."""
    k = contact_arrays(cfg, make_object(CYL)).field("k")
    return k**0.4 * (1.25 * inertia * omega**2) ** 0.6


def test_paper_tier_fast_impact_is_the_fictitious_inertia():
    cfg = load_config("paper")
    peak, held, omega, _r, _n = _impact(cfg)
    # about 4 N against about 1 N held, and the Hertz energy estimate of J = 0.01 kg m^2
    # accounts for it
    assert 3.8 < peak < 4.7 and peak > 3.5 * held
    assert peak == pytest.approx(_hertz_peak(cfg, cfg.contact.inertia, omega), rel=0.05)


def test_physical_tier_fast_impact_stays_at_or_below_the_held_force():
    cfg = load_config("pneumatic")
    peak, held, _omega, r, n_close = _impact(cfg)
    close = r.force.max(axis=0)[:n_close]
    assert peak < 0.6 * held  # measured: 0.45 N against 0.95 N held
    assert close.max() <= held * (1 + 1e-9)  # the force grows to the held force, no overshoot
    assert r.outcome == "success"


def test_impact_grows_with_the_inertia_as_the_hertz_law_predicts():
    peaks = [_impact(_with_inertia(J_REAL * m))[0] for m in (1.0, 2.0, 10.0)]
    assert peaks[0] < peaks[1] < peaks[2]
    # with the paper tier's J on the physical finger the impact is inertial again: the Hertz
    # energy estimate gives it within 10 % and it is well above the held force
    cfg = _with_inertia(0.01)
    peak, held, omega, _r, _n = _impact(cfg)
    assert peak == pytest.approx(_hertz_peak(cfg, 0.01, omega), rel=0.1)
    assert peak > 2.5 * held


def test_a_blocked_finger_raises_its_own_chamber_pressure():
    # an immovable rod that only finger 0 reaches: it stops there while finger 1 closes freely
    rod = {"kind": "cylinder", "radius": 0.008, "position": [-0.025, 0.05], "fixed": True}
    r = grasp_run("pneumatic", obj=rod | {"mass": 0.03}, speed=FAST, nominal=True)
    pc = r.chamber_pressure
    assert r.force[1].max() == 0.0 and r.force[0].max() > 0.5
    gap = pc[0] - pc[1]
    k = int(np.argmax(gap))
    assert gap[k] > 4.0  # kPa; measured 7.5 kPa while the motor runs
    assert r.theta[0, k] < r.theta[1, k] - 0.3
    # one line feeds both: at rest the chambers meet the line's pressure again
    assert abs(pc[0, -1] - pc[1, -1]) < 0.5 and abs(pc[0, -1] - r.pressure[0, -1]) < 0.5
    # the air the blocked chamber did not take bends the free finger past its target (1 rad)
    assert r.theta[1, -1] > 1.08
    assert r.to_dict()["chamber_pressure"] == pc.tolist()
    paper = grasp_run("paper", obj=rod | {"mass": 0.03}, speed=FAST, nominal=True)
    assert paper.chamber_pressure is None and "chamber_pressure" not in paper.to_dict()


def test_grasp_success_on_the_physical_tier_is_seeded_and_classifies():
    a = grasp_success("pneumatic", obj=CYL, speed=FAST, samples=16, seed=3)
    b = grasp_success("pneumatic", obj=CYL, speed=FAST, samples=16, seed=3, chunk_size=5)
    np.testing.assert_array_equal(a.force_max, b.force_max)
    assert a.success_rate == 1.0
    fragile = grasp_success("pneumatic", obj=CYL | {"crush_force": 2.5}, speed=FAST, samples=16)
    assert fragile.success_rate == 1.0
    paper = grasp_success("paper", obj=CYL | {"crush_force": 2.5}, speed=FAST, samples=16)
    assert paper.failures["crushed"] == 16  # the paper tier's fictitious inertia crushes it
    sweep = success_vs_speed("pneumatic", obj=CYL, speeds=[math.pi / 3, FAST], samples=8)
    assert sweep.success_rate.tolist() == [1.0, 1.0]
