"""Fingers driven by a pressure trace: the numba kernel against its numpy reference and against
scipy's solve_ivp, the direction picking zeta, hard stops and argument checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softtwin.config import ConfigError, load_config
from softtwin.engine.driven import drive_fingers
from softtwin.model.params import GripperArrays
from softtwin.model.source import loading_direction


def _times(n: int, t_end: float, seed: int = 0) -> np.ndarray:
    steps = np.random.default_rng(seed).uniform(0.5, 1.5, n - 1)
    return np.concatenate([[0.0], np.cumsum(steps) / steps.sum() * t_end])


def _pressure(t: np.ndarray) -> np.ndarray:
    """Two smooth steps up and down, plus ripple, kPa."""
    step = 60.0 / (1 + np.exp(-(t - 0.5) / 0.05)) - 60.0 / (1 + np.exp(-(t - 3.0) / 0.08))
    return np.maximum(step + 0.8 * np.sin(2 * np.pi * 9.0 * t), 0.0)


def _ivp(t, p, direction, wn, zl, zu, g, k2=0.0, k3=0.0):
    """The finger equation integrated interval by interval (zeta switches at samples)."""
    y = np.array([0.0, 0.0])
    out = [0.0]
    for k in range(t.size - 1):
        zeta = zl if direction[k] > 0 else zu
        slope = (p[k + 1] - p[k]) / (t[k + 1] - t[k])

        def rhs(s, state, k=k, zeta=zeta, slope=slope):
            th, om = state
            pk = p[k] + slope * (s - t[k])
            f = th * (1 + k2 * th + k3 * th * th)
            return [om, wn * wn * g * pk - 2 * zeta * wn * om - wn * wn * f]

        sol = solve_ivp(rhs, (t[k], t[k + 1]), y, rtol=1e-11, atol=1e-12, method="DOP853")
        y = sol.y[:, -1]
        out.append(y[0])
    return np.array(out)


@pytest.mark.parametrize(("k2", "k3"), [(0.0, 0.0), (0.3, 0.2)])
def test_kernel_matches_solve_ivp_on_irregular_times(k2, k3):
    t = _times(400, 5.0)
    p = _pressure(t)
    d = loading_direction(p)
    wn, zl, zu, g = 6.5, 0.9, 1.6, 0.008
    theta = drive_fingers(
        "one-finger", t, p, wn=wn, zeta_load=zl, zeta_unload=zu, gain=g, k2=k2, k3=k3
    )
    expected = _ivp(t, p, d, wn, zl, zu, g, k2, k3)
    assert expected.max() > 0.2  # the trace bends the finger well away from its stops
    np.testing.assert_allclose(theta[0], expected, rtol=0, atol=2e-7)


def test_kernel_equals_reference():
    t = _times(300, 4.0, seed=2)
    p = np.stack([_pressure(t), 0.5 * _pressure(t + 0.2)])
    a = GripperArrays.from_config(load_config("four-finger-two-pump"))
    fast = drive_fingers(a, t, p, substeps=3)
    ref = drive_fingers(a, t, p, substeps=3, reference=True)
    assert a.n_pumps == 2 and fast.shape == (a.n_fingers, t.size)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12)


def test_direction_picks_zeta():
    t = np.linspace(0.0, 3.0, 301)
    p = np.full(t.size, 40.0)
    load = drive_fingers("one-finger", t, p, direction=np.ones(t.size), zeta_load=0.2)
    unload = drive_fingers("one-finger", t, p, direction=-np.ones(t.size), zeta_load=0.2)
    same = drive_fingers("one-finger", t, p, direction=-np.ones(t.size), zeta_unload=0.2)
    assert load.max() > 1.3 * 40 * 0.0048  # underdamped overshoot with zeta 0.2
    assert unload.max() <= 40 * 0.0048 * (1 + 1e-9)  # the preset's zeta_unload of 1
    np.testing.assert_array_equal(load, same)


def test_the_default_direction_ignores_ripple():
    t = np.linspace(0.0, 4.0, 801)
    p = _pressure(t)
    auto = drive_fingers("one-finger", t, p, zeta_unload=3.0)
    by_hand = drive_fingers(
        "one-finger", t, p, zeta_unload=3.0, direction=loading_direction(p, deadband=5.0)
    )
    raw = drive_fingers(
        "one-finger", t, p, zeta_unload=3.0, direction=loading_direction(p, deadband=0.0)
    )
    np.testing.assert_array_equal(auto, by_hand)
    assert np.abs(raw - auto).max() > 1e-3  # the ripple's flips would change the response


def test_hard_stops_hold_the_angle():
    t = np.linspace(0.0, 3.0, 301)
    theta = drive_fingers("one-finger", t, np.full(t.size, 500.0), theta_max=0.5, zeta_load=0.3)
    assert theta.max() == 0.5
    assert np.all(theta[0, -50:] == 0.5)
    neg = drive_fingers("one-finger", t, np.full(t.size, -50.0))
    assert np.all(neg == 0.0)


def test_initial_state_and_overrides_per_finger():
    t = np.linspace(0.0, 2.0, 201)
    p = np.zeros(t.size)
    theta = drive_fingers("paper", t, p, theta0=[0.3, 0.0], gain=[0.01, 0.02])
    assert theta[0, 0] == 0.3 and theta[1, 0] == 0.0
    assert theta[0, -1] < 0.3  # the bent finger relaxes


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"pressure": np.zeros(5)}, "pressure"),
        ({"t": np.array([0.0, 1.0, 1.0, 2.0])}, "t"),
        ({"direction": np.zeros(4)}, "direction"),
        ({"substeps": 0}, "substeps"),
        ({"wn": -1.0}, "wn"),
        ({"gain": [1.0, 2.0]}, "gain"),
        ({"pressure": np.array([0.0, np.nan, 0.0, 0.0])}, "pressure"),
    ],
)
def test_bad_arguments_are_refused_by_name(kwargs, name):
    args = {"t": np.array([0.0, 0.1, 0.3, 0.4]), "pressure": np.zeros(4)}
    args.update(kwargs)
    t, p = args.pop("t"), args.pop("pressure")
    with pytest.raises(ConfigError, match=name):
        drive_fingers("one-finger", t, p, **args)
