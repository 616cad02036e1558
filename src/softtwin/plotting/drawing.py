"""Drawing the gripper: each finger a constant-curvature arc of its bending angle.

A soft bending finger of length L bent by theta (rad) is drawn as a circular arc of curvature
kappa = theta / L: the tangent turns by theta from base to tip. The fingers hang from a palm
and bend towards its middle; dashed arcs mark the targets. Matplotlib is imported only when a
:class:`GripperDrawing` is made, and only its Agg canvas is used (no global backend change) unless
a window is asked for.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np

__all__ = [
    "ARC_POINTS",
    "GripperDrawing",
    "arc_points",
    "finger_layout",
    "has_display",
    "write_gif",
]

#: Points per drawn arc.
ARC_POINTS = 41


def has_display() -> bool:
    """Whether a window can be opened: on macOS and Windows, or with an X11/Wayland display.

    Returns
    -------
    bool
    """
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def arc_points(theta: float, length: float = 1.0, n: int = ARC_POINTS) -> np.ndarray:
    """Points of a constant-curvature arc of ``length`` bent by ``theta``.

    Local frame: the base at (0, 0), the straight finger along -y, bending towards +x. At arc
    length s the tangent has turned by phi = theta s / L, and the point is
    ((1 - cos phi) / kappa, -sin phi / kappa) with kappa = theta / L, written with ``np.sinc``
    so that theta = 0 gives the straight finger without a division by zero.

    Parameters
    ----------
    theta : float
        Bending angle, rad: how far the tangent turns from base to tip.
    length : float, optional
        Arc length, in the units of the points (1: fractions of the finger's length).
    n : int, optional
        Number of points, evenly spaced along the arc from base to tip.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2): x and y of each point.

    Examples
    --------
    >>> arc_points(0.0, 2.0, 3).round(6).tolist()
    [[0.0, -0.0], [0.0, -1.0], [0.0, -2.0]]
    """
    s = np.linspace(0.0, length, n)
    phi = theta * s / length
    # sin(phi) / kappa = s sinc(phi / pi); (1 - cos phi) / kappa = s (phi / 2) sinc(phi / 2 pi)^2
    x = s * 0.5 * phi * np.sinc(phi / (2.0 * np.pi)) ** 2
    y = -s * np.sinc(phi / np.pi)
    return np.stack([x, y], axis=1)


def finger_layout(n_fingers: int, length: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Base x positions along the palm and bending directions (+1 right, -1 left) per finger.

    Two fingers face each other, at -L/2 and +L/2, and bend towards the middle, as a two-finger
    gripper seen from the front. Any other count stands in a row, 3/4 L apart, all bending to
    the right, so that no two arcs cross at any angle up to 180 deg.

    Parameters
    ----------
    n_fingers : int
        Number of fingers.
    length : float, optional
        Finger length L, in the units of the drawing.

    Returns
    -------
    base_x : numpy.ndarray
        Shape (n_fingers,): x of each finger's base.
    direction : numpy.ndarray
        Shape (n_fingers,): +1.0 for a finger bending right, -1.0 for one bending left.
    """
    if n_fingers == 2:
        return np.array([-0.5, 0.5]) * length, np.array([1.0, -1.0])
    x = (np.arange(n_fingers) - (n_fingers - 1) / 2.0) * 0.75 * length
    return x, np.ones(n_fingers)


