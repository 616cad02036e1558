"""Finger mechanics of the physical tier, its parameter arrays, static law and grasp plan.

The finger is a rigid-body rotation with its real inertia J, driven by the chamber pressure
through a torque scale separate from J (docs/model.md, "Physical tier"):
J theta'' = T_p p_c - s kappa (k_e theta + k_h z + k_v (theta - theta_v)) - c_s theta'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from softtwin.config import ConfigError, GripperConfig
from softtwin.model.command import GraspPlan
from softtwin.model.material import bouc_wen_virgin, creep_time, mullins_factor
from softtwin.model.pneumatics import equilibrium_travel

__all__ = [
    "OMEGA_BOUND",
    "PUMP_COLUMNS",
    "FINGER_COLUMNS",
    "PhysicalArrays",
    "angular_acceleration",
    "finger_damping",
    "stop_constraint",
    "held_acceleration",
    "static_pressure",
    "static_angle",
    "physical_substeps",
    "physical_settle_time",
    "plan_physical_grasp",
    "physical_profile_inputs",
]

#: Finger speed bound of the Bouc-Wen rate in :func:`physical_substeps`, rad/s.
OMEGA_BOUND = 5.0
#: Columns of :attr:`PhysicalArrays.pump`.
PUMP_COLUMNS = (
    "regulator",
    "area_lead",
    "line_volume",
    "tau",
    "rate_limit",
    "max_pressure",
    "stroke",
    "stall_torque",
    "no_load_speed",
    "B",
)
#: Columns of :attr:`PhysicalArrays.finger`.
FINGER_COLUMNS = (
    "pump",
    "inertia",
    "torque_per_kpa",
    "stiffness",
    "damping",
    "hysteresis_stiffness",
    "yield_angle",
    "hysteresis_share",
    "viscous_stiffness",
    "viscous_time",
    "chamber_volume",
    "chamber_growth",
    "conductance",
    "leak_conductance",
    "mullins_first",
    "mullins_strain",
    "mullins_cyclic",
    "mullins_travel",
    "memory_time",
    "recovery_time",
    "theta_max",
    "spread_scale",
    "unbending_damping",
)


def angular_acceleration(p_chamber, torque, omega, inertia, torque_per_kpa, damping):
    """theta'' = (T_p p_c - material torque - c_s theta') / J, rad/s^2.

    Parameters
    ----------
    p_chamber : float or ndarray
        Chamber gauge pressure, kPa.
    torque : float or ndarray
        Material restoring torque, N m.
    omega : float or ndarray
        Angular velocity, rad/s.
    inertia : float or ndarray
        J, kg m^2.
    torque_per_kpa : float or ndarray
        T_p, N m/kPa.
    damping : float or ndarray
        c_s (already scaled by the sample's damping factor), N m s/rad.

    Returns
    -------
    float or ndarray
    """
    return (torque_per_kpa * p_chamber - torque - damping * omega) / inertia


def finger_damping(omega, damping, unbending_damping):
    """Structural damping c(omega): ``damping`` while the finger bends or rests (omega >= 0),
    ``unbending_damping`` while it unbends (omega < 0), N m s/rad.

    The measured fingers of the shared real trials lag their chamber pressure about 0.3 s on
    the rise and about 1 s on the release (docs/model.md, "Physical tier").

    Parameters
    ----------
    omega : float or ndarray
        Velocity after :func:`stop_constraint`, rad/s.
    damping, unbending_damping : float or ndarray
        The two dampings, N m s/rad.

    Returns
    -------
    float or ndarray
    """
    return np.where(omega < 0.0, unbending_damping, damping)


def stop_constraint(theta, omega, top):
    """Velocity of a finger at its stops: none into a stop it rests on.

    At the upper stop (theta >= top) the velocity is min(omega, 0); at the lower one (theta
    <= 0) max(omega, 0). A finger that rests on a stop (that velocity 0) is held there while
    its acceleration points into the stop (:func:`held_acceleration`), so the chamber's volume,
    the Bouc-Wen element and the cyclic softening see no motion that the stop prevents.

    Parameters
    ----------
    theta, omega : ndarray
        Angle (rad) and velocity (rad/s).
    top : ndarray
        Upper stop, rad (theta_max, or lower where an object holds the finger).

    Returns
    -------
    omega_eff : ndarray
        rad/s.
    """
    up = np.where(theta >= top, np.minimum(omega, 0.0), omega)
    return np.where(theta <= 0.0, np.maximum(up, 0.0), up)


def held_acceleration(theta, omega_eff, accel, top):
    """Acceleration of a finger resting on a stop: none into it.

    Parameters
    ----------
    theta : ndarray
        Angle, rad.
    omega_eff : ndarray
        Velocity after :func:`stop_constraint`, rad/s.
    accel : ndarray
        Free acceleration, rad/s^2.
    top : ndarray
        Upper stop, rad.

    Returns
    -------
    ndarray
        rad/s^2.
    """
    rest = omega_eff == 0.0
    a = np.where(rest & (theta >= top), np.minimum(accel, 0.0), accel)
    return np.where(rest & (theta <= 0.0), np.maximum(a, 0.0), a)


@dataclass(frozen=True)
class PhysicalArrays:
    """The physical tier's parameters as flat arrays for the kernels.

    Attributes
    ----------
    pump : ndarray, (P, len(PUMP_COLUMNS))
        Per-pump parameters (SI; pressures kPa), columns :data:`PUMP_COLUMNS`.
    finger : ndarray, (F, len(FINGER_COLUMNS))
        Per-finger parameters, columns :data:`FINGER_COLUMNS`.
    n : float
        Polytropic index.
    p_amb : float
        Ambient pressure, kPa.
    travel_memory : float
        Travel of the rate memory, rad.
    table_speed, table_sigma_k, table_sigma_c : ndarray, (K,)
        Speed-to-spread table: rad/s, relative stiffness and damping spreads.
    """

    pump: np.ndarray
    finger: np.ndarray
    n: float
    p_amb: float
    travel_memory: float
    table_speed: np.ndarray
    table_sigma_k: np.ndarray
    table_sigma_c: np.ndarray

    @property
    def n_pumps(self) -> int:
        """Number of pumps."""
        return self.pump.shape[0]

    @property
    def n_fingers(self) -> int:
        """Number of fingers."""
        return self.finger.shape[0]

    def col(self, name: str) -> np.ndarray:
        """One parameter column by name (pump or finger table).

        Parameters
        ----------
        name : str
            A name of :data:`PUMP_COLUMNS` or :data:`FINGER_COLUMNS`.

        Returns
        -------
        ndarray
        """
        if name in PUMP_COLUMNS:
            return self.pump[:, PUMP_COLUMNS.index(name)]
        return self.finger[:, FINGER_COLUMNS.index(name)]

    @property
    def pump_of(self) -> np.ndarray:
        """Pump index of each finger (int)."""
        return self.finger[:, 0].astype(np.int64)

    @classmethod
    def from_config(cls, cfg: GripperConfig) -> PhysicalArrays:
        """Flatten a config's physical tier.

        Parameters
        ----------
        cfg : GripperConfig
            A config with a ``physical`` block.

        Returns
        -------
        PhysicalArrays

        Raises
        ------
        ConfigError
            If the config has no physical block.
        """
        ph = cfg.physical
        if ph is None:
            raise ConfigError(f"config {cfg.name}: physical: missing (this is a paper-tier config)")
        pn, me, ma, un = ph.pneumatics, ph.mechanics, ph.material, ph.uncertainty
        pumps = [
            [
                1.0 if p.source == "regulator" else 0.0,
                pn.piston_area * pn.lead,
                pn.syringe_volume + pn.dead_volume,
                p.tau,
                p.rate_limit,
                p.max_pressure,
                p.stroke,
                pn.stall_torque,
                pn.no_load_speed,
                p.B,
            ]
            for p in cfg.pumps
        ]
        fingers = [
            [
                float(f.pump),
                me.inertia,
                me.torque_per_kpa,
                me.stiffness,
                me.damping,
                ma.hysteresis_stiffness,
                ma.yield_angle,
                ma.hysteresis_share,
                ma.viscous_stiffness,
                ma.viscous_time,
                pn.chamber_volume,
                pn.chamber_growth,
                pn.conductance,
                pn.leak_conductance,
                ma.mullins_first,
                ma.mullins_strain,
                ma.mullins_cyclic,
                ma.mullins_travel,
                ma.memory_time,
                ma.recovery_time,
                f.theta_max,
                f.spread_scale,
                me.damping if me.unbending_damping is None else me.unbending_damping,
            ]
            for f in cfg.fingers
        ]
        return cls(
            pump=np.array(pumps, dtype=float),
            finger=np.array(fingers, dtype=float),
            n=float(pn.polytropic_index),
            p_amb=float(pn.ambient_pressure),
            travel_memory=float(un.travel_memory),
            table_speed=np.array(un.speeds, dtype=float),
            table_sigma_k=np.array(un.sigma_stiffness, dtype=float),
            table_sigma_c=np.array(un.sigma_damping, dtype=float),
        )


def _cyclic_after_loading(theta: float, col, memory: float = 0.0, cyclic: float = 0.0) -> float:
    """Cyclic softening f after one monotonic loading from 0 to theta (RK4 in theta), from a
    strain memory ``memory`` (rad) and cyclic softening ``cyclic`` left by earlier loadings."""
    d_c, t_s, trav = col("mullins_cyclic"), col("mullins_strain"), col("mullins_travel")
    if d_c == 0 or theta <= 0:
        return float(cyclic)
    steps = 64
    h = theta / steps

    def rate(x, f):
        return (d_c * (1.0 - math.exp(-max(x, memory) / t_s)) - f) / trav

    f = float(cyclic)
    for k in range(steps):
        x = k * h
        k1 = rate(x, f)
        k2 = rate(x + h / 2, f + h / 2 * k1)
        k3 = rate(x + h / 2, f + h / 2 * k2)
        k4 = rate(x + h, f + h * k3)
        f += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return f


#: Columns of a finger's static-law parameters for the compiled planning functions.
_STATIC_COLUMNS = (
    "mullins_cyclic",
    "mullins_strain",
    "mullins_travel",
    "mullins_first",
    "stiffness",
    "hysteresis_stiffness",
    "yield_angle",
    "torque_per_kpa",
    "theta_max",
)

_mullins_nb = njit(cache=True)(mullins_factor)
_virgin_nb = njit(cache=True)(bouc_wen_virgin)


@njit(cache=True)
def _static_pressure_nb(theta, memory, cyclic, prm):
    """:func:`static_pressure` compiled: :func:`_cyclic_after_loading`'s RK4 (the same
    operations in the same order), the Mullins factor and the virgin Bouc-Wen curve.
    ``prm`` holds the finger's :data:`_STATIC_COLUMNS`."""
    d_c, t_s, trav = prm[0], prm[1], prm[2]
    f = cyclic
    if d_c != 0 and theta > 0:
        steps = 64
        h = theta / steps
        for k in range(steps):
            x = k * h
            k1 = (d_c * (1.0 - math.exp(-max(x, memory) / t_s)) - f) / trav
            xm = x + h / 2
            k2 = (d_c * (1.0 - math.exp(-max(xm, memory) / t_s)) - (f + h / 2 * k1)) / trav
            k3 = (d_c * (1.0 - math.exp(-max(xm, memory) / t_s)) - (f + h / 2 * k2)) / trav
            xe = x + h
            k4 = (d_c * (1.0 - math.exp(-max(xe, memory) / t_s)) - (f + h * k3)) / trav
            f += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    s = _mullins_nb(max(theta, memory), f, prm[3], t_s)
    torque = s * (prm[4] * theta + prm[5] * _virgin_nb(theta, prm[6]))
    return torque / prm[7]


@njit(cache=True)
def _static_angle_nb(p, memory, cyclic, prm):
    """:func:`static_angle` compiled (the same bisection)."""
    lo, hi = 0.0, prm[8]
    if _static_pressure_nb(hi, memory, cyclic, prm) <= p:
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _static_pressure_nb(mid, memory, cyclic, prm) <= p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _static_params(arrays: PhysicalArrays, finger: int) -> np.ndarray:
    return np.array([float(arrays.col(name)[finger]) for name in _STATIC_COLUMNS])


def static_pressure(
    arrays: PhysicalArrays, finger: int, theta: float, memory: float = 0.0, cyclic: float = 0.0
) -> float:
    """Chamber pressure that holds a nominal finger at theta after a monotonic loading from
    straight.

    At rest the Maxwell branch has relaxed, z sits on its virgin curve and the memory is the
    larger of theta and the memory the finger had: T_p p = s (k_e theta + k_h z_virgin(theta))
    with s the Mullins factor at that memory and the cyclic softening after the loading
    (:func:`_cyclic_after_loading`, compiled in :func:`_static_pressure_nb`).

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters.
    finger : int
        Finger index.
    theta : float
        Angle, rad (>= 0).
    memory : float, optional
        Strain memory before the loading, rad (0: a fresh finger).
    cyclic : float, optional
        Cyclic softening before the loading, fraction (0: a fresh finger).

    Returns
    -------
    float
        Gauge pressure, kPa.
    """
    prm = _static_params(arrays, finger)
    return float(_static_pressure_nb(float(theta), float(memory), float(cyclic), prm))


def static_angle(
    arrays: PhysicalArrays, finger: int, p: float, memory: float = 0.0, cyclic: float = 0.0
) -> float:
    """Inverse of :func:`static_pressure` by bisection, rad (capped at theta_max).

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters.
    finger : int
        Finger index.
    p : float
        Gauge pressure, kPa.
    memory, cyclic : float, optional
        Strain memory (rad) and cyclic softening before the loading (0: a fresh finger).

    Returns
    -------
    float
    """
    prm = _static_params(arrays, finger)
    return float(_static_angle_nb(float(p), float(memory), float(cyclic), prm))


def _static_pressure_reference(arrays, finger, theta, memory=0.0, cyclic=0.0):
    """:func:`static_pressure` in plain Python (the compiled path's oracle in the tests)."""

    def col(name):
        return float(arrays.col(name)[finger])

    f = _cyclic_after_loading(theta, col, memory, cyclic)
    s = mullins_factor(max(theta, memory), f, col("mullins_first"), col("mullins_strain"))
    torque = s * (
        col("stiffness") * theta
        + col("hysteresis_stiffness") * bouc_wen_virgin(theta, col("yield_angle"))
    )
    return float(torque / col("torque_per_kpa"))


def physical_substeps(arrays: PhysicalArrays, dt: float, least: int = 1) -> int:
    """RK4 substeps per output step, from the fastest rate of the equations.

    The fastest rate lambda bounds the mechanical frequency with the air spring of a closed
    chamber at max pressure, the fill rates of chambers and of the line (its volume where the
    closed system reaches max_pressure), the Maxwell, memory and Bouc-Wen rates (the latter
    at :data:`OMEGA_BOUND`); h lambda <= 1 keeps RK4 inside its stability region with a
    margin of 2.8 (|h lambda| < 2.78 on the real axis, 2.83 on the imaginary one). On the
    pneumatic preset one substep of 10 ms stays within 4e-5 rad of 32 substeps over a grasp
    and release (docs/model.md).

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters.
    dt : float
        Output step, s.
    least : int, optional
        Lower bound (the config's ``substeps``).

    Returns
    -------
    int
    """
    c = arrays.col
    n, pa = arrays.n, arrays.p_amb
    p_abs = pa + float(c("max_pressure").max())
    k_inst = c("stiffness") + c("viscous_stiffness") + c("hysteresis_stiffness")
    k_air = c("torque_per_kpa") * n * p_abs * c("chamber_growth") / c("chamber_volume")
    j = c("inertia")
    # the larger of the two dampings: the overdamped finger's fast rate grows with it
    c_max = np.maximum(c("damping"), c("unbending_damping"))
    lam_mech = np.sqrt((k_inst + k_air) / j) + c_max / j
    lam_chamber = n * p_abs * (c("conductance") + c("leak_conductance")) / c("chamber_volume")
    lam = [lam_mech.max(), lam_chamber.max()]
    for jp in range(arrays.n_pumps):
        mine = arrays.pump_of == jp
        if c("regulator")[jp] == 0:
            v_min = _line_volume_at(arrays, jp, float(c("max_pressure")[jp]))
            lam.append(n * p_abs * float(c("conductance")[mine].sum()) / v_min)
        elif c("tau")[jp] > 0:
            lam.append(1.0 / float(c("tau")[jp]))
    lam += [
        float((1.0 / c("viscous_time")).max()),
        float((1.0 / c("memory_time")).max()),
        float((OMEGA_BOUND / c("yield_angle")).max()),
    ]
    rate = max(lam)
    n_sub = max(int(least), int(math.ceil(dt * rate))) if math.isfinite(rate) else math.inf
    if n_sub > MAX_PHYSICAL_SUBSTEPS:
        raise ConfigError(
            f"physical: the tier's fastest rate {rate:.4g} 1/s needs {n_sub:.4g} substeps per "
            f"step of {dt:g} s; allowed at most {MAX_PHYSICAL_SUBSTEPS} (a time constant, "
            "yield angle or stiffness of [physical] is too extreme for the fixed-step RK4)"
        )
    return int(n_sub)


#: Most RK4 substeps per output step the physical tier may need (a rate of 1e6 1/s at
#: dt = 0.01 s); beyond, a run of a few seconds would take hours.
MAX_PHYSICAL_SUBSTEPS = 10_000


def _line_volume_at(arrays: PhysicalArrays, j: int, p: float) -> float:
    """Line volume of syringe pump j where its closed system rests at pressure p, m^3."""
    c = arrays.col
    mine = np.flatnonzero(arrays.pump_of == j)
    angles = [static_angle(arrays, i, p) for i in mine]
    v_line = float(c("line_volume")[j])
    v_c = float(c("chamber_volume")[mine].sum())
    v0 = v_line + v_c
    v = v0 * (arrays.p_amb / (arrays.p_amb + p)) ** (1.0 / arrays.n)
    grown = float(np.dot(c("chamber_growth")[mine], angles))
    return max(v - v_c - grown, 0.02 * v_line)


def mechanical_decay_time(inertia, damping, stiffness):
    """Time constant of the slowest pole of J s^2 + c s + k, s.

    Underdamped (c^2 < 4 J k) the envelope decays at c / (2 J); overdamped the slow real pole
    is 2 k / (c + sqrt(c^2 - 4 J k)) (the stable form of (c - sqrt(c^2 - 4 J k)) / (2 J)),
    which falls as the damping grows: a heavily damped finger creeps back over c / k.

    Parameters
    ----------
    inertia, damping, stiffness : array_like
        J (kg m^2), c (N m s/rad) and k (N m/rad).

    Returns
    -------
    ndarray
    """
    j = np.asarray(inertia, dtype=float)
    c = np.maximum(np.asarray(damping, dtype=float), 1e-12)
    k = np.asarray(stiffness, dtype=float)
    disc = c * c - 4.0 * j * k
    rate = np.where(disc < 0.0, c / (2.0 * j), 2.0 * k / (c + np.sqrt(np.maximum(disc, 0.0))))
    return 1.0 / np.maximum(rate, 1e-12)


def physical_settle_time(arrays: PhysicalArrays) -> float:
    """Time after the command stops within which the nominal finger has settled, s.

    Six creep time constants (the slowest material rate), or ten of the slowest mechanical
    decay (:func:`mechanical_decay_time`, with the larger of the bending and unbending
    dampings) or of a chamber's fill time V_c / (n p_amb C), whichever is longest.

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters.

    Returns
    -------
    float
    """
    c = arrays.col
    creep = creep_time(c("stiffness"), c("viscous_stiffness"), c("viscous_time")).max()
    damping = np.maximum(c("damping"), c("unbending_damping"))
    mech = mechanical_decay_time(c("inertia"), damping, c("stiffness")).max()
    fill = (c("chamber_volume") / (arrays.n * arrays.p_amb * c("conductance"))).max()
    return float(max(6.0 * creep, min(10.0 * mech, 60.0), 10.0 * fill))


def _pump_pressure(
    arrays: PhysicalArrays, targets: np.ndarray, j: int, memory: np.ndarray
) -> tuple[float, list]:
    mine = np.flatnonzero(arrays.pump_of == j)
    p = float(np.mean([static_pressure(arrays, i, targets[i], *memory[i]) for i in mine]))
    return p, [static_angle(arrays, i, p, *memory[i]) for i in mine]


def _check_target(arrays: PhysicalArrays, target) -> np.ndarray:
    tgt = np.asarray(target, dtype=float)
    if tgt.ndim > 1 or (tgt.ndim == 1 and tgt.shape[0] != arrays.n_fingers):
        raise ConfigError(
            f"target: give one angle or one per finger ({arrays.n_fingers}); got shape {tgt.shape}"
        )
    tgt = np.broadcast_to(tgt, (arrays.n_fingers,)).copy()
    for i, (t, tmax) in enumerate(zip(tgt, arrays.col("theta_max"))):
        if not np.isfinite(t) or t < 0 or t > tmax:
            raise ConfigError(
                f"target = {t:.6g} rad (finger {i}): allowed [0, theta_max = {tmax:.6g}]"
            )
    return tgt


def plan_physical_grasp(
    cfg: GripperConfig,
    arrays: PhysicalArrays,
    target,
    speed: float,
    dt: float,
    duration: float | None = None,
    release: bool = False,
    memory=None,
) -> GraspPlan:
    """A grasp command planned with the physical tier's static law.

    Each pump's pressure is the mean of the static pressures of its fingers' targets (for
    fingers with the given strain memory and cyclic softening); a
    syringe runs at ``speed`` to the travel that holds that pressure in the closed air
    (:func:`softtwin.model.pneumatics.equilibrium_travel`); a regulator's set point ramps
    at B speed to it. ``GraspPlan.w_cmd`` holds motor speeds (syringe) or set points in kPa
    (regulator); ``goal`` the travel goals.

    Parameters
    ----------
    cfg : GripperConfig
        The config (pump limits).
    arrays : PhysicalArrays
        Its physical tier.
    target : float or array_like, (F,)
        Target angle, rad.
    speed : float
        Motor speed, rad/s, in (0, max_speed].
    dt : float
        Output step, s.
    duration : float, optional
        Length, s; None: until settled (twice with a release).
    release : bool, optional
        After settling, run back (syringe to zero travel, regulator set point to 0).
    memory : array_like, (F, 2), optional
        Strain memory (rad) and cyclic softening of each finger before the grasp (a used
        gripper, :class:`softtwin.sim.Gripper`); default a fresh gripper.

    Returns
    -------
    GraspPlan

    Raises
    ------
    ConfigError
        If the speed, target or duration is not allowed, or the target needs more than a
        pump's stroke or max_pressure.
    """
    vmax = min(p.max_speed for p in cfg.pumps)
    if not np.isfinite(speed) or speed <= 0 or speed > vmax * (1 + 1e-12):
        raise ConfigError(f"speed = {speed:.6g} rad/s: allowed 0 < speed <= max_speed = {vmax:.6g}")
    speed = float(speed)
    tgt = _check_target(arrays, target)
    c = arrays.col
    n_p = arrays.n_pumps
    mem = np.zeros((arrays.n_fingers, 2)) if memory is None else np.asarray(memory, float)
    travel = np.zeros(n_p)
    p_req = np.zeros(n_p)
    t_move = np.zeros(n_p)
    for j in range(n_p):
        p, angles = _pump_pressure(arrays, tgt, j, mem)
        p_req[j] = p
        if p > c("max_pressure")[j] * (1 + 1e-12):
            raise ConfigError(
                f"target = {tgt[arrays.pump_of == j].mean():.6g} rad needs {p:.4g} kPa on pump "
                f"{j}, above its max_pressure = {c('max_pressure')[j]:.4g} kPa"
            )
        if c("regulator")[j]:
            t_move[j] = p / (c("B")[j] * speed)
            continue
        pn = cfg.physical.pneumatics
        travel[j] = equilibrium_travel(
            p,
            angles,
            pn.syringe_volume,
            pn.dead_volume,
            pn.chamber_volume,
            pn.chamber_growth,
            c("area_lead")[j],
            arrays.p_amb,
            arrays.n,
        )
        if travel[j] > c("stroke")[j] * (1 + 1e-12):
            raise ConfigError(
                f"target = {tgt[arrays.pump_of == j].mean():.6g} rad needs {travel[j]:.4g} rad "
                f"of travel on pump {j}, beyond its stroke = {c('stroke')[j]:.4g} rad"
            )
        load = 1e3 * p * c("area_lead")[j]
        w_slow = c("no_load_speed")[j] * max(1.0 - load / c("stall_torque")[j], 0.0)
        if w_slow <= 0:
            raise ConfigError(
                f"target needs {p:.4g} kPa on pump {j}: the motor stalls there "
                f"(stall_torque = {c('stall_torque')[j]:.4g} N m)"
            )
        t_move[j] = travel[j] / min(speed, w_slow)
    t_stop = float(t_move.max())
    settle = physical_settle_time(arrays)
    t_release = t_stop + settle if release else None
    if duration is None:
        duration = t_stop + settle if not release else 2 * (t_stop + settle)
    elif not np.isfinite(duration) or duration <= 0:
        raise ConfigError(f"duration = {duration}: allowed > 0 s")
    n_steps = int(round(duration / dt))
    if n_steps < 1:
        raise ConfigError(f"duration = {duration} s is shorter than one step dt = {dt} s")
    w = np.full((n_p, n_steps), speed)
    goal = np.broadcast_to(travel[:, None], w.shape).copy()
    if release:
        k0 = int(round(t_release / dt))
        w[:, k0:] = -speed
        goal[:, k0:] = 0.0
    u = _as_setpoints(arrays, w, goal, p_req, dt)
    return GraspPlan(u, goal, travel, tgt, speed, t_stop, t_release)


def _as_setpoints(arrays, w, goal, p_top, dt):
    """Regulator rows of a motor-speed command turned into set points (ramp at B w)."""
    out = w.copy()
    for j in range(arrays.n_pumps):
        if not arrays.col("regulator")[j]:
            continue
        b = arrays.col("B")[j]
        u = np.cumsum(b * w[j] * dt)
        # the ramp cannot pass the top it aims for nor fall below zero
        level = 0.0
        for k in range(u.size):
            level = min(max(level + b * w[j, k] * dt, 0.0), p_top[j])
            u[k] = level
        out[j] = u
    return out


def physical_profile_inputs(arrays: PhysicalArrays, motor_speed, dt: float):
    """Kernel inputs of a motor-speed profile on the physical tier.

    Syringe rows keep the speeds (goals at the stroke ends); regulator rows become set points
    ramping at B w, kept in [0, max_pressure].

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters.
    motor_speed : array_like, (P, T) or (T,) with one pump
        Motor speed, rad/s.
    dt : float
        Step, s.

    Returns
    -------
    u, goal : ndarray, (P, T)
        Commands (rad/s or kPa) and travel goals (rad).

    Raises
    ------
    ConfigError
        If the profile's shape or values are not allowed.
    """
    w = np.asarray(motor_speed, dtype=float)
    if w.ndim == 1 and arrays.n_pumps == 1:
        w = w[None]
    if w.ndim != 2 or w.shape[0] != arrays.n_pumps or w.shape[1] < 1:
        raise ConfigError(
            f"motor_speed: shape (pumps={arrays.n_pumps}, steps >= 1) expected; got {w.shape}"
        )
    if not np.all(np.isfinite(w)):
        raise ConfigError("motor_speed: allowed finite values, rad/s")
    stroke = arrays.col("stroke")
    goal = np.where(w >= 0, stroke[:, None], 0.0)
    return _as_setpoints(arrays, w, goal, arrays.col("max_pressure"), dt), goal
