"""``softtwin validate``: the replay CSV, the JSON, the same numbers as ``st.validate``, and
one-line errors with nothing written."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import softtwin as st
from softtwin.cli import main
from softtwin.config import load_config
from softtwin.engine.driven import drive_fingers


def write_log(path, t, p, theta, extra=""):
    lines = ["t,pressure,theta_0" + extra]
    lines += [f"{a:.6g},{b:.6g},{c:.9g}" for a, b, c in zip(t, p, theta)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture
def logs(tmp_path):
    """Two pressure-driven trials whose angles the one-finger preset makes exactly."""
    folder = tmp_path / "data"
    folder.mkdir()
    cfg = load_config("one-finger")
    for k, level in enumerate((40.0, 70.0)):
        t = np.arange(0.0, 6.0, 0.025 + 0.005 * k)
        p = np.where((t > 0.5) & (t < 3.0), level, 0.0)
        theta = drive_fingers(cfg, t, p, substeps=8)[0]
        write_log(folder / f"trial_{k}.csv", t, p, theta)
    return folder


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_csv_and_library_agree(capsys, logs, tmp_path):
    out = tmp_path / "replay.csv"
    code, text, err = run(
        capsys, "validate", str(logs), "--config", "one-finger", "--out", str(out), "--json"
    )
    assert code == 0, err
    doc = json.loads(text)
    lib = st.validate("one-finger", logs)
    assert [t["trial"] for t in doc["trials"]] == ["trial_0.csv", "trial_1.csv"]
    assert [t["fit"] for t in doc["trials"]] == [r.fit for r in lib.trials]
    assert doc["fit_median"] == pytest.approx(lib.fit_median)
    # the preset made these angles: the replay reproduces them (substeps differ: 1e-4 rad)
    assert all(f > 99.0 for t in doc["trials"] for f in t["fit"])
    with out.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["trial", "t", "theta_0", "theta_0_sim"]
    sim = np.array([float(r[3]) for r in rows[1:]])
    meas = np.array([float(r[2]) for r in rows[1:]])
    np.testing.assert_allclose(sim, meas, atol=1e-3)
    assert {r[0] for r in rows[1:]} == {"trial_0.csv", "trial_1.csv"}


def test_table_output(capsys, logs, tmp_path):
    code, text, _ = run(
        capsys, "validate", str(logs), "--config", "one-finger", "--out", str(tmp_path / "r.csv")
    )
    assert code == 0 and "trial_1.csv" in text and "median fit" in text


def test_sensor_delay_in_the_config_shifts_the_replay(logs, tmp_path):
    cfg = load_config("one-finger").with_updates({"sensors.angle_delay": 0.2})
    plain = st.validate("one-finger", logs).trials[0]
    late = st.validate(cfg, logs).trials[0]
    k = int(np.argmax(plain.t > 1.0))
    expect = np.interp(late.t[k] - 0.2, plain.t, plain.simulated[0])
    assert late.simulated[0, k] == pytest.approx(expect, abs=1e-9)
    assert late.fit[0] < plain.fit[0]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--config", "no-such-preset"], "no-such-preset"),
        (["--config", "one-finger", "--out", "{tmp}/replay.txt"], ".csv"),
        (["--config", "one-finger", "--out", "{tmp}/missing/replay.csv"], "does not exist"),
    ],
)
def test_bad_arguments_are_one_line_and_write_nothing(capsys, logs, tmp_path, args, fragment):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "replay.csv")]
    before = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = run(capsys, "validate", str(logs), *args)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_bad_data_is_one_line_naming_file_column_and_line(capsys, logs, tmp_path):
    bad = logs / "trial_1.csv"
    text = bad.read_text().splitlines()
    text[7] = text[7].rsplit(",", 1)[0] + ",oops"
    bad.write_text("\n".join(text) + "\n")
    out = tmp_path / "replay.csv"
    code, _, err = run(capsys, "validate", str(logs), "--config", "one-finger", "--out", str(out))
    assert code == 2 and not out.exists()
    line = err.strip()
    assert "\n" not in line and "trial_1.csv" in line and "theta_0" in line and "line 8" in line


def test_a_finger_the_config_lacks_is_refused(capsys, tmp_path):
    t = np.arange(0.0, 2.0, 0.05)
    path = tmp_path / "two.csv"
    lines = ["t,pressure,theta_0,theta_1"] + [f"{a:.3f},10,0,0" for a in t]
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "replay.csv"
    code, _, err = run(capsys, "validate", str(path), "--config", "one-finger", "--out", str(out))
    assert code == 2 and not out.exists() and "finger 1" in err and "theta_1" in err
