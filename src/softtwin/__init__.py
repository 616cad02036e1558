"""softtwin: a digital twin of multi-fingered soft pneumatic grippers on shared pumps.

>>> import softtwin as st
>>> cfg = st.load_config("paper")
>>> run = st.simulate(cfg, target=1.0, speed=6.283185307179586)
>>> run.theta.shape[0]
2
"""

from .commands import parse_speed
from .config import ConfigError, GripperConfig, list_presets, load_config
from .engine.rollout import set_num_threads
from .envs import register_envs
from .sim import Gripper, MonteCarloResult, RunResult, monte_carlo, simulate, transfer_function

__version__ = "0.1.0"

register_envs()

__all__ = [
    "ConfigError",
    "Gripper",
    "GripperConfig",
    "MonteCarloResult",
    "RunResult",
    "list_presets",
    "load_config",
    "monte_carlo",
    "parse_speed",
    "set_num_threads",
    "simulate",
    "transfer_function",
    "identify",
    "__version__",
]


def __getattr__(name: str):
    # Heavier parts load on first use, so `import softtwin` stays fast.
    if name == "identify":
        from .sysid import identify

        return identify
    raise AttributeError(f"module 'softtwin' has no attribute {name!r}")
