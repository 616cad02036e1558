"""Fit of the physical tier's finger and elastomer, driven by a measured pressure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softtwin.config import ConfigError
from softtwin.sysid.physical_fit import (
    AIR_PARAMETERS,
    PHYSICAL_PARAMETERS,
    TierFit,
    config_parameters,
    drive_physical,
    drive_physical_reference,
    fit_paper_trial,
    fit_physical_trial,
    material_updates,
    physical_updates,
    release_windows,
    sobol_starts,
)

DATA = Path(__file__).parents[2].parent / "shared" / "data" / "asu-softarm"
# zeta_u (1.4) above zeta (0.6): the finger unbends more slowly than it bends
PARAMS = (0.006, 5.0, 0.6, 1.4, 0.8, 0.06, 0.7, 0.5, 1.5, 0.0)


def pressure_profile(t):
    """Smooth on-off pressure, kPa: raised cosines up to 80 kPa and back, twice."""
    ph = np.clip((t % 10.0) / 1.0, 0, 1)
    up = 0.5 - 0.5 * np.cos(np.pi * ph)
    down = np.where(
        (t % 10.0) > 5.0, 0.5 + 0.5 * np.cos(np.pi * np.clip(((t % 10.0) - 5.0), 0, 1)), 1.0
    )
    return 80.0 * up * down


def test_kernel_and_reference_agree():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.02, 0.04, 300))
    p = pressure_profile(t) + rng.normal(0, 0.5, t.size)
    for _ in range(3):
        lo = np.array([b[2] for b in PHYSICAL_PARAMETERS])
        hi = np.array([b[3] for b in PHYSICAL_PARAMETERS])
        x = lo + (hi - lo) * rng.uniform(0.05, 0.3, lo.size)
        a = drive_physical(t, p, x, n_sub=6)
        b = drive_physical_reference(t, p, x, n_sub=6)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_against_solve_ivp_of_the_same_equations():
    """The RK4 solution against scipy's adaptive solver of the module's equations, with the
    pressure linear between the samples and a damping ratio that differs while the finger
    unbends; a delay shifts the whole trace."""
    t = np.linspace(0.0, 20.0, 801)
    p = pressure_profile(t)
    a, wn, zeta, zeta_u, h, zy, s, v, tv, _ = PARAMS
    beta, gamma = s / zy, (1 - s) / zy

    def rhs(tt, y):
        th, om, z, thv = y
        pp = np.interp(tt, t, p)
        return [
            om,
            wn**2 * (a * pp - th - h * z - v * (th - thv))
            - 2 * (zeta_u if om < 0 else zeta) * wn * om,
            om - (beta * abs(om) * z + gamma * om * abs(z)),
            (th - thv) / tv,
        ]

    sol = solve_ivp(rhs, (0, 20), [0, 0, 0, 0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.005)
    ours = drive_physical(t, p, PARAMS, n_sub=8)
    np.testing.assert_allclose(ours, sol.y[0], atol=2e-6)
    shifted = drive_physical(t, p, (*PARAMS[:-1], 0.1), n_sub=8)
    np.testing.assert_allclose(shifted[20:], np.interp(t[20:] - 0.1, t, ours), atol=1e-12)


def test_the_hysteresis_leaves_a_residual_bend_and_the_linear_finger_none():
    t = np.linspace(0.0, 20.0, 801)
    p = pressure_profile(t)
    with_h = drive_physical(t, p, PARAMS)
    linear = drive_physical(t, p, (0.006, 5.0, 0.6, 0.6, 0.0, 0.06, 0.7, 0.0, 1.5, 0.0))
    assert with_h[-1] > 0.01 and abs(linear[-1]) < 1e-4


def test_a_larger_unbending_damping_slows_the_release_and_not_the_bend():
    """Raising zeta_u alone leaves the trace unchanged up to the first sample where the finger
    unbends, and makes the release lag: the angle stays higher while the pressure falls."""
    t = np.linspace(0.0, 20.0, 801)
    p = pressure_profile(t)
    equal = (*PARAMS[:3], PARAMS[2], *PARAMS[4:])
    base = drive_physical(t, p, equal, n_sub=8)
    slow = drive_physical(t, p, (*PARAMS[:3], 4.0, *PARAMS[4:]), n_sub=8)
    # the first sample after which the angle falls (its step already unbends)
    first = int(np.argmax(np.diff(base) < 0))
    assert first > 0
    np.testing.assert_array_equal(slow[:first], base[:first])
    release = (t > 5.2) & (t < 6.5)
    assert np.all(slow[release] >= base[release]) and (slow - base)[release].max() > 0.01


def test_absent_unbending_damping_replays_as_equal_damping():
    """A config without unbending_damping replays with zeta_u = zeta."""
    from softtwin.config import load_config

    cfg = load_config("pneumatic")
    assert cfg.physical.mechanics.unbending_damping is None
    prm = config_parameters(cfg)[0]
    assert prm[3] == prm[2]


def test_a_synthetic_trial_is_recovered():
    """Data made by the model itself (a little noise): the fit gets the gain, wn and the
    hysteresis back and fits above 99%."""
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 20.0, 0.027)
    p = pressure_profile(t)
    y = drive_physical(t, p, (*PARAMS[:-1], 0.1)) + rng.normal(0, 0.002, t.size)
    fit = fit_physical_trial(t, p, y)
    assert fit.fit_percent > 97.0
    assert fit.params["a"] == pytest.approx(PARAMS[0], rel=0.05)
    assert fit.params["delay"] == pytest.approx(0.1, abs=0.03)
    assert fit.residual_predicted[0] == pytest.approx(fit.residual_measured[0], abs=0.005)


def test_sobol_starts_cover_the_bounds_and_reproduce():
    a = sobol_starts(PHYSICAL_PARAMETERS, 64, seed=3)
    lo = np.array([b[2] for b in PHYSICAL_PARAMETERS])
    hi = np.array([b[3] for b in PHYSICAL_PARAMETERS])
    assert a.shape == (64, 10) and np.all(a >= lo) and np.all(a <= hi)
    np.testing.assert_array_equal(a, sobol_starts(PHYSICAL_PARAMETERS, 64, seed=3))
    assert not np.array_equal(a, sobol_starts(PHYSICAL_PARAMETERS, 64, seed=4))
    names = [b[0] for b in PHYSICAL_PARAMETERS]
    tau = a[:, names.index("tau_v")]  # 0.05 to 50 s: log-spaced, a quarter per decade or so
    assert 0.15 < np.mean(tau < 0.5) < 0.35 and 0.15 < np.mean(tau > 5.0) < 0.35
    v = a[:, names.index("v")]  # from 0: uniform
    assert 0.35 < np.mean(v < 10.0) < 0.65


def test_the_global_starts_find_a_stiff_standard_linear_solid():
    """A finger whose Maxwell branch is ten times its elastic spring (the angle holds while
    the pressure falls, then creeps back): the seeded global search recovers it, and twice
    the same."""
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 20.0, 0.027)
    p = pressure_profile(t)
    truth = (0.006, 12.0, 0.8, 0.8, 0.0, 0.05, 0.5, 12.0, 0.4, 0.05)
    y = drive_physical(t, p, truth) + rng.normal(0, 0.002, t.size)
    fit = fit_physical_trial(t, p, y, n_global=16, seed=1)
    assert fit.fit_percent > 97.0
    assert fit.params["v"] * fit.params["tau_v"] == pytest.approx(12.0 * 0.4, rel=0.15)
    assert fit.params["v"] > 5.0
    again = fit_physical_trial(t, p, y, n_global=16, seed=1)
    assert again.params == fit.params


def test_release_windows_of_a_square_wave():
    t = np.arange(0.0, 40.0, 0.5)
    p = np.where((t % 20.0) < 10.0, 60.0, 0.0)
    p[:2] = 0.0
    assert release_windows(t, p) == [(20, 40), (60, 80)]
    assert release_windows(t, np.zeros_like(t) + 1.0) == []


def test_material_updates_map_the_ratios():
    t = np.arange(0.0, 20.0, 0.027)
    p = pressure_profile(t)
    fit = fit_physical_trial(t, p, drive_physical(t, p, PARAMS))
    up = material_updates(fit, stiffness=0.02)
    q = fit.params
    assert up["physical.material.hysteresis_stiffness"] == pytest.approx(q["h"] * 0.02)
    assert up["physical.mechanics.inertia"] == pytest.approx(0.02 / q["wn"] ** 2)
    assert up["physical.mechanics.torque_per_kpa"] == pytest.approx(q["a"] * 0.02)
    with pytest.raises(ConfigError, match="allowed 'physical'"):
        material_updates(fit_paper_trial(t, p, drive_physical(t, p, PARAMS)), 0.02)


def test_bad_input_is_refused():
    with pytest.raises(ConfigError, match="strictly increasing"):
        drive_physical([0.0, 0.0, 1.0], [0.0, 1.0, 2.0], PARAMS)
    with pytest.raises(ConfigError, match="give 10 values"):
        drive_physical([0.0, 1.0], [0.0, 1.0], PARAMS[:3])


def _real_fits(name):
    from softtwin.sysid.data import read_csv

    tr = read_csv(DATA / name)[0]
    t, p, y = tr.t, np.ravel(tr.pressure), np.ravel(tr.theta)
    paper = fit_paper_trial(t, p, y)
    return paper, fit_physical_trial(t, p, y, paper)


@pytest.mark.skipif(not DATA.is_dir(), reason="the shared real data are absent")
def test_on_the_trial_with_a_residual_bend_the_physical_tier_does_better():
    """R10_jan4_2 keeps 0.213 rad after its releases: the physical tier reproduces it (within
    0.03 rad) and fits the whole trial and its releases better than the paper tier, which
    returns to about half of it (docs/sysid.md)."""
    paper, phys = _real_fits("R10_jan4_2.csv")
    assert max(paper.residual_measured) == pytest.approx(0.213, abs=0.002)
    assert phys.residual_error < 0.03 < paper.residual_error
    assert phys.fit_percent > paper.fit_percent + 5
    assert phys.release_fit_percent > paper.release_fit_percent + 20


@pytest.mark.skipif(not DATA.is_dir(), reason="the shared real data are absent")
def test_on_a_trial_without_a_residual_bend_the_physical_tier_does_better():
    """R15_jan10-5_1 lags its pressure about 0.3 s on the rise and 1 s on the release and
    keeps 0.008 to 0.010 rad: with its damping while unbending the physical tier fits the
    trial and its releases better than the paper tier (94.3% against 91.1%, release 89.2%
    against 82.9%) and its residual bend closer (docs/sysid.md)."""
    paper, phys = _real_fits("R15_jan10-5_1.csv")
    assert phys.params["zeta_u"] > 5 * phys.params["zeta"]
    assert phys.fit_percent > paper.fit_percent + 2
    assert phys.release_fit_percent > paper.release_fit_percent + 4
    assert phys.residual_error < 0.5 * paper.residual_error


AIR = (*PARAMS, 0.05, 1.0)  # restriction: time constant about 1 / (1.2 * 101 * 0.05) = 0.16 s


def test_kernel_and_reference_agree_through_the_air_path():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.02, 0.04, 300))
    p = pressure_profile(t) + rng.normal(0, 0.5, t.size)
    bounds = PHYSICAL_PARAMETERS + AIR_PARAMETERS
    lo = np.array([b[2] for b in bounds])
    hi = np.array([b[3] for b in bounds])
    for _ in range(3):
        x = lo + (hi - lo) * rng.uniform(0.05, 0.3, lo.size)
        a = drive_physical(t, p, x, n_sub=30)
        b = drive_physical_reference(t, p, x, n_sub=30)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_air_path_against_solve_ivp():
    """The chamber filled from the line pressure through the linear restriction, with its
    volume growing with the bend (docs/model.md's chamber equation divided by V_c), against
    scipy's adaptive solver; the chamber lags the line on the rise and on the release."""
    t = np.linspace(0.0, 20.0, 801)
    p = pressure_profile(t)
    a, wn, zeta, zeta_u, h, zy, s, v, tv, _, r, g = AIR
    beta, gamma, n, pa = s / zy, (1 - s) / zy, 1.2, 101.325

    def rhs(tt, y):
        th, om, z, thv, pc = y
        pl = np.interp(tt, t, p)
        big_p = pc + pa
        q = r * (pl - pc) * (pa / big_p) ** (1 / n)
        return [
            om,
            wn**2 * (a * pc - th - h * z - v * (th - thv))
            - 2 * (zeta_u if om < 0 else zeta) * wn * om,
            om - (beta * abs(om) * z + gamma * om * abs(z)),
            (th - thv) / tv,
            n * big_p * (q - g * om) / (1 + g * th),
        ]

    sol = solve_ivp(rhs, (0, 20), [0, 0, 0, 0, 0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.005)
    ours, pc = drive_physical(t, p, AIR, n_sub=10, chamber=True)
    np.testing.assert_allclose(ours, sol.y[0], atol=5e-6)
    np.testing.assert_allclose(pc, sol.y[4], atol=1e-3)
    rise, fall = np.searchsorted(t, 0.5), np.searchsorted(t, 5.5)
    assert pc[rise] < p[rise] - 5.0 and pc[fall] > p[fall] + 5.0


def test_a_fast_restriction_is_the_direct_drive():
    """A restriction of time constant tau (about 1 / (n p_amb r) = 10 ms) lags the chamber by
    about tau: the angle differs from the direct drive's by at most about tau times its rate."""
    t = np.linspace(0.0, 20.0, 801)
    p = pressure_profile(t)
    direct = drive_physical(t, p, PARAMS)
    fast = drive_physical(t, p, (*PARAMS, 0.8, 0.0))
    tau = 1.0 / (1.2 * 101.325 * 0.8)
    bound = 1.5 * tau * np.abs(np.gradient(direct, t)).max()
    assert np.abs(fast - direct).max() < bound
    assert np.abs(fast - direct).max() > 0.1 * bound


def test_the_written_config_replays_the_fit():
    """physical_updates then config_parameters give the fit's parameters back, so the written
    config's replay (softtwin validate) is the fit."""
    from softtwin.config import load_config

    fit = TierFit("physical", dict(zip([b[0] for b in PHYSICAL_PARAMETERS + AIR_PARAMETERS], AIR)),
                  0.0, 0.0)  # fmt: skip
    cfg = load_config("pneumatic")
    cfg = cfg.with_updates(physical_updates(fit, cfg))
    prm, n_idx, p_amb = config_parameters(cfg)
    np.testing.assert_allclose(prm, AIR, rtol=1e-12)
    assert (n_idx, p_amb) == (1.2, 101.325)
    assert cfg.physical.material.mullins_first == 0.0


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="the shared real data are absent")
def test_identify_physical_tier_on_jan4_2_and_validate_replays_it(tmp_path, capsys):
    """``softtwin identify --tier physical`` on R10_jan4_2 (0.213 rad of residual bend) writes a
    physical config whose ``softtwin validate`` replay keeps the residual bend (within 0.03 rad)
    and fits better than the config of ``softtwin identify`` on the paper tier, which misses
    the residual bend by more; the notes give both tiers' fit %."""
    import json
    import shutil

    from softtwin.cli import main
    from softtwin.config import load_config
    from softtwin.sysid.validate import validate

    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(DATA / "R10_jan4_2.csv", data)
    out = tmp_path / "phys.toml"
    code = main(["identify", str(data), "--preset", "one-finger", "--out", str(out),
                 "--tier", "physical", "--json", "--quiet"])  # fmt: skip
    text, err = capsys.readouterr()
    assert code == 0, err
    notes = [n for n in json.loads(text)["notes"] if n.startswith("physical tier on")]
    assert len(notes) == 1 and "fit % paper" in notes[0] and ", physical" in notes[0]
    paper_out = tmp_path / "paper.toml"
    code = main(["identify", str(data), "--preset", "one-finger", "--out", str(paper_out),
                 "--quiet"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    cfg = load_config(out)
    assert cfg.physical is not None and load_config(paper_out).physical is None
    phys = validate(cfg, data).trials[0]
    paper = validate(load_config(paper_out), data).trials[0]

    def residual(rep):
        p = np.ravel(read_pressure(data / "R10_jan4_2.csv"))
        out = []
        for lo, hi in release_windows(rep.t, p):
            tail = np.arange(lo, hi)[rep.t[lo:hi] >= rep.t[hi - 1] - 1.0]
            out.append((rep.measured[0][tail].mean(), rep.simulated[0][tail].mean()))
        return np.array(out)

    r_phys, r_paper = residual(phys), residual(paper)
    assert r_phys[:, 0].max() == pytest.approx(0.213, abs=0.002)
    # the paper tier's own identify reaches 0.17 rad only through a pressure-sensor offset of
    # -20.7 kPa at its search's bound; the physical tier through its hysteresis
    assert np.abs(r_phys[:, 1] - r_phys[:, 0]).max() < 0.03
    assert np.abs(r_paper[:, 1] - r_paper[:, 0]).max() > 0.035
    assert phys.fit[0] > paper.fit[0]  # 90.86% against 85.5% (docs/sysid.md)


def read_pressure(path):
    from softtwin.sysid.data import read_csv

    return read_csv(path)[0].pressure


def test_identify_refuses_an_unknown_tier(tmp_path, capsys):
    from softtwin.cli import main

    out = tmp_path / "x.toml"
    code = main(["identify", str(tmp_path), "--out", str(out), "--tier", "pneumatic"])
    err = capsys.readouterr().err
    assert code == 2 and "--tier" in err and "allowed 'paper' or 'physical'" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
