"""softtwin: a digital twin of multi-fingered soft pneumatic grippers on shared pumps.

>>> import softtwin as st
>>> cfg = st.load_config("paper")
>>> run = st.simulate(cfg, target=1.0, speed=6.283185307179586, nominal=True)
>>> run.theta.shape[0]
2
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from softtwin.envs import register_envs

__version__ = "0.1.0"

register_envs()

# The public API: each name and the submodule it lives in. A submodule is imported on first use
# of one of its names, so `import softtwin` stays fast: it registers the environments (Gymnasium)
# but loads neither pydantic and the config models nor the engine until they are needed.
_LAZY = {
    "ConfigError": "config",
    "GripperConfig": "config",
    "list_presets": "config",
    "load_config": "config",
    "parse_speed": "checks",
    "set_num_threads": "engine.threads",
    "Gripper": "sim",
    "MonteCarloResult": "sim",
    "RunResult": "sim",
    "monte_carlo": "sim",
    "simulate": "sim",
    "transfer_function": "sim",
    "identify": "sysid",
    "validate": "sysid",
    "to_control": "control",
    "grasp_success": "grasp",
    "Cylinder": "contact.objects",
    "Box": "contact.objects",
}

__all__ = [*_LAZY, "__version__"]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from softtwin.checks import parse_speed
    from softtwin.config import ConfigError, GripperConfig, list_presets, load_config
    from softtwin.contact.objects import Box, Cylinder
    from softtwin.control import to_control
    from softtwin.engine.threads import set_num_threads
    from softtwin.grasp import grasp_success
    from softtwin.sim import (
        Gripper,
        MonteCarloResult,
        RunResult,
        monte_carlo,
        simulate,
        transfer_function,
    )
    from softtwin.sysid import identify, validate


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
        globals()[name] = value
        return value
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f".{name}", __name__)  # a submodule, e.g. softtwin.sim
    raise AttributeError(f"module 'softtwin' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