class GripperDrawing:
    """A reusable figure of one gripper; :meth:`draw` returns an RGB frame (H, W, 3) uint8.

    Parameters
    ----------
    n_fingers : int
        Number of fingers.
    pump_of : array_like of int
        The pump of each finger, shape (n_fingers,); fingers on one pump share a colour.
    theta_max : float or array_like
        Upper stop of each finger, rad (angles are drawn clipped to [0, theta_max]).
    max_pressure : float or array_like
        Largest pressure of each pump, kPa.
    size_px : int, optional
        Width and height of the frame, pixels.
    window : bool, optional
        Draw in a pyplot window (render mode "human") instead of an off-screen canvas.
    title : str, optional
        Text above the fingers, such as the gripper's name.
    """

    def __init__(
        self,
        n_fingers: int,
        pump_of,
        theta_max,
        max_pressure,
        size_px: int = 400,
        window: bool = False,
        title: str = "",
    ):
        try:
            import matplotlib
        except ImportError as err:  # pragma: no cover - matplotlib is a core dependency
            raise ImportError("rendering needs matplotlib: pip install matplotlib") from err
        self.n_fingers = int(n_fingers)
        self.pump_of = np.asarray(pump_of, dtype=int)
        self.theta_max = np.broadcast_to(np.asarray(theta_max, dtype=float), (self.n_fingers,))
        self.max_pressure = np.atleast_1d(np.asarray(max_pressure, dtype=float))
        self.title = title
        self.window = bool(window)
        dpi = 100
        inches = size_px / dpi
        if self.window:
            import matplotlib.pyplot as plt

            plt.ion()
            self.fig = plt.figure(figsize=(inches, inches), dpi=dpi)
            self._plt = plt
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(inches, inches), dpi=dpi)
            FigureCanvasAgg(self.fig)
            self._plt = None
        del matplotlib
        self._build()

    def _build(self) -> None:
        ax = self.fig.add_axes((0.02, 0.02, 0.96, 0.84))
        self.ax = ax
        base_x, self.direction = finger_layout(self.n_fingers)
        self.base_x = base_x
        reach = np.where(self.direction > 0, 0.75, -0.75)  # widest tip offset drawn, L
        lo = min(float((base_x + np.minimum(reach, 0)).min()), -0.6) - 0.15
        hi = max(float((base_x + np.maximum(reach, 0)).max()), 0.6) + 0.15
        half = max(hi - lo, 1.35) / 2
        mid = (hi + lo) / 2
        ax.set_xlim(mid - half, mid + half)
        ax.set_ylim(-0.5 - half, -0.5 + half)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.plot(
            [base_x.min() - 0.15, base_x.max() + 0.15],
            [0.0, 0.0],
            color="0.25",
            lw=8,
            solid_capstyle="butt",
        )
        colors = [f"C{j % 10}" for j in self.pump_of]
        self._fingers = [ax.plot([], [], color=c, lw=7, solid_capstyle="round")[0] for c in colors]
        self._targets = [ax.plot([], [], color=c, lw=1.2, ls="--", alpha=0.8)[0] for c in colors]
        self._tips = [ax.plot([], [], marker="x", color="k", ms=7, ls="")[0] for _ in colors]
        self._text = self.fig.text(
            0.5, 0.98, "", ha="center", va="top", fontsize=8, family="monospace"
        )

    def _place(self, i: int, theta: float) -> np.ndarray:
        pts = arc_points(float(np.clip(theta, 0.0, self.theta_max[i])))
        pts[:, 0] = self.base_x[i] + self.direction[i] * pts[:, 0]
        return pts

    def draw(self, theta, target=None, pressure=None, time: float | None = None):
        """Draw the fingers at ``theta`` with ``target`` marked.

        Parameters
        ----------
        theta : array_like
            Bending angle of each finger, rad, shape (F,).
        target : array_like, optional
            Target angle of each finger, rad, shape (F,), drawn dashed.
        pressure : array_like, optional
            Pressure of each pump, kPa, written above the fingers.
        time : float, optional
            Simulated time, s, written above the fingers.

        Returns
        -------
        numpy.ndarray or None
            The RGB frame (H, W, 3) uint8, or None when drawing in a window.
        """
        theta = np.asarray(theta, dtype=float)
        for i in range(self.n_fingers):
            pts = self._place(i, theta[i])
            self._fingers[i].set_data(pts[:, 0], pts[:, 1])
            if target is not None:
                tp = self._place(i, float(np.asarray(target)[i]))
                self._targets[i].set_data(tp[:, 0], tp[:, 1])
                self._tips[i].set_data([tp[-1, 0]], [tp[-1, 1]])
        head = [self.title] if self.title else []
        if time is not None:
            head.append(f"t = {time:5.2f} s")
        lines = [" | ".join(head)] if head else []
        if pressure is not None:
            lines.append(
                "  ".join(f"p{j} {p:5.1f} kPa" for j, p in enumerate(np.atleast_1d(pressure)))
            )
        lines.append("deg  " + " ".join(f"{np.degrees(t):5.1f}" for t in theta))
        self._text.set_text("\n".join(lines))
        if self.window:
            self.fig.canvas.draw_idle()
            self._plt.pause(0.001)
            return None
        self.fig.canvas.draw()
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        return np.array(buf[:, :, :3])

    def close(self) -> None:
        """Release the figure (safe to call twice)."""
        if self.fig is not None and self._plt is not None:
            self._plt.close(self.fig)
        self.fig = None


def write_gif(path: str | Path, frames: Iterable[np.ndarray], fps: float) -> Path:
    """Write RGB frames as a looping GIF, atomically.

    Uses matplotlib's :class:`~matplotlib.animation.PillowWriter` on a temporary ``.gif`` beside
    ``path``, renamed over ``path`` when complete; on error no file is left behind.

    Parameters
    ----------
    path : str or Path
        The GIF to write; its folder must exist.
    frames : iterable of numpy.ndarray
        RGB frames (H, W, 3) uint8, all of one size; at least one.
    fps : float
        Frames per second.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``frames`` is empty.
    """
    import tempfile

    from matplotlib.animation import PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError("frames: no frames to write; allowed one or more")
    h, w = first.shape[:2]
    dpi = 100
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.axis("off")
    image = ax.imshow(first, interpolation="nearest")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".gif", dir=path.parent)
    os.close(fd)
    try:
        writer = PillowWriter(fps=fps)
        with writer.saving(fig, tmp, dpi):
            writer.grab_frame()
            for frame in frames:
                image.set_data(frame)
                writer.grab_frame()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
