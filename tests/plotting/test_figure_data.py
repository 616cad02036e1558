"""The data behind the figures: what a figure draws is what its numbers say.

The sweep's line plot keeps every varied field apart and uses a Student t interval; speed axes
are labelled as multiples of pi; the coordination histogram counts every trial; the fan's title
gives the summary's sigma(e_ss); titles name softtwin, not the paper; labels do not overlap;
the spread table's two spreads have their own axes and units.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy import stats

import softtwin as st
from softtwin.config import ConfigError
from softtwin.plotting.paper import (
    coordination_bins,
    plot_coordination,
    plot_hysteresis,
    plot_monte_carlo_fan,
)
from softtwin.plotting.style import is_speed, source_label
from softtwin.plotting.sweep import plot_sweep, sweep_lines, varied_fields
from softtwin.plotting.sysid import plot_spread

SPEEDS = (math.pi / 3, 2 * math.pi / 3, math.pi)
WNS = (1.5, 1.9)
SEEDS = (0, 1, 2)


def _table(extra: dict | None = None) -> pd.DataFrame:
    """A results table in the column order of docs/sweep.md: y depends strongly on wn."""
    rows = []
    rng = np.random.default_rng(0)
    for speed in SPEEDS:
        for wn in WNS:
            for seed in SEEDS:
                rows.append(
                    {
                        "point": len(rows),
                        "point_id": f"p{len(rows)}",
                        "seed": seed,
                        "speed": speed,
                        "fingers.0.wn": wn,
                        **(extra or {}),
                        "status": "ok",
                        "error": "",
                        "sigma_ess_0": 10.0 * wn + 0.01 * speed + 0.1 * rng.standard_normal(),
                        "seconds": 0.0,
                    }
                )
    return pd.DataFrame(rows)


def test_varied_fields_are_the_columns_between_seed_and_status():
    assert varied_fields(_table()) == ["speed", "fingers.0.wn"]
    assert varied_fields(_table({"mass": 0.05})) == ["speed", "fingers.0.wn", "mass"]
    assert varied_fields(pd.DataFrame({"a": [1]})) == []


def test_a_line_per_value_of_the_other_varied_field_with_a_t_interval():
    df = _table()
    lines = sweep_lines(df, "speed", "sigma_ess_0")
    assert [line["fixed"] for line in lines] == [{"fingers.0.wn": wn} for wn in WNS]
    assert [line["label"] for line in lines] == ["fingers.0.wn = 1.5", "fingers.0.wn = 1.9"]
    t975 = stats.t.ppf(0.975, len(SEEDS) - 1)
    for line, wn in zip(lines, WNS):
        assert line["x"] == list(SPEEDS)
        assert line["n"] == [len(SEEDS)] * len(SPEEDS)
        assert line["interval"] == ["t"] * len(SPEEDS)
        for k, speed in enumerate(SPEEDS):
            vals = df[(df["speed"] == speed) & (df["fingers.0.wn"] == wn)]["sigma_ess_0"]
            half = t975 * vals.std(ddof=1) / math.sqrt(len(vals))
            assert line["mean"][k] == pytest.approx(vals.mean(), rel=1e-12)
            assert line["high"][k] - line["mean"][k] == pytest.approx(half, rel=1e-12)
            assert line["mean"][k] - line["low"][k] == pytest.approx(half, rel=1e-12)
    # the two lines are 4 apart: an average over wn would sit between them
    assert min(lines[1]["low"]) > max(lines[0]["high"])


def test_the_line_plot_draws_the_lines_and_says_what_the_bars_are():
    fig = plot_sweep(_table(), "speed", "sigma_ess_0")
    (ax,) = fig.axes
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["fingers.0.wn = 1.5", "fingers.0.wn = 1.9"]
    assert "Student t 95% interval over seeds" in ax.get_title()
    assert "mean of 3 seeds" in ax.get_title()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["pi/3", "2pi/3", "pi"]


def test_one_seed_per_point_draws_no_interval():
    df = _table()
    df = df[df["seed"] == 0]
    lines = sweep_lines(df, "fingers.0.wn", "sigma_ess_0")
    assert len(lines) == len(SPEEDS)
    assert [line["label"] for line in lines] == ["speed = pi/3", "speed = 2pi/3", "speed = pi"]
    for line in lines:
        assert line["interval"] == ["one seed"] * len(WNS)
        assert line["low"] == line["mean"] == line["high"]


def test_a_single_grasp_point_keeps_its_wilson_interval():
    df = pd.DataFrame(
        {
            "point": [0, 1],
            "point_id": ["a", "b"],
            "seed": [0, 0],
            "speed": [math.pi / 3, math.pi],
            "status": ["ok", "ok"],
            "success_rate": [0.5, 0.8],
            "ci_low": [0.3, 0.6],
            "ci_high": [0.7, 0.9],
        }
    )
    (line,) = sweep_lines(df, "speed", "success_rate")
    assert line["interval"] == ["Wilson", "Wilson"]
    assert line["low"] == [0.3, 0.6] and line["high"] == [0.7, 0.9]
    assert "Wilson 95% interval" in plot_sweep(df, "speed", "success_rate").axes[0].get_title()


def test_a_heat_map_labels_speeds_as_multiples_of_pi():
    fig = plot_sweep(_table(), "speed", "sigma_ess_0", x2="fingers.0.wn")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["pi/3", "2pi/3", "pi"]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["1.5", "1.9"]
    fig = plot_sweep(_table(), "fingers.0.wn", "sigma_ess_0", x2="speed")
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["pi/3", "2pi/3", "pi"]


def test_a_heat_map_refuses_to_average_over_a_third_varied_field():
    df = pd.concat([_table({"mass": 0.05}), _table({"mass": 0.08})], ignore_index=True)
    with pytest.raises(ConfigError, match=r"^x2 = 'fingers.0.wn': .* average over 'mass'"):
        plot_sweep(df, "speed", "sigma_ess_0", x2="fingers.0.wn")
    # a field that is in the table but holds one value is not averaged over
    plot_sweep(_table({"mass": 0.05}), "speed", "sigma_ess_0", x2="fingers.0.wn")


def test_speed_fields():
    assert is_speed("speed") and is_speed("command.speed") and is_speed("best_speed")
    assert not is_speed("fingers.0.wn") and not is_speed("speedup")


@pytest.fixture(scope="module")
def runs():
    return (
        st.simulate("paper", speed=2 * math.pi, seed=0),
        st.simulate("paper", speed=math.pi / 12, seed=0),
    )


def test_the_coordination_histogram_counts_every_trial(runs):
    rng = np.random.default_rng(1)
    high = rng.gamma(4.0, 1.2, 500)
    low = np.concatenate([rng.gamma(2.0, 4.0, 480), [28.5, 31.0, 44.0]])  # a long tail
    bins = coordination_bins(high, low)
    assert bins[0] <= min(high.min(), low.min()) and bins[-1] >= max(high.max(), low.max())
    assert np.all(np.diff(bins) > 0)
    fig = plot_coordination(*runs, high, low)
    axh = fig.axes[-1]
    counts = [sum(bar.get_height() for bar in c) for c in axh.containers]
    assert counts == [high.size, low.size]
    assert axh.get_title() == "Distribution over 500 trials per speed"


def test_coordination_bins_reach_the_paper_bounds_when_every_trial_is_small():
    bins = coordination_bins(np.full(10, 0.5), np.full(10, 1.0), limits=(5.0, 10.0))
    assert bins[0] == 0.0 and bins[-1] == 12.0 and bins.size == 41


def test_the_fan_title_gives_sigma_of_the_batch_it_names():
    fan = st.monte_carlo("paper", speed=math.pi / 3, samples=20, seed=0, trajectories=True)
    big = st.monte_carlo("paper", speed=math.pi / 3, samples=200, seed=0)
    # the fan's trials are the first of the larger batch (same seed), so only the count differs
    np.testing.assert_array_equal(fan.steady_state_error, big.steady_state_error[:20])
    own = plot_monte_carlo_fan(fan, 0).axes[0].get_title()
    assert f"sigma(e_ss) = {fan.sigma_ess[0]:.3f} rad over 20 trials" in own
    title = plot_monte_carlo_fan(fan, 0, sigma_batch=big).axes[0].get_title()
    assert f"sigma(e_ss) = {big.sigma_ess[0]:.3f} rad over 200 trials" in title
    other = st.monte_carlo("paper", speed=math.pi, samples=20, seed=0)
    with pytest.raises(ValueError, match=r"^sigma_batch: ran at 3.14\d* rad/s; allowed only"):
        plot_monte_carlo_fan(fan, 0, sigma_batch=other)


def test_reproduce_titles_the_fan_with_the_headline_sigma(tmp_path, monkeypatch):
    import softtwin.plotting.runs as runs_module
    from softtwin.reproduce import reproduce

    saved = {}
    monkeypatch.setattr(runs_module, "save_figure", lambda fig, path: saved.update({path: fig}))
    small = {"samples": 30, "fan_samples": 8, "episodes": 1, "grasps": 1, "q_samples": 4}
    summary = reproduce("paper", tmp_path, grasp_samples=0, **small)
    sweep = summary["speed_uncertainty"]
    k = sweep["speeds"].index(summary["monte_carlo"]["speed"])
    title = saved[tmp_path / "monte_carlo.png"].axes[0].get_title()
    assert f"sigma(e_ss) = {sweep['sigma_ess'][k][0]:.3f} rad over 30 trials" in title
    assert summary["headline"][0]["softtwin"].startswith(f"{sweep['sigma_ess'][k][0]:.3f}")
    for path, fig in saved.items():
        titles = [ax.get_title() for ax in fig.axes]
        titles += [fig._suptitle.get_text()] if fig._suptitle else []
        assert not any(t.startswith("paper") for t in titles), (path.name, titles)
        assert _overlaps(fig) == [], path.name


def test_source_label():
    assert source_label("paper") == "softtwin, paper preset"
    assert source_label("three-finger") == "softtwin, three-finger preset"
    assert source_label("mine") == "softtwin, config mine"
    assert source_label("") == "softtwin"


def _text_boxes(fig):
    """Window extents of every visible axis label, tick label, title and legend, by panel (an
    axes and its twin are one panel)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)  # the layout as save_figure's PNG has it
    canvas.draw()
    renderer = canvas.get_renderer()
    boxes = []
    for ax in fig.axes:
        n = tuple(np.round(ax.get_position().bounds, 6))
        items = [ax.title]
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_visible():
                items.append(axis.label)
                items += _drawn_tick_labels(axis)
        for item in items:
            if item.get_text():
                boxes.append((n, item.get_text(), item.get_window_extent(renderer)))
        if ax.get_legend() is not None:
            boxes.append((n, "legend", ax.get_legend().get_window_extent(renderer)))
    return boxes


