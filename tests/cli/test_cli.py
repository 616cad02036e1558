"""The command line: results as JSON and tables, and one-line errors with exit status 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import softtwin as st
from softtwin.cli import main


def run_cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_montecarlo_json_matches_the_library(capsys):
    code, out, _ = run_cli(
        capsys,
        "montecarlo",
        "--preset",
        "paper",
        "--speed",
        "5pi/3",
        "--samples",
        "400",
        "--seed",
        "0",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    mc = st.monte_carlo("paper", speed=5 * np.pi / 3, samples=400, seed=0)
    np.testing.assert_allclose(data["sigma_ess"], mc.sigma_ess)
    np.testing.assert_allclose(data["mean_ess"], mc.mean_ess)
    assert set(data["spread_deg"]) >= {"median", "p90", "max"}
    assert data["spread_deg"]["max"] == pytest.approx(np.degrees(mc.max_spread).max())


def test_montecarlo_table(capsys):
    code, out, _ = run_cli(capsys, "montecarlo", "--speed", "pi", "--samples", "100", "--quiet")
    assert code == 0
    assert "sigma e_ss" in out and "max finger spread" in out


def test_simulate_json_and_plot(capsys, tmp_path):
    png = tmp_path / "run.png"
    code, out, _ = run_cli(
        capsys, "simulate", "--target", "0.8", "--speed", "2pi", "--plot", str(png), "--json"
    )
    assert code == 0
    data = json.loads(out)
    run = st.simulate("paper", target=0.8, speed=2 * np.pi, nominal=True)
    np.testing.assert_allclose(data["final_theta"], run.theta[:, -1])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["run.png"]  # no temporary left behind


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["simulate", "--speed", "9"], "speed = 9 rad/s"),
        (["simulate", "--speed", "fast"], "speed 'fast'"),
        (["simulate", "--target", "5"], "target = 5 rad"),
        (["simulate", "--preset", "nope"], "not a preset"),
        (["montecarlo", "--samples", "0"], "samples = 0"),
        (["montecarlo", "--samples", "many"], "--samples"),
        (["simulate", "--bogus"], "No such option"),
        (["simulate", "--plot", "/nonexistent-dir/x.png"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, args, fragment):
    code, out, err = run_cli(capsys, *args)
    assert code == 2
    assert err.count("\n") == 1 and fragment in err
    assert "Traceback" not in err


def test_bad_config_file(capsys, tmp_path, paper_dict, write_config):
    paper_dict["fingers"][0]["zeta_load"] = -1.0
    path = write_config(paper_dict)
    code, _, err = run_cli(capsys, "simulate", "--config", str(path))
    assert code == 2 and "fingers.0.zeta_load" in err and err.count("\n") == 1


def test_installed_script_exit_code():
    exe = Path(sys.executable).with_name("softtwin")
    env = dict(os.environ, COLUMNS="120")
    bad = subprocess.run(
        [str(exe), "montecarlo", "--speed", "7"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "speed = 7" in bad.stderr
    ok = subprocess.run([str(exe), "presets"], capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0 and "paper" in ok.stdout
