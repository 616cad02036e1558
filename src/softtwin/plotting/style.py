"""The look shared by every figure: speed labels, finger colours, the motor line, legends.

Nothing here imports matplotlib; the helpers take axes made by :mod:`softtwin.plotting.runs`.
"""

from __future__ import annotations

import math

from softtwin.config import list_presets

__all__ = [
    "FINGER_COLORS",
    "MOTOR_STYLE",
    "finger_color",
    "is_speed",
    "merge_legends",
    "source_label",
    "speed_label",
]

#: Line style of a motor command (gray dashed), drawn on a right-hand axis.
MOTOR_STYLE = {"color": "0.5", "ls": "--", "lw": 1.0}

#: Colours of the fingers, in order, repeated past the sixth finger.
FINGER_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")

#: Denominators of the multiples of pi that :func:`speed_label` writes as fractions.
_PI_DENOMINATORS = (1, 2, 3, 4, 6, 12)


def speed_label(v: float) -> str:
    """Write a speed as a multiple of pi when it is one: ``2pi``, ``5pi/3``, ``pi/12``.

    Parameters
    ----------
    v : float
        The speed, rad/s (or an angle, rad).

    Returns
    -------
    str
        ``k pi / d`` for a positive whole ``k`` and ``d`` one of 1, 2, 3, 4, 6, 12 (within
        1e-9), written the way :func:`softtwin.checks.parse_speed` reads it; otherwise the value
        with two decimals (``3.10``).

    Examples
    --------
    >>> speed_label(5 * math.pi / 3), speed_label(math.pi), speed_label(3.1)
    ('5pi/3', 'pi', '3.10')
    """
    for den in _PI_DENOMINATORS:
        num = v * den / math.pi
        if abs(num - round(num)) < 1e-9 and round(num) > 0:
            n = int(round(num))
            head = "pi" if n == 1 else f"{n}pi"
            return head if den == 1 else f"{head}/{den}"
    return f"{v:.2f}"


def source_label(config_name: str) -> str:
    """Say that a figure shows the twin, and which config it ran, for the head of a title.

    A bare config name ("paper: ...") would read as a result of the paper the preset is taken
    from; the figures show what softtwin computes with that preset.

    Parameters
    ----------
    config_name : str
        The name of the config (``GripperConfig.name``); empty when unknown.

    Returns
    -------
    str
        ``softtwin, paper preset`` for a shipped preset, ``softtwin, config my-gripper`` for
        another config, ``softtwin`` for an empty name.

    Examples
    --------
    >>> source_label("paper"), source_label("my-gripper"), source_label("")
    ('softtwin, paper preset', 'softtwin, config my-gripper', 'softtwin')
    """
    if not config_name:
        return "softtwin"
    if config_name in list_presets():
        return f"softtwin, {config_name} preset"
    return f"softtwin, config {config_name}"


def is_speed(name: str) -> bool:
    """Whether a parameter or column named ``name`` holds a motor speed (rad/s).

    Parameters
    ----------
    name : str
        A field (``speed``, ``command.speed``) or a column (``best_speed``).

    Returns
    -------
    bool
        True when its last dotted part is ``speed`` or ends in ``_speed``.

    Examples
    --------
    >>> is_speed("speed"), is_speed("best_speed"), is_speed("fingers.0.wn")
    (True, True, False)
    """
    last = name.split(".")[-1]
    return last == "speed" or last.endswith("_speed")


def finger_color(i: int) -> str:
    """The colour of finger ``i`` (see :data:`FINGER_COLORS`).

    Parameters
    ----------
    i : int
        Finger index, from 0.

    Returns
    -------
    str
        A matplotlib colour name.
    """
    return FINGER_COLORS[i % len(FINGER_COLORS)]


def merge_legends(ax, ax2, **kw) -> None:
    """Draw one legend on ``ax`` for the lines of ``ax`` and of its twin ``ax2``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The main axes; the legend is drawn here, its lines first.
    ax2 : matplotlib.axes.Axes
        The twin axes (``ax.twinx()``), whose lines follow.
    **kw
        Passed to :meth:`matplotlib.axes.Axes.legend` (``loc``, ``fontsize``).
    """
    lines, labels = ax.get_legend_handles_labels()
    l2, lb2 = ax2.get_legend_handles_labels()
    ax.legend(lines + l2, labels + lb2, **kw)
