"""identify's work budget: data whose fits would exceed the engine's limit are refused before
any fit, naming the data; ordinary data pass."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softtwin.checks import MAX_WORK
from softtwin.cli import main
from softtwin.config import ConfigError, load_config
from softtwin.sysid import identify, load_data
from softtwin.sysid.identify import FIT_SIMULATIONS, _check_work


def _log(path: Path, fine: float, n_fine: int, coarse: float, duration: float) -> Path:
    """One trial: ``n_fine`` samples ``fine`` s apart (they set the median interval, hence the
    engine step), then samples ``coarse`` s apart up to ``duration`` s (gaps the reader takes:
    shorter than 5 s)."""
    t = np.concatenate([fine * np.arange(n_fine), np.arange(fine * n_fine, duration, coarse)])
    w = np.where(t < duration / 2, 1.0, -1.0)
    rows = "\n".join(f"{float(a)!r},{float(b)},0.1,0.1" for a, b in zip(t, w))
    path.write_text("t,motor_speed,theta_0,theta_1\n" + rows + "\n")
    return path


def test_identify_refuses_data_past_the_work_budget_before_fitting(tmp_path):
    # an hour's trial on a 5e-5 s grid: 7.2e7 steps x 1600 fits x 2 fingers = 2.3e11 > 1e11
    path = _log(tmp_path / "dense.csv", 5e-5, 3000, 4.9, 3600.0)
    ds = load_data(path)
    assert ds.trials[0].sample_interval == pytest.approx(5e-5)
    steps = ds.trials[0].duration / 5e-5  # 3596.75 s: the last sample of the 4.9 s stride
    assert steps * FIT_SIMULATIONS * 2 > MAX_WORK
    with pytest.raises(ConfigError, match=r"^data \(.*dense\.csv\): the request needs 7193\d{4} "
                       r"steps x 1600 samples x 2 fingers = 2\.3e\+11 finger-steps; allowed at "
                       r"most 1e\+11$"):  # fmt: skip
        identify(path, "paper")


def test_the_cli_refuses_it_in_one_line(tmp_path, capsys):
    path = _log(tmp_path / "dense.csv", 5e-5, 3000, 4.9, 3600.0)
    code = main(["identify", str(path), "--preset", "paper", "--out", str(tmp_path / "o.toml")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "finger-steps; allowed at most 1e+11" in err
    assert not (tmp_path / "o.toml").exists()


def test_the_same_trial_on_a_coarser_grid_passes_the_budget(tmp_path):
    # the same hour at 1 ms: 3.6e6 steps x 1600 x 2 = 1.2e10, under the limit
    path = _log(tmp_path / "coarse.csv", 1e-3, 3000, 4.9, 3600.0)
    _check_work(load_data(path), load_config("paper"))
