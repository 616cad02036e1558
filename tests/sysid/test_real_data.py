"""The shared real data (a soft bending actuator on a pressure regulator) load as logged.

The data live in the ``shared`` folder beside the repository (``shared/data/asu-softarm``, see
its README); every test here skips when that folder is absent.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from softtwin.cli import main
from softtwin.config import load_config
from softtwin.sysid import DataError, DataWarning, identify, load_data, validate

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "asu-softarm"

pytestmark = pytest.mark.skipif(
    not DATA.is_dir(), reason=f"the shared real data folder {DATA} is absent"
)

COLUMNS = ("t", "pressure", "pressure_command", "theta_0")


def files():
    return sorted(DATA.glob("*.csv"))


def stem(path: Path) -> str:
    """The session of a file: its name between the pressure tag and the repeat number."""
    return path.stem.split("_", 1)[1].rsplit("_", 1)[0]


def parse(path: Path) -> dict[str, np.ndarray]:
    """Read a file with the csv module alone: comments skipped, the first other row the header."""
    with path.open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    header, body = rows[0], rows[1:]
    return {name: np.array([float(r[k]) for r in body]) for k, name in enumerate(header)}


def test_every_file_loads_with_the_files_numbers():
    assert len(files()) == 9
    with pytest.warns(DataWarning, match="README.md"):  # the README is noted, not read
        ds = load_data(DATA)
    assert len(ds.trials) == 9 and not ds.synthetic
    assert ds.sessions == () and all(t.session is None for t in ds.trials)
    assert len(ds.warnings) == 1 and "README.md" in ds.warnings[0]
    assert len({t.n_rows for t in ds.trials}) > 1  # the trials differ in length
    for path, trial in zip(files(), ds.trials):
        ref = parse(path)
        assert set(ref) == set(COLUMNS)
        assert trial.source == str(path) and trial.fingers == (0,)
        assert trial.first_line == 6  # four comment lines, then the header
        assert trial.motor_speed is None
        np.testing.assert_array_equal(trial.t, ref["t"])
        np.testing.assert_array_equal(trial.pressure, ref["pressure"])
        np.testing.assert_array_equal(trial.pressure_command, ref["pressure_command"])
        np.testing.assert_array_equal(trial.theta[0], ref["theta_0"])


def test_one_folder_per_session(tmp_path):
    for path in files():
        folder = tmp_path / stem(path)
        folder.mkdir(exist_ok=True)
        shutil.copy(path, folder / path.name)
    ds = load_data(tmp_path)
    assert ds.sessions == ("jan10-4", "jan10-5", "jan4")
    assert [t.session for t in ds.trials] == [s for s in ds.sessions for _ in range(3)]
    assert not ds.warnings
    by_name = {Path(t.source).name: t for t in ds.trials}
    for path in files():
        np.testing.assert_array_equal(by_name[path.name].theta[0], parse(path)["theta_0"])


def test_a_session_column_added_to_each_file(tmp_path):
    for path in files():
        lines = path.read_text(encoding="utf-8").splitlines()
        out = []
        for line in lines:
            if line.startswith("#"):
                out.append(line)
            elif line.startswith("t,"):
                out.append(line + ",session")
            else:
                out.append(f"{line},{stem(path)}")
        (tmp_path / path.name).write_text("\n".join(out) + "\n", encoding="utf-8")
    ds = load_data(tmp_path)
    assert sorted(ds.sessions) == ["jan10-4", "jan10-5", "jan4"]
    assert [t.session for t in ds.trials] == [stem(p) for p in files()]
    for path, trial in zip(files(), ds.trials):
        np.testing.assert_array_equal(trial.pressure, parse(path)["pressure"])


def test_a_broken_copy_is_refused_in_one_line_and_nothing_is_written(tmp_path, capsys):
    src = files()[3]
    lines = src.read_text(encoding="utf-8").splitlines()
    cells = lines[100].split(",")
    cells[3] = "nan"
    lines[100] = ",".join(cells)
    bad = tmp_path / src.name
    bad.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(DataError) as e:
        load_data(bad)
    msg = str(e.value)
    assert "\n" not in msg and src.name in msg and "column 'theta_0'" in msg and "line 101" in msg
    out = tmp_path / "fitted.toml"
    assert main(["identify", str(bad), "--out", str(out), "--report", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "line 101" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == [src.name]


def test_one_finger_preset_numbers_are_the_datas():
    """The preset's gain, target and pressure slew are those of the jan10 sessions."""
    cfg = load_config("one-finger")
    pump, finger = cfg.pumps[0], cfg.fingers[0]
    with pytest.warns(DataWarning, match="README.md"):
        ds = load_data(DATA)
    gains, plateaus, slews = [], [], []
    for trial in ds.trials:
        if stem(Path(trial.source)).startswith("jan10"):
            hold = (trial.t > 5.0) & (trial.t < 9.5)  # the first step's plateau
            p, theta = trial.pressure[hold].mean(), trial.theta[0][hold].mean()
            gains.append(theta / p)
            plateaus.append(theta)
            rise = (
                trial.t[np.argmax(trial.pressure > 0.9 * p)]
                - trial.t[np.argmax(trial.pressure > 0.1 * p)]
            )
            slews.append(0.8 * p / rise)
    assert len(gains) == 6
    assert min(gains) <= finger.G <= max(gains)
    assert min(plateaus) <= cfg.default_target <= max(plateaus)
    assert pump.B * pump.max_speed == pytest.approx(np.median(slews), rel=0.05)
    assert finger.theta_max > max(t.theta.max() for t in ds.trials)


