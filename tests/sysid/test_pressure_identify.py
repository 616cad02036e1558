"""Pressure-driven identification on synthetic regulator logs made with the twin and its sensors.

The logs are made with the twin's own pieces: the regulator's chamber pressure
(:func:`softtwin.model.source.regulator_pressure`), the fingers driven by it
(:func:`softtwin.engine.driven.drive_fingers`) and the sensors
(:func:`softtwin.model.sensors.sense_angle`, :func:`~softtwin.model.sensors.sense_pressure`)
with a known angle delay and pressure offset, at irregular sample times.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from softtwin.cli import main
from softtwin.config import load_config
from softtwin.engine.driven import drive_fingers
from softtwin.model.sensors import sense_angle, sense_pressure
from softtwin.model.source import regulator_pressure
from softtwin.sysid import identify, load_data, validate
from softtwin.sysid.driven_fit import combinations

TRUE = {
    "pumps.0.source": "regulator",
    "pumps.0.tau": 0.12,
    "pumps.0.rate_limit": 90.0,
    "fingers.0.wn": 9.0,
    "fingers.0.zeta_load": 0.8,
    "fingers.0.zeta_unload": 1.6,
    "fingers.0.G": 0.0050,
    "sensors.angle_delay": 0.15,
    "sensors.pressure_offset": 3.0,
    "sensors.angle_noise": 0.002,
    "sensors.pressure_noise": 0.3,
}


def true_config(**changes):
    return load_config("one-finger").with_updates(TRUE | changes)


def make_trial(cfg, seed, levels=(80.0, 50.0), on=4.0, off=4.0, substeps=8):
    """Set-point steps through the regulator, fingers and sensors; irregular 20-40 ms samples."""
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.02, 0.04, size=2000))])
    t = t[t < 0.5 + len(levels) * (on + off)]
    u = np.zeros_like(t)
    for k, level in enumerate(levels):
        start = 0.5 + k * (on + off)
        u[(t >= start) & (t < start + on)] = level
    pump = cfg.pumps[0]
    p = regulator_pressure(t, u, tau=pump.tau, rate_limit=pump.rate_limit)
    theta = drive_fingers(cfg, t, p, substeps=substeps)
    return {
        "t": t,
        "pressure": sense_pressure(p, cfg.sensors, rng),
        "pressure_command": u,
        "theta_0": sense_angle(t, theta, cfg.sensors, rng)[0],
    }


def write(folder, name, cols, session=None):
    keys = list(cols) + (["session"] if session else [])
    lines = ["# synthetic: made with the twin and its sensors", ",".join(keys)]
    for k in range(cols["t"].size):
        row = [f"{cols[c][k]:.9g}" for c in cols] + ([session] if session else [])
        lines.append(",".join(row))
    path = folder / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("regulator")
    cfg = true_config()
    for k, levels in enumerate([(80.0, 50.0), (60.0, 90.0), (70.0, 40.0)]):
        write(folder, f"step_{k + 1}.csv", make_trial(cfg, k, levels))
    return folder


@pytest.fixture(scope="module")
def result(logs):
    return identify(logs, "one-finger")


def inside(res, path, truth):
    p = res.parameter(path)
    assert p.status == "fitted", (path, p)
    assert p.low <= truth <= p.high, (path, truth, p.low, p.high, p.value)
    return p


def test_known_sensor_offset_and_delay_are_recovered_within_their_intervals(result):
    delay = inside(result, "sensors.angle_delay", 0.15)
    offset = inside(result, "sensors.pressure_offset", 3.0)
    assert delay.high - delay.low < 0.05 and offset.high - offset.low < 2.0
    cfg = result.config
    assert cfg.sensors.angle_delay == pytest.approx(delay.value)
    assert cfg.sensors.pressure_offset == pytest.approx(offset.value)


def test_finger_and_regulator_are_recovered_and_written_as_a_regulator(result):
    for path in ("fingers.0.wn", "fingers.0.zeta_load", "fingers.0.zeta_unload", "fingers.0.G"):
        inside(result, path, TRUE[path])
    inside(result, "pumps.0.tau", 0.12)
    inside(result, "pumps.0.rate_limit", 90.0)
    assert result.config.pumps[0].source == "regulator"
    assert result.to_dict()["config"]["pumps"][0]["source"] == "regulator"
    # the offset is not absorbed into G: G within 2% of the truth
    assert result.config.fingers[0].G == pytest.approx(0.005, rel=0.02)


def test_written_config_fits_its_trials_as_well_as_their_own_fits_and_nothing_warns(result):
    assert not result.warnings
    for tf in result.trial_fits:
        assert tf.fit_percent[0] > 97.0
        assert tf.fit_percent[0] >= tf.fit_percent_own[0] - 10.0


def test_one_session_keeps_sigma_gain_and_says_why(result):
    p = result.parameter("uncertainty.sigma_gain")
    assert p.status == "undetermined" and "one session" in p.note
    assert result.config.uncertainty.sigma_gain == 0.0


def test_correlation_matrix_and_combinations_come_from_the_joint_covariance(result):
    c = result.correlations[0]
    m = np.array(c["matrix"])
    assert m.shape == (len(c["names"]),) * 2
    np.testing.assert_allclose(np.diag(m), 1.0)
    np.testing.assert_allclose(m, m.T)
    assert all(np.abs(m).ravel() <= 1 + 1e-9)
    rel = [k["rel_se"] for k in c["combinations"]]
    assert rel == sorted(rel)
    ff = result.pressure_fits[0]
    names, vals, cov = ff.summary_cov()
    assert names == c["names"]
    np.testing.assert_allclose(np.sqrt(np.diag(cov))[:-1], ff.lsq.se[: len(names) - 1])


def test_combinations_of_a_known_covariance():
    # log a and log b perfectly correlated with slope 2: a^2 / b is fixed exactly
    va, a, b = 0.01, 2.0, 3.0
    cov = np.array([[va * a * a, 2 * va * a * b], [2 * va * a * b, 4 * va * b * b]])
    best, worst = combinations(["a", "b"], [a, b], cov)
    # log b - 2 log a is fixed; normalised to the largest exponent 1: a^1 b^-0.5
    assert best["exponents"] == pytest.approx({"a": 1.0, "b": -0.5})
    assert best["value"] == pytest.approx(a / np.sqrt(b))
    assert best["rel_se"] == pytest.approx(0.0, abs=1e-6)
    # the open direction: a^0.5 b^1 (normalised), relative s.e. sqrt(var) along it
    assert worst["exponents"] == pytest.approx({"a": 0.5, "b": 1.0})
    assert worst["rel_se"] == pytest.approx(np.sqrt(va * (0.5 + 2) ** 2), rel=1e-6)


def test_two_sessions_give_each_sessions_gain_and_sigma_gain(tmp_path):
    base = true_config()
    other = true_config(**{"fingers.0.G": 0.0065})
    for k in range(2):
        write(tmp_path, f"a_{k}.csv", make_trial(base, 10 + k), session="day1")
        write(tmp_path, f"b_{k}.csv", make_trial(other, 20 + k), session="day2")
    res = identify(tmp_path, "one-finger")
    gains = {sg.session: sg.gain for sg in res.session_gains}
    assert gains["day1"] == pytest.approx(0.0050, rel=0.02)
    assert gains["day2"] == pytest.approx(0.0065, rel=0.02)
    expect = np.std([0.0050, 0.0065], ddof=1) / np.mean([0.0050, 0.0065])
    assert res.config.uncertainty.sigma_gain == pytest.approx(expect, rel=0.1)
    assert res.parameter("uncertainty.sigma_gain").status == "fitted"
    # one config cannot fit both sessions' gains, and says so for every trial
    gaps = [w for w in res.warnings if "more than 10 points worse" in w]
    assert len(gaps) == 4
    assert res.to_dict()["session_gains"][0]["session"] in ("day1", "day2")


def test_validate_replays_the_written_config(tmp_path, logs, result):
    cfg_path = result.write_config(tmp_path / "fitted.toml")
    v = validate(cfg_path, logs)
    assert [r.input for r in v.trials] == ["pressure"] * 3
    for r, tf in zip(v.trials, result.trial_fits):
        assert r.fit[0] == pytest.approx(tf.fit_percent[0], abs=1e-6)
    assert v.fit_median > 97.0


def test_validate_from_the_set_point_when_no_pressure_is_logged(tmp_path, result):
    cols = make_trial(true_config(), 5)
    del cols["pressure"]
    write(tmp_path, "cmd.csv", cols)
    v = validate(true_config(), tmp_path)
    assert v.trials[0].input == "pressure_command"
    assert v.trials[0].fit[0] > 97.0
    with pytest.raises(ValueError, match="source"):
        validate("one-finger", tmp_path)  # a syringe cannot take a set point


def test_cli_identify_json_has_warnings_and_sessions(tmp_path, logs, capsys):
    out = tmp_path / "fitted.toml"
    assert (
        main(["identify", str(logs), "--preset", "one-finger", "--out", str(out), "-q", "--json"])
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert doc["warnings"] == [] and "correlations" in doc and "session_gains" in doc
    assert load_data(logs).trials[0].pressure_command is not None
    assert load_config(out).pumps[0].source == "regulator"


def test_plot_replay_draws_measured_against_replayed(logs, result):
    from softtwin.plotting.sysid import plot_replay

    r = validate(result.config, logs).trials[0]
    fig = plot_replay(r)
    top, res = fig.axes[:2]
    assert r.label in top.get_title() and "pressure" in top.get_title()
    sim_line = top.get_lines()[0]
    np.testing.assert_allclose(sim_line.get_ydata(), np.degrees(r.simulated[0]))
    np.testing.assert_allclose(
        res.get_lines()[0].get_ydata(), np.degrees(r.measured[0] - r.simulated[0])
    )


def test_holdout_trials_are_replayed_apart(logs):
    res = identify(logs, "one-finger", holdout=0.34, seed=3)
    assert len(res.trial_fits) == 2 and len(res.holdout_fits) == 1
    held = res.holdout_fits[0]
    assert held.role == "holdout" and held.label not in res.pressure_fits[0].gains
    assert held.fit_percent[0] > 97.0


def test_a_parameter_at_a_bound_of_its_search_is_a_warning(tmp_path):
    """An unloading far slower than any damping the search allows: zeta_unload ends on its
    upper bound (20), and identify says so."""
    cfg = true_config(**{"fingers.0.zeta_unload": 60.0, "substeps": 20})
    for k in range(2):
        write(tmp_path, f"slow_{k}.csv", make_trial(cfg, 30 + k, substeps=80))
    res = identify(tmp_path, "one-finger")
    assert any("zeta_unload sits at a bound of its search (20)" in w for w in res.warnings)
    assert any("zeta_unload" in w for w in res.to_dict()["warnings"])


def test_an_offset_the_data_do_not_pin_down_keeps_the_prior_and_says_so(logs, monkeypatch):
    """With a resolution finer than the fit's interval, the offset counts as undetermined: a
    note says so, the prior (0) is written and the fit is repeated without it."""
    import sys

    # the module, not the function of the same name that softtwin.sysid exports
    monkeypatch.setattr(sys.modules["softtwin.sysid.identify"], "OFFSET_RESOLUTION", 1e-6)
    res = identify(logs, "one-finger")
    p = res.parameter("sensors.pressure_offset")
    assert p.status == "undetermined" and p.value == 0.0 and p.low is None
    assert res.config.sensors.pressure_offset == 0.0
    assert any("do not determine the pressure offset" in n for n in res.notes)
    assert "offset" not in res.pressure_fits[0].names
    # the delay is still fitted, and the refit without the offset absorbs 3 kPa into the fit
    assert res.parameter("sensors.angle_delay").status == "fitted"


def test_report_of_a_pressure_driven_fit(tmp_path, result):
    written = result.write_report(tmp_path / "report")
    names = sorted(p.name for p in written)
    assert names == ["report.json", "report.md"] + [f"trial_0{k}_train.png" for k in range(3)]
    text = (tmp_path / "report" / "report.md").read_text()
    for heading in ("## Sessions", "## Correlations of finger 0", "## Notes"):
        assert heading in text
    assert "Step metrics" not in text and "## Warnings" not in text
    assert "driven by each trial's logged pressure" in text
    assert "not fitted on the pressure-driven path" in text
    doc = json.loads((tmp_path / "report" / "report.json").read_text())
    assert doc["warnings"] == [] and doc["correlations"]["0"]["names"][0] == "wn"
