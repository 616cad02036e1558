"""The shared look and the figure helpers: speed labels, colours, legends, panels, PNG output,
and the two softening figures that draw different things."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from softtwin.plotting.paper import plot_softening_over_grasps
from softtwin.plotting.runs import new_axes, new_panels, png_bytes, save_figure
from softtwin.plotting.style import FINGER_COLORS, finger_color, merge_legends, speed_label
from softtwin.plotting.sysid import plot_fitted_softening

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "v, label",
    [
        (math.pi, "pi"),
        (2 * math.pi, "2pi"),
        (5 * math.pi / 3, "5pi/3"),
        (math.pi / 12, "pi/12"),
        (2 * math.pi / 4, "pi/2"),  # the smallest denominator wins
        (3.1, "3.10"),
        (0.0, "0.00"),
        (-math.pi, "-3.14"),
    ],
)
def test_speed_label(v, label):
    assert speed_label(v) == label


def test_finger_colours_repeat():
    assert [finger_color(i) for i in range(len(FINGER_COLORS))] == list(FINGER_COLORS)
    assert finger_color(len(FINGER_COLORS)) == FINGER_COLORS[0]


def test_one_legend_for_an_axes_and_its_twin():
    fig, ax = new_axes()
    ax.plot([0, 1], [0, 1], label="angle")
    ax2 = ax.twinx()
    ax2.plot([0, 1], [1, 0], label="motor command")
    merge_legends(ax, ax2, loc="best")
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["angle", "motor command"]
    assert ax2.get_legend() is None


def test_panels_and_axes():
    fig, axes = new_panels(1, 3, figsize=(9.0, 3.0))
    assert axes.shape == (1, 3) and len(fig.axes) == 3
    assert tuple(fig.get_size_inches()) == (9.0, 3.0)
    fig, axes = new_panels(2, 1, sharex=True)
    assert axes.shape == (2, 1)
    assert axes[0, 0].get_shared_x_axes().joined(axes[0, 0], axes[1, 0])
    fig2, ax = new_axes(axes[1, 0])
    assert fig2 is fig and ax is axes[1, 0]


def test_png_bytes_are_what_save_figure_writes(tmp_path):
    def figure():
        fig, ax = new_axes(figsize=(2.0, 2.0))
        ax.plot([0, 1], [0, 1])
        return fig

    data = png_bytes(figure(), dpi=50)
    assert data.startswith(PNG)
    path = save_figure(figure(), tmp_path / "f.png", dpi=50)
    assert path.read_bytes() == data
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_the_two_softening_figures_draw_different_things():
    n = 5
    grasp = np.arange(1, n + 1)
    soft = np.linspace(1.0, 0.9, n)[:, None] * np.ones((1, 2))
    fig = plot_softening_over_grasps(grasp, 0.9 + 0.0 * soft, 0.1 * soft, soft, math.pi, "paper")
    assert fig._suptitle.get_text() == (
        "softtwin, paper preset: softening (Mullins effect) over 5 grasps at pi rad/s, one gripper"
    )
    assert [ax.get_xlabel() for ax in fig.axes[:2]] == ["grasp number", "grasp number"]
    cycles = [
        {"finger": 0, "cycle": k, "stiffness": 1.0 - 0.01 * k, "model_run": 1.0 - 0.011 * k}
        for k in range(4)
    ]
    fit = plot_fitted_softening(SimpleNamespace(cycles=cycles, d_inf=0.2, n_c=15.0))
    (ax,) = fit.axes
    assert ax.get_title() == "softening: d_inf = 0.2, N_c = 15"
    assert ax.get_xlabel() == "completed cycles" and ax.get_ylabel() == "stiffness factor s"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["finger 0: hold estimate", "finger 0: fitted s(N_eff) (wn_run / wn)^2"]
