"""Objects to grasp and the grasp task: pydantic models, validated at the boundary.

- :class:`Cylinder` (a circle in the grasp plane) and :class:`Box` (a rectangle): rigid, of
  mass m, free to slide in the plane when pushed (they do not rotate), standing on a support
  until lifted; gravity acts along the lift axis, out of the plane.
- :class:`GraspTask`: the phases of a grasp (close, lift, hold) and the tolerances that decide
  success.

Every model forbids unknown fields; bad values raise :class:`softtwin.ConfigError` (a
``ValueError``) naming the field, the value and what is allowed, e.g.
``object.radius: Input should be greater than 0 (got -0.01)``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from softtwin.config import ConfigError

__all__ = [
    "Cylinder",
    "Box",
    "GraspObject",
    "GraspTask",
    "make_object",
    "make_task",
    "OBJECT_KINDS",
]

OBJECT_KINDS = ("cylinder", "box")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class _Object(_Model):
    mass: float = Field(gt=0, allow_inf_nan=False, description="mass, kg")
    mu: float = Field(
        default=0.5,
        ge=0,
        allow_inf_nan=False,
        description="friction coefficient between finger and object surfaces",
    )
    position: tuple[float, float] | None = Field(
        default=None,
        description="centre (x, y) in the grasp plane at the start, m "
        "(default: between the fingers, half a finger length out from their bases)",
    )
    modulus: float = Field(default=2e9, gt=0, description="Young's modulus of the object, Pa")
    poisson: float = Field(default=0.35, ge=0, le=0.5, description="Poisson ratio of the object")
    crush_force: float = Field(
        default=30.0, gt=0, description="largest normal force one finger may apply, N"
    )
    fixed: bool = Field(default=False, description="held in place (a fixed obstacle)")


class Cylinder(_Object):
    """A cylinder standing on the support: a circle of ``radius`` (m) in the grasp plane."""

    kind: Literal["cylinder"] = "cylinder"
    radius: float = Field(gt=0, allow_inf_nan=False, description="radius, m")

    @property
    def half_width(self) -> float:
        """Largest distance of its outline from its centre, m."""
        return float(self.radius)


class Box(_Object):
    """A box standing on the support: a ``width`` x ``depth`` rectangle (m) turned by ``angle``."""

    kind: Literal["box"] = "box"
    width: float = Field(gt=0, allow_inf_nan=False, description="size along its own x axis, m")
    depth: float = Field(gt=0, allow_inf_nan=False, description="size along its own y axis, m")
    angle: float = Field(
        default=0.0,
        ge=-math.pi,
        le=math.pi,
        description="turn of its x axis from the plane's x axis, rad",
    )

    @property
    def half_width(self) -> float:
        return 0.5 * math.hypot(self.width, self.depth)


GraspObject = Annotated[Union[Cylinder, Box], Field(discriminator="kind")]
_OBJECT = TypeAdapter(GraspObject)


class GraspTask(_Model):
    """The phases of a grasp and what counts as success (SI units).

    1. Close: a grasp command at the given motor speed to ``target`` (the config's
       ``default_target`` when None); the object stands on the support. Lasts until the motor
       stops plus ``close_settle`` (default: five time constants of the slowest nominal
       finger, half of :func:`softtwin.model.command.settle_time` without spread).
    2. Lift: the gripper rises by ``lift_height`` with a trapezoidal speed profile (acceleration
       ``lift_accel`` up to ``lift_speed``, then deceleration).
    3. Hold: the gripper stays up for ``hold_time``.

    Success: the object rose with the gripper to within ``slip_tolerance`` of ``lift_height``,
    held by at least two fingers pressing from opposite sides, and no finger pressed it harder
    than its ``crush_force``.
    """

    target: float | None = Field(default=None, ge=0, description="grasp target angle, rad")
    close_settle: float | None = Field(
        default=None, gt=0, description="closing time after the motor stops, s"
    )
    lift_height: float = Field(default=0.05, gt=0, le=10.0, description="lift height h, m")
    lift_speed: float = Field(default=0.05, gt=0, le=10.0, description="top lift speed, m/s")
    lift_accel: float = Field(default=0.5, gt=0, le=1000.0, description="lift acceleration, m/s^2")
    hold_time: float = Field(default=2.0, ge=0, le=600.0, description="hold duration T, s")
    slip_tolerance: float = Field(
        default=0.005, gt=0, description="largest slip of the object during lift and hold, m"
    )
    gravity: float = Field(default=9.81, ge=0, le=100.0, description="gravity g, m/s^2")
    support_mu: float = Field(
        default=0.0, ge=0, description="friction coefficient of the object on its support"
    )


def _format(err: ValidationError, prefix: str) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"] if p not in OBJECT_KINDS)
    where = f"{prefix}.{loc}" if loc else prefix
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
    hidden = first["type"] in ("extra_forbidden", "missing")
    shown = "" if hidden else f" (got {first.get('input')!r})"
    return f"{where}: {msg}{shown}"


def make_object(obj: Cylinder | Box | dict[str, Any] | None = None, **fields) -> Cylinder | Box:
    """A validated object from a model, a dict or keywords (``kind`` "cylinder" or "box").

    Parameters
    ----------
    obj : Cylinder, Box, dict or None
        The object, or its fields; None: only ``fields``.
    **fields
        Fields that override those of ``obj`` (SI units: m, kg).

    Returns
    -------
    Cylinder or Box

    Raises
    ------
    ConfigError
        If a field is unknown or out of range, naming it.

    Examples
    --------
    >>> make_object(kind="cylinder", radius=0.03, mass=0.05).radius
    0.03
    """
    if isinstance(obj, (Cylinder, Box)) and not fields:
        return obj
    data = dict(obj.model_dump() if isinstance(obj, (Cylinder, Box)) else (obj or {}))
    data.update(fields)
    kind = data.get("kind", "cylinder")
    if kind not in OBJECT_KINDS:
        raise ConfigError(f"object.kind = {kind!r}: allowed {', '.join(map(repr, OBJECT_KINDS))}")
    data["kind"] = kind
    try:
        return _OBJECT.validate_python(data)
    except ValidationError as err:
        raise ConfigError(_format(err, "object")) from None


def make_task(task: GraspTask | dict[str, Any] | None = None, **fields) -> GraspTask:
    """A validated :class:`GraspTask` from a model, a dict or keywords.

    Parameters
    ----------
    task : GraspTask, dict or None
        The task, or its fields; None: the defaults.
    **fields
        Fields that override those of ``task`` (SI units: m, m/s, s).

    Returns
    -------
    GraspTask

    Raises
    ------
    ConfigError
        If a field is unknown or out of range, naming it.
    """
    if isinstance(task, GraspTask) and not fields:
        return task
    data = dict(task.model_dump() if isinstance(task, GraspTask) else (task or {}))
    data.update(fields)
    try:
        return GraspTask.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format(err, "task")) from None
