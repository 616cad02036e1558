"""python-control systems of the twin against the twin itself, with its zero-order hold."""

from __future__ import annotations

import builtins

import control
import numpy as np
import pytest

import softtwin as st
from softtwin.control import to_control

PRESETS = ["paper", "three-finger", "four-finger-two-pump"]


def zoh_response(sys, run):
    """The twin's input (held over each step) through the ZOH discretisation, at its samples."""
    dt = float(run.t[1] - run.t[0])
    disc = control.sample_system(sys, dt, method="zoh")
    return control.forced_response(disc, T=run.t, U=run.motor_speed).outputs


def profiles(n_pumps, n=300):
    """A step, a ramp and a delayed step per pump, inside the stroke and the pressure limit."""
    k = np.arange(n)
    scale = 1.0 + 0.5 * np.arange(n_pumps)[:, None]
    step = np.broadcast_to(1.5 * scale, (n_pumps, n))
    ramp = scale * np.linspace(0.0, 2.5, n)[None, :]
    delayed = np.where(k[None, :] >= 20, 1.8 * scale, 0.0)
    return {"step": step, "ramp": ramp, "delayed": delayed}


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("shape", ["step", "ramp", "delayed"])
def test_state_space_with_zoh_is_the_twin(preset, shape):
    cfg = st.load_config(preset)
    w = profiles(cfg.n_pumps)[shape]
    run = st.simulate(cfg, nominal=True, motor_speed=w)
    sys = to_control(cfg)
    assert np.max(np.abs(zoh_response(sys, run) - run.theta)) < 1e-6
    # the discretisation to_control makes is the same system
    disc = to_control(cfg, dt=cfg.dt)
    out = control.forced_response(disc, T=run.t, U=run.motor_speed).outputs
    assert np.max(np.abs(out - run.theta)) < 1e-6


def test_state_space_with_leak_is_the_twin():
    cfg = st.load_config("four-finger-two-pump").with_updates({"pumps.0.tau_leak": 2.0})
    w = profiles(cfg.n_pumps)["delayed"]
    run = st.simulate(cfg, nominal=True, motor_speed=w)
    assert np.max(np.abs(zoh_response(to_control(cfg), run) - run.theta)) < 1e-6


def test_naive_forced_response_misses_the_hold():
    """The continuous system under forced_response interpolates the input linearly between
    samples: on a grasp at 2 pi rad/s it lags the twin by about 4.5e-3 rad (docs/model.md)."""
    paper = st.load_config("paper")
    run = st.simulate(paper, target=1.0, speed=2 * np.pi, nominal=True)
    sys = to_control(paper)
    naive = control.forced_response(sys, T=run.t, U=run.motor_speed).outputs
    gap = np.max(np.abs(naive - run.theta))
    assert 4.0e-3 < gap < 5.0e-3
    # with the hold matched only the step where the motor stops inside is not held
    assert np.max(np.abs(zoh_response(sys, run) - run.theta)) < 2e-6


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("direction", ["load", "unload"])
def test_transfer_function_is_eq7(preset, direction):
    cfg = st.load_config(preset)
    ss = to_control(cfg, direction=direction)
    for i in range(cfg.n_fingers):
        tf = to_control(cfg, finger=i, direction=direction)
        assert isinstance(tf, control.TransferFunction)
        assert tf.input_labels == ["motor_speed"]
        assert tf.output_labels == [f"theta_{i}"]
        num, den = st.transfer_function(cfg, finger=i, direction=direction)
        np.testing.assert_array_equal(np.ravel(tf.num[0][0]), num)
        np.testing.assert_array_equal(np.ravel(tf.den[0][0]), den)
        # the state space's channel from finger i's pump is the same system (no leak)
        pump = cfg.fingers[i].pump
        channel = ss[i, pump]
        s = 1j * np.array([0.3, 1.0, 2.0, 7.0])
        np.testing.assert_allclose(channel(s), tf(s), rtol=1e-10)


def test_state_space_names_and_shape():
    cfg = st.load_config("four-finger-two-pump")
    sys = to_control(cfg)
    assert isinstance(sys, control.StateSpace)
    assert sys.input_labels == ["motor_speed_0", "motor_speed_1"]
    assert sys.output_labels == [f"theta_{i}" for i in range(4)]
    assert sys.state_labels[:2] == ["pressure_0", "pressure_1"]
    assert sys.state_labels[2:4] == ["theta_0", "omega_0"]
    assert sys.nstates == 2 + 2 * 4
    assert sys.name == cfg.name
    # a finger moves only with its own pump
    for i, f in enumerate(cfg.fingers):
        for j in range(cfg.n_pumps):
            dc = abs(sys[i, j](1j * 1.0))
            assert (dc > 0) == (j == f.pump)
    paper = to_control("paper")
    assert paper.input_labels == ["motor_speed"]
    assert to_control("paper", dt=0.01).dt == 0.01


def test_unload_damping_is_used():
    load = to_control("paper", finger=0)
    unload = to_control("paper", finger=0, direction="unload")
    cfg = st.load_config("paper")
    wn = cfg.fingers[0].resolved_wn
    assert np.ravel(load.den[0][0])[1] == pytest.approx(2 * cfg.fingers[0].zeta_load * wn)
    assert np.ravel(unload.den[0][0])[1] == pytest.approx(2 * cfg.fingers[0].zeta_unload * wn)


def test_gripper_accepted():
    g = st.Gripper("paper")
    np.testing.assert_array_equal(to_control(g).A, to_control("paper").A)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"finger": 2}, "finger = 2"),
        ({"finger": -1}, "finger = -1"),
        ({"direction": "up"}, "direction = 'up'"),
        ({"dt": 0.0}, "dt = 0.0"),
        ({"dt": 0.5}, "dt = 0.5"),
        ({"dt": float("nan")}, "dt = nan"),
        ({"dt": True}, "dt = True"),
    ],
)
def test_bad_arguments_name_the_parameter(kwargs, match):
    with pytest.raises(st.ConfigError, match=match):
        to_control("paper", **kwargs)


def test_missing_python_control_names_the_extra(monkeypatch):
    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "control":
            raise ModuleNotFoundError("No module named 'control'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(ImportError, match=r"softtwin\[control\]"):
        to_control("paper")
