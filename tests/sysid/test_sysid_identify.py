"""Identification round trips: logs simulated by the twin from known parameters, through a
sensor model (delay, noise, quantisation), are identified back.

Tolerances (issue 5): wn and gains within 2%, damping ratios within 5%, the spread table within
sampling error. Oracles: the known true config, and for sampled trials the draws themselves
(``standard_draws`` + ``sampled_parameters`` give each trial's true zeta and wn).
Data sets are small and shared through module-scoped fixtures.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from softtwin.cli import main
from softtwin.config import ConfigError, load_config
from softtwin.model.params import GripperArrays
from softtwin.model.stiffness import restoring_curve
from softtwin.model.uncertainty import sampled_parameters, standard_draws
from softtwin.sysid import DataError, identify, load_data
from softtwin.sysid.synthetic import (
    SensorModel,
    cyclic_profile,
    step_profile,
    synthesize,
    trials_table,
    write_csv,
)

ROOT = Path(__file__).resolve().parents[2]
DT = 0.05
TRUE = load_config("paper").with_updates(
    {
        "pumps.0.B": 11.6,
        "fingers.0.wn": 1.74,
        "fingers.0.zeta_load": 0.63,
        "fingers.0.zeta_unload": 0.86,
        "fingers.0.G": 0.0134,
        "fingers.1.wn": 2.02,
        "fingers.1.zeta_load": 0.77,
        "fingers.1.zeta_unload": 0.92,
        "fingers.1.G": 0.0121,
        "softening.d_inf": 0.2,
        "softening.N_c": 6.0,
        "softening.tau_rec": 40.0,
    }
)
SPEEDS = (2 * math.pi, 4 * math.pi / 3, math.pi)


def padded(profiles):
    n = max(p.size for p in profiles)
    return [np.concatenate([p, np.zeros(n - p.size)]) for p in profiles]


def step_trials(cfg, speeds, *, deflate=True, seeds=None, noise0=0, travel=6.0, hold=5.0):
    profiles = padded(
        [step_profile(v, travel, DT, hold=hold, rest=hold, deflate=deflate) for v in speeds]
    )
    seeds = seeds or [None] * len(speeds)
    return [
        synthesize(cfg, p, DT, seed=s, nominal=s is None, noise_seed=noise0 + k)
        for k, (p, s) in enumerate(zip(profiles, seeds))
    ]


def drop(trials, column):
    return [{k: v for k, v in tr.items() if k != column} for tr in trials]


def write_trials(folder: Path, name: str, trials) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / name, trials_table(trials))
    return folder


def true_value(cfg, path: str) -> float:
    node = cfg.model_dump()
    for part in path.split("."):
        node = node[int(part)] if part.isdigit() else node[part]
    return float(node)


def check(result, path, truth, rel):
    p = result.parameter(path)
    assert p.status == "fitted", (path, p)
    assert p.value == pytest.approx(truth, rel=rel), path
    # the 95% interval is honest enough: the truth is within three half-widths of the estimate
    assert abs(p.value - truth) <= 3 * (p.high - p.low) / 2, (path, p.value, truth, p.low, p.high)


# -------------------------------------------------------------------------- nominal trials


@pytest.fixture(scope="module")
def nominal_trials():
    return step_trials(TRUE, SPEEDS)


@pytest.fixture(scope="module")
def nominal_dir(tmp_path_factory, nominal_trials):
    return write_trials(tmp_path_factory.mktemp("nominal"), "steps.csv", nominal_trials)


@pytest.fixture(scope="module")
def nominal(nominal_dir):
    return identify(nominal_dir, "paper")


@pytest.mark.parametrize("finger", [0, 1])
def test_round_trip_recovers_wn_gains_and_damping(nominal, finger):
    f = f"fingers.{finger}"
    check(nominal, f"{f}.wn", true_value(TRUE, f"{f}.wn"), 0.02)
    check(nominal, f"{f}.G", true_value(TRUE, f"{f}.G"), 0.02)
    check(nominal, f"{f}.zeta_load", true_value(TRUE, f"{f}.zeta_load"), 0.05)
    check(nominal, f"{f}.zeta_unload", true_value(TRUE, f"{f}.zeta_unload"), 0.05)
    delay = nominal.parameter(f"{f}.delay")
    assert delay.status == "nuisance" and delay.value == pytest.approx(0.03, abs=0.01)


def test_round_trip_recovers_the_pump_gain(nominal):
    check(nominal, "pumps.0.B", 11.6, 0.02)
    assert nominal.config.pumps[0].B == nominal.parameter("pumps.0.B").value


def test_angle_delay_is_written_into_the_sensors(nominal):
    p = nominal.parameter("sensors.angle_delay")
    assert p.status == "fitted" and p.low <= 0.03 <= p.high
    assert nominal.config.sensors.angle_delay == pytest.approx(p.value)


def test_pressure_offset_is_fitted_with_b_not_absorbed_into_it(tmp_path, nominal_trials):
    """A +3 kPa pressure-sensor offset is fitted (p = B q + offset), B stays within 1%."""
    shifted = [dict(tr, pressure=np.asarray(tr["pressure"]) + 3.0) for tr in nominal_trials]
    res = identify(write_trials(tmp_path, "offset.csv", shifted), "paper")
    check(res, "sensors.pressure_offset", 3.0, 0.02)  # within three half-widths, as below
    assert res.config.sensors.pressure_offset == res.parameter("sensors.pressure_offset").value
    check(res, "pumps.0.B", 11.6, 0.01)
    for i in (0, 1):
        check(res, f"fingers.{i}.G", true_value(TRUE, f"fingers.{i}.G"), 0.02)


def test_fitted_config_holds_the_fitted_values_and_reproduces_the_trials(nominal):
    cfg = nominal.config
    for p in nominal.parameters:
        if p.status == "fitted" and p.path.startswith(("fingers", "pumps")):
            assert true_value(cfg, p.path) == p.value
    assert nominal.fit_summary("train")["min"] > 97.0  # nominal trials: only sensor noise left
    for tf in nominal.trial_fits:
        for f in tf.fingers:
            assert tf.rmse[f] < 2 * SensorModel().angle_noise
            m = tf.metrics[f]["load"]
            assert m["simulated"]["overshoot"] == pytest.approx(m["measured"]["overshoot"], abs=1.5)


def test_undetermined_parts_keep_the_prior(nominal):
    prior = load_config("paper")
    for path in (
        "fingers.0.k2",
        "fingers.1.k3",
        "softening.d_inf",
        "softening.N_c",
        "uncertainty.sigma_zeta.0",
        "fingers.0.spread_scale",
    ):
        p = nominal.parameter(path)
        assert p.status == "undetermined" and p.low is None, path
    assert nominal.config.softening == prior.softening
    assert nominal.config.uncertainty == prior.uncertainty
    assert "no large-amplitude" in nominal.parameter("fingers.0.k2").note


def test_sparse_jacobian_branch_gives_the_same_fit(nominal_dir, nominal, monkeypatch):
    import softtwin.sysid.fit as fit

    monkeypatch.setattr(fit, "DENSE_MAX", 10)  # large data sets use a sparse Jacobian and LSMR
    res = identify(nominal_dir, "paper")
    for i in (0, 1):
        for name in ("wn", "zeta_load", "zeta_unload", "G"):
            path = f"fingers.{i}.{name}"
            assert res.parameter(path).value == pytest.approx(
                nominal.parameter(path).value, rel=1e-3
            )


def test_motor_speed_only_identifies_the_product_gb(tmp_path, nominal_trials):
    res = identify(write_trials(tmp_path, "motor.csv", drop(nominal_trials, "pressure")), "paper")
    b = res.parameter("pumps.0.B")
    assert b.status == "undetermined" and b.value == 10.9 and res.config.pumps[0].B == 10.9
    for i in (0, 1):
        gb = res.parameter(f"fingers.{i}.GB")
        assert gb.value == pytest.approx(true_value(TRUE, f"fingers.{i}.G") * 11.6, rel=0.02)
        assert "only G*B" in res.parameter(f"fingers.{i}.G").note
        check(res, f"fingers.{i}.wn", true_value(TRUE, f"fingers.{i}.wn"), 0.02)


def test_pressure_only_identifies_g(tmp_path, nominal_trials):
    res = identify(
        write_trials(tmp_path, "pressure.csv", drop(nominal_trials, "motor_speed")), "paper"
    )
    assert res.parameter("pumps.0.B").status == "undetermined"
    assert any("reconstructed from the pressure" in n for n in res.notes)
    for i in (0, 1):
        # the rebuilt speed's error is not in G's interval (its note says so): value only
        g = res.parameter(f"fingers.{i}.G")
        assert g.value == pytest.approx(true_value(TRUE, f"fingers.{i}.G"), rel=0.02)
        assert "rebuilt from the pressure" in g.note
        check(res, f"fingers.{i}.wn", true_value(TRUE, f"fingers.{i}.wn"), 0.02)
        check(res, f"fingers.{i}.zeta_load", true_value(TRUE, f"fingers.{i}.zeta_load"), 0.05)


def test_without_deflation_zeta_unload_is_undetermined(tmp_path):
    trials = step_trials(TRUE, SPEEDS[:2], deflate=False, noise0=10)
    res = identify(write_trials(tmp_path, "inflate.csv", trials), "paper")
    prior = load_config("paper")
    for i in (0, 1):
        p = res.parameter(f"fingers.{i}.zeta_unload")
        assert p.status == "undetermined" and p.low is None and "no deflation" in p.note
        assert res.config.fingers[i].zeta_unload == prior.fingers[i].zeta_unload
        check(res, f"fingers.{i}.zeta_load", true_value(TRUE, f"fingers.{i}.zeta_load"), 0.05)


def test_holdout_trials_are_not_fitted_and_are_reported_apart(nominal_dir):
    res = identify(nominal_dir, "paper", holdout=0.3, seed=1)
    assert len(res.holdout_fits) == 1 and len(res.trial_fits) == 2
    held = res.holdout_fits[0].label
    assert held not in {e.label for e in res.trial_estimates}
    assert held not in {tf.label for tf in res.trial_fits}
    assert res.fit_summary("holdout")["min"] > 97.0
    assert res.to_dict()["fit"]["holdout"]["n"] == 2


# ---------------------------------------------------------------------- config and the CLI


def test_cli_identify_writes_config_and_report_accepted_by_other_commands(
    tmp_path, nominal_dir, capsys
):
    out, report = tmp_path / "fitted.toml", tmp_path / "report"
    assert (
        main(
            [
                "identify",
                str(nominal_dir),
                "--out",
                str(out),
                "--report",
                str(report),
                "--json",
                "-q",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["synthetic"] is True and summary["out"] == str(out)
    text = out.read_text()
    assert text.startswith("# SYNTHETIC DATA") and "95% [" in text
    cfg = load_config(out)
    wn = next(p for p in summary["parameters"] if p["path"] == "fingers.0.wn")
    assert cfg.fingers[0].wn == wn["value"]
    names = {p.name for p in report.iterdir()}
    assert {"report.md", "report.json"} <= names and any(n.endswith(".png") for n in names)
    assert "| fingers.0.wn |" in (report / "report.md").read_text()
    assert main(["simulate", "--config", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["config"] == cfg.name
    assert main(["montecarlo", "--config", str(out), "--samples", "64", "--json", "-q"]) == 0
    assert json.loads(capsys.readouterr().out)["samples"] == 64


@pytest.mark.parametrize(
    "change, message",
    [
        ({"holdout": 1.0}, "holdout = 1.0: allowed a fraction 0 <= holdout < 1"),
        ({"holdout": "0.2"}, "holdout = '0.2': allowed a finite number"),
        ({"seed": -1}, "seed = -1: allowed a whole number >= 0"),
        ({"deadband": -0.1}, "deadband = -0.1: allowed a finite number >= 0 rad/s"),
    ],
)
def test_bad_arguments_are_named_by_their_parameter_before_the_data_are_read(
    tmp_path, change, message
):
    with pytest.raises(ConfigError) as err:
        identify(tmp_path / "missing", "paper", **change)
    assert str(err.value) == message


def test_the_report_folder_is_checked_before_any_figure(tmp_path, nominal):
    taken = tmp_path / "taken"
    taken.write_text("keep")
    with pytest.raises(ConfigError, match=r"^folder \S+taken: is .*file, expected a folder"):
        nominal.write_report(taken)
    with pytest.raises(ConfigError, match=r"^folder \S+: parent folder \S+nope does not exist"):
        nominal.write_report(tmp_path / "nope" / "report")
    assert taken.read_text() == "keep" and not (tmp_path / "nope").exists()


def test_fitted_config_drives_the_environments(tmp_path, nominal):
    gym = pytest.importorskip("gymnasium")
    path = nominal.write_config(tmp_path / "fitted.toml")
    for env_id in ("softtwin/SpeedSelection-v0", "softtwin/GripperControl-v0"):
        env = gym.make(env_id, config=str(path))
        obs, _ = env.reset(seed=0)
        env.action_space.seed(0)
        obs2, reward, *_ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs2)) and np.isfinite(reward), env_id
        env.close()


def test_deadband_silences_encoder_noise_at_standstill(tmp_path, nominal_trials):
    from softtwin.sysid.fit import prepare_trial

    rng = np.random.default_rng(5)
    noisy = []
    for tr in nominal_trials:
        tr = dict(tr)
        still = tr["motor_speed"] == 0
        jitter = 0.02 * rng.standard_normal(still.size)
        tr["motor_speed"] = tr["motor_speed"] + np.where(still, jitter, 0.0)
        noisy.append(tr)
    data = load_data(write_trials(tmp_path, "noisy.csv", noisy))
    cfg = load_config("paper")
    raw = prepare_trial(data.trials[0], cfg, 10.9)
    clean = prepare_trial(data.trials[0], cfg, 10.9, deadband=0.1)
    assert raw.n_deflations > 5  # every negative blip would switch to the unloading damping
    assert (clean.n_inflations, clean.n_deflations) == (1, 1)
    res = identify(data, "paper", deadband=0.1)
    check(res, "fingers.0.zeta_unload", true_value(TRUE, "fingers.0.zeta_unload"), 0.05)


# --------------------------------------------------------------------- spread from repeats

C_TRUE = (0.8, 1.2)
SPREAD_TRUE = TRUE.with_updates(
    {
        "uncertainty.speeds": [math.pi / 3, 2 * math.pi],
        "uncertainty.sigma_zeta": [0.11, 0.05],
        "uncertainty.sigma_wn": [0.12, 0.06],
        "fingers.0.spread_scale": C_TRUE[0],
        "fingers.1.spread_scale": C_TRUE[1],
    }
)
REPEATS = 5


@pytest.fixture(scope="module")
def spread_case(tmp_path_factory):
    folder = tmp_path_factory.mktemp("spread")
    seeds = {}
    for name, v in (("slow", math.pi / 3), ("fast", 2 * math.pi)):
        ss = [7000 + 100 * int(v) + k for k in range(REPEATS)]
        trials = step_trials(
            SPREAD_TRUE, [v] * REPEATS, seeds=ss, noise0=50 + int(v), travel=5.0, hold=4.0
        )
        write_trials(folder, f"{name}.csv", trials)
        seeds[name] = (v, ss)
    return identify(folder, "paper"), seeds


def realised(seed, speed):
    arrays = GripperArrays.from_config(SPREAD_TRUE)
    zl, zu, wn = sampled_parameters(arrays, standard_draws(seed, 0, 1, 2), speed)
    return {"zeta_load": zl[0], "zeta_unload": zu[0], "wn": wn[0]}


def test_per_trial_fits_recover_each_trials_draw(spread_case):
    res, seeds = spread_case
    by_label = {(e.label, e.finger): e for e in res.trial_estimates}
    for name, (v, ss) in seeds.items():
        for k, seed in enumerate(ss):
            truth = realised(seed, v)
            for i in (0, 1):
                est = by_label[(f"{name}.csv#trial{k}", i)]
                assert est.values["wn"] == pytest.approx(truth["wn"][i], rel=0.02)
                assert est.values["zeta_load"] == pytest.approx(truth["zeta_load"][i], rel=0.05)
                assert est.values["zeta_unload"] == pytest.approx(truth["zeta_unload"][i], rel=0.05)


def test_spread_table_within_sampling_error(spread_case):
    res, seeds = spread_case
    table = res.spread
    assert table is not None
    np.testing.assert_allclose(table.speeds, [math.pi / 3, 2 * math.pi], rtol=1e-3)
    unc = SPREAD_TRUE.uncertainty
    dof = 2 * (REPEATS - 1)  # two fingers, independent draws
    lo, hi = math.sqrt(chi2.ppf(0.005, dof) / dof), math.sqrt(chi2.ppf(0.995, dof) / dof)
    for b, (name, (v, ss)) in enumerate(sorted(seeds.items(), key=lambda kv: kv[1][0])):
        for est, true_sigma, key in (
            (table.sigma_zeta[b], unc.sigma_zeta[b], "zeta_load"),
            (table.sigma_wn[b], unc.sigma_wn[b], "wn"),
        ):
            # against the table that made the data: within the 99% sampling range of an sd
            assert lo * true_sigma <= est <= hi * true_sigma, (name, key, est, true_sigma)
            # against the spread the draws actually had (no sampling error left)
            draws = np.array([realised(s, v)[key] for s in ss])  # (trials, fingers)
            real = math.sqrt(np.mean((draws.std(axis=0, ddof=1) / np.array(C_TRUE)) ** 2))
            assert est == pytest.approx(real, rel=0.25), (name, key, est, real)
        assert table.sigma_zeta_ci[b, 0] <= table.sigma_zeta[b] <= table.sigma_zeta_ci[b, 1]
    c0, c1 = table.spread_scale[0], table.spread_scale[1]
    assert (c0 + c1) / 2 == pytest.approx(1.0)
    assert c1 > c0  # finger 1 spreads more
    cfg = res.config
    assert cfg.uncertainty.sigma_zeta == pytest.approx(list(table.sigma_zeta))
    assert cfg.fingers[1].spread_scale == pytest.approx(c1)


def test_nominal_values_from_sampled_trials_within_their_intervals(spread_case):
    res, _ = spread_case
    for i in (0, 1):
        for name in ("wn", "zeta_load", "zeta_unload", "G"):
            path = f"fingers.{i}.{name}"
            p = res.parameter(path)
            truth = true_value(SPREAD_TRUE, path)
            assert p.low <= truth <= p.high or abs(p.value - truth) <= 1.5 * (p.high - p.low) / 2


# ---------------------------------------------------------------- softening and stiffening


@pytest.fixture(scope="module")
def softening_result(tmp_path_factory, nominal_trials):
    folder = write_trials(tmp_path_factory.mktemp("soft"), "steps.csv", nominal_trials)
    profile = cyclic_profile(
        2 * math.pi, 6.0, 0.1, cycles=16, hold=8.0, rest=1.5, pauses={10: 60.0}
    )
    write_csv(folder / "cyclic.csv", synthesize(TRUE, profile, 0.1, nominal=True, noise_seed=99))
    return identify(folder, "paper")


def test_softening_law_from_a_cyclic_run(softening_result):
    res = softening_result
    check(res, "softening.d_inf", 0.2, 0.10)
    check(res, "softening.N_c", 6.0, 0.15)
    check(res, "softening.tau_rec", 40.0, 0.2)
    loss = res.parameter("softening.loss")  # 1 - s(N) over the 16 cycles, with recovery
    assert 0.05 < loss.value < 0.2 and loss.low < loss.value < loss.high
    assert res.config.softening.d_inf == res.parameter("softening.d_inf").value
    assert len(res.cyclic_fits) == 1 and res.fit_summary("cyclic")["min"] > 97.0
    cycles = [c for c in res.softening.cycles if c["finger"] == 0]
    assert all(c["settled"] for c in cycles)
    assert cycles[0]["stiffness"] == pytest.approx(1.0, abs=0.02)
    assert cycles[9]["stiffness"] < cycles[0]["stiffness"] - 0.1  # softened
    assert cycles[10]["stiffness"] > cycles[9]["stiffness"]  # recovered over the rest


def test_a_gripper_that_does_not_soften_gets_d_inf_zero(tmp_path, nominal_trials):
    hard = TRUE.with_updates({"softening.d_inf": 0.0, "softening.tau_rec": 0.0})
    write_trials(tmp_path, "steps.csv", nominal_trials)  # d_inf only acts after a cycle
    profile = cyclic_profile(2 * math.pi, 6.0, 0.1, cycles=8, hold=8.0, rest=1.5, pauses={5: 30.0})
    write_csv(tmp_path / "cyclic.csv", synthesize(hard, profile, 0.1, nominal=True, noise_seed=98))
    res = identify(tmp_path, "paper")  # the prior softens (d_inf 0.15): the data must win
    loss = res.parameter("softening.loss")
    assert loss.status == "derived" and loss.high < 0.02
    d = res.parameter("softening.d_inf")
    assert d.status == "fitted" and d.value == 0.0 and "no softening" in d.note
    assert res.config.softening.d_inf == 0.0
    for name in ("N_c", "tau_rec"):
        p = res.parameter(f"softening.{name}")
        prior = getattr(load_config("paper").softening, name)
        assert p.status == "undetermined" and p.value == prior
    json.dumps(res.to_dict(), allow_nan=False)  # strict JSON despite the degenerate fit


def test_nonlinear_stiffness_from_a_large_amplitude_trial(tmp_path):
    cfg = TRUE.with_updates({"fingers.0.k2": -0.03, "fingers.0.k3": 0.09, "fingers.1.k3": 0.05})
    trials = step_trials(cfg, SPEEDS[:2], noise0=20)
    large = padded([step_profile(math.pi / 5, 10.5, DT, hold=5.0, rest=5.0)])[0]
    write_trials(tmp_path, "steps.csv", trials)
    write_csv(tmp_path / "large.csv", synthesize(cfg, large, DT, nominal=True, noise_seed=30))
    res = identify(tmp_path, "paper")
    for i in (0, 1):
        assert res.parameter(f"fingers.{i}.k3").status == "fitted"
        fc, tc = res.config.fingers[i], cfg.fingers[i]
        theta = np.linspace(0.1, 1.4, 50)
        # the static curve p(theta) = f(theta) / G, the quantity the data inform
        fitted = restoring_curve(theta, fc.k2, fc.k3) / fc.G
        true = restoring_curve(theta, tc.k2, tc.k3) / tc.G
        np.testing.assert_allclose(fitted, true, rtol=0.02)
        check(res, f"fingers.{i}.wn", tc.wn, 0.02)


def test_second_pump_of_a_two_pump_gripper(tmp_path):
    prior = load_config("four-finger-two-pump")
    truth = prior.with_updates({"pumps.1.B": 12.0, "fingers.2.wn": 2.1, "fingers.3.G": 0.0118})
    profiles = padded([step_profile(v, 6.0, DT, hold=5.0, rest=5.0) for v in SPEEDS[:2]])
    trials = [
        synthesize(truth, p, DT, pump=1, nominal=True, noise_seed=40 + k)
        for k, p in enumerate(profiles)
    ]
    tmp_path.mkdir(exist_ok=True)
    write_csv(tmp_path / "pump1.csv", trials_table(trials, pump=1))
    assert set(load_data(tmp_path).trials[0].fingers) == {2, 3}
    res = identify(tmp_path, prior)
    check(res, "pumps.1.B", 12.0, 0.02)
    check(res, "fingers.2.wn", 2.1, 0.02)
    check(res, "fingers.3.G", 0.0118, 0.02)
    assert res.parameter("pumps.0.B").status == "undetermined"
    assert res.parameter("fingers.0.wn").status == "undetermined"
    assert res.config.fingers[0] == prior.fingers[0]


# ------------------------------------------------------------------------- the example data


def _example_module():
    spec = importlib.util.spec_from_file_location(
        "make_sysid_data", ROOT / "examples" / "make_sysid_data.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    try:
        spec.loader.exec_module(mod)
    finally:
        del sys.modules[spec.name]
    return mod


def test_example_data_are_reproducible_and_labelled_synthetic(tmp_path):
    mod = _example_module()
    written = mod.main(mod.Args(out=tmp_path))
    committed = ROOT / "examples" / "data"
    assert sorted(p.name for p in written) == sorted(p.name for p in committed.glob("*.csv"))
    for path in written:
        text = path.read_text()
        assert text.startswith("# SYNTHETIC DATA")
        assert text == (committed / path.name).read_text(), path.name
    assert sum(p.stat().st_size for p in written) < 600_000


def test_overdamped_fingers_are_written_as_a_consistent_correlated_set(tmp_path):
    """Overdamped responses make wn and zeta nearly collinear: the fit writes its own values
    of both (never a prior beside a fitted partner), reports the correlation and the
    combination the data fix, and the written config replays its trials as well as their own
    fits do."""
    cfg = TRUE.with_updates(
        {
            "fingers.0.zeta_load": 4.0,
            "fingers.0.zeta_unload": 5.0,
            "fingers.1.zeta_load": 3.5,
            "fingers.1.zeta_unload": 4.5,
        }
    )
    res = identify(write_trials(tmp_path, "od.csv", step_trials(cfg, SPEEDS)), "paper")
    for i in (0, 1):
        for name in ("wn", "zeta_load", "zeta_unload", "G"):
            p = res.parameter(f"fingers.{i}.{name}")
            assert p.status == "fitted" and p.low <= true_value(cfg, p.path) <= p.high, p
            assert getattr(res.config.fingers[i], name) == p.value
        # G is fixed by the static response: its interval is narrow despite wn's
        g = res.parameter(f"fingers.{i}.G")
        assert (g.high - g.low) / g.value < 0.05
        c = res.correlations[i]
        m = np.array(c["matrix"], dtype=float)
        iw, iz = c["names"].index("wn"), c["names"].index("zeta_load")
        assert m[iw, iz] > 0.9
        assert c["combinations"][0]["rel_se"] < 0.01 < c["combinations"][-1]["rel_se"]
        assert any(f"finger {i}: wn and zeta_load are correlated" in n for n in res.notes)
    for tf in res.trial_fits:
        for f in tf.fingers:
            assert tf.fit_percent[f] >= tf.fit_percent_own[f] - 1.0
    assert not res.warnings


def test_sessions_of_motor_speed_logs_get_their_own_gain_and_sigma_gain(tmp_path):
    """Two session folders, the second rig's fingers 25% stiffer in gain: each session's G per
    finger, and their spread as uncertainty.sigma_gain."""
    other = TRUE.with_updates(
        {"fingers.0.G": 1.25 * TRUE.fingers[0].G, "fingers.1.G": 1.25 * TRUE.fingers[1].G}
    )
    write_trials(tmp_path / "monday", "mon.csv", step_trials(TRUE, SPEEDS[:2], noise0=50))
    write_trials(tmp_path / "tuesday", "tue.csv", step_trials(other, SPEEDS[:2], noise0=60))
    res = identify(tmp_path, "paper")
    gains = {(sg.session, sg.finger): sg.gain for sg in res.session_gains}
    for i in (0, 1):
        g = TRUE.fingers[i].G
        assert gains[("monday", i)] == pytest.approx(g, rel=0.03)
        assert gains[("tuesday", i)] == pytest.approx(1.25 * g, rel=0.03)
        # the nominal G is the mean of the sessions'
        assert res.config.fingers[i].G == pytest.approx(1.125 * g, rel=0.03)
    expect = np.std([1.0, 1.25], ddof=1) / 1.125
    assert res.config.uncertainty.sigma_gain == pytest.approx(expect, rel=0.1)
    assert res.parameter("uncertainty.sigma_gain").status == "fitted"
    assert res.parameter("sessions.tuesday.fingers.1.G").status == "derived"
    json.dumps(res.to_dict(), allow_nan=False)


def test_two_trials_of_one_name_are_refused_in_one_line(tmp_path):
    for day in ("monday", "tuesday"):
        write_trials(tmp_path / day, "steps.csv", step_trials(TRUE, SPEEDS[:1], noise0=70))
    with pytest.raises(DataError) as e:
        identify(tmp_path, "paper")
    msg = str(e.value)
    assert "\n" not in msg and "steps.csv#trial0" in msg and "distinct names" in msg


def test_validate_replays_motor_speed_logs_as_identify_does(nominal, nominal_trials, tmp_path):
    from softtwin.sysid import validate

    # with the pressure logged too, validate drives the fingers by it; without, by the motor
    logs = write_trials(tmp_path / "motor", "steps.csv", drop(nominal_trials, "pressure"))
    replay = validate(nominal.config, logs)
    assert [r.input for r in replay.trials] == ["motor_speed"] * len(replay.trials)
    by_label = {tf.label: tf for tf in nominal.trial_fits + nominal.holdout_fits}
    for r in replay.trials:
        tf = by_label[r.label]
        np.testing.assert_allclose(r.simulated, tf.simulated, atol=1e-12)
        assert r.fit == pytest.approx([tf.fit_percent[f] for f in r.fingers], abs=1e-9)
    regulator = nominal.config.with_updates({"pumps.0.source": "regulator"})
    with pytest.raises(DataError, match="motor speed drives a syringe"):
        validate(regulator, logs)
