"""System identification: calibrate the twin from a gripper's logged data.

>>> import softtwin.sysid as sysid                      # doctest: +SKIP
>>> result = sysid.identify("examples/data", prior="paper")   # doctest: +SKIP
>>> result.write_config("fitted.toml")                  # doctest: +SKIP

- :mod:`.data`: CSV loading and validation (the data format).
- :mod:`.metrics`: step metrics, one function for measured and simulated traces.
- :mod:`.fit`: per-finger least squares through the twin's engine.
- :mod:`.spread`: the speed-to-spread table from repeated trials.
- :mod:`.softening_fit`: softening from a long cyclic run.
- :mod:`.driven_fit`: fits of pressure-driven logs (regulator, fingers driven by the pressure).
- :mod:`.identify`: the whole pipeline and its result object.
- :mod:`.validate`: replay of logged trials through a config (``softtwin validate``).
- :mod:`.report`, :mod:`.toml_writer`: report files and the config writer (the report's
  figures are drawn by :mod:`softtwin.plotting.sysid`).
- :mod:`.synthetic`: synthetic logs from the twin (examples and tests; not measurements).
"""

from softtwin.sysid.data import DataError, Dataset, DataWarning, Trial, load_data, read_csv
from softtwin.sysid.identify import (
    IdentificationResult,
    ParameterEstimate,
    SessionGain,
    TrialFit,
    identify,
)
from softtwin.sysid.metrics import StepInfo, step_info
from softtwin.sysid.toml_writer import dumps_config, write_config
from softtwin.sysid.validate import Replay, ValidationResult, validate

__all__ = [
    "DataError",
    "DataWarning",
    "Dataset",
    "IdentificationResult",
    "ParameterEstimate",
    "Replay",
    "SessionGain",
    "StepInfo",
    "Trial",
    "TrialFit",
    "ValidationResult",
    "dumps_config",
    "identify",
    "load_data",
    "read_csv",
    "step_info",
    "validate",
    "write_config",
]
