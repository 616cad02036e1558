"""simulate and montecarlo report what a config's non-ideal sensors read, in text and --json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import softtwin as st
from softtwin.cli import main
from softtwin.config import load_config

SENSORS = {"angle_delay": 0.4, "pressure_offset": 3.0, "pressure_gain": 1.1}


def _config(tmp_path, **sensors):
    """The paper preset's file with a [sensors] block appended."""
    text = "\n".join(f"{k} = {v}" for k, v in sensors.items())
    preset = Path(st.__file__).parent / "presets" / "paper.toml"
    path = tmp_path / "sensed.toml"
    path.write_text(preset.read_text() + f"\n[sensors]\n{text}\n")
    return path, load_config(path)


def _run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_simulate_json_carries_the_sensor_readings_at_the_end(capsys, tmp_path):
    path, cfg = _config(tmp_path, **SENSORS)
    args = ("simulate", "--config", str(path), "--speed", "pi/3", "--duration", "1.2")
    data = json.loads(_run(capsys, *args, "--json"))
    run = st.simulate(cfg, speed=np.pi / 3, duration=1.2, nominal=True)
    assert data["final_theta"] == run.theta[:, -1].tolist()  # the state keeps its key
    # independent of the twin's sensor code: the state 0.4 s before the end, p * 1.1 + 3
    t = run.t
    expected = [np.interp(t[-1] - 0.4, t, th) for th in run.theta]
    np.testing.assert_allclose(data["final_theta_measured"], expected, rtol=1e-12)
    assert data["final_theta_measured"][0] < data["final_theta"][0] - 0.01  # still rising
    np.testing.assert_allclose(
        data["steady_state_error_measured"], run.target - np.array(expected), rtol=1e-12
    )
    np.testing.assert_allclose(
        data["final_pressure_measured"], 1.1 * run.pressure[:, -1] + 3.0, rtol=1e-12
    )
    assert data["sensors"]["angle_delay"] == 0.4
    text = _run(capsys, *args)
    assert f"sensor reads {expected[0]:.5f} rad" in text
    assert f"sensor reads {1.1 * run.pressure[0, -1] + 3.0:.3f} kPa" in text


def test_simulate_json_of_ideal_sensors_keeps_its_keys(capsys):
    data = json.loads(_run(capsys, "simulate", "--speed", "2pi", "--json"))
    assert set(data) == {
        "config",
        "speed",
        "target",
        "final_theta",
        "steady_state_error",
        "max_spread_deg",
        "duration",
        "cycles",
    }
    data = json.loads(_run(capsys, "montecarlo", "--samples", "20", "--json", "--quiet"))
    assert "sensors" not in data and "sigma_ess_true" not in data


def test_montecarlo_json_reports_the_sensed_and_the_state_spread(capsys, tmp_path):
    path, cfg = _config(tmp_path, angle_noise=0.05)
    args = ("montecarlo", "--config", str(path), "--samples", "300", "--seed", "4")
    data = json.loads(_run(capsys, *args, "--json", "--quiet"))
    plain = st.monte_carlo("paper", speed=2 * np.pi, samples=300, seed=4)
    # the state's spread is the ideal twin's; the sensed one adds the noise in quadrature
    np.testing.assert_allclose(data["sigma_ess_true"], plain.sigma_ess, rtol=1e-12)
    np.testing.assert_allclose(data["mean_ess_true"], plain.mean_ess, rtol=1e-12)
    gap = np.array(data["sigma_ess"]) ** 2 - plain.sigma_ess**2
    np.testing.assert_allclose(gap, 0.05**2, rtol=0.4)
    assert data["sensors"]["angle_noise"] == 0.05
    text = _run(capsys, *args, "--quiet")
    assert "e_ss as the sensors read" in text
    assert f"{plain.sigma_ess[0]:.4f}" in text