# ---------------------------------------------------------------------- identify and validate


def session_copy(tmp_path, *stems):
    for path in files():
        if stem(path) in stems:
            shutil.copy(path, tmp_path / path.name)
    return tmp_path


@pytest.fixture(scope="module")
def jan10_4(tmp_path_factory):
    folder = session_copy(tmp_path_factory.mktemp("jan10-4"), "jan10-4")
    return identify(folder, "one-finger")


@pytest.fixture(scope="module")
def everything():
    with pytest.warns(DataWarning, match="README.md"):
        return identify(DATA, "one-finger")


def test_jan10_4_predicts_jan10_5_at_85_percent(jan10_4, tmp_path):
    replay = validate(jan10_4.config, session_copy(tmp_path, "jan10-5"))
    assert len(replay.trials) == 3
    for r in replay.trials:
        assert r.input == "pressure" and r.fit[0] >= 85.0, (r.label, r.fit)


def test_jan10_4_written_config_is_within_10_points_of_the_trials_own_fits(jan10_4):
    assert len(jan10_4.trial_fits) == 3
    for tf in jan10_4.trial_fits:
        assert tf.fit_percent[0] >= tf.fit_percent_own[0] - 10.0
        assert tf.fit_percent_own[0] > 85.0
    assert not jan10_4.warnings


def test_jan10_4_written_config_is_a_regulator_with_fitted_sensors(jan10_4):
    cfg = jan10_4.config
    assert cfg.pumps[0].source == "regulator"
    assert cfg.pumps[0].tau > 0 and cfg.pumps[0].rate_limit > 0
    assert jan10_4.parameter("sensors.angle_delay").status == "fitted"
    assert cfg.sensors.angle_delay == jan10_4.parameter("sensors.angle_delay").value
    # the README: a lag of 0.07-0.3 s between pressure and angle (with the finger's own lag)
    assert 0.0 < cfg.sensors.angle_delay < 0.5
    # the gain is the plateaus' angle per kPa of the preset's check, within 5%
    assert cfg.fingers[0].G == pytest.approx(0.0047, rel=0.05)


def test_all_shared_trials_run_without_preparation_and_report_each_sessions_gain(everything):
    gains = {sg.session: sg for sg in everything.session_gains}
    assert sorted(gains) == ["R10_jan4", "R15_jan10-4", "R15_jan10-5"]
    assert all(len(sg.trials) == 3 for sg in gains.values())
    # the jan4 repeats disagree by about 2x; the jan10 repeats within a few percent
    assert 1.7 < gains["R10_jan4"].spread < 2.3
    assert gains["R15_jan10-4"].spread < 1.05 and gains["R15_jan10-5"].spread < 1.05
    assert any("R10_jan4" in w and "disagree" in w for w in everything.warnings)
    # the between-session spread is in the written config
    means = [sg.gain for sg in gains.values()]
    sig = np.std(means, ddof=1) / np.mean(means)
    assert everything.config.uncertainty.sigma_gain == pytest.approx(sig)
    assert everything.config.uncertainty.sigma_gain > 0.1


def test_all_shared_trials_warn_where_one_config_cannot_fit_them(everything):
    """One gain for sessions 2x apart: the replay of each trial is far below its own fit, and
    identify says so for every such trial instead of staying silent."""
    doc = everything.to_dict()
    for tf in everything.trial_fits:
        gap = tf.fit_percent_own[0] - tf.fit_percent[0]
        warned = any(w.startswith(f"{tf.label}, finger 0") for w in doc["warnings"])
        assert warned == (gap > 10.0), (tf.label, gap)


def test_validate_cli_on_the_real_data(jan10_4, tmp_path, capsys):
    cfg = jan10_4.write_config(tmp_path / "fitted.toml")
    out = tmp_path / "replay.csv"
    assert main(["validate", str(DATA), "--config", str(cfg), "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [t["trial"] for t in doc["trials"]] == [p.name for p in files()]
    assert doc["fit_median"] == pytest.approx(
        float(np.median([t["fit"][0] for t in doc["trials"]]))
    )
    with out.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["trial", "t", "theta_0", "theta_0_sim"]
    assert len(rows) - 1 == sum(len(parse(p)["t"]) for p in files())
    first = parse(files()[0])
    np.testing.assert_allclose(
        [float(r[2]) for r in rows[1 : 1 + first["t"].size]], first["theta_0"], atol=1e-6
    )


def test_one_day_two_sessions_one_config_fits_both(tmp_path):
    """jan10-4 and jan10-5 (same day): two sessions by file-name stem, gains within 1%, a small
    sigma_gain, and the written config within 10 points of every trial's own fit."""
    res = identify(session_copy(tmp_path, "jan10-4", "jan10-5"), "one-finger")
    assert sorted(sg.session for sg in res.session_gains) == ["R15_jan10-4", "R15_jan10-5"]
    assert 0.0 < res.config.uncertainty.sigma_gain < 0.02
    assert len(res.trial_fits) == 6 and not res.warnings
    for tf in res.trial_fits:
        assert tf.fit_percent[0] >= tf.fit_percent_own[0] - 10.0 and tf.fit_percent[0] > 85.0
