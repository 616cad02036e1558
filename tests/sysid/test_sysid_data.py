"""Logged-data loading: the format, and bad input rejected in one line naming file, column, line.

No fitting happens here: every bad file fails while reading, before any config is written.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softtwin.cli import main
from softtwin.sysid import DataError, DataWarning, identify, load_data, read_csv
from softtwin.sysid.synthetic import write_csv

N = 40  # rows per trial


def rows(n=N, trial=None, dt=0.05, speed=2.0):
    """Plain CSV rows of a simple inflate-hold trial (numbers only matter for the format)."""
    out = []
    for k in range(n):
        w = speed if 5 <= k < 15 else 0.0
        theta = 0.01 * max(0, k - 5)
        cells = [
            f"{k * dt:.3f}",
            f"{w:.3f}",
            f"{10.9 * w * dt * max(0, min(k, 15) - 5):.2f}",
            f"{theta:.4f}",
            f"{0.9 * theta:.4f}",
        ]
        if trial is not None:
            cells.append(str(trial))
        out.append(cells)
    return out


def write(tmp_path, name, header, body, comments=()):
    path = tmp_path / name
    lines = list(comments) + [",".join(header)] + [",".join(r) for r in body]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


HEADER = ["t", "motor_speed", "pressure", "theta_0", "theta_1"]


def one_line_error(exc_info, *parts):
    msg = str(exc_info.value)
    assert "\n" not in msg
    for p in parts:
        assert p in msg, f"{p!r} not in {msg!r}"
    return msg


def test_reads_a_valid_file_with_comments_and_trials(tmp_path):
    body = rows(trial=0) + rows(trial=1)
    path = write(
        tmp_path, "log.csv", HEADER + ["trial"], body, ["# SYNTHETIC test data", "# second comment"]
    )
    trials = read_csv(path)
    assert [t.trial_id for t in trials] == [0, 1]
    assert trials[0].fingers == (0, 1)
    assert trials[0].theta.shape == (2, N)
    assert trials[1].first_line == 3 + N + 1  # two comments, header, then trial 0's rows
    assert trials[0].synthetic
    assert trials[0].sample_interval == pytest.approx(0.05)
    np.testing.assert_allclose(trials[1].t, trials[0].t)


def test_unknown_column_is_ignored_with_a_warning(tmp_path):
    body = [r + ["hello"] for r in rows()]
    path = write(tmp_path, "log.csv", HEADER + ["note"], body)
    with pytest.warns(DataWarning, match="'note' is not part of the format"):
        ds = load_data(path)
    assert ds.warnings and "note" in ds.warnings[0]


def test_folder_reads_every_csv_and_warns_about_other_files(tmp_path):
    write(tmp_path, "a.csv", HEADER, rows())
    write(tmp_path, "b.csv", HEADER, rows(n=50))
    (tmp_path / "readme.txt").write_text("not data")
    with pytest.warns(DataWarning, match="readme.txt"):
        ds = load_data(tmp_path)
    assert [t.n_rows for t in ds.trials] == [N, 50]  # files may differ in length


def test_missing_t_column(tmp_path):
    path = write(tmp_path, "log.csv", ["time"] + HEADER[1:], rows())
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "column 't'", "line 1")


def test_missing_theta_column(tmp_path):
    path = write(tmp_path, "log.csv", HEADER[:3], [r[:3] for r in rows()])
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "theta_0", "line 1")


def test_missing_both_inputs(tmp_path):
    path = write(tmp_path, "log.csv", ["t", "theta_0"], [[r[0], r[3]] for r in rows()])
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "motor_speed", "pressure")


@pytest.mark.parametrize(
    "bad,problem",
    [
        ("nan", "not a finite number"),
        ("", "empty cell"),
        ("inf", "not a finite number"),
        ("abc", "not a number"),
    ],
)
@pytest.mark.parametrize("column", [1, 3, 4])
def test_bad_cells_name_column_and_first_bad_line(tmp_path, bad, problem, column):
    body = rows()
    body[7][column] = bad
    body[20][column] = bad  # a later bad cell is not the one reported
    path = write(tmp_path, "cells.csv", HEADER, body, ["# comment line"])
    with pytest.raises(DataError) as e:
        read_csv(path)
    # line 1 comment, line 2 header, data row k on line k + 3
    one_line_error(e, "cells.csv", f"column {HEADER[column]!r}", "line 10", problem)


def test_short_row(tmp_path):
    body = rows()
    body[4] = body[4][:3]
    path = write(tmp_path, "short.csv", HEADER, body)
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "short.csv", "'theta_0'", "line 6", "3 cells")


@pytest.mark.parametrize("kind", ["equal", "decreasing"])
def test_non_increasing_time(tmp_path, kind):
    body = rows()
    body[12][0] = body[11][0] if kind == "equal" else "0.1"
    path = write(tmp_path, "time.csv", HEADER, body)
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "time.csv", "column 't'", "line 14", "strictly increasing")


def test_time_may_restart_between_trials(tmp_path):
    path = write(tmp_path, "log.csv", HEADER + ["trial"], rows(trial=3) + rows(trial=5))
    assert [t.trial_id for t in read_csv(path)] == [3, 5]


def test_too_short_trial(tmp_path):
    path = write(tmp_path, "log.csv", HEADER + ["trial"], rows(trial=0) + rows(n=10, trial=1))
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "column 't'", f"line {N + 2}", "10 rows", "at least 30")


def test_mixed_trial_lengths_in_one_file(tmp_path):
    path = write(tmp_path, "mixed.csv", HEADER + ["trial"], rows(trial=0) + rows(n=N + 5, trial=1))
    trials = read_csv(path)
    assert [(t.trial_id, t.n_rows) for t in trials] == [(0, N), (1, N + 5)]
    assert trials[1].first_line == N + 2
    np.testing.assert_array_equal(trials[1].t, [float(r[0]) for r in rows(n=N + 5)])


def test_comment_lines_before_and_after_the_header(tmp_path):
    body = rows(trial=0) + rows(trial=1)
    lines = ["# rig: bench 2", ",".join(HEADER + ["trial"])]
    for k, r in enumerate(body):
        if k in (0, 10, N):
            lines.append("# operator note, 1,2,3")
        lines.append(",".join(r))
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    trials = read_csv(path)
    assert [t.n_rows for t in trials] == [N, N]
    assert trials[0].first_line == 4  # comment, header, comment, then the first row
    assert trials[1].first_line == 2 + N + 3 + 1  # three comments among the rows so far
    np.testing.assert_array_equal(trials[0].theta[0], [float(r[3]) for r in rows()])
    body[12][3] = "x"
    lines[2 + 1 + 12 + 1] = ",".join(body[12])  # data row 12 comes after two comments
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "column 'theta_0'", "line 17", "not a number")


def test_several_unknown_columns_give_one_note_naming_them(tmp_path):
    body = [r + ["a", "1"] for r in rows()]
    path = write(tmp_path, "log.csv", HEADER + ["note", "valve"], body)
    with pytest.warns(DataWarning) as caught:
        ds = load_data(path)
    assert len(caught) == 1 and len(ds.warnings) == 1
    assert "'note'" in ds.warnings[0] and "'valve'" in ds.warnings[0]
    assert "log.csv" in ds.warnings[0]


def test_irregular_time_stamps_are_used_as_logged(tmp_path):
    body = rows()
    times = np.cumsum(np.r_[0.0, np.linspace(0.027, 0.042, N - 1)[::-1]])
    for r, t in zip(body, times):
        r[0] = f"{t:.5f}"
    (trial,) = read_csv(write(tmp_path, "log.csv", HEADER, body))
    np.testing.assert_array_equal(trial.t, [float(r[0]) for r in body])
    assert np.ptp(np.diff(trial.t)) > 0.01


def test_pressure_command_is_kept(tmp_path):
    header = ["t", "pressure", "pressure_command", "theta_0"]
    body = [[r[0], r[2], "96.5", r[3]] for r in rows()]
    (trial,) = read_csv(write(tmp_path, "reg.csv", header, body))
    assert trial.motor_speed is None
    np.testing.assert_array_equal(trial.pressure_command, np.full(N, 96.5))
    assert not trial.pressure_command.flags.writeable
    (plain,) = read_csv(write(tmp_path, "plain.csv", HEADER, rows()))
    assert plain.pressure_command is None and plain.session is None


def test_pressure_command_alone_loads_but_identify_needs_a_measured_input(tmp_path):
    header = ["t", "pressure_command", "theta_0"]
    path = write(tmp_path, "log.csv", header, [[r[0], "96.5", r[3]] for r in rows()])
    (trial,) = read_csv(path)
    assert trial.pressure is None and trial.motor_speed is None
    assert np.all(trial.pressure_command == 96.5)
    with pytest.raises(DataError) as e:
        identify(path, "one-finger")
    one_line_error(e, "log.csv", "pressure", "set point")


def test_a_log_without_any_input_column_is_refused(tmp_path):
    path = write(tmp_path, "log.csv", ["t", "theta_0"], [[r[0], r[3]] for r in rows()])
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "motor_speed", "pressure_command")


def test_session_column(tmp_path):
    body = [r + ["0", "monday"] for r in rows()] + [r + ["1", "tuesday"] for r in rows(n=N + 3)]
    path = write(tmp_path, "log.csv", HEADER + ["trial", "session"], body)
    ds = load_data(path)
    assert [t.session for t in ds.trials] == ["monday", "tuesday"]
    assert ds.sessions == ("monday", "tuesday")


def test_session_must_not_change_within_a_trial(tmp_path):
    body = [r + ["a" if k < 20 else "b"] for k, r in enumerate(rows())]
    path = write(tmp_path, "log.csv", HEADER + ["session"], body)
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "column 'session'", "line 22", "changes within a trial")


def test_empty_session_cell(tmp_path):
    body = [r + ["" if k == 5 else "a"] for k, r in enumerate(rows())]
    path = write(tmp_path, "log.csv", HEADER + ["session"], body)
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "log.csv", "column 'session'", "line 7", "empty cell")


def test_session_folders(tmp_path):
    for session, n in (("day1", N), ("day2", N + 2)):
        (tmp_path / session).mkdir()
        write(tmp_path / session, "a.csv", HEADER, rows(n=n))
        write(tmp_path / session, "b.csv", HEADER + ["trial"], rows(trial=0) + rows(trial=1))
    write(tmp_path, "loose.csv", HEADER, rows())
    ds = load_data(tmp_path)
    assert [t.session for t in ds.trials] == [None] + ["day1"] * 3 + ["day2"] * 3
    assert ds.sessions == ("day1", "day2")
    assert [t.n_rows for t in ds.trials][1:5] == [N, N, N, N + 2]
    (tmp_path / "empty").mkdir()
    with pytest.warns(DataWarning, match="empty"):
        assert len(load_data(tmp_path).trials) == 7


def test_session_column_must_agree_with_its_folder(tmp_path):
    (tmp_path / "day1").mkdir()
    write(tmp_path / "day1", "ok.csv", HEADER + ["session"], [r + ["day1"] for r in rows()])
    assert load_data(tmp_path).sessions == ("day1",)
    write(tmp_path / "day1", "x.csv", HEADER + ["session"], [r + ["day2"] for r in rows()])
    with pytest.raises(DataError) as e:
        load_data(tmp_path)
    one_line_error(e, "x.csv", "column 'session'", "line 2", "'day1'", "'day2'")


def test_folder_of_empty_session_folders(tmp_path):
    (tmp_path / "day1").mkdir()
    with pytest.raises(DataError, match="no .csv file"), pytest.warns(DataWarning):
        load_data(tmp_path)


def test_trial_rows_must_be_contiguous(tmp_path):
    body = rows(trial=0) + rows(trial=1) + rows(trial=0)
    path = write(tmp_path, "log.csv", HEADER + ["trial"], body)
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "column 'trial'", f"line {2 * N + 2}", "contiguous")


def test_not_a_csv_file(tmp_path):
    path = tmp_path / "log.txt"
    path.write_text("t,motor_speed,theta_0\n0,0,0\n")
    with pytest.raises(DataError) as e:
        load_data(path)
    one_line_error(e, "log.txt", "not a CSV file")


def test_binary_file_named_csv(tmp_path):
    path = tmp_path / "image.csv"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(DataError) as e:
        load_data(path)
    one_line_error(e, "image.csv", "not a CSV file")


def test_toml_file_named_csv(tmp_path):
    path = tmp_path / "config.csv"
    path.write_text('name = "paper"\n[[pumps]]\nB = 10.9\n')
    with pytest.raises(DataError) as e:
        load_data(path)
    one_line_error(e, "config.csv", "column 't'")


def test_missing_path_and_empty_folder(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        load_data(tmp_path / "nothing.csv")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no .csv file"):
        load_data(tmp_path / "empty")


def test_pump_and_trial_columns_must_be_whole_numbers(tmp_path):
    body = [r + ["1.5"] for r in rows()]
    path = write(tmp_path, "log.csv", HEADER + ["pump"], body)
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "column 'pump'", "line 2", "whole number")


# ------------------------------------------------------------------------ CLI: exit 2, no config

BAD_CASES = {
    "missing_t": (["time"] + HEADER[1:], None),
    "missing_theta": (HEADER[:3], None),
    "nan": (HEADER, ("nan", 7, 3)),
    "empty": (HEADER, ("", 9, 4)),
    "time": (HEADER, ("0.0", 12, 0)),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_cli_bad_data_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, case):
    header, edit = BAD_CASES[case]
    body = [r[: len(header)] for r in rows()]
    if edit is not None:
        value, row, col = edit
        body[row][col] = value
    data = write(tmp_path, f"{case}.csv", header, body)
    out = tmp_path / "fitted.toml"
    report = tmp_path / "report"
    code = main(["identify", str(data), "--out", str(out), "--report", str(report)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("softtwin: error: ")
    assert f"{case}.csv" in err[0] and re.search(r"line \d+", err[0])
    assert not out.exists() and not report.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{case}.csv"]


def test_cli_not_csv_and_bad_arguments(tmp_path, capsys):
    txt = tmp_path / "log.txt"
    txt.write_text("hello\n")
    out = tmp_path / "fitted.toml"
    assert main(["identify", str(txt), "--out", str(out)]) == 2
    assert "not a CSV file" in capsys.readouterr().err
    data = write(tmp_path, "log.csv", HEADER, rows())
    assert main(["identify", str(data), "--out", str(tmp_path / "fitted.json")]) == 2
    assert "must end in .toml" in capsys.readouterr().err
    assert main(["identify", str(data), "--out", str(out), "--holdout", "1.5"]) == 2
    assert "holdout" in capsys.readouterr().err
    assert main(["identify", str(data), "--out", str(tmp_path / "no" / "f.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not out.exists()


def test_cli_finger_not_in_prior(tmp_path, capsys):
    header = HEADER + ["theta_2"]
    body = [r + [r[3]] for r in rows()]
    data = write(tmp_path, "log.csv", header, body)
    out = tmp_path / "fitted.toml"
    assert main(["identify", str(data), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "theta_2" in err and "finger 2 is not in the prior config" in err
    assert not out.exists()


# ------------------------------------------------------------------------ properties

FIXTURE_OK = [HealthCheck.function_scoped_fixture]  # tmp_path is shared; each file name differs


@settings(max_examples=30, deadline=None, suppress_health_check=FIXTURE_OK)
@given(n=st.integers(30, 80), n_fingers=st.integers(1, 3), seed=st.integers(0, 2**32 - 1))
def test_written_tables_read_back(tmp_path, n, n_fingers, seed):
    rng = np.random.default_rng(seed)
    table = {
        "t": np.cumsum(rng.uniform(0.01, 0.1, n)),
        "motor_speed": rng.uniform(-6, 6, n),
        "pressure": rng.uniform(0, 150, n),
    }
    for i in range(n_fingers):
        table[f"theta_{i}"] = rng.uniform(-0.1, 2.5, n)
    path = write_csv(tmp_path / f"t{seed}.csv", table)
    (trial,) = read_csv(path)
    assert trial.fingers == tuple(range(n_fingers)) and trial.synthetic
    np.testing.assert_allclose(trial.t, table["t"], atol=5e-4)
    np.testing.assert_allclose(trial.motor_speed, table["motor_speed"], atol=5e-4)
    np.testing.assert_allclose(trial.pressure, table["pressure"], atol=0.05)
    np.testing.assert_allclose(
        trial.theta, np.stack([table[f"theta_{i}"] for i in range(n_fingers)]), atol=5e-6
    )


@settings(max_examples=40, deadline=None, suppress_health_check=FIXTURE_OK)
@given(
    row=st.integers(0, N - 1),
    col=st.integers(0, len(HEADER) - 1),
    bad=st.sampled_from(["", " ", "nan", "NaN", "-inf", "1e999", "x", "1,2"]),
)
def test_any_bad_cell_is_found_at_its_line_and_column(tmp_path, row, col, bad):
    body = rows()
    body[row][col] = f'"{bad}"' if "," in bad else bad
    path = write(tmp_path, "prop.csv", HEADER, body)
    with pytest.raises(DataError) as e:
        read_csv(path)
    one_line_error(e, "prop.csv", f"column {HEADER[col]!r}", f"line {row + 2}")
