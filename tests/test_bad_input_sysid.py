"""Bad logs for identify: implausible magnitudes and time stamps refused naming file, column and
line; a log read as a stream (memory about its size); the config and the report written
together or not at all."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softtwin.cli import main
from softtwin.cli.sysid import _write_outputs
from softtwin.sysid.data import LIMITS, MAX_TRIAL_SECONDS, DataError, load_data

HEADER = "t,motor_speed,pressure,theta_0,theta_1"


def log(tmp_path: Path, n=60, dt=0.05, change=None, name="log.csv") -> Path:
    """A plain trial; ``change(k, row)`` may edit row k (a list of floats) before writing."""
    lines = [HEADER]
    for k in range(n):
        row = [k * dt, 2.0 if 5 <= k < 15 else 0.0, 1.1 * min(k, 15), 0.01 * k, 0.011 * k]
        if change is not None:
            change(k, row)
        lines.append(",".join(repr(float(v)) for v in row))
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def refused(path: Path, *parts: str) -> str:
    with pytest.raises(DataError) as info:
        load_data(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path))
    for p in parts:
        assert p in msg, f"{p!r} not in {msg!r}"
    return msg


def set_cell(k0, col, value):
    def change(k, row):
        if k == k0:
            row[col] = value

    return change


@pytest.mark.parametrize(
    "col, name, value",
    [
        (1, "motor_speed", 1e300),
        (1, "motor_speed", -2e4),
        (2, "pressure", 1e6),
        (3, "theta_0", 1e3),
        (0, "t", 2e6),
    ],
)
def test_implausible_magnitudes_name_file_column_and_line(tmp_path, col, name, value):
    # row 20 is file line 22 (the header is line 1)
    change = set_cell(20, col, value) if name != "t" else (lambda k, r: r.__setitem__(0, value + k))
    line = 22 if name != "t" else 2
    refused(log(tmp_path, change=change), f"column {name!r}", f"line {line}", "not plausible")


def test_time_in_milliseconds_is_refused(tmp_path):
    path = log(tmp_path, n=4000, dt=1.0)  # a 40 s trial at 10 ms, logged in ms
    refused(path, "column 't'", "spans 3999 s", "milliseconds")


def test_one_mistyped_time_stamp_is_refused(tmp_path):
    # the last stamp typed 1000 times too large: a gap of almost an hour
    path = log(tmp_path, change=lambda k, r: r.__setitem__(0, 2950.0) if k == 59 else None)
    refused(path, "column 't'", "line 61", "mistyped time stamp")
    # a jump of 10 s inside a 50 ms log, the rest shifted with it
    path = log(tmp_path, change=lambda k, r: r.__setitem__(0, r[0] + (10.0 if k >= 30 else 0.0)))
    refused(path, "column 't'", "line 32", "mistyped time stamp")


def test_a_dataset_of_more_logged_time_than_the_bound_is_refused(tmp_path):
    # 28 files of almost an hour each (60 rows a minute apart): 28 x 3599 s > 1e5 s
    for k in range(28):
        log(tmp_path, dt=61.0, name=f"long_{k:02d}.csv")
    with pytest.raises(DataError, match=r"long_27\.csv: the trials read so far span"):
        load_data(tmp_path)
    (tmp_path / "long_27.csv").unlink()
    assert len(load_data(tmp_path).trials) == 27


def test_irregular_but_plausible_stamps_are_read(tmp_path):
    rng = np.random.default_rng(0)
    stamps = np.cumsum(rng.uniform(0.01, 0.09, 60))
    path = log(tmp_path, change=lambda k, r: r.__setitem__(0, float(stamps[k])))
    (trial,) = load_data(path).trials
    np.testing.assert_array_equal(trial.t, stamps)
    assert MAX_TRIAL_SECONDS == 3600.0


@settings(max_examples=30, deadline=None)
@given(
    col=st.integers(1, 4),
    value=st.floats(allow_nan=False, allow_infinity=False).filter(lambda v: abs(v) > 1e5),
    row=st.integers(0, 59),
)
def test_any_huge_cell_is_refused_and_any_plausible_one_read(tmp_path_factory, col, value, row):
    folder = tmp_path_factory.mktemp("h")
    name = HEADER.split(",")[col]
    limit = LIMITS["theta" if name.startswith("theta") else name][0]
    path = log(folder, change=set_cell(row, col, value))
    refused(path, f"column {name!r}", f"line {row + 2}")
    ok = log(
        folder, change=set_cell(row, col, float(np.clip(value, -limit, limit)) / 2), name="b.csv"
    )
    (trial,) = load_data(ok).trials
    assert trial.n_rows == 60


def test_identify_refuses_an_implausible_log_in_one_line(tmp_path, capsys):
    path = log(tmp_path, change=set_cell(20, 1, 1e300))
    out, report = tmp_path / "fit.toml", tmp_path / "report"
    code = main(["identify", str(path), "--out", str(out), "--report", str(report), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "column 'motor_speed', line 22" in err
    assert not out.exists() and not report.exists()


class _Result:
    """Stands in for an IdentifyResult: writes what it is told, fails where it is told."""

    def __init__(self, fail_config=False, fail_report=False):
        self.fail_config, self.fail_report = fail_config, fail_report

    def write_config(self, path):
        Path(path).write_text("name = 'x'\n")
        if self.fail_config:
            raise OSError("disk full")

    def write_report(self, folder):
        Path(folder).mkdir(exist_ok=True)
        (Path(folder) / "report.md").write_text("# report\n")
        if self.fail_report:
            raise OSError("disk full")


@pytest.mark.parametrize("fail", ["config", "report"])
def test_config_and_report_are_written_together_or_not_at_all(tmp_path, fail):
    out, report = tmp_path / "fit.toml", tmp_path / "report"
    result = _Result(fail_config=fail == "config", fail_report=fail == "report")
    with pytest.raises(OSError, match="disk full"):
        _write_outputs(result, out, report)
    assert not out.exists() and not report.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no temporary left behind
    _write_outputs(_Result(), out, report)
    assert out.read_text() == "name = 'x'\n" and (report / "report.md").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.toml", "report"]


def _big_log(path: Path, rows: int) -> int:
    rng = np.random.default_rng(0)
    k = np.arange(rows)
    cols = np.column_stack(
        [
            (k % 20_000) * 0.01,
            rng.uniform(-6, 6, rows),
            rng.uniform(0, 150, rows),
            rng.uniform(0, 2, rows),
            rng.uniform(0, 2, rows),
            k // 20_000,
        ]
    )
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(HEADER + ",trial\n")
        for lo in range(0, rows, 50_000):
            block = cols[lo : lo + 50_000]
            fh.writelines(
                f"{a:.6f},{b:.6f},{c:.6f},{d:.6f},{e:.6f},{int(f)}\n" for a, b, c, d, e, f in block
            )
    return path.stat().st_size


def _peak_ratio(path: Path, size: int) -> float:
    tracemalloc.start()
    try:
        ds = load_data(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(ds.trials) >= 2
    return peak / size


def test_reading_needs_less_than_3x_the_file_in_memory(tmp_path):
    path = tmp_path / "big.csv"
    size = _big_log(path, 60_000)  # about 3 MB
    assert _peak_ratio(path, size) < 3.0


@pytest.mark.slow
def test_a_log_of_tens_of_megabytes_needs_less_than_3x_its_size(tmp_path):
    path = tmp_path / "big.csv"
    size = _big_log(path, 500_000)  # about 24 MB
    assert size > 20 * 2**20
    assert _peak_ratio(path, size) < 3.0
