"""Contact and grasping: fingertip-object contact and Monte Carlo prediction of grasp success.

- :mod:`.geometry`: constant-curvature finger arcs and their closest points to a circle or box.
- :mod:`.forces`: Hunt-Crossley normal force with a Hertz stiffness, regularised friction.
- :mod:`.dynamics`: the object's motion, the implicit friction solve and the contact step size.
- :mod:`.objects`: the objects (cylinder, box) and the grasp task, validated.
- :mod:`.params`, :mod:`.state`: flat arrays and per-sample state for the kernel.
- :mod:`.grasp`: close, lift and hold through the kernel; success rate and failure modes.
- :mod:`.figures`: success rate against speed, a grasp drawn in the plane.

See docs/contact.md.
"""

from .grasp import (
    FAILURE_MODES,
    OUTCOMES,
    GraspResult,
    GraspRun,
    SuccessSweep,
    grasp_run,
    grasp_success,
    success_vs_speed,
    wilson_interval,
)
from .objects import Box, Cylinder, GraspTask, make_object, make_task

__all__ = [
    "Box",
    "Cylinder",
    "GraspTask",
    "make_object",
    "make_task",
    "OUTCOMES",
    "FAILURE_MODES",
    "GraspResult",
    "GraspRun",
    "SuccessSweep",
    "grasp_run",
    "grasp_success",
    "success_vs_speed",
    "wilson_interval",
]
