"""Step metrics: the one function for measured and simulated traces, against python-control."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softtwin.sysid.fit import fit_percent, noise_level
from softtwin.sysid.metrics import damping_from_overshoot, step_info

control = pytest.importorskip("control")


def second_order_step(zeta: float, wn: float, t_end: float, n: int = 4001):
    sys = control.tf([wn**2], [1.0, 2.0 * zeta * wn, wn**2])
    t = np.linspace(0.0, t_end, n)
    resp = control.step_response(sys, t)
    return resp.time, np.squeeze(resp.outputs)


@settings(max_examples=25, deadline=None)
@given(zeta=st.floats(0.1, 1.5), wn=st.floats(0.5, 5.0), gain=st.floats(0.2, 3.0))
def test_matches_control_step_info(zeta, wn, gain):
    t, y = second_order_step(zeta, wn, 30.0 / (zeta * wn))
    y = gain * y
    ours = step_info(t, y, final_value=gain)
    ref = control.step_info(y, t, yfinal=gain)
    assert ours.rise_time == pytest.approx(ref["RiseTime"], abs=1e-12)
    assert ours.overshoot == pytest.approx(ref["Overshoot"], abs=1e-9)
    assert ours.peak == pytest.approx(ref["Peak"], abs=1e-12)
    assert ours.peak_time == pytest.approx(ref["PeakTime"], abs=1e-12)
    if math.isfinite(ref["SettlingTime"]):
        assert ours.settling_time == pytest.approx(ref["SettlingTime"], abs=1e-12)
    assert ours.steady_state == gain


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7, 0.9])
def test_overshoot_matches_the_closed_form_and_inverts(zeta):
    t, y = second_order_step(zeta, 1.9, 40.0, n=40001)
    info = step_info(t, y, final_value=1.0)
    expected = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))
    assert info.overshoot == pytest.approx(expected, rel=1e-4)
    assert info.peak_time == pytest.approx(math.pi / (1.9 * math.sqrt(1 - zeta**2)), abs=2e-3)
    assert damping_from_overshoot(info.overshoot) == pytest.approx(zeta, rel=1e-4)


def test_falling_response_measured_like_a_rising_one():
    t, y = second_order_step(0.6, 2.0, 20.0)
    up = step_info(t, 0.3 + y, final_value=1.3, initial_value=0.3)
    down = step_info(t, 1.3 - y, final_value=0.3, initial_value=1.3)
    assert down.rise_time == pytest.approx(up.rise_time)
    assert down.overshoot == pytest.approx(up.overshoot)
    assert down.peak == pytest.approx(1.3 - (up.peak - 0.3))
    assert down.settling_time == pytest.approx(up.settling_time)


def test_default_final_value_averages_the_tail_of_a_noisy_trace():
    t, y = second_order_step(0.7, 1.9, 30.0)
    rng = np.random.default_rng(3)
    noisy = y + 0.01 * rng.standard_normal(y.size)
    info = step_info(t, noisy)
    assert info.steady_state == pytest.approx(1.0, abs=0.003)  # 400 samples: se 0.0005
    assert info.rise_time == pytest.approx(step_info(t, y, final_value=1.0).rise_time, abs=0.1)


def test_undefined_metrics_are_nan_and_bad_shapes_raise():
    t = np.linspace(0, 1, 11)
    flat = step_info(t, np.zeros(11))
    assert math.isnan(flat.rise_time) and math.isnan(flat.overshoot)
    assert flat.to_dict()["rise_time"] is None
    with pytest.raises(ValueError, match="same length"):
        step_info(t, np.zeros(5))
    assert math.isnan(damping_from_overshoot(0.0))


def test_fit_percent_and_noise_level():
    rng = np.random.default_rng(0)
    y = np.sin(np.linspace(0, 6, 2000))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    assert fit_percent(y, -y) < 0
    noisy = y + 0.02 * rng.standard_normal(y.size)
    assert noise_level(noisy) == pytest.approx(0.02, rel=0.1)
