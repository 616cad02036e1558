"""Integration of the twin: the numba kernel, its numpy reference and the driver around them."""

from softtwin.engine.rollout import GripperState, advance
from softtwin.engine.threads import set_num_threads

__all__ = ["GripperState", "advance", "set_num_threads"]