def _drawn_tick_labels(axis):
    """The tick labels an axis draws: visible ones at ticks inside its view."""
    lo, hi = sorted(axis.get_view_interval())
    eps = 1e-9 * max(1.0, hi - lo)
    labels = []
    for tick in axis.get_major_ticks():
        if lo - eps <= tick.get_loc() <= hi + eps:
            labels += [t for t in (tick.label1, tick.label2) if t.get_visible() and t.get_text()]
    return labels


def _overlaps(fig, gap_inches: float = 0.16):
    """Pairs of texts that touch: two of one panel that overlap, or two of different panels
    less than ``gap_inches`` apart side by side (a twin axis's label beside the next panel's
    reads as one label)."""
    from matplotlib.transforms import Bbox

    def widened(box, pad):
        return Bbox.from_extents(box.x0 - pad, box.y0, box.x1 + pad, box.y1)

    boxes = _text_boxes(fig)
    pad = 0.5 * gap_inches * fig.dpi
    found = []
    for i, (n, a, box_a) in enumerate(boxes):
        for m, b, box_b in boxes[i + 1 :]:
            if n == m:
                touch = box_a.overlaps(box_b)
            else:
                touch = widened(box_a, pad).overlaps(widened(box_b, pad))
            if touch:
                found.append((n, a, m, b))
    return found


