"""Contact physics: fingertip-object contact, a leaf below the engine.

- :mod:`.geometry`: constant-curvature finger arcs and their closest points to a circle or box.
- :mod:`.forces`: Hunt-Crossley normal force with a Hertz stiffness, regularised friction.
- :mod:`.dynamics`: the object's motion, the implicit friction solve and the contact step size.
- :mod:`.objects`: the objects (cylinder, box) and the grasp task, validated.
- :mod:`.params`, :mod:`.state`: flat arrays and per-sample state for the kernel.

Grasp prediction (close, lift and hold through the engine) is :mod:`softtwin.grasp`; its
figures are :mod:`softtwin.plotting.grasp`. See docs/contact.md.
"""

from softtwin.contact.objects import Box, Cylinder, GraspTask, make_object, make_task

__all__ = ["Box", "Cylinder", "GraspTask", "make_object", "make_task"]
