"""Flat arrays of a gripper's parameters, the form the numerical kernels take.

Kernels never see config objects, so a new config never triggers a recompilation. The kernel
takes the per-finger, per-pump, table and scalar parameters packed into four float arrays; the
rows of each are named here (``FINGER_*``, ``PUMP_*``, ``TABLE_*``, ``SCALAR_*``), and numba reads
these module-level integers as compile-time constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softtwin.config import GripperConfig

__all__ = [
    "GripperArrays",
    "ZETA_FLOOR_FRACTION",
    "WN_FLOOR_FRACTION",
    "FINGER_ROWS",
    "FINGER_WN_NOM",
    "FINGER_ZETA_LOAD",
    "FINGER_ZETA_UNLOAD",
    "FINGER_GAIN",
    "FINGER_THETA_MAX",
    "FINGER_K2",
    "FINGER_K3",
    "FINGER_SPREAD_SCALE",
    "PUMP_ROWS",
    "PUMP_B",
    "PUMP_MAX_PRESSURE",
    "PUMP_STROKE",
    "PUMP_INV_TAU_LEAK",
    "TABLE_ROWS",
    "TABLE_SPEED",
    "TABLE_SIGMA_ZETA",
    "TABLE_SIGMA_WN",
    "SCALAR_ROWS",
    "SCALAR_D_INF",
    "SCALAR_N_C",
    "SCALAR_INV_TAU_REC",
    "SCALAR_CYCLE_THRESHOLD",
]

#: Sampled damping ratios are kept at or above this fraction of their nominal value.
ZETA_FLOOR_FRACTION = 0.05
#: Sampled natural frequencies are kept at or above this fraction of their nominal value.
WN_FLOOR_FRACTION = 0.05

#: Rows of the packed per-finger parameters ``fpar`` (rows, F), in order.
FINGER_ROWS = (
    "wn_nom",
    "zeta_load",
    "zeta_unload",
    "gain",
    "theta_max",
    "k2",
    "k3",
    "spread_scale",
)
(
    FINGER_WN_NOM,
    FINGER_ZETA_LOAD,
    FINGER_ZETA_UNLOAD,
    FINGER_GAIN,
    FINGER_THETA_MAX,
    FINGER_K2,
    FINGER_K3,
    FINGER_SPREAD_SCALE,
) = range(len(FINGER_ROWS))
#: Rows of the packed per-pump parameters ``ppar`` (rows, P), in order.
PUMP_ROWS = ("B", "max_pressure", "stroke", "inv_tau_leak")
PUMP_B, PUMP_MAX_PRESSURE, PUMP_STROKE, PUMP_INV_TAU_LEAK = range(len(PUMP_ROWS))
#: Rows of the packed speed-to-spread table ``table`` (rows, K), in order.
TABLE_ROWS = ("table_speed", "table_sigma_zeta", "table_sigma_wn")
TABLE_SPEED, TABLE_SIGMA_ZETA, TABLE_SIGMA_WN = range(len(TABLE_ROWS))
#: Entries of the packed scalars ``spar`` (entries,), in order.
SCALAR_ROWS = ("d_inf", "n_c", "inv_tau_rec", "cycle_threshold")
SCALAR_D_INF, SCALAR_N_C, SCALAR_INV_TAU_REC, SCALAR_CYCLE_THRESHOLD = range(len(SCALAR_ROWS))


@dataclass(frozen=True)
class GripperArrays:
    """Per-finger, per-pump and table arrays of one gripper (float64 unless noted), read-only.

    Shapes: F fingers, P pumps, K rows of the speed-to-spread table. Made by
    :meth:`from_config`; :meth:`packed` gives the kernel's parameter arguments.

    Attributes
    ----------
    pump_of : ndarray, (F,) int64
        Pump index of each finger.
    wn_nom : ndarray, (F,)
        Nominal natural frequency, rad/s.
    zeta_load, zeta_unload : ndarray, (F,)
        Nominal damping ratios while the pump loads and unloads (dimensionless).
    gain : ndarray, (F,)
        Static gain G from pressure to angle, rad/kPa.
    theta_max : ndarray, (F,)
        Hard stop of the bending angle, rad.
    k2, k3 : ndarray, (F,)
        Coefficients of the restoring curve f(theta), 1/rad and 1/rad^2.
    spread_scale : ndarray, (F,)
        Scale c_i of the sampled spread (dimensionless).
    B : ndarray, (P,)
        Pressure per motor travel, kPa/rad.
    max_speed : ndarray, (P,)
        Largest motor speed, rad/s.
    max_pressure : ndarray, (P,)
        Largest pressure, kPa.
    stroke : ndarray, (P,)
        Motor travel at the end of the stroke, rad.
    inv_tau_leak : ndarray, (P,)
        Inverse leak time constant, 1/s; 0 when the leak is off.
    table_speed : ndarray, (K,)
        Motion speeds of the speed-to-spread table, rad/s.
    table_sigma_zeta, table_sigma_wn : ndarray, (K,)
        Spread of the damping ratio (dimensionless) and of wn (rad/s) at those speeds.
    d_inf, n_c : float
        Softening law s(N) = 1 - d_inf (1 - exp(-N / n_c)): final loss (fraction) and cycle
        scale (cycles).
    inv_tau_rec : float
        Inverse recovery time constant of the softening at rest, 1/s; 0 when recovery is off.
    cycle_threshold : float
        Angle above which a finger starts a load-unload cycle, rad.
    """

    pump_of: np.ndarray
    wn_nom: np.ndarray
    zeta_load: np.ndarray
    zeta_unload: np.ndarray
    gain: np.ndarray
    theta_max: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    spread_scale: np.ndarray
    B: np.ndarray
    max_speed: np.ndarray
    max_pressure: np.ndarray
    stroke: np.ndarray
    inv_tau_leak: np.ndarray
    table_speed: np.ndarray
    table_sigma_zeta: np.ndarray
    table_sigma_wn: np.ndarray
    d_inf: float
    n_c: float
    inv_tau_rec: float
    cycle_threshold: float

    @property
    def n_fingers(self) -> int:
        """Number of fingers F."""
        return int(self.wn_nom.shape[0])

    @property
    def n_pumps(self) -> int:
        """Number of pumps P."""
        return int(self.B.shape[0])

    @property
    def is_linear(self) -> bool:
        """True when f(theta) = theta for every finger (k2 = k3 = 0)."""
        return bool(np.all(self.k2 == 0.0) and np.all(self.k3 == 0.0))

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kernel's parameter arguments ``(pump_of, fpar, ppar, table, spar)``.

        Fresh writable C-contiguous arrays (the kernel is compiled for one array type):
        ``pump_of`` (F,) int64, ``fpar`` (8, F) with the rows :data:`FINGER_ROWS`, ``ppar``
        (4, P) with :data:`PUMP_ROWS`, ``table`` (3, K) with :data:`TABLE_ROWS` and ``spar`` (4,)
        with :data:`SCALAR_ROWS`, each row indexed by its constant (``fpar[FINGER_GAIN]``).
        """
        fpar = np.empty((len(FINGER_ROWS), self.n_fingers))
        ppar = np.empty((len(PUMP_ROWS), self.n_pumps))
        table = np.empty((len(TABLE_ROWS), self.table_speed.shape[0]))
        spar = np.empty(len(SCALAR_ROWS))
        for rows, out in ((FINGER_ROWS, fpar), (PUMP_ROWS, ppar), (TABLE_ROWS, table)):
            for r, name in enumerate(rows):
                out[r] = getattr(self, name)
        for r, name in enumerate(SCALAR_ROWS):
            spar[r] = getattr(self, name)
        return np.array(self.pump_of, dtype=np.int64), fpar, ppar, table, spar

    @classmethod
    def from_config(cls, cfg: GripperConfig) -> GripperArrays:
        """The arrays of a validated config.

        Parameters
        ----------
        cfg : GripperConfig
            The validated config.

        Returns
        -------
        GripperArrays
        """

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
