"""Flat arrays of a gripper's parameters, the form the numerical kernels take.

Kernels never see config objects, so a new config never triggers a recompilation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softtwin.config import GripperConfig

__all__ = ["GripperArrays", "ZETA_FLOOR_FRACTION", "WN_FLOOR_FRACTION"]

#: Sampled damping ratios are kept at or above this fraction of their nominal value.
ZETA_FLOOR_FRACTION = 0.05
#: Sampled natural frequencies are kept at or above this fraction of their nominal value.
WN_FLOOR_FRACTION = 0.05


@dataclass(frozen=True)
class GripperArrays:
    """Per-finger, per-pump and table arrays (float64 unless noted), read-only.

    Shapes: F fingers, P pumps, K rows of the speed-to-spread table.
    """

    pump_of: np.ndarray  # (F,) int64, pump index of each finger
    wn_nom: np.ndarray  # (F,) rad/s
    zeta_load: np.ndarray  # (F,)
    zeta_unload: np.ndarray  # (F,)
    gain: np.ndarray  # (F,) G, rad/kPa
    theta_max: np.ndarray  # (F,) rad
    k2: np.ndarray  # (F,) 1/rad
    k3: np.ndarray  # (F,) 1/rad^2
    spread_scale: np.ndarray  # (F,)
    B: np.ndarray  # (P,) kPa/rad
    max_speed: np.ndarray  # (P,) rad/s
    max_pressure: np.ndarray  # (P,) kPa
    stroke: np.ndarray  # (P,) rad
    inv_tau_leak: np.ndarray  # (P,) 1/s, 0 when the leak is off
    table_speed: np.ndarray  # (K,) rad/s
    table_sigma_zeta: np.ndarray  # (K,)
    table_sigma_wn: np.ndarray  # (K,) rad/s
    d_inf: float
    n_c: float
    inv_tau_rec: float  # 1/s, 0 when recovery is off
    cycle_threshold: float  # rad

    @property
    def n_fingers(self) -> int:
        return int(self.wn_nom.shape[0])

    @property
    def n_pumps(self) -> int:
        return int(self.B.shape[0])

    @property
    def is_linear(self) -> bool:
        """True when f(theta) = theta for every finger (k2 = k3 = 0)."""
        return bool(np.all(self.k2 == 0.0) and np.all(self.k3 == 0.0))

    @classmethod
    def from_config(cls, cfg: GripperConfig) -> GripperArrays:
        def arr(values, dtype=np.float64):
            a = np.ascontiguousarray(values, dtype=dtype)
            a.setflags(write=False)
            return a

        fingers, pumps, unc, soft = cfg.fingers, cfg.pumps, cfg.uncertainty, cfg.softening
        return cls(
            pump_of=arr([f.pump for f in fingers], np.int64),
            wn_nom=arr([f.resolved_wn for f in fingers]),
            zeta_load=arr([f.zeta_load for f in fingers]),
            zeta_unload=arr([f.zeta_unload for f in fingers]),
            gain=arr([f.G for f in fingers]),
            theta_max=arr([f.theta_max for f in fingers]),
            k2=arr([f.k2 for f in fingers]),
            k3=arr([f.k3 for f in fingers]),
            spread_scale=arr([f.spread_scale for f in fingers]),
            B=arr([p.B for p in pumps]),
            max_speed=arr([p.max_speed for p in pumps]),
            max_pressure=arr([p.max_pressure for p in pumps]),
            stroke=arr([p.stroke for p in pumps]),
            inv_tau_leak=arr([0.0 if p.tau_leak == 0 else 1.0 / p.tau_leak for p in pumps]),
            table_speed=arr(unc.speeds),
            table_sigma_zeta=arr(unc.sigma_zeta),
            table_sigma_wn=arr(unc.sigma_wn),
            d_inf=float(soft.d_inf),
            n_c=float(soft.N_c),
            inv_tau_rec=0.0 if soft.tau_rec == 0 else 1.0 / soft.tau_rec,
            cycle_threshold=float(soft.cycle_threshold),
        )
