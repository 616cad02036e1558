"""Drawing the gripper: each finger a constant-curvature arc of its bending angle.

A soft bending finger of length L bent by theta (rad) is drawn as a circular arc of curvature
kappa = theta / L: the tangent turns by theta from base to tip. The fingers hang from a palm
and bend towards its middle; dashed arcs mark the targets. A :class:`GripperDrawing` draws its
frames with Pillow straight into an RGB image (hundreds of frames per second, so that recording
an environment's episodes costs little); matplotlib is imported only to show them in a window
and to write a GIF.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from softtwin.checks import whole_number

__all__ = [
    "ARC_POINTS",
    "GraspDrawing",
    "GripperDrawing",
    "PALM_COLOUR",
    "PUMP_COLOURS",
    "arc_points",
    "finger_layout",
    "has_display",
    "monospace_font",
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


#: Matplotlib's default colour cycle ("C0" .. "C9"), RGB: the colour of each pump's fingers.
PUMP_COLOURS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
#: Palm colour (matplotlib's grey "0.25"), RGB.
PALM_COLOUR = (64, 64, 64)
#: Line widths at 400 px, in pixels (matplotlib's 8, 7 and 1.2 pt at 100 dpi); they scale with
#: the smaller side of the frame.
PALM_PX, FINGER_PX, TARGET_PX = 11.0, 9.7, 1.7
#: Text height at 400 px, pixels (8 pt at 100 dpi).
TEXT_PX = 11.0


def monospace_font(size: int):
    """A monospace font of ``size`` px: matplotlib's DejaVu Sans Mono when it can be found (by
    path, without importing matplotlib), else Pillow's default font.

    Parameters
    ----------
    size : int
        Font size, pixels.

    Returns
    -------
    PIL.ImageFont.FreeTypeFont or PIL.ImageFont.ImageFont
    """
    import importlib.util

    from PIL import ImageFont

    spec = importlib.util.find_spec("matplotlib")
    for folder in (spec.submodule_search_locations or []) if spec else []:
        path = Path(folder) / "mpl-data" / "fonts" / "ttf" / "DejaVuSansMono.ttf"
        if path.is_file():
            return ImageFont.truetype(str(path), size)
    try:
        return ImageFont.load_default(size)
    except TypeError:  # pragma: no cover - Pillow < 10.1 has one bitmap size
        return ImageFont.load_default()


def _band(pts: np.ndarray, half_width: float) -> list[tuple[float, float]]:
    """Outline of a thick line along ``pts`` (pixels), ``half_width`` each side: one polygon
    without the notches that Pillow's wide polylines leave at their joints."""
    d = np.gradient(pts, axis=0)
    d /= np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    off = np.stack([-d[:, 1], d[:, 0]], axis=1) * half_width
    return list(map(tuple, np.concatenate([pts + off, (pts - off)[::-1]]).tolist()))


def _darken(frame: np.ndarray, coverage: np.ndarray, x: int, y: int) -> None:
    """Black text: scale the pixels under ``coverage`` (0..255, top left at x, y) towards black,
    clipped to the frame."""
    h, w = frame.shape[:2]
    ch, cw = coverage.shape
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + cw, w), min(y + ch, h)
    if x1 <= x0 or y1 <= y0:
        return
    keep = 1.0 - coverage[y0 - y : y1 - y, x0 - x : x1 - x, None] / 255.0
    region = frame[y0:y1, x0:x1]
    region[...] = (region * keep + 0.5).astype(np.uint8)