def test_the_hysteresis_figure_has_no_overlapping_labels():
    fast = st.simulate("paper", speed=2 * math.pi, release=True, nominal=True)
    slow = st.simulate("paper", speed=math.pi / 3, release=True, nominal=True)
    fig = plot_hysteresis(fast, 0, 0.7, 0.8, loops=(slow,))
    assert _overlaps(fig) == []


def test_the_grasp_figure_has_no_overlapping_labels(paper_grasp_run):
    from softtwin.plotting.grasp import plot_grasp

    fig = plot_grasp(paper_grasp_run)
    assert _overlaps(fig) == []
    assert len(_drawn_tick_labels(fig.axes[0].xaxis)) <= 6


@pytest.fixture(scope="module")
def paper_grasp_run():
    from softtwin.grasp import grasp_run
    from softtwin.reproduce import GRASP_OBJECT

    return grasp_run("paper", obj=GRASP_OBJECT, speed=5 * math.pi / 3, nominal=True)


def test_the_spread_table_has_an_axis_per_spread_with_its_unit():
    speeds = np.array([math.pi / 3, math.pi, 2 * math.pi])
    table = SimpleNamespace(
        speeds=speeds,
        sigma_zeta=np.array([0.05, 0.04, 0.03]),
        sigma_zeta_ci=np.array([[0.04, 0.06], [0.03, 0.05], [0.02, 0.04]]),
        sigma_wn=np.array([0.2, 0.15, 0.1]),
        sigma_wn_ci=np.array([[0.15, 0.25], [0.1, 0.2], [0.08, 0.12]]),
    )
    fig = plot_spread(table)
    ax_z, ax_w = fig.axes
    assert ax_z.get_ylabel() == "sigma_zeta (no unit)"
    assert ax_w.get_ylabel() == "sigma_wn (rad/s)"
    np.testing.assert_array_equal(ax_z.lines[0].get_ydata(), table.sigma_zeta)
    np.testing.assert_array_equal(ax_w.lines[0].get_ydata(), table.sigma_wn)
    for ax in (ax_z, ax_w):
        assert [t.get_text() for t in ax.get_xticklabels()] == ["pi/3", "pi", "2pi"]
    assert _overlaps(fig) == []
