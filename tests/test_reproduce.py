"""``softtwin reproduce``: every output written, numbers equal to direct library calls, only its
own files touched, and bad input refused with one line and exit status 2."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import softtwin as st
from softtwin.agents import train_speed_selection
from softtwin.cli import main
from softtwin.reproduce import (
    LOW_SPEED,
    OUTPUT_FILES,
    format_headline,
    reproduce,
    run_coordination,
    run_hysteresis,
    run_monte_carlo,
    run_softening,
)

PNG = b"\x89PNG\r\n\x1a\n"
SMALL = {
    "samples": 40,
    "seed": 3,
    "episodes": 2,
    "fan_samples": 12,
    "grasps": 6,
    "q_samples": 16,
    "grasp_samples": 12,
}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    (out / "notes.txt").write_text("mine")
    (out / "summary.json").write_text("stale")
    summary = reproduce("paper", out, **SMALL)
    return out, summary


def test_writes_every_output_and_nothing_else(small_run):
    out, summary = small_run
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([*OUTPUT_FILES, "notes.txt"])  # no temporary files left
    assert (out / "notes.txt").read_text() == "mine"
    for name in OUTPUT_FILES:
        if name.endswith(".png"):
            assert (out / name).read_bytes()[:8] == PNG
            assert (out / name).stat().st_size > 10_000
    on_disk = json.loads((out / "summary.json").read_text())  # the stale file was replaced
    assert on_disk["seed"] == 3 and on_disk["files"] == list(OUTPUT_FILES)
    assert on_disk == json.loads(json.dumps(summary))


def test_sweep_numbers_are_monte_carlo_calls(small_run):
    _, summary = small_run
    sw = summary["speed_uncertainty"]
    expected = sorted([*(np.pi / 3 * np.arange(1, 7)), LOW_SPEED])
    np.testing.assert_allclose(sw["speeds"], expected)
    for v, sigma, mean in zip(sw["speeds"], sw["sigma_ess"], sw["mean_ess"]):
        mc = st.monte_carlo("paper", speed=v, samples=40, seed=3)
        np.testing.assert_allclose(sigma, mc.sigma_ess, rtol=1e-12)
        np.testing.assert_allclose(mean, mc.mean_ess, rtol=1e-12)
    low = st.monte_carlo("paper", speed=LOW_SPEED, samples=40, seed=3)
    high = st.monte_carlo("paper", speed=2 * np.pi, samples=40, seed=3)
    co = summary["coordination"]
    assert co["low"]["mc_max_diff_deg"]["max"] == pytest.approx(np.degrees(low.max_spread.max()))
    assert co["high"]["mc_max_diff_deg"]["median"] == pytest.approx(
        np.degrees(np.median(high.max_spread))
    )
    fan = st.monte_carlo("paper", speed=np.pi / 3, samples=12, seed=3)
    np.testing.assert_allclose(summary["monte_carlo"]["sigma_ess"], fan.sigma_ess, rtol=1e-12)


def test_trials_and_learning_are_library_calls(small_run):
    _, summary = small_run
    for key, v in (("high", 2 * np.pi), ("low", LOW_SPEED)):
        run = st.simulate("paper", speed=v, seed=3)
        assert summary["coordination"][key]["trial_max_diff_deg"] == pytest.approx(
            np.degrees(np.max(run.theta.max(axis=0) - run.theta.min(axis=0)))
        )
        nominal = st.simulate("paper", speed=v, nominal=True)
        assert summary["coordination"][key]["nominal_max_diff_deg"] == pytest.approx(
            np.degrees(nominal.max_spread)
        )
    q = train_speed_selection("paper", episodes=2, seed=3, samples=16)
    assert summary["q_learning"]["best_speed"] == q.best_speed
    np.testing.assert_allclose(summary["q_learning"]["q_table"], q.q_table)
    hyst = st.simulate("paper", speed=2 * np.pi, release=True, nominal=True)
    assert summary["hysteresis"]["peak_angle_loading"] == pytest.approx(hyst.theta[0].max())


def test_softening_is_one_ageing_gripper(small_run):
    _, summary = small_run
    so = summary["softening"]
    gripper = st.Gripper("paper")
    for _ in range(6):
        run = gripper.simulate(speed=so["speed"], seed=3, release=True)
    k = int(np.flatnonzero(run.motor_speed[0] < 0)[0])
    np.testing.assert_allclose(so["ess_last"], run.target - run.theta[:, k], rtol=1e-12)
    assert so["cycles"] == gripper.cycles.tolist() == [6, 6]
    assert so["softening_last"][0] < 1.0
    assert so["ess_drift"][0] < 0  # softer fingers bend further than the target


def test_grasp_success_is_the_library_sweep(small_run):
    from softtwin.grasp import grasp_run, success_vs_speed
    from softtwin.reproduce import GRASP_OBJECT

    _, summary = small_run
    g = summary["grasp"]
    sweep = success_vs_speed("paper", obj=GRASP_OBJECT, samples=12, seed=3)
    np.testing.assert_allclose(g["speeds"], sweep.speeds)
    assert g["success_rate"] == sweep.success_rate.tolist()
    assert g["ci_low"] == sweep.ci_low.tolist() and g["failures"] == sweep.failures
    drawn = grasp_run(
        "paper", obj=GRASP_OBJECT, speed=summary["q_learning"]["best_speed"], nominal=True
    )
    assert g["drawn"]["outcome"] == drawn.outcome
    assert summary["headline"][-1]["paper"] == "not modelled (future work)"


def test_the_grasp_experiment_can_be_skipped(tmp_path):
    ticks = []
    summary = reproduce(
        "paper",
        tmp_path,
        **{**SMALL, "grasp_samples": 0},
        progress=lambda d, n: ticks.append((d, n)),
    )
    # 2 one-unit experiments, 7 sweep speeds, 2 episodes, coordination, softening, summary
    total = 2 + 7 + 2 + 1 + 1 + 1
    assert {n for _, n in ticks} == {total} and ticks[-1] == (total, total)
    assert [d for d, _ in ticks] == sorted(d for d, _ in ticks)  # never goes back
    assert summary["grasp"] is None
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f for f in OUTPUT_FILES if not f.startswith("grasp")
    )
    assert summary["files"] == [f for f in OUTPUT_FILES if not f.startswith("grasp")]


def test_a_config_the_object_does_not_fit_is_refused_before_any_work(tmp_path):
    cfg = st.load_config("paper").with_updates({"contact.spacing": 0.05})
    out = tmp_path / "o"
    with pytest.raises(st.ConfigError, match="grasp_samples.*0 skips it"):
        reproduce(cfg, out, **SMALL)
    assert not out.exists()


def test_headline_table(small_run):
    _, summary = small_run
    rows = summary["headline"]
    assert [r["paper"] for r in rows][:3] == ["about 0.1 rad", "about 0.05 rad", "5pi/3 or 2pi"]
    text = format_headline(rows)
    assert text.count("\n") == len(rows) + 1 and "paper" in text.splitlines()[0]


def test_refuses_an_out_path_that_is_a_file(tmp_path):
    f = tmp_path / "taken"
    f.write_text("keep")
    with pytest.raises(st.ConfigError, match=r"^out .*taken: is .*file, expected a folder"):
        reproduce("paper", f, **SMALL)
    assert f.read_text() == "keep"


def test_a_missing_output_folder_is_made_with_its_parents(tmp_path):
    out = tmp_path / "a" / "b"
    reproduce("paper", out, **{**SMALL, "grasp_samples": 0, "samples": 2, "fan_samples": 2})
    assert (out / "summary.json").is_file()


@pytest.mark.parametrize(
    "change, message",
    [
        ({"samples": 1}, "samples = 1: allowed a whole number >= 2"),
        ({"seed": -1}, "seed = -1: allowed a whole number >= 0"),
        ({"episodes": 1.5}, "episodes = 1.5: allowed a whole number >= 1"),
        ({"grasps": True}, "grasps = True: allowed a whole number >= 1"),
        ({"grasp_samples": -1}, "grasp_samples = -1: allowed a whole number >= 0"),
    ],
)
def test_bad_arguments_are_named_by_their_parameter(tmp_path, change, message):
    out = tmp_path / "o"
    with pytest.raises(st.ConfigError) as err:
        reproduce("paper", out, **{**SMALL, **change})
    assert str(err.value) == message  # the parameter's name, never a command-line flag
    assert not out.exists()


def test_each_experiment_is_one_call_giving_its_summary_entry(small_run):
    _, summary = small_run
    cfg = st.load_config("paper")
    speeds = summary["search_speeds"]
    assert run_hysteresis(cfg, speeds=speeds).numbers == summary["hysteresis"]
    fan = run_monte_carlo(cfg, speeds=speeds, samples=12, seed=3)
    assert fan.numbers == summary["monte_carlo"] and set(fan.figures) == {"monte_carlo.png"}
    v_high = summary["high_speed"]
    high, low = (st.monte_carlo(cfg, speed=v, samples=40, seed=3) for v in (v_high, LOW_SPEED))
    coord = run_coordination(
        cfg,
        high_speed=v_high,
        low_speed=LOW_SPEED,
        seed=3,
        spread_high=high.max_spread,
        spread_low=low.max_spread,
    )
    assert coord.numbers == summary["coordination"]
    learned = summary["q_learning"]["best_speed"]
    soft = run_softening(cfg, speed=learned, grasps=6, seed=3)
    assert soft.to_dict() == summary["softening"] and set(soft.figures) == {"softening.png"}


# --- the command line ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, match",
    [
        (["--preset", "nope"], "not a preset"),
        (["--config", "missing.toml"], "cannot be read"),
        (["--config", "."], "cannot be read"),
        (["--speeds", "pi/3,7"], "allowed 0 <"),
        (["--episodes", "0"], "episodes"),
        (["--samples", "1"], "samples"),
        (["--grasp-samples", "-1"], "--grasp-samples"),
        (["--out", "afile"], "existing file"),
        (["--bogus"], "No such option"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, match, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    assert main(["reproduce", "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("softtwin: error:"), err
    assert match in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing written


def test_unreadable_config_file(tmp_path, capsys):
    cfg = tmp_path / "gripper.toml"
    cfg.write_bytes(b"\xff\xfe not utf-8")
    assert main(["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "cannot be read" in capsys.readouterr().err


def _script() -> str:
    here = Path(sys.executable).parent / "softtwin"
    return str(here) if here.exists() else "softtwin"


def test_installed_script_end_to_end(tmp_path):
    out = tmp_path / "figs"
    env = {**os.environ, "COLUMNS": "200"}
    done = subprocess.run(
        [
            _script(),
            "reproduce",
            "--out",
            str(out),
            "--samples",
            "30",
            "--episodes",
            "1",
            "--grasps",
            "3",
            "--grasp-samples",
            "4",
            "--seed",
            "1",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # --quiet and not a tty: no progress
    assert "learned speed" in done.stdout and "about 0.05 rad" in done.stdout
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    bad = subprocess.run(
        [_script(), "reproduce", "--out", str(out / "summary.json")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "existing file" in bad.stderr
