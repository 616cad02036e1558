"""Integration of the twin: the numba kernel, its numpy reference and the driver around them.

- :mod:`.kernel`: the one compiled kernel (numba), batch-first over samples.
- :mod:`.reference`: its plain numpy twin, for the tests.
- :mod:`.rollout`: the driver: state arrays, the kernel's arguments by name
  (:class:`~.rollout.KernelArgs`), backend choice.
- :mod:`.threads`: the one thread policy (serial, parallel region or pool).
"""

from softtwin.engine.rollout import GripperState, advance
from softtwin.engine.threads import set_num_threads

__all__ = ["GripperState", "advance", "set_num_threads"]
