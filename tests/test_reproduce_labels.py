"""The reproduce figures say what is lag and what is hysteresis, and the paper preset's
summary.json stays as it was (a frozen copy of the run before the labels, timings aside)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import softtwin as st
from softtwin.plotting.paper import LOOP_KINDS, loop_area, plot_hysteresis
from softtwin.reproduce import reproduce, run_hysteresis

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


@pytest.mark.slow
def test_the_paper_summary_is_unchanged(tmp_path):
    """softtwin reproduce on the paper preset: summary.json equals the frozen run of the code
    before the labels, byte for byte once the wall times are left out."""
    summary = reproduce("paper", tmp_path)
    written = json.loads((tmp_path / "summary.json").read_text())
    frozen = json.loads(FROZEN.read_text())
    assert _canonical(written) == _canonical(frozen)
    assert _canonical(summary) == _canonical(frozen)