class GripperDrawing:
    """A reusable drawing of one gripper; :meth:`draw` returns an RGB frame (H, W, 3) uint8.

    The frame is a numpy array painted directly (no matplotlib figure), with Pillow's
    ``ImageDraw`` rasterising each finger in a mask of its bounding box, so that recording every
    step of an episode costs little beside stepping it: the palm, each finger as its arc in its
    pump's colour, the targets dashed with a cross at their tips (drawn once per target), the
    title, time, pressures and angles as text above the fingers (from glyphs drawn once), and
    one bar per pump along the bottom, filled to its share of ``max_pressure``. With
    ``window=True`` the frame is shown in a pyplot window instead.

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
    width : int, optional
        Width of the frame, pixels (default 400).
    height : int, optional
        Height of the frame, pixels (default 400).
    window : bool, optional
        Show the frames in a pyplot window (render mode "human") instead of returning them.
    title : str, optional
        Text above the fingers, such as the gripper's name.
    """

    def __init__(
        self,
        n_fingers: int,
        pump_of,
        theta_max,
        max_pressure,
        width: int = 400,
        height: int = 400,
        window: bool = False,
        title: str = "",
    ):
        try:
            from PIL import Image, ImageDraw
        except ImportError as err:  # pragma: no cover - Pillow comes with matplotlib
            raise ImportError("rendering needs Pillow: pip install pillow") from err
        self._image_module, self._draw_module = Image, ImageDraw
        self.n_fingers = int(n_fingers)
        self.pump_of = np.asarray(pump_of, dtype=int)
        self.theta_max = np.broadcast_to(np.asarray(theta_max, dtype=float), (self.n_fingers,))
        self.max_pressure = np.atleast_1d(np.asarray(max_pressure, dtype=float))
        self.title = title
        self.width = whole_number(width, "width", low=1)
        self.height = whole_number(height, "height", low=1)
        self.window = bool(window)
        self._plt = None
        self._shown = None
        self._build()

    def _build(self) -> None:
        w, h = self.width, self.height
        base_x, self.direction = finger_layout(self.n_fingers)
        self.base_x = base_x
        reach = np.where(self.direction > 0, 0.75, -0.75)  # widest tip offset drawn, L
        lo = min(float((base_x + np.minimum(reach, 0)).min()), -0.6) - 0.15
        hi = max(float((base_x + np.maximum(reach, 0)).max()), 0.6) + 0.15
        half = max(hi - lo, 1.35) / 2
        # the square of side 2 half around (mid, -0.5) fills the box below the text, centred
        self._scale = min(0.96 * w, 0.84 * h) / (2 * half)
        self._origin = (0.5 * w - (hi + lo) / 2 * self._scale, 0.56 * h - 0.5 * self._scale)
        k = min(w, h) / 400.0
        self._finger_px = max(1, round(FINGER_PX * k))
        self._target_px = max(1, round(TARGET_PX * k))
        self._tip_px = max(2, round(4.0 * k))
        self._font = monospace_font(max(6, round(TEXT_PX * k)))
        self._line_px = max(1, round(TEXT_PX * k * 1.2))
        self._glyphs: dict[str, np.ndarray] = {}
        self._colours = [PUMP_COLOURS[j % len(PUMP_COLOURS)] for j in self.pump_of]
        # dashes at 80 % opacity over the white background
        self._faded = [tuple(round(0.8 * c + 0.2 * 255) for c in rgb) for rgb in self._colours]
        background = self._image_module.new("RGB", (w, h), (255, 255, 255))
        palm = self._pixels(np.array([[base_x.min() - 0.15, 0.0], [base_x.max() + 0.15, 0.0]]))
        self._draw_module.Draw(background).line(
            [tuple(q) for q in palm], fill=PALM_COLOUR, width=max(1, round(PALM_PX * k))
        )
        self._background = np.array(background)
        self._target_key: tuple | None = None
        self._target_layer = (np.zeros(0, dtype=np.intp), np.zeros((0, 3), dtype=np.uint8))

    def _pixels(self, pts: np.ndarray) -> np.ndarray:
        """Pixel coordinates (x right, y down) of drawing coordinates (x right, y up)."""
        x0, y0 = self._origin
        return np.stack([x0 + pts[:, 0] * self._scale, y0 - pts[:, 1] * self._scale], axis=1)

    def _place(self, i: int, theta: float) -> np.ndarray:
        pts = arc_points(float(np.clip(theta, 0.0, self.theta_max[i])))
        pts[:, 0] = self.base_x[i] + self.direction[i] * pts[:, 0]
        return self._pixels(pts)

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
        # the frame is a numpy array: Pillow rasterises each shape in a small mask of its own
        # bounding box, so no full-frame conversion between Pillow and numpy is made per frame
        frame = self._background.copy()
        r = self._finger_px / 2
        for i in range(self.n_fingers):
            pts = self._place(i, theta[i])
            self._fill(frame, pts, r, self._colours[i])
        if target is not None:
            idx, values = self._targets(np.asarray(target, dtype=float))
            frame.reshape(-1, 3)[idx] = values
        if pressure is not None:
            self._pressure_bars(frame, np.atleast_1d(np.asarray(pressure, dtype=float)))
        head = [self.title] if self.title else []
        if time is not None:
            head.append(f"t = {time:5.2f} s")
        lines = [" | ".join(head)] if head else []
        if pressure is not None:
            lines.append(
                "  ".join(f"p{j} {p:5.1f} kPa" for j, p in enumerate(np.atleast_1d(pressure)))
            )
        lines.append("deg  " + " ".join(f"{np.degrees(t):5.1f}" for t in theta))
        y = round(0.02 * self.height)
        for line in lines:
            mask = self._text_mask(line)
            _darken(frame, mask, (self.width - mask.shape[1]) // 2, y)
            y += self._line_px
        if self.window:
            self._show(frame)
            return None
        return frame

    def _fill(self, frame: np.ndarray, pts: np.ndarray, r: float, colour) -> None:
        """Paint a finger (a band of half width ``r`` along ``pts``, round ends) into ``frame``."""
        h, w = frame.shape[:2]
        x0 = max(0, int(np.floor(pts[:, 0].min() - r)) - 1)
        y0 = max(0, int(np.floor(pts[:, 1].min() - r)) - 1)
        x1 = min(w, int(np.ceil(pts[:, 0].max() + r)) + 2)
        y1 = min(h, int(np.ceil(pts[:, 1].max() + r)) + 2)
        if x1 <= x0 or y1 <= y0:
            return
        local = pts - (x0, y0)
        mask = self._image_module.new("L", (x1 - x0, y1 - y0), 0)
        pen = self._draw_module.Draw(mask)
        pen.polygon(_band(local, r), fill=255)
        for x, y in (local[0], local[-1]):  # round caps
            pen.ellipse((x - r, y - r, x + r, y + r), fill=255)
        inside = np.asarray(mask) > 0
        region = frame[y0:y1, x0:x1]
        for c, value in enumerate(colour):  # one channel at a time: several times faster
            region[..., c][inside] = value  # than assigning an RGB triple under a mask

    def _targets(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat pixel indices and colours of the dashed target arcs and their tip crosses, drawn
        once per distinct target (a target stays the same over an episode)."""
        key = tuple(target.tolist())
        if key == self._target_key:
            return self._target_layer
        layer = self._image_module.new("RGB", (self.width, self.height), (255, 255, 255))
        pen = self._draw_module.Draw(layer)
        t = self._tip_px
        for i in range(self.n_fingers):
            tp = self._place(i, float(target[i]))
            for k in range(0, len(tp) - 1, 4):  # dashes: two segments drawn, two left out
                pen.line(
                    [tuple(q) for q in tp[k : k + 3]], fill=self._faded[i], width=self._target_px
                )
            x, y = tp[-1]
            pen.line((x - t, y - t, x + t, y + t), fill=(0, 0, 0), width=self._target_px)
            pen.line((x - t, y + t, x + t, y - t), fill=(0, 0, 0), width=self._target_px)
        pixels = np.asarray(layer).reshape(-1, 3)
        idx = np.flatnonzero(np.any(pixels != 255, axis=1))
        self._target_key, self._target_layer = key, (idx, pixels[idx].copy())
        return self._target_layer

    def _pressure_bars(self, frame: np.ndarray, pressure: np.ndarray) -> None:
        """One bar per pump along the bottom edge, filled to pressure / max_pressure in the
        colour of the pump's fingers."""
        w, h = self.width, self.height
        thick = max(2, round(0.015 * h))
        left, right = round(0.2 * w), max(round(0.8 * w) - 1, round(0.2 * w))
        for j, p in enumerate(pressure):
            y = h - (j + 1) * (thick + 2) - 2
            if y < 0:
                break
            top = self.max_pressure[j % self.max_pressure.size]
            share = float(np.clip(p / top, 0.0, 1.0)) if top > 0 else 0.0
            bar = frame[y : y + thick + 1, left : right + 1]
            bar[[0, -1], :] = (160, 160, 160)
            bar[:, [0, -1]] = (160, 160, 160)
            if share > 0:
                bar[:, : round(share * (right - left)) + 1] = PUMP_COLOURS[j % len(PUMP_COLOURS)]

    def _text_mask(self, line: str) -> np.ndarray:
        """Coverage (0..255) of ``line`` in the monospace font, glued from glyphs drawn once
        each: drawing the same few characters anew for every frame would cost more than the
        fingers."""
        cells = []
        for char in line:
            cell = self._glyphs.get(char)
            if cell is None:
                advance = max(1, round(self._font.getlength(char)))
                glyph = self._image_module.new("L", (advance, self._line_px), 0)
                self._draw_module.Draw(glyph).text((0, 0), char, fill=255, font=self._font)
                cell = self._glyphs[char] = np.asarray(glyph)
            cells.append(cell)
        if not cells:
            return np.zeros((self._line_px, 1), dtype=np.uint8)
        return np.ascontiguousarray(np.concatenate(cells, axis=1))

    def _show(self, frame: np.ndarray) -> None:
        if self._plt is None:
            import matplotlib.pyplot as plt

            plt.ion()
            dpi = 100
            fig = plt.figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
            ax = fig.add_axes((0, 0, 1, 1))
            ax.axis("off")
            self._shown = ax.imshow(frame, interpolation="nearest")
            self._plt = plt
        else:
            self._shown.set_data(frame)
        self._shown.figure.canvas.draw_idle()
        self._plt.pause(0.001)

    def close(self) -> None:
        """Release the window, if one was opened (safe to call twice)."""
        if self._shown is not None and self._plt is not None:
            self._plt.close(self._shown.figure)
        self._shown = None


class GraspDrawing:
    """A reusable drawing of a grasp in its plane; :meth:`draw` returns an RGB frame (H, W, 3).

    The elements of :func:`softtwin.plotting.grasp.plot_grasp` (the palm, each finger as a band
    around its arc in its own colour, the object in grey, the time, outcome and heights as
    text), drawn with Pillow so that an environment's episodes can be recorded quickly.

    Parameters
    ----------
    layout : numpy.ndarray
        The fingers' layout (F, 9), columns ``softtwin.contact.params.LAYOUT_COLUMNS``: base
        point and directions, bending side, length (m) and half thickness (m).
    shape : softtwin.contact.objects.Cylinder or softtwin.contact.objects.Box
        The object.
    palm_y : float or None
        Height of the palm in the grasp plane, m (None: no palm drawn).
    width : int, optional
        Width of the frame, pixels (default 400).
    height : int, optional
        Height of the frame, pixels (default 400).
    title : str, optional
        Text before the time, such as the gripper's name.
    """

    def __init__(self, layout, shape, palm_y, width: int = 400, height: int = 400, title=""):
        from PIL import Image, ImageDraw

        from softtwin.contact.params import LAYOUT_COLUMNS

        self._image_module, self._draw_module = Image, ImageDraw
        self.layout = np.asarray(layout, dtype=float)
        self.shape = shape
        self.palm_y = palm_y
        self.width = whole_number(width, "width", low=1)
        self.height = whole_number(height, "height", low=1)
        self.title = title
        col = LAYOUT_COLUMNS.index
        reach = float(np.max(self.layout[:, col("length")])) * 1.1
        xmid = float(np.mean(self.layout[:, col("bx")]))
        y_low = float(np.min(self.layout[:, col("by")])) - 0.15 * reach
        y_high = y_low + 1.45 * reach
        w, h = self.width, self.height
        self._scale = min(0.96 * w / (2 * reach), 0.8 * h / (y_high - y_low))
        # the view's centre at the middle of the box below the text
        self._centre = (xmid, (y_low + y_high) / 2, 0.5 * w, 0.58 * h)
        self._reach = reach
        k = min(w, h) / 400.0
        self._font = monospace_font(max(6, round(TEXT_PX * k)))
        self._line_px = max(1, round(TEXT_PX * k * 1.2))
        faded = [tuple(round(0.8 * c + 0.2 * 255) for c in rgb) for rgb in PUMP_COLOURS]
        self._colours = [faded[i % len(faded)] for i in range(len(self.layout))]

    def _pixels(self, x, y) -> list[tuple[float, float]]:
        xm, ym, px, py = self._centre
        xs = px + (np.asarray(x, dtype=float) - xm) * self._scale
        ys = py - (np.asarray(y, dtype=float) - ym) * self._scale
        return list(zip(np.atleast_1d(xs).tolist(), np.atleast_1d(ys).tolist()))

    def draw(self, theta, obj, force, time: float, outcome: str = ""):
        """Draw the fingers at ``theta`` around the object at ``obj``.

        Parameters
        ----------
        theta : array_like
            Bending angle of each finger, rad, shape (F,).
        obj : array_like
            The object's x, y in the plane and height z, and the gripper's height zb, m (4,).
        force : array_like
            Normal force of each finger on the object, N, shape (F,).
        time : float
            Simulated time, s.
        outcome : str, optional
            Written after the time (such as "held 0.40 s").

        Returns
        -------
        numpy.ndarray
            The RGB frame (H, W, 3) uint8.
        """
        from softtwin.contact.geometry import arc_point_np, arc_tangent_np

        image = self._image_module.new("RGB", (self.width, self.height), (255, 255, 255))
        pen = self._draw_module.Draw(image)
        if self.palm_y is not None:
            xm, side, top = self._centre[0], 2 * self._reach, self.palm_y
            low = top - 0.1 * self._reach
            band = self._pixels([xm - side, xm + side, xm + side, xm - side], [top, top, low, low])
            pen.polygon(band, fill=(217, 217, 217))
            pen.line(band[:2], fill=(0, 0, 0), width=2)
        theta = np.asarray(theta, dtype=float)
        s_unit = np.linspace(0.0, 1.0, 40)
        for i, row in enumerate(self.layout):
            bx, by, dx, dy, nx, ny, _sig, length, half = row
            s = s_unit * length
            x, y = arc_point_np(bx, by, dx, dy, nx, ny, length, theta[i], s)
            tx, ty = arc_tangent_np(dx, dy, nx, ny, length, theta[i], s)
            ox, oy = -ty * half, tx * half
            outline = self._pixels(
                np.concatenate([x + ox, (x - ox)[::-1]]), np.concatenate([y + oy, (y - oy)[::-1]])
            )
            pen.polygon(outline, fill=self._colours[i], outline=(0, 0, 0))
        ox, oy, oz, zb = (float(v) for v in np.asarray(obj, dtype=float)[:4])
        radius = getattr(self.shape, "radius", None)
        if radius is not None:
            (cx, cy), r = self._pixels(ox, oy)[0], radius * self._scale
            pen.ellipse((cx - r, cy - r, cx + r, cy + r), fill=(191, 191, 191), outline=(0, 0, 0))
        else:
            ca, sa = math.cos(self.shape.angle), math.sin(self.shape.angle)
            hx, hy = self.shape.width / 2, self.shape.depth / 2
            corners = [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
            xs = [ox + ca * a - sa * b for a, b in corners]
            ys = [oy + sa * a + ca * b for a, b in corners]
            pen.polygon(self._pixels(xs, ys), fill=(191, 191, 191), outline=(0, 0, 0))
        head = f"{self.title}: " if self.title else ""
        lines = [
            f"{head}t = {time:5.2f} s" + (f", {outcome}" if outcome else ""),
            f"object {1e3 * oz:5.1f} mm up (gripper {1e3 * zb:5.1f} mm)",
            "N  " + " ".join(f"{f:5.2f}" for f in np.atleast_1d(force)),
        ]
        y = 0.02 * self.height
        for line in lines:
            x = (self.width - pen.textlength(line, font=self._font)) / 2
            pen.text((x, y), line, fill=(0, 0, 0), font=self._font)
            y += self._line_px
        return np.array(image)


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
