"""Sensor models: delay by interpolation on irregular times, gain and offset, noise from the
generator, and ideal sensors returning their input bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from softtwin.config import ConfigError, SensorsConfig
from softtwin.model.sensors import sense_angle, sense_pressure, sensor_rng


def _times(n: int) -> np.ndarray:
    steps = np.random.default_rng(1).uniform(0.01, 0.05, n - 1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def test_ideal_sensors_return_the_input_bit_for_bit():
    t = _times(200)
    theta = np.random.default_rng(0).normal(size=(3, t.size))
    p = np.random.default_rng(1).normal(size=(2, t.size)) * 50
    rng = np.random.default_rng(5)
    np.testing.assert_array_equal(sense_angle(t, theta, SensorsConfig(), rng), theta)
    np.testing.assert_array_equal(sense_pressure(p, SensorsConfig(), rng), p)
    assert rng.standard_normal() == np.random.default_rng(5).standard_normal()  # nothing drawn


def test_delay_of_a_ramp_is_the_ramp_shifted_and_held_at_the_start():
    t = _times(300)
    theta = np.stack([2.0 * t, 0.5 + t])
    d = 0.137
    out = sense_angle(t, theta, SensorsConfig(angle_delay=d))
    lagged = np.maximum(t - d, 0.0)
    np.testing.assert_allclose(out[0], 2.0 * lagged, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[1], 0.5 + lagged, rtol=0, atol=1e-12)


def test_delay_of_a_sine_on_irregular_times():
    t = np.sort(np.random.default_rng(3).uniform(0.0, 5.0, 4000))
    t[0] = 0.0
    out = sense_angle(t, np.sin(2.0 * t), SensorsConfig(angle_delay=0.3))
    late = t > 0.4
    # linear interpolation of a sine with steps below 5 ms: error below h^2 / 8 * 4
    np.testing.assert_allclose(out[late], np.sin(2.0 * (t[late] - 0.3)), atol=2e-4)


def test_pressure_gain_offset():
    p = np.array([[0.0, 10.0, 50.0]])
    out = sense_pressure(p, SensorsConfig(pressure_gain=0.9, pressure_offset=-2.5))
    np.testing.assert_allclose(out, 0.9 * p - 2.5, rtol=0, atol=1e-12)


def test_noise_has_the_configured_spread_and_repeats_with_the_seed():
    t = np.linspace(0.0, 1.0, 20001)
    s = SensorsConfig(angle_noise=0.01, pressure_noise=0.7)
    a1 = sense_angle(t, np.zeros(t.size), s, sensor_rng(42))
    a2 = sense_angle(t, np.zeros(t.size), s, sensor_rng(42))
    a3 = sense_angle(t, np.zeros(t.size), s, sensor_rng(43))
    np.testing.assert_array_equal(a1, a2)
    assert not np.array_equal(a1, a3)
    assert a1.std() == pytest.approx(0.01, rel=0.03)
    assert abs(a1.mean()) < 4 * 0.01 / np.sqrt(t.size)
    pr = sense_pressure(np.full(t.size, 30.0), s, sensor_rng(42, key=1))
    assert pr.std() == pytest.approx(0.7, rel=0.03)
    assert pr.mean() == pytest.approx(30.0, abs=4 * 0.7 / np.sqrt(t.size))


def test_without_a_generator_there_is_no_noise():
    s = SensorsConfig(angle_noise=0.05, pressure_noise=1.0, pressure_offset=1.0)
    assert sensor_rng(None) is None
    np.testing.assert_array_equal(sense_angle([0.0, 1.0], [0.2, 0.3], s), [0.2, 0.3])
    np.testing.assert_array_equal(sense_pressure([0.0, 1.0], s), [1.0, 2.0])


def test_bad_arguments_are_refused():
    with pytest.raises(ConfigError, match="theta"):
        sense_angle([0.0, 1.0], [0.0, 1.0, 2.0], SensorsConfig())
    with pytest.raises(ConfigError, match="sensors"):
        sense_pressure([1.0], {"pressure_gain": 2.0})
