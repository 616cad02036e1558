"""Design, speed and grasp sweeps: a spec of points, a job per point, a tidy Parquet table.

Needs the optional extra ``softtwin[sweep]`` (Dask distributed, pandas, pyarrow).
"""

from softtwin.sweep.runner import run_sweep
from softtwin.sweep.spec import JOBS, Point, SweepSpec, load_spec, spec_from_dict

__all__ = ["JOBS", "Point", "SweepSpec", "load_spec", "run_sweep", "spec_from_dict"]
