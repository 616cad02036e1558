"""The installed ``softtwin`` script as users run it: ``--version``, shell completion,
``python -m softtwin``, progress lines in a log, CSV tables, pi expressions and per-finger
targets, and messages that name the flag the user typed."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

import softtwin as st
from softtwin.cli import common

EXE = Path(sys.executable).with_name("softtwin")
DATA = Path(__file__).resolve().parents[2] / "examples" / "data" / "synthetic_steps_fast.csv"
GRASP = ["grasp", "--radius", "0.03", "--mass", "0.05", "--hold", "0.5", "--samples", "24"]
LINE = re.compile(
    r"^(?P<what>[\w -]+): (?P<done>\d+)/(?P<total>\d+) \(\d+%\), [\d.e+-]+/s, "
    r"elapsed \d+:\d\d(?P<eta>, ETA (\d+:\d\d|-))?$"
)


def softtwin(*args, every: float | None = None, columns: int | None = None, python=False):
    env = dict(os.environ)
    env.pop(common.PROGRESS_ENV, None)
    if every is not None:
        env[common.PROGRESS_ENV] = str(every)
    if columns is not None:
        env["COLUMNS"] = str(columns)
    head = [sys.executable, "-m", "softtwin"] if python else [str(EXE)]
    return subprocess.run(
        [*head, *map(str, args)], capture_output=True, text=True, env=env, timeout=600
    )


def read_csv(path: Path) -> tuple[str, list[str], list[list[str]]]:
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# ")
    rows = list(csv.reader(lines[1:]))
    return lines[0], rows[0], rows[1:]


def progress_lines(stderr: str, what: str) -> list[re.Match]:
    lines = stderr.splitlines()
    assert lines, "no progress line"
    found = [LINE.match(line) for line in lines]
    assert all(found), lines
    assert {m["what"] for m in found} == {what}
    return found


# ------------------------------------------------------------------ version, completion, -m


@pytest.mark.parametrize("python", [False, True])
def test_version(python):
    done = softtwin("--version", python=python)
    assert done.returncode == 0 and done.stdout == f"softtwin {version('softtwin')}\n"


def test_python_m_softtwin_runs_the_command_line():
    done = softtwin("simulate", "--speed", "9", python=True)
    assert done.returncode == 2 and done.stderr.startswith("softtwin: error: --speed = 9")


def test_shell_completion():
    assert "--install-completion" in softtwin("--help", columns=200).stdout
    script = softtwin("--show-completion", "bash")
    assert script.returncode == 0 and "_SOFTTWIN_COMPLETE" in script.stdout
    env = dict(os.environ, _SOFTTWIN_COMPLETE="complete_bash", COMP_WORDS="softtwin sim")
    done = subprocess.run(
        [str(EXE)], capture_output=True, text=True, env=dict(env, COMP_CWORD="1"), timeout=300
    )
    assert done.returncode == 0 and done.stdout.split() == ["simulate"]


# ------------------------------------------------------------------------------ progress


def test_montecarlo_progress_in_a_log_has_rate_and_eta_and_a_last_line():
    done = softtwin("montecarlo", "--samples", "400", "--json", every=0)
    assert done.returncode == 0, done.stderr
    found = progress_lines(done.stderr, "Monte Carlo")
    assert [int(m["total"]) for m in found] == [400] * len(found)
    done_counts = [int(m["done"]) for m in found]
    assert done_counts == sorted(done_counts) and done_counts[-1] == 400
    assert found[-1]["eta"] is None and all(m["eta"] for m in found[:-1])
    assert len(found) >= 2
    assert json.loads(done.stdout)["samples"] == 400  # stdout stays clean JSON


def test_quiet_prints_no_progress():
    done = softtwin("montecarlo", "--samples", "100", "--json", "--quiet", every=0)
    assert done.returncode == 0 and done.stderr == ""


@pytest.mark.parametrize(
    "args, what",
    [
        (GRASP + ["--json"], "grasp"),
        (
            ["train-q", "--episodes", "1", "--samples", "16", "--speeds", "pi/3,2pi"],
            "Q-learning episodes",
        ),
        (["animate", "--out", "{tmp}/a.gif", "--duration", "1", "--fps", "10"], "frames"),
        (
            ["sweep", "{tmp}/spec.toml", "--out", "{tmp}/r.parquet", "--workers", "0"],
            "sweep points",
        ),
    ],
)
def test_long_commands_show_progress_in_a_log(tmp_path, args, what):
    (tmp_path / "spec.toml").write_text(
        'base = "paper"\njob = "montecarlo"\n[command]\nsamples = 8\n'
        '[grid]\nspeed = ["pi", "2pi"]\n'
    )
    done = softtwin(*(a.format(tmp=tmp_path) for a in args), every=0)
    assert done.returncode == 0, done.stderr
    found = progress_lines(done.stderr, what)
    assert found[-1]["done"] == found[-1]["total"] and found[-1]["eta"] is None


def test_log_lines_come_at_most_once_per_interval(monkeypatch, capsys):
    clock = iter([100.0, 101.0, 104.0, 106.0, 106.5, 107.0, 120.0])
    monkeypatch.setattr(common.time, "monotonic", lambda: next(clock))
    update = common._LogLines("work", 5.0)  # starts at 100 s
    for done in (1, 2, 3, 4, 10, 10):  # at 101, 104, 106, 106.5, 107, 120 s
        update(done, 10)
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        "work: 3/10 (30%), 0.5/s, elapsed 0:06, ETA 0:14",
        "work: 10/10 (100%), 1.43/s, elapsed 0:07",
    ]


def test_a_bad_progress_interval_is_refused(monkeypatch):
    monkeypatch.setenv(common.PROGRESS_ENV, "often")
    with pytest.raises(ValueError, match="SOFTTWIN_PROGRESS_SECONDS = 'often'"):
        with common.progress("x", quiet=False):
            pass


# ----------------------------------------------------------------------------------- CSV


def test_simulate_csv_is_the_trajectory_bit_for_bit(tmp_path):
    path = tmp_path / "traj.csv"
    done = softtwin("simulate", "--target", "1.0,0.8", "--speed", "5pi/3", "--csv", path)
    assert done.returncode == 0, done.stderr
    comment, columns, rows = read_csv(path)
    assert "t s" in comment and "theta_i rad" in comment and "pressure_j kPa" in comment
    assert columns == ["t", "theta_0", "theta_1", "pressure_0", "motor_speed_0"]
    table = np.array(rows, dtype=float)
    run = st.simulate("paper", target=[1.0, 0.8], speed=5 * math.pi / 3, nominal=True)
    expected = np.vstack([run.t[None, :], run.theta, run.pressure, run.motor_speed]).T
    np.testing.assert_array_equal(table, expected)
    assert [p.name for p in tmp_path.iterdir()] == ["traj.csv"]


def test_montecarlo_csv_has_one_row_per_trial(tmp_path):
    path = tmp_path / "samples.csv"
    done = softtwin("montecarlo", "--samples", "64", "--speed", "pi/3", "--csv", path, "--quiet")
    assert done.returncode == 0, done.stderr
    _, columns, rows = read_csv(path)
    mc = st.monte_carlo("paper", speed=math.pi / 3, samples=64, seed=0)
    assert len(rows) == 64 and [int(r[0]) for r in rows] == list(range(64))
    table = {name: np.array([float(r[k]) for r in rows]) for k, name in enumerate(columns)}
    for i in range(2):
        for name in ("zeta_load", "zeta_unload", "wn", "final_theta", "steady_state_error"):
            np.testing.assert_array_equal(table[f"{name}_{i}"], getattr(mc, name)[:, i])
    np.testing.assert_array_equal(table["max_spread"], mc.max_spread)


def test_grasp_csv_rows_are_the_samples_and_their_outcomes(tmp_path):
    path = tmp_path / "grasp.csv"
    done = softtwin(*GRASP, "--csv", path, "--json", "--quiet")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    _, columns, rows = read_csv(path)
    assert len(rows) == 24
    outcomes = [r[columns.index("outcome")] for r in rows]
    assert outcomes.count("success") == round(24 * summary["success_rate"])
    for mode, count in summary["failures"].items():
        assert outcomes.count(mode) == count
    force = np.array([[float(r[columns.index(f"force_max_{i}")]) for i in range(2)] for r in rows])
    assert np.median(force.max(axis=1)) == pytest.approx(summary["force_max_median"])
    # sample k of a seed is the same gripper in grasp and montecarlo
    mc = st.monte_carlo("paper", speed=2 * math.pi, samples=24, seed=0)
    for name in ("zeta_load", "zeta_unload", "wn"):
        got = np.array([[float(r[columns.index(f"{name}_{i}")]) for i in range(2)] for r in rows])
        np.testing.assert_array_equal(got, getattr(mc, name))


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--csv", "{tmp}/t.txt"], "must end in .csv"),
        (["montecarlo", "--csv", "{tmp}/missing/s.csv"], "does not exist"),
        (GRASP + ["--csv", "{tmp}/folder.csv"], "is a folder"),
    ],
)
def test_a_bad_csv_path_is_refused_before_any_work(tmp_path, args, message):
    (tmp_path / "folder.csv").mkdir()
    before = sorted(tmp_path.iterdir())
    done = softtwin(*(a.format(tmp=tmp_path) for a in args), every=0)
    assert done.returncode == 2
    assert done.stderr.startswith(f"softtwin: error: --csv {tmp_path}") and message in done.stderr
    assert done.stderr.count("\n") == 1  # no progress line: nothing ran
    assert sorted(tmp_path.iterdir()) == before


# ------------------------------------------------------------ angles, speeds, flag names


@pytest.mark.parametrize(
    "target, expected",
    [
        ("pi/3", [math.pi / 3] * 2),
        ("1.0,0.8", [1.0, 0.8]),
        ("pi/3, pi/4", [math.pi / 3, math.pi / 4]),
    ],
)
def test_target_takes_pi_expressions_and_one_value_per_finger(target, expected):
    done = softtwin("simulate", "--target", target, "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["target"] == expected


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--target", "1,0.8,0.7"], "--target: give one angle or one per finger"),
        (["simulate", "--target", "5"], "--target = 5 rad (finger 0): allowed"),
        (["simulate", "--seed", "-1"], "--seed = -1: allowed a whole number >= 0"),
        (["montecarlo", "--seed", "-1"], "--seed = -1: allowed a whole number >= 0"),
        (GRASP + ["--seed", "-1"], "--seed = -1"),
        (["reproduce", "--seed", "-1", "--out", "{tmp}/r"], "--seed = -1"),
        (["animate", "--out", "{tmp}/a.gif", "--seed", "-1"], "--seed = -1"),
        (["simulate", "--target", "1,,0.8"], "--target '1,,0.8': give one value or one per finger"),
        (["montecarlo", "--target", "fast"], "--target 'fast': not a number"),
        (GRASP + ["--target", "1.0,0.8"], "--target '1.0,0.8': grasp takes one angle"),
        (["grasp", "--mass", "0.05"], "--radius: required for a cylinder"),
        (
            ["grasp", "--object", "box", "--width", "0.05", "--mass", "0.05"],
            "--depth: required for a box",
        ),
        (GRASP + ["--mass", "-1"], "--mass: "),
        (["identify", DATA, "--out", "{tmp}/f.toml", "--deadband", "slow"], "--deadband 'slow'"),
    ],
)
def test_messages_name_the_flag(tmp_path, args, message):
    done = softtwin(*(str(a).format(tmp=tmp_path) for a in args))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("softtwin: error: ")
    assert message in done.stderr and "Field required" not in done.stderr


def test_grasp_takes_a_pi_target_and_a_pi_box_angle():
    box = ["grasp", "--object", "box", "--width", "0.05", "--depth", "0.04", "--mass", "0.05"]
    done = softtwin(
        *box,
        "--angle",
        "pi/12",
        "--target",
        "pi/3",
        "--samples",
        "4",
        "--hold",
        "0.2",
        "--json",
        "--quiet",
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["object"]["angle"] == math.pi / 12
    assert out["target"] == [math.pi / 3] * 2


def test_identify_table_keeps_whole_names_at_80_columns_and_logs_progress(tmp_path):
    done = softtwin(
        "identify", DATA, "--out", tmp_path / "f.toml", "--deadband", "pi/600", every=0, columns=80
    )
    assert done.returncode == 0, done.stderr
    progress_lines(done.stderr, "Identifying")
    assert "…" not in done.stdout
    names = re.findall(r"^│ (\S+)\s+│", done.stdout, flags=re.M)
    assert "fingers.0.zeta_unload" in names and "pumps.0.B" in names
    assert all(re.fullmatch(r"[\w.]+", n) for n in names)


def test_print_table_widens_a_table_printed_to_a_pipe(capsys, monkeypatch):
    from rich.table import Table

    monkeypatch.setenv("COLUMNS", "40")
    table = Table()
    table.add_column("parameter", no_wrap=True)
    table.add_column("value")
    name = "uncertainty.fingers.0.a_very_long_parameter_name_" + "x" * 40
    table.add_row(name, "1.0")
    common.print_table(table)
    assert name in capsys.readouterr().out
