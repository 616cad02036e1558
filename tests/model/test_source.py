"""Pressure sources: the regulator's exact solution against closed forms and solve_ivp, and the
ripple-robust loading direction on the shared real logs and on a synthetic triangle."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softtwin.config import ConfigError
from softtwin.model.source import DEFAULT_DEADBAND, loading_direction, regulator_pressure

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "asu-softarm"


def _irregular_times(n: int, seed: int = 0, t_end: float = 3.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.2, 1.8, n - 1)
    return np.concatenate([[0.0], np.cumsum(steps) / steps.sum() * t_end])


def test_pure_lag_is_the_exponential():
    t = _irregular_times(60)
    p = regulator_pressure(t, np.full(t.size, 40.0), tau=0.3, rate_limit=0.0)
    np.testing.assert_allclose(p, 40.0 * (1.0 - np.exp(-t / 0.3)), rtol=1e-12, atol=1e-12)


def test_pure_rate_limit_is_the_ramp_to_the_set_point():
    t = _irregular_times(50)
    p = regulator_pressure(t, np.full(t.size, 40.0), tau=0.0, rate_limit=25.0)
    np.testing.assert_allclose(p, np.minimum(25.0 * t, 40.0), rtol=0, atol=1e-12)


def test_no_lag_and_no_limit_follow_the_set_point_one_sample_later():
    t = _irregular_times(20)
    u = np.linspace(0.0, 30.0, t.size)
    p = regulator_pressure(t, u, tau=0.0, rate_limit=0.0, p0=0.0)
    np.testing.assert_array_equal(p[1:], u[:-1])


def test_lag_and_limit_ramp_then_decay():
    tau, r, u = 0.2, 50.0, 60.0
    t1 = (u - r * tau) / r  # the error reaches r tau after this ramp
    t = _irregular_times(80)
    p = regulator_pressure(t, np.full(t.size, u), tau=tau, rate_limit=r)
    expected = np.where(t <= t1, r * t, u - r * tau * np.exp(-(t - t1) / tau))
    np.testing.assert_allclose(p, expected, rtol=1e-12, atol=1e-12)


def test_steps_up_and_down_match_solve_ivp():
    tau, r = 0.15, 80.0
    t = _irregular_times(120, seed=3, t_end=4.0)
    u = np.where(t < 1.0, 50.0, np.where(t < 2.5, 10.0, 70.0))
    p = regulator_pressure(t, u, tau=tau, rate_limit=r)
    state = 0.0
    for k in range(t.size - 1):
        uk = u[k]
        sol = solve_ivp(
            lambda _s, y: [np.clip((uk - y[0]) / tau, -r, r)],
            (t[k], t[k + 1]),
            [state],
            rtol=1e-11,
            atol=1e-11,
            max_step=0.002,
        )
        state = sol.y[0, -1]
        assert p[k + 1] == pytest.approx(state, abs=1e-6)


def test_the_set_point_is_capped_to_the_pump():
    t = np.linspace(0.0, 5.0, 101)
    p = regulator_pressure(t, np.full(t.size, 500.0), tau=0.1, rate_limit=0.0, max_pressure=80.0)
    assert p.max() <= 80.0
    assert p[-1] == pytest.approx(80.0, rel=1e-9)


def test_rows_are_independent_regulators():
    t = np.linspace(0.0, 1.0, 11)
    u = np.stack([np.full(11, 10.0), np.full(11, 20.0)])
    p = regulator_pressure(t, u, tau=0.1, rate_limit=0.0)
    np.testing.assert_allclose(p[1], 2.0 * p[0], rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"tau": -1.0, "rate_limit": 0.0}, "tau"),
        ({"tau": 0.1, "rate_limit": float("nan")}, "rate_limit"),
        ({"tau": 0.1, "rate_limit": 0.0, "max_pressure": 0.0}, "max_pressure"),
        ({"tau": 0.1, "rate_limit": 0.0, "p0": float("inf")}, "p0"),
    ],
)
def test_bad_constants_are_refused_by_name(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        regulator_pressure([0.0, 1.0], [1.0, 1.0], **kwargs)


def test_bad_times_and_set_points_are_refused():
    with pytest.raises(ConfigError, match="t:"):
        regulator_pressure([0.0, 0.0], [1.0, 1.0], tau=0.1, rate_limit=0.0)
    with pytest.raises(ConfigError, match="setpoint"):
        regulator_pressure([0.0, 1.0], [1.0, np.nan], tau=0.1, rate_limit=0.0)
    with pytest.raises(ConfigError, match="setpoint"):
        regulator_pressure([0.0, 1.0], [1.0, 1.0, 1.0], tau=0.1, rate_limit=0.0)


def test_direction_refuses_bad_band_and_initial():
    with pytest.raises(ConfigError, match="deadband"):
        loading_direction([0.0, 1.0], deadband=-1.0)
    with pytest.raises(ConfigError, match="initial"):
        loading_direction([0.0, 1.0], initial=0)
    with pytest.raises(ConfigError, match="pressure"):
        loading_direction([0.0, np.inf])


def test_triangle_with_ripple_gives_one_segment_per_ramp():
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 8.0, 2001)
    tri = 50.0 * (1.0 - np.abs((t % 4.0) - 2.0) / 2.0)  # peaks at t = 2 and 6, troughs at 0, 4, 8
    ripple = 1.0 * np.sin(2 * np.pi * 7.0 * t) + rng.normal(0.0, 0.3, t.size)
    d = loading_direction(tri + ripple)
    segments = 1 + int(np.count_nonzero(np.diff(d)))
    assert segments == 4  # load, unload, load, unload
    true = np.where((t % 4.0) < 2.0, 1, -1)
    # the trigger turns once the pressure left the last extreme by the band: a lag of at most
    # (band + ripple) / slope = (5 + 2.5) / 25 s after each turning point
    wrong = d != true
    assert np.all((t[wrong] % 2.0) <= (DEFAULT_DEADBAND + 2.5) / 25.0)
    # the raw slope's sign flips at nearly every sample of ripple
    assert np.count_nonzero(np.diff(np.sign(np.diff(tri + ripple)))) > 100


def _trial(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    cols = rows[0]
    values = np.array(rows[1:], dtype=float)
    return {c: values[:, i] for i, c in enumerate(cols)}


@pytest.mark.skipif(not DATA.is_dir(), reason="shared real data not present")
def test_real_regulator_logs_give_one_loading_and_one_unloading_segment_per_step():
    files = sorted(DATA.glob("*.csv"))
    assert len(files) == 9
    for path in files:
        d = _trial(path)
        p, cmd = d["pressure"], d["pressure_command"]
        direction = loading_direction(p)
        runs = np.split(direction, np.flatnonzero(np.diff(direction)) + 1)
        signs = [int(r[0]) for r in runs]
        assert signs == [1, -1, 1, -1], path.name  # two steps, each loaded then released
        # each unloading segment starts after a release of the set point
        on = cmd > 0.5 * cmd.max()
        starts = np.flatnonzero(np.diff(direction) < 0) + 1
        for k in starts:
            assert not on[k], path.name
        # a deadband of zero reads the ripple as dozens of cycles, as the issue reports
        raw = loading_direction(p, deadband=0.0)
        assert np.count_nonzero(np.diff(raw)) > 40, path.name


def test_travel_path_is_the_kernels_motor_travel():
    from softtwin.config import load_config
    from softtwin.engine.rollout import GripperState, advance
    from softtwin.model.params import GripperArrays
    from softtwin.model.source import travel_path

    a = GripperArrays.from_config(load_config("paper"))
    rng = np.random.default_rng(0)
    w = rng.uniform(-6.0, 6.0, (1, 300))
    goal = np.where(w > 0, a.stroke[0], 0.0)
    phi = travel_path(w, goal, 0.01, a.stroke)
    state = GripperState.initial(1, a)
    ends = []
    for k in range(w.shape[1]):
        advance(
            a, np.zeros((1, 2, 2)), state, w[None, :, k : k + 1], goal[None, :, k : k + 1], 0.01, 2
        )
        ends.append(state.phi[0, 0])
    np.testing.assert_allclose(phi[0, 1:], ends, rtol=0, atol=1e-9)
    assert phi.min() >= 0.0 and phi.max() <= a.stroke[0]


def test_regulator_commands_leave_syringes_alone_and_reproduce_the_regulator():
    from softtwin.config import GripperConfig, load_config
    from softtwin.model.params import GripperArrays
    from softtwin.model.source import regulator_commands, source_arrays, travel_path

    cfg = load_config("one-finger")
    a = GripperArrays.from_config(cfg)
    w = np.concatenate([np.full((1, 50), 4.0), np.zeros((1, 50)), np.full((1, 60), -4.0)], axis=1)
    goal = np.where(w > 0, 2.0, 0.0)
    same_w, same_goal, sp = regulator_commands(a, cfg.pumps, w, goal, 0.01)
    assert sp is None and same_w is w and same_goal is goal
    d = cfg.model_dump()
    d["pumps"][0].update(source="regulator", tau=0.15, rate_limit=20.0)
    reg = GripperConfig.model_validate(d)
    ka = source_arrays(a, [True])
    assert ka.inv_tau_leak[0] == 0.0 and ka.stroke[0] >= a.max_pressure[0] / a.B[0]
    w2, goal2, sp = regulator_commands(ka, reg.pumps, w, goal, 0.01)
    t = 0.01 * np.arange(w.shape[1] + 1)
    p = regulator_pressure(t, sp[0], tau=0.15, rate_limit=20.0)
    # the equivalent motion's travel, times B, is the regulator's pressure
    phi = travel_path(w2, goal2, 0.01, ka.stroke)
    np.testing.assert_allclose(a.B[0] * phi[0], p, rtol=0, atol=1e-8)
    # the set point is the syringe's pressure at each step's end
    phi_syr = travel_path(w, goal, 0.01, [np.inf])
    np.testing.assert_allclose(sp[0, :-1], a.B[0] * phi_syr[0, 1:], rtol=0, atol=1e-12)
