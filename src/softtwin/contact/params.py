"""Flat arrays of the contact model (finger layout and object), the form the kernel takes.

Built from a validated :class:`~softtwin.config.GripperConfig` and object; checks that the object
clears every (straight) finger at the start. Kernels never see these models, so a new object
never recompiles anything. The columns of the finger layout (``LAY_*``) and the entries of the
object vector (``OBJP_*``) are named here; the kernel and its reference index with the names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from softtwin.config import ConfigError, GripperConfig
from softtwin.contact.forces import SHAPE_BOX, SHAPE_CIRCLE, hertz_stiffness
from softtwin.contact.geometry import box_contact_point_np, circle_contact_point_np
from softtwin.contact.objects import Box, Cylinder

__all__ = [
    "ContactArrays",
    "finger_placements",
    "finger_gaps",
    "grasp_centre",
    "contact_arrays",
    "LAYOUT_COLUMNS",
    "LAY_BX",
    "LAY_BY",
    "LAY_DX",
    "LAY_DY",
    "LAY_NX",
    "LAY_NY",
    "LAY_SIGMA",
    "LAY_LENGTH",
    "LAY_RADIUS",
    "OBJECT_FIELDS",
    "OBJP_SHAPE",
    "OBJP_RADIUS",
    "OBJP_COS_A",
    "OBJP_SIN_A",
    "OBJP_HX",
    "OBJP_HY",
    "OBJP_INV_MASS",
    "OBJP_MASS",
    "OBJP_K",
    "OBJP_LAM",
    "OBJP_MU",
    "OBJP_EPS",
    "OBJP_GRAVITY",
    "OBJP_SUPPORT_MU",
    "OBJP_PALM",
    "OBJP_PALM_Y",
]

#: Columns of :attr:`ContactArrays.layout`, one row per finger: base point (m), unit direction
#: and unit bending normal, bending sign (+1/-1), length (m) and the finger's half-thickness
#: (m). The first eight are the leading parameters of
#: :func:`~softtwin.contact.forces.finger_contact`, in order.
LAYOUT_COLUMNS = ("bx", "by", "dx", "dy", "nx", "ny", "sigma", "length", "radius")
(
    LAY_BX,
    LAY_BY,
    LAY_DX,
    LAY_DY,
    LAY_NX,
    LAY_NY,
    LAY_SIGMA,
    LAY_LENGTH,
    LAY_RADIUS,
) = range(len(LAYOUT_COLUMNS))
#: Entries of :attr:`ContactArrays.obj`, in order: shape code
#: (:data:`~softtwin.contact.forces.SHAPE_CIRCLE` or ``SHAPE_BOX``), cylinder radius (m), cosine
#: and sine of the box's angle, the box's half width and half depth (m), 1/mass (1/kg, 0 for a
#: fixed object), mass (kg), Hertz stiffness k (N/m^1.5), Hunt-Crossley damping lambda
#: (N s/m^2.5), friction coefficient, slip velocity eps of the regularised friction (m/s),
#: gravity (m/s^2), the support's friction coefficient, 1.0 when there is a palm, the palm's
#: y (m).
OBJECT_FIELDS = (
    "shape",
    "radius",
    "cos_a",
    "sin_a",
    "hx",
    "hy",
    "inv_mass",
    "mass",
    "k",
    "lam",
    "mu",
    "eps",
    "gravity",
    "support_mu",
    "palm",
    "palm_y",
)
(
    OBJP_SHAPE,
    OBJP_RADIUS,
    OBJP_COS_A,
    OBJP_SIN_A,
    OBJP_HX,
    OBJP_HY,
    OBJP_INV_MASS,
    OBJP_MASS,
    OBJP_K,
    OBJP_LAM,
    OBJP_MU,
    OBJP_EPS,
    OBJP_GRAVITY,
    OBJP_SUPPORT_MU,
    OBJP_PALM,
    OBJP_PALM_Y,
) = range(len(OBJECT_FIELDS))


@dataclass(frozen=True)
class ContactArrays:
    """The contact model as arrays.

    Attributes
    ----------
    layout : ndarray, (F, 9)
        One row per finger, columns :data:`LAYOUT_COLUMNS` (``layout[i, LAY_LENGTH]``).
    inv_inertia : ndarray, (F,)
        Inverse bending inertia of each finger, 1/(kg m^2).
    obj : ndarray, (16,)
        The object, entries :data:`OBJECT_FIELDS` (``obj[OBJP_MASS]``).
    start : tuple of float
        The object's start position (x, y), m.
    force_scale : float
        The largest normal force the fingers can produce, N.
    """

    layout: np.ndarray
    inv_inertia: np.ndarray
    obj: np.ndarray
    start: tuple[float, float]
    force_scale: float

    def field(self, name: str) -> float:
        """One entry of :attr:`obj` by its name in :data:`OBJECT_FIELDS`.

        Parameters
        ----------
        name : str
            The entry, such as ``"mass"`` (kg) or ``"k"`` (N/m^1.5).

        Returns
        -------
        float
        """
        return float(self.obj[OBJECT_FIELDS.index(name)])


def finger_placements(cfg: GripperConfig) -> list[tuple[tuple[float, float], float, int]]:
    """Where each finger stands: the config's layout or the default two opposed bases.

    Parameters
    ----------
    cfg : GripperConfig
        The config (its ``contact`` section, see :class:`~softtwin.config.ContactConfig`).

    Returns
    -------
    list of (base, direction, bend)
        Per finger: base point (x, y) in m, direction in rad, bending sign +1 or -1.
    """
    c = cfg.contact
    if c.layout is not None:
        return [(tuple(p.base), float(p.direction), int(p.bend)) for p in c.layout]
    out = []
    for i in range(cfg.n_fingers):
        if i % 2 == 0:
            out.append(((-0.5 * c.spacing, 0.0), 0.5 * math.pi + c.splay, -1))
        else:
            out.append(((0.5 * c.spacing, 0.0), 0.5 * math.pi - c.splay, 1))
    return out


def grasp_centre(cfg: GripperConfig) -> tuple[float, float]:
    """Default object position: the mean base point moved half a finger length along the mean
    finger direction (over distinct placements); with one placement, moved further by half
    ``contact.spacing`` to the side the finger curls to.

    Parameters
    ----------
    cfg : GripperConfig
        The config.

    Returns
    -------
    tuple of float
        The position (x, y), m.
    """
    # distinct placements only: fingers stacked on one base count once
    places = sorted({(p[0], round(p[1], 12)) for p in finger_placements(cfg)})
    if len(places) == 1:
        # a lone finger's centre line would put the object on it: move the object to the
        # side the finger curls to, by half the default spacing (where a mirrored finger
        # would leave it)
        (bx, by), ang, bend = finger_placements(cfg)[0]
        dx, dy = math.cos(ang), math.sin(ang)
        half, side = 0.5 * cfg.contact.length, 0.5 * cfg.contact.spacing
        x, y = bx + half * dx - bend * dy * side, by + half * dy + bend * dx * side
        return float(np.round(x, 12)), float(np.round(y, 12))
    bx = np.mean([p[0][0] for p in places])
    by = np.mean([p[0][1] for p in places])
    dx = np.mean([math.cos(p[1]) for p in places])
    dy = np.mean([math.sin(p[1]) for p in places])
    norm = math.hypot(dx, dy)
    if norm < 1e-9:
        return float(bx), float(by)
    half = 0.5 * cfg.contact.length
    # round off what the mean of opposed directions leaves (1e-18 m is not a position)
    return float(np.round(bx + half * dx / norm, 12)), float(np.round(by + half * dy / norm, 12))


def _layout(cfg: GripperConfig) -> np.ndarray:
    c = cfg.contact
    places = finger_placements(cfg)
    out = np.empty((len(places), len(LAYOUT_COLUMNS)))
    for i, ((bx, by), ang, bend) in enumerate(places):
        dx, dy = math.cos(ang), math.sin(ang)
        row = out[i]
        row[LAY_BX], row[LAY_BY], row[LAY_DX], row[LAY_DY] = bx, by, dx, dy
        row[LAY_NX], row[LAY_NY] = -bend * dy, bend * dx  # sigma * rot90(d)
        row[LAY_SIGMA], row[LAY_LENGTH], row[LAY_RADIUS] = float(bend), c.length, c.radius
    out.setflags(write=False)
    return out


def finger_gaps(
    layout: np.ndarray, obj: Cylinder | Box, x: float, y: float, theta: float = 0.0
) -> np.ndarray:
    """Distance from each finger's surface to the object.

    Parameters
    ----------
    layout : ndarray, (F, 9)
        The finger layout (:attr:`ContactArrays.layout`).
    obj : Cylinder or Box
        The object.
    x, y : float
        The object's position, m.
    theta : float, optional
        Every finger's bending angle, rad (default 0: straight).

    Returns
    -------
    ndarray, (F,)
        Gaps, m; negative where a finger overlaps the object.
    """
    gaps = []
    for row in layout:
        bx, by, dx, dy = row[LAY_BX], row[LAY_BY], row[LAY_DX], row[LAY_DY]
        nx, ny, length, w = row[LAY_NX], row[LAY_NY], row[LAY_LENGTH], row[LAY_RADIUS]
        if isinstance(obj, Cylinder):
            g, *_ = circle_contact_point_np(bx, by, dx, dy, nx, ny, length, theta, x, y, obj.radius)
        else:
            ca, sa = math.cos(obj.angle), math.sin(obj.angle)
            g, *_ = box_contact_point_np(
                bx,
                by,
                dx,
                dy,
                nx,
                ny,
                length,
                theta,
                x,
                y,
                ca,
                sa,
                0.5 * obj.width,
                0.5 * obj.depth,
            )
        gaps.append(float(g) - w)
    return np.array(gaps)


def _check_clear(cfg: GripperConfig, layout: np.ndarray, obj: Cylinder | Box, x: float, y: float):
    palm_y = cfg.contact.palm_y
    if palm_y is not None:
        if isinstance(obj, Cylinder):
            low = y - obj.radius
        else:
            low = y - (
                abs(math.sin(obj.angle)) * 0.5 * obj.width
                + abs(math.cos(obj.angle)) * 0.5 * obj.depth
            )
        if low < palm_y:
            raise ConfigError(
                f"object.position = ({x:.4g}, {y:.4g}) m: the object reaches "
                f"{1e3 * (palm_y - low):.3g} mm into the palm (contact.palm_y = {palm_y:.4g} m) "
                "at the start; allowed: "
                f"y >= {palm_y + (y - low):.4g} m"
            )
    gaps = finger_gaps(layout, obj, x, y)
    i = int(np.argmin(gaps))
    if gaps[i] >= 0.0:
        return
    where = f"at position ({x:.4g}, {y:.4g}) m"
    if isinstance(obj, Cylinder):
        room = gaps[i] + obj.radius  # largest radius that clears finger i
        if room <= 0.0:
            raise ConfigError(
                f"object.position = ({x:.4g}, {y:.4g}) m: the object's centre lies on finger {i} "
                f"(its base or body) at the start; allowed: a position clear of every finger"
            )
        opening = 2.0 * room
        raise ConfigError(
            f"object.radius = {obj.radius:.4g} m: the cylinder {where} overlaps finger {i} by "
            f"{-gaps[i] * 1e3:.3g} mm at the start (wider than the opening of about "
            f"{opening * 1e3:.3g} mm there); allowed: object.radius < {room:.4g} m at this "
            f"object.position"
        )
    raise ConfigError(
        f"object.width, object.depth = {obj.width:.4g}, {obj.depth:.4g} m: the box {where} "
        f"overlaps finger {i} by {-gaps[i] * 1e3:.3g} mm at the start (wider than the opening); "
        f"allowed: a box that clears every straight finger (smaller, or another object.position)"
    )


def contact_arrays(
    cfg: GripperConfig, obj: Cylinder | Box, gravity: float = 9.81, support_mu: float = 0.0
) -> ContactArrays:
    """Flat arrays of the contact between the config's fingers and ``obj``.

    Parameters
    ----------
    cfg : GripperConfig
        The config; its ``contact`` section places the fingers and sets their material.
    obj : Cylinder or Box
        The object, validated.
    gravity : float, optional
        Gravity, m/s^2.
    support_mu : float, optional
        Friction coefficient between the object and its support.

    Returns
    -------
    ContactArrays

    Raises
    ------
    ConfigError
        If the object overlaps a finger (or its base) at the start, naming the field.
    """
    c = cfg.contact
    layout = _layout(cfg)
    x, y = obj.position if obj.position is not None else grasp_centre(cfg)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ConfigError(f"object.position = ({x}, {y}): allowed finite coordinates, m")
    _check_clear(cfg, layout, obj, float(x), float(y))
    inertia = np.full(cfg.n_fingers, c.inertia)
    if isinstance(obj, Cylinder):
        shape, radius, hx, hy, ca, sa = SHAPE_CIRCLE, obj.radius, 0.0, 0.0, 1.0, 0.0
        r_obj = obj.radius
    else:
        shape, radius = SHAPE_BOX, 0.0
        hx, hy, ca, sa = 0.5 * obj.width, 0.5 * obj.depth, math.cos(obj.angle), math.sin(obj.angle)
        r_obj = math.inf  # a flat face
    k = hertz_stiffness(c.modulus, c.poisson, obj.modulus, obj.poisson, c.radius, r_obj)
    lam = 1.5 * c.damping * k
    inv_mass = 0.0 if obj.fixed else 1.0 / obj.mass
    palm = c.palm_y is not None
    palm_y = float(c.palm_y) if palm else 0.0
    vec = np.empty(len(OBJECT_FIELDS))
    vec[OBJP_SHAPE], vec[OBJP_RADIUS], vec[OBJP_COS_A], vec[OBJP_SIN_A] = shape, radius, ca, sa
    vec[OBJP_HX], vec[OBJP_HY], vec[OBJP_INV_MASS], vec[OBJP_MASS] = hx, hy, inv_mass, obj.mass
    vec[OBJP_K], vec[OBJP_LAM], vec[OBJP_MU], vec[OBJP_EPS] = k, lam, obj.mu, c.slip_velocity
    vec[OBJP_GRAVITY], vec[OBJP_SUPPORT_MU] = gravity, support_mu
    vec[OBJP_PALM], vec[OBJP_PALM_Y] = float(palm), palm_y
    vec.setflags(write=False)
    inv_j = np.ascontiguousarray(1.0 / inertia)
    inv_j.setflags(write=False)
    # largest normal force: the pump's full pressure on a finger blocked at a fifth of its length
    torque = max(
        float(j * f.resolved_wn**2 * f.G * cfg.pumps[f.pump].max_pressure)
        for j, f in zip(inertia, cfg.fingers)
    )
    force_scale = torque / (0.2 * c.length)
    return ContactArrays(layout, inv_j, vec, (float(x), float(y)), force_scale)
