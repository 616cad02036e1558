"""The reproduce figures say what is lag and what is hysteresis, and the paper preset's
summary.json equals a frozen copy of the run before the labels (timings aside)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import softtwin as st
from softtwin.cli import main
from softtwin.plotting.paper import LOOP_KINDS, loop_area, plot_hysteresis
from softtwin.reproduce import (
    LOOP_SPEEDS,
    TIER_FILES,
    lag_and_hysteresis,
    reproduce,
    run_hysteresis,
    run_lag_and_hysteresis,
)

FROZEN = Path(__file__).parent / "data" / "paper_summary.json"


def _canonical(summary: dict) -> str:
    rest = {k: v for k, v in summary.items() if k != "timing_s"}
    return json.dumps(rest, sort_keys=True)


@pytest.fixture(scope="module")
def paper_loops():
    cfg = st.load_config("paper")
    speeds = [math.pi / 3, 2 * math.pi]
    return cfg, speeds, run_hysteresis(cfg, speeds=speeds)


def test_the_paper_loop_is_labelled_viscous_lag(paper_loops):
    """The loop panel names the damping switch's lag and says the loop closes with speed."""
    _, _, exp = paper_loops
    fig = exp.figures["hysteresis.png"]
    title = fig.axes[2].get_title()
    assert "viscous lag (damping switch)" in title
    assert "not hysteresis" in title and "closes as the speed falls" in title
    assert "Fig. 3" in fig.get_suptitle()


def test_the_legend_areas_are_the_summary_numbers(paper_loops):
    """Each loop's legend area equals its summary loop_area_rad_kpa (same data, 3 digits)."""
    _, _, exp = paper_loops
    texts = [t.get_text() for t in exp.figures["hysteresis.png"].axes[2].get_legend().get_texts()]
    areas = [float(m) for t in texts for m in re.findall(r"loop ([0-9.]+) rad kPa", t)]
    want = [exp.numbers["loop_area_rad_kpa"], exp.numbers["slow"]["loop_area_rad_kpa"]]
    assert areas == [float(f"{a:.3g}") for a in want]


def test_the_paper_loop_does_close_as_the_speed_falls():
    """What the label claims: the paper tier's loop area falls toward 0 with the speed (roughly
    in proportion: viscous lag), from 2pi down to pi/48 rad/s."""
    areas = []
    speeds = [2 * math.pi, math.pi / 3, math.pi / 12, math.pi / 48]
    for v in speeds:
        run = st.simulate("paper", speed=v, release=True, nominal=True)
        areas.append(loop_area(run.pressure[0], run.theta[0]))
    assert all(a > b for a, b in zip(areas, areas[1:]))
    assert areas[-1] < 0.02 * areas[0]
    # the slowest loops shrink about in proportion to the speed
    assert areas[-1] / areas[-2] == pytest.approx(0.25, rel=0.2)


def test_loop_area_against_a_closed_form():
    """A parallelogram loop of width P and height H, sheared: area P H."""
    p = np.array([0.0, 10.0, 12.0, 2.0, 0.0])
    th = np.array([0.0, 0.0, 0.5, 0.5, 0.0])
    assert loop_area(p, th) == pytest.approx(5.0, rel=1e-15)


def test_an_unknown_loop_kind_is_refused():
    run = st.simulate("paper", speed=2 * math.pi, release=True, nominal=True)
    with pytest.raises(ValueError, match="loop_kind = 'viscous'"):
        plot_hysteresis(run, loop_kind="viscous")
    assert set(LOOP_KINDS) == {"lag", "hysteresis"}


@pytest.fixture(scope="module")
def tiers():
    return run_lag_and_hysteresis()


def test_lag_closes_and_hysteresis_keeps_a_loop_as_the_speed_falls(tiers):
    """From 2pi down to pi/192 rad/s (each speed a quarter of the one before at the slow end):
    the paper tier's area falls with the speed, a quarter per step; the physical tier's
    converges to a positive limit (its last two areas within 5%, above 1 rad kPa)."""
    n = tiers.numbers
    assert n["speeds"] == list(LOOP_SPEEDS)
    lag, hys = n["lag"]["loop_area_rad_kpa"], n["hysteresis"]["loop_area_rad_kpa"]
    assert n["lag"]["config"] == "paper" and not n["lag"]["physical"]
    assert n["hysteresis"]["config"] == "pneumatic" and n["hysteresis"]["physical"]
    assert all(a > b for a, b in zip(lag, lag[1:]))
    assert lag[-1] / lag[-2] == pytest.approx(0.25, rel=0.05)
    assert lag[-1] < 0.01 * lag[0]
    assert hys[-1] > 1.0 and hys[-1] / hys[-2] == pytest.approx(1.0, abs=0.05)
    assert hys[-1] > 10 * lag[-1]
    # the paper tier comes back straight; the physical tier keeps a residual bend
    assert max(n["lag"]["final_angle"]) == 0.0
    assert min(n["hysteresis"]["final_angle"]) > 0.01


def test_the_tier_figure_labels_and_units(tiers):
    fig = tiers.figures["lag_and_hysteresis.png"]
    ax_lag, ax_hys, ax_area = fig.axes[:3]
    assert "viscous lag (damping switch)" in ax_lag.get_title()
    assert "paper preset" in ax_lag.get_title()
    assert "hysteresis" in ax_hys.get_title() and "pneumatic preset" in ax_hys.get_title()
    for ax in (ax_lag, ax_hys):
        assert ax.get_xlabel() == "pump pressure (kPa)"
        assert ax.get_ylabel().endswith("bending angle (rad)")
        assert len(ax.get_legend().get_texts()) == len(LOOP_SPEEDS)
    assert ax_area.get_xlabel() == "motor speed (rad/s)"
    assert ax_area.get_ylabel() == "loop area (rad kPa)"
    assert ax_area.get_xscale() == ax_area.get_yscale() == "log"
    # the area panel draws the numbers
    for line, key in zip(ax_area.get_lines(), ("lag", "hysteresis")):
        np.testing.assert_array_equal(line.get_ydata(), tiers.numbers[key]["loop_area_rad_kpa"])


def test_lag_and_hysteresis_writes_only_its_files(tmp_path):
    (tmp_path / "summary.json").write_text("mine")
    numbers = lag_and_hysteresis(tmp_path, speeds=(2 * math.pi, math.pi / 3))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(("summary.json", *TIER_FILES))
    assert (tmp_path / "summary.json").read_text() == "mine"
    assert json.loads((tmp_path / "lag_and_hysteresis.json").read_text()) == numbers


@pytest.mark.slow
def test_the_paper_summary_is_unchanged(tmp_path):
    """softtwin reproduce on the paper preset (with --tiers, which adds its own two files):
    summary.json equals the frozen run of the code before the labels, byte for byte once the
    wall times are left out."""
    assert main(["reproduce", "--out", str(tmp_path), "--quiet", "--tiers"]) == 0
    written = json.loads((tmp_path / "summary.json").read_text())
    frozen = json.loads(FROZEN.read_text())
    assert _canonical(written) == _canonical(frozen)
    assert all((tmp_path / f).exists() for f in TIER_FILES)
    summary = reproduce("paper", tmp_path / "library")
    assert _canonical(summary) == _canonical(frozen)
