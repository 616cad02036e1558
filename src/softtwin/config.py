"""Gripper configuration: pydantic models, validation and preset loading.

A config describes one gripper: its pumps, its fingers (each wired to exactly one pump), the
speed-dependent uncertainty table and the softening law. Units are SI except pressure, which is
in kPa, and motor travel, which is in radians of the motor shaft.

Configs are read from TOML (a preset name shipped in ``softtwin/presets`` or a file path),
validated here, and turned into plain arrays (:class:`softtwin.model.params.GripperArrays`) for
the numerical core. Unknown keys are errors, never ignored.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from types import UnionType
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

__all__ = [
    "ConfigError",
    "PumpConfig",
    "FingerConfig",
    "UncertaintyConfig",
    "SofteningConfig",
    "SensorsConfig",
    "FingerPlacement",
    "ContactConfig",
    "GripperConfig",
    "PneumaticsConfig",
    "MechanicsConfig",
    "MaterialConfig",
    "PhysicalUncertaintyConfig",
    "PhysicalConfig",
    "load_config",
    "list_presets",
]


class ConfigError(ValueError):
    """A configuration or argument is invalid; the message names the field and what is allowed."""


#: Largest config file read, bytes.
MAX_CONFIG_BYTES = 1 << 20


class _Model(BaseModel):
    """Base of every config block: unknown keys, NaN and infinity refused, no type coercion of
    strings or booleans into numbers (ints into float fields stay allowed: TOML writes ``2``)."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )

    @field_validator("*", mode="before")
    @classmethod
    def _no_coercion(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if field is not None and _numeric(field.annotation):
            bad = _coerced(value)
            if bad is not None:
                raise ValueError(f"expected a number, not a {type(bad).__name__}")
        return value


def _numeric(annotation: Any) -> bool:
    """True for a float or int annotation, or a list, tuple or optional of them."""
    if annotation in (float, int):
        return True
    origin = get_origin(annotation)
    if origin is Literal:
        return all(isinstance(a, int) and not isinstance(a, bool) for a in get_args(annotation))
    if origin in (list, tuple, Union, UnionType):
        return any(_numeric(a) for a in get_args(annotation) if a is not type(None))
    return False


def _coerced(value: Any) -> Any:
    """The first string or boolean in ``value`` (a number or a list of them), else None."""
    if isinstance(value, (str, bool, bytes)):
        return value
    if isinstance(value, (list, tuple)):
        return next((v for v in value if isinstance(v, (str, bool, bytes))), None)
    return None


class PumpConfig(_Model):
    """One pressure source: the paper's syringe or a pressure regulator.

    ``source = "syringe"`` (default, paper eq. 3): motor speed w in, dp/dt = B * w.
    ``source = "regulator"``: a pressure set point u in (kPa); the pressure follows it as a first
    order lag with a rate limit, dp/dt = clip((u - p) / tau, -rate_limit, rate_limit). The
    syringe fields still bound the regulator: ``max_pressure`` caps the set point, and
    ``B * max_speed`` is the slew a speed command maps to where an interface speaks motor speed.
    """

    source: Literal["syringe", "regulator"] = Field(
        default="syringe", description="what drives the pressure: a syringe or a regulator"
    )
    tau: float = Field(
        default=0.0, ge=0, le=100.0, description="regulator lag time constant, s (0: no lag)"
    )
    rate_limit: float = Field(
        default=0.0,
        ge=0,
        le=1e6,
        description="regulator pressure slew limit, kPa/s (0: no limit)",
    )
    B: float = Field(gt=0, le=1e4, description="pressure gain, kPa per rad of motor travel")
    max_speed: float = Field(gt=0, le=1e3, description="largest motor speed magnitude, rad/s")
    max_pressure: float = Field(gt=0, le=1e4, description="largest pressure the pump holds, kPa")
    stroke: float = Field(
        gt=0, le=1e4, description="motor travel available, rad (travel kept in [0, stroke])"
    )
    tau_leak: float = Field(
        default=0.0,
        ge=0,
        le=1e15,
        description="leak time constant, s; 0 disables the leak (default), else at least 1e-3",
    )

    @model_validator(mode="after")
    def _leak(self) -> PumpConfig:
        if 0 < self.tau_leak < 1e-3:
            raise ValueError(f"tau_leak = {self.tau_leak}: allowed 0 (no leak) or 1e-3..1e15 s")
        return self


class FingerConfig(_Model):
    """One soft bending finger (paper eqs. 1-2), in the identifiable form.

    Give either ``wn`` (rad/s) or all of ``E`` (Pa), ``I`` (m^4), ``L`` (m) with ``M_eq``; in
    the second form wn = sqrt(2 E I / L^2 / M_eq).
    """

    pump: int = Field(ge=0, description="index of the pump that inflates this finger")
    pump: int = Field(ge=0, le=1000, description="index of the pump that inflates this finger")
    wn: float | None = Field(
        default=None, gt=0, le=1e3, description="nominal natural frequency, rad/s"
    )
    E: float | None = Field(default=None, ge=1e2, le=1e12, description="Young's modulus, Pa")
    I: float | None = Field(  # noqa: E741
        default=None, ge=1e-20, le=1.0, description="second moment of area, m^4"
    )
    L: float | None = Field(default=None, ge=1e-4, le=10.0, description="finger length, m")
    M_eq: float | None = Field(
        default=None, ge=1e-12, le=1e3, description="equivalent mass (inertia), kg m^2"
    )
    zeta_load: float = Field(gt=0, le=100.0, description="damping ratio while the pump inflates")
    zeta_unload: float = Field(gt=0, le=100.0, description="damping ratio while the pump deflates")
    G: float = Field(
        gt=0, le=100.0, description="static pressure-to-angle gain of the nominal finger, rad/kPa"
    )
    theta_max: float = Field(gt=0, le=2 * math.pi, description="upper hard stop, rad")
    k2: float = Field(
        default=0.0, ge=-100.0, le=100.0, description="quadratic stiffening coefficient, 1/rad"
    )
    k3: float = Field(
        default=0.0, ge=0, le=1e3, description="cubic stiffening coefficient, 1/rad^2"
    )
    spread_scale: float = Field(
        default=1.0,
        ge=0,
        le=100.0,
        description="per-finger multiplier c_i of the uncertainty spreads",
    )

    @model_validator(mode="after")
    def _one_stiffness_form(self) -> FingerConfig:
        geometric = [self.E, self.I, self.L]
        if self.wn is not None and any(v is not None for v in geometric):
            raise ValueError("give either wn or (E, I, L, M_eq), not both")
        if self.wn is None:
            if any(v is None for v in geometric) or self.M_eq is None:
                raise ValueError("wn is missing: give wn (rad/s) or all of E, I, L and M_eq")
            if not 0 < self.resolved_wn <= 1e3:
                raise ValueError(
                    f"E, I, L and M_eq give wn = {self.resolved_wn:.6g} rad/s; allowed 0..1e3"
                )
        # f(theta) = theta (1 + k2 theta + k3 theta^2) must keep a positive slope on [0, theta_max]
        slope_min = min(
            1 + 2 * self.k2 * t + 3 * self.k3 * t * t
            for t in (0.0, self.theta_max, _vertex(self.k2, self.k3, self.theta_max))
        )
        if slope_min <= 0:
            raise ValueError(
                f"k2={self.k2}, k3={self.k3} make the stiffness curve f(theta) lose its positive "
                f"slope inside [0, theta_max]; allowed: 1 + 2 k2 theta + 3 k3 theta^2 > 0 there"
            )
        return self

    def slope_max(self) -> float:
        """Largest slope of the stiffness curve f on [0, theta_max], 1 (1 for a linear finger).

        Returns
        -------
        float
            max of 1 + 2 k2 theta + 3 k3 theta^2 there (a convex curve: at an end).
        """
        t = self.theta_max
        return max(1.0, 1 + 2 * self.k2 * t + 3 * self.k3 * t * t)

    @property
    def resolved_wn(self) -> float:
        """Natural frequency used by the model, rad/s."""
        if self.wn is not None:
            return float(self.wn)
        assert self.E is not None and self.I is not None and self.L is not None
        assert self.M_eq is not None
        k_n = 2.0 * self.E * self.I / self.L**2
        return math.sqrt(k_n / self.M_eq)


#: Largest step x rate RK4 takes stably: its region reaches 2.78 on the negative real axis
#: and 2.83 on the imaginary axis; 2.5 keeps a margin for the directions in between.
RK4_LIMIT = 2.5


def _vertex(k2: float, k3: float, theta_max: float) -> float:
    """Where the slope of f has its minimum inside [0, theta_max] (or 0)."""
    if k3 > 0:
        return min(max(-k2 / (3 * k3), 0.0), theta_max)
    return 0.0


class UncertaintyConfig(_Model):
    """Speed-to-spread table of the Monte Carlo model (paper eqs. 4-5).

    Piecewise-linear in speed inside the table, linear extrapolation below the first speed
    (never below 0), constant above the last.
    """

    speeds: list[float] = Field(
        min_length=1, max_length=1000, description="motor speeds, rad/s, increasing, <= 1e3"
    )
    sigma_zeta: list[float] = Field(
        min_length=1, max_length=1000, description="spread of zeta at each speed, 0..10"
    )
    sigma_wn: list[float] = Field(
        min_length=1, max_length=1000, description="spread of wn at each speed, rad/s, 0..1e3"
    )
    sigma_gain: float = Field(
        default=0.0,
        ge=0,
        le=1.0,
        description="relative spread of the static gain G between sessions (one draw per "
        "sample, shared by a pump's fingers), fraction; 0: none (the paper)",
    )

    @model_validator(mode="after")
    def _table(self) -> UncertaintyConfig:
        n = len(self.speeds)
        if len(self.sigma_zeta) != n or len(self.sigma_wn) != n:
            raise ValueError(
                f"speeds, sigma_zeta and sigma_wn must have the same length; got "
                f"{n}, {len(self.sigma_zeta)}, {len(self.sigma_wn)}"
            )
        if any(b <= a for a, b in zip(self.speeds, self.speeds[1:])):
            raise ValueError(f"speeds must be strictly increasing; got {self.speeds}")
        if self.speeds[0] <= 0 or self.speeds[-1] > 1e3:
            raise ValueError(f"speeds must lie in (0, 1e3] rad/s; got {self.speeds}")
        for name, high in (("sigma_zeta", 10.0), ("sigma_wn", 1e3)):
            if any(v < 0 or v > high for v in getattr(self, name)):
                raise ValueError(f"{name} must lie in [0, {high:g}]; got {getattr(self, name)}")
        return self


class SensorsConfig(_Model):
    """What the gripper's sensors report (applied to every output and observation).

    The reported angle is the true angle ``angle_delay`` seconds earlier plus noise; the reported
    pressure is ``pressure_gain * p + pressure_offset`` plus noise. Defaults are ideal sensors,
    which leave every output equal to the state.
    """

    angle_delay: float = Field(default=0.0, ge=0, le=10.0, description="angle sensor delay, s")
    angle_noise: float = Field(
        default=0.0, ge=0, le=1.0, description="angle sensor noise, standard deviation, rad"
    )
    pressure_offset: float = Field(
        default=0.0, ge=-1000.0, le=1000.0, description="pressure sensor offset, kPa"
    )
    pressure_gain: float = Field(
        default=1.0, gt=0, le=10.0, description="pressure sensor gain, reported kPa per kPa"
    )
    pressure_noise: float = Field(
        default=0.0, ge=0, le=1000.0, description="pressure sensor noise, standard deviation, kPa"
    )

    @property
    def ideal(self) -> bool:
        """True when the sensors report the state unchanged."""
        return self == SensorsConfig()


class SofteningConfig(_Model):
    """Cycle-by-cycle softening (Mullins effect): s(N) = 1 - d_inf (1 - exp(-N / N_c))."""

    d_inf: float = Field(default=0.0, ge=0, lt=1, description="asymptotic stiffness loss, fraction")
    N_c: float = Field(default=20.0, ge=1e-3, le=1e9, description="cycles to reach 63% of the loss")
    tau_rec: float = Field(
        default=0.0,
        ge=0,
        le=1e12,
        description="recovery time constant at rest, s; 0 disables recovery",
    )
    cycle_threshold: float = Field(
        default=0.2,
        gt=0,
        le=2 * math.pi,
        description="angle a finger must rise above, rad; a cycle completes when it falls back "
        "below half of it",
    )


class FingerPlacement(_Model):
    """Where one finger sits in the grasp plane of the contact model (docs/contact.md)."""

    base: tuple[float, float] = Field(description="base point (x, y) in the grasp plane, m")
    direction: float = Field(
        ge=-2 * math.pi, le=2 * math.pi, description="angle of the straight finger from +x, rad"
    )
    bend: Literal[-1, 1] = Field(description="side it curls to: +1 counter-clockwise, -1 clockwise")

    @model_validator(mode="after")
    def _finite(self) -> FingerPlacement:
        if not all(math.isfinite(v) and abs(v) <= 10.0 for v in self.base):
            raise ValueError(f"base = {self.base}: allowed finite coordinates in [-10, 10] m")
        return self


def _si(default: float, description: str, **limits) -> Any:
    return Field(default=default, allow_inf_nan=False, description=description, **limits)


class ContactConfig(_Model):
    """Finger geometry and surface of the planar contact model (docs/contact.md).

    Without ``layout`` the fingers alternate between two opposed bases: even fingers at
    (-spacing/2, 0) curling clockwise, odd fingers at (+spacing/2, 0) curling counter-clockwise,
    both pointing along +y splayed outwards by ``splay``. Objects stay on the +y side of the
    palm, the line y = ``palm_y``.
    """

    length: float = _si(0.1, "finger length L, m", gt=0, le=1.0)
    radius: float = _si(0.008, "finger half-thickness, m", gt=0, le=0.1)
    modulus: float = _si(0.5e6, "Young's modulus of the finger's surface, Pa", gt=0, le=1e12)
    poisson: float = _si(0.49, "Poisson ratio of the finger", ge=0, le=0.5)
    damping: float = _si(1.0, "Hunt-Crossley damping factor alpha, s/m", ge=0, le=1e3)
    slip_velocity: float = _si(
        1e-5, "regularisation velocity eps of Coulomb friction, m/s", gt=0, le=1.0
    )
    inertia: float = _si(
        0.01,
        "finger inertia about its base, kg m^2: sets the torque J wn^2 per rad of the "
        "finger equation (0.01: about E I / L of a 0.5 MPa, 20 x 16 mm, 0.1 m finger)",
        gt=0,
        le=1e3,
    )
    spacing: float = _si(0.09, "distance between the two default bases, m", gt=0, le=10.0)
    splay: float = _si(
        0.0, "outward tilt of the default fingers, rad", ge=-math.pi / 2, le=math.pi / 2
    )
    layout: list[FingerPlacement] | None = Field(
        default=None, description="one placement per finger (default: two opposed bases)"
    )
    palm_y: float | None = _si(
        0.0, "the palm is the line y = palm_y, m; None: no palm", ge=-10.0, le=10.0
    )

    @model_validator(mode="after")
    def _thin(self) -> ContactConfig:
        if self.radius >= self.length:
            raise ValueError(f"radius = {self.radius} m must be below length = {self.length} m")
        return self


class GripperConfig(_Model):
    """A whole gripper: pumps, fingers, uncertainty, softening and simulation defaults."""

    name: str = Field(default="custom", max_length=200)
    description: str = Field(default="", max_length=10_000)
    pumps: list[PumpConfig] = Field(min_length=1, max_length=1000)
    fingers: list[FingerConfig] = Field(min_length=1, max_length=1000)
    uncertainty: UncertaintyConfig
    softening: SofteningConfig = SofteningConfig()
    sensors: SensorsConfig = SensorsConfig()
    contact: ContactConfig = ContactConfig()
    physical: PhysicalConfig | None = Field(
        default=None, description="the physical tier (docs/model.md); None: the paper tier"
    )
    default_target: float = Field(
        default=1.0, ge=0, le=2 * math.pi, description="default grasp target, rad"
    )
    dt: float = Field(default=0.01, gt=0, le=0.1, description="default output step, s")
    substeps: int = Field(default=2, ge=1, le=1000, description="integrator substeps per step")

    @model_validator(mode="after")
    def _wiring(self) -> GripperConfig:
        n_pumps = len(self.pumps)
        for i, f in enumerate(self.fingers):
            if f.pump >= n_pumps:
                raise ValueError(
                    f"fingers.{i}.pump = {f.pump} names no pump; allowed: 0..{n_pumps - 1}"
                )
        for j in range(n_pumps):
            if not any(f.pump == j for f in self.fingers):
                raise ValueError(f"pumps.{j} drives no finger; every pump needs at least one")
        layout = self.contact.layout
        if layout is not None and len(layout) != len(self.fingers):
            raise ValueError(
                f"contact.layout has {len(layout)} entries; "
                f"give one per finger ({len(self.fingers)})"
            )
        h = self.dt / self.substeps
        for i in range(len(self.fingers)):
            rate = self.fastest_rate(i)
            if h * rate > RK4_LIMIT:
                raise ValueError(
                    f"fingers.{i}: stiffness and damping give a fastest rate of {rate:.4g} 1/s, "
                    f"too fast for the step dt / substeps = {h:.4g} s; allowed "
                    f"(dt / substeps) x rate <= {RK4_LIMIT} (RK4 stability): lower wn, k2, k3, "
                    "zeta or dt, or raise substeps"
                )
        return self

    def fastest_rate(self, finger: int) -> float:
        """Largest eigenvalue magnitude of a finger's linearised equation, 1/s.

        theta'' + 2 zeta wn theta' + wn^2 f'(theta) theta has rates of magnitude wn sqrt(f')
        when underdamped and up to about 2 zeta wn when overdamped; wn and zeta are taken six
        spreads above nominal (the largest the Monte Carlo draws reach in practice), f' at its
        largest on [0, theta_max].

        Parameters
        ----------
        finger : int
            Index of the finger.

        Returns
        -------
        float
            The rate, 1/s; RK4 stays stable while (dt / substeps) x rate <= :data:`RK4_LIMIT`.
        """
        f = self.fingers[finger]
        u = self.uncertainty
        wn = f.resolved_wn + 6.0 * f.spread_scale * max(u.sigma_wn)
        zeta = max(f.zeta_load, f.zeta_unload) + 6.0 * f.spread_scale * max(u.sigma_zeta)
        omega = wn * math.sqrt(f.slope_max())
        z = zeta * wn / omega
        return omega * (z + math.sqrt(z * z - 1.0) if z > 1.0 else 1.0)

    @property
    def n_fingers(self) -> int:
        """Number of fingers."""
        return len(self.fingers)

    @property
    def n_pumps(self) -> int:
        """Number of pumps."""
        return len(self.pumps)

    def with_updates(self, updates: dict[str, Any]) -> GripperConfig:
        """Return a new validated config with some values changed.

        Parameters
        ----------
        updates : dict of str to object
            New values by dotted path, list items by index: ``{"fingers.0.wn": 2.0}`` (in the
            field's unit, here rad/s).

        Returns
        -------
        GripperConfig

        Raises
        ------
        ConfigError
            If a path names no field, an index is out of range, or a new value is invalid.
        """
        data = self.model_dump()
        for path, value in updates.items():
            _set_path(data, path, value)
        return _validate(data, source=f"{self.name} (updated)")


def _set_path(data: dict[str, Any], path: str, value: Any) -> None:
    parts = path.split(".")
    node: Any = data
    for k, part in enumerate(parts[:-1]):
        node = _child(node, part, ".".join(parts[: k + 1]))
    last = parts[-1]
    if isinstance(node, list):
        idx = _index(node, last, path)
        node[idx] = value
    elif isinstance(node, dict) and last in node:
        node[last] = value
    else:
        raise ConfigError(f"{path}: unknown config field")


def _child(node: Any, part: str, where: str) -> Any:
    if isinstance(node, list):
        return node[_index(node, part, where)]
    if isinstance(node, dict) and part in node:
        return node[part]
    raise ConfigError(f"{where}: unknown config field")


def _index(node: list[Any], part: str, where: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise ConfigError(f"{where}: index must be 0..{len(node) - 1}")
    return int(part)


def _format_validation(err: ValidationError, source: str) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "<root>"
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        msg = "unknown key (not part of the config schema)"
    value = first.get("input")
    shown = "" if first["type"] in ("extra_forbidden", "missing") else f" (got {value!r})"
    if isinstance(value, dict) or len(shown) > 120:  # a whole block: the message says enough
        shown = ""
    more = f" [+{len(err.errors()) - 1} more]" if len(err.errors()) > 1 else ""
    return f"{source}: {loc}: {msg}{shown}{more}"


def _validate(data: dict[str, Any], source: str) -> GripperConfig:
    try:
        return GripperConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_validation(err, source)) from None
    except RecursionError:
        raise ConfigError(f"{source}: tables or arrays nested too deeply") from None


def list_presets() -> list[str]:
    """Return the names of the presets shipped with the package, sorted.

    Returns
    -------
    list of str
        Names that :func:`load_config` takes, such as ``"paper"``.
    """
    files = resources.files("softtwin.presets").iterdir()
    return sorted(p.name[:-5] for p in files if p.name.endswith(".toml"))


def load_config(source: str | Path | GripperConfig) -> GripperConfig:
    """Load and validate a gripper config.

    Parameters
    ----------
    source : str, Path or GripperConfig
        A preset name (see :func:`list_presets`), a path to a ``.toml`` file, or an already
        validated :class:`GripperConfig` (returned as is).

    Returns
    -------
    GripperConfig

    Raises
    ------
    ConfigError
        If the preset is unknown, the file cannot be read or parsed, or a value is invalid;
        the message names the source, the field (``fingers.0.zeta_load``) and what is allowed.

    Examples
    --------
    >>> load_config("paper").n_fingers
    2
    """
    if isinstance(source, GripperConfig):
        return source
    text: str
    name = str(source)
    path = Path(name)
    if name in list_presets():
        text = resources.files("softtwin.presets").joinpath(f"{name}.toml").read_text("utf-8")
    elif path.suffix == ".toml" or path.exists():
        try:
            size = path.stat().st_size
            if size > MAX_CONFIG_BYTES:
                raise ConfigError(
                    f"config file {name}: {size} bytes; allowed at most {MAX_CONFIG_BYTES}"
                )
            text = path.read_text("utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"config file {name}: cannot be read ({err})") from None
    else:
        raise ConfigError(
            f"config {name!r}: not a preset ({', '.join(list_presets())}) nor a .toml file"
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config {name}: not valid TOML ({err})") from None
    except RecursionError:
        raise ConfigError(f"config {name}: tables or arrays nested too deeply") from None
    return _validate(data, source=name)


# --- physical tier (docs/model.md, "Physical tier") -------------------------------------------


class PneumaticsConfig(_Model):
    """Air path of the physical tier: syringe, tube, one chamber per finger, restrictions, leak.

    Every volume holds polytropic air (p_abs proportional to density^n). The syringe's line
    volume is ``syringe_volume + dead_volume - piston_area * lead * travel``; a finger's chamber
    volume is ``chamber_volume + chamber_growth * theta``. Flows are mass flows expressed as
    volume of ambient air per second.
    """

    piston_area: float = _si(5.6e-4, "syringe piston area, m^2", gt=0, le=1e-2)
    lead: float = _si(1.273e-3, "piston travel per rad of motor, m/rad", gt=0, le=0.1)
    syringe_volume: float = _si(20e-6, "air in the syringe at zero travel, m^3", gt=0, le=1e-2)
    dead_volume: float = _si(1e-6, "tube and fitting volume of the shared line, m^3", ge=0, le=1e-2)
    chamber_volume: float = _si(1.5e-6, "chamber volume of a straight finger, m^3", gt=0, le=1e-2)
    chamber_growth: float = _si(
        1.5e-6, "chamber volume added per rad of bend, m^3/rad", ge=0, le=1e-2
    )
    polytropic_index: float = _si(
        1.2, "polytropic index n: 1 isothermal .. 1.4 adiabatic", ge=1.0, le=1.4
    )
    ambient_pressure: float = _si(101.325, "ambient (absolute) pressure, kPa", gt=10, le=1000)
    conductance: float = _si(
        2.2e-7,
        "flow conductance of each finger's restriction from the shared line, m^3 of ambient "
        "air per s per kPa",
        gt=0,
        le=1e-4,
    )
    leak_conductance: float = _si(
        0.0, "leak conductance of each chamber to ambient, m^3/(s kPa); 0: no leak", ge=0, le=1e-4
    )
    stall_torque: float = _si(
        0.2, "motor torque at zero speed (linear torque-speed curve), N m", gt=0, le=100.0
    )
    no_load_speed: float = _si(8.0, "motor speed at zero load torque, rad/s", gt=0, le=1000.0)


class MechanicsConfig(_Model):
    """Finger mechanics of the physical tier: real inertia, separate from the torque scale.

    J theta'' = torque_per_kpa * p_chamber - (material torque) - c(theta') theta', with
    c = damping while theta' >= 0 (bending or at rest) and unbending_damping while theta' < 0.
    """

    inertia: float = _si(1.17e-4, "finger inertia about its base, kg m^2", gt=0, le=1.0)
    torque_per_kpa: float = _si(
        3.2e-4, "bending torque per kPa of chamber pressure, N m/kPa", gt=0, le=1.0
    )
    stiffness: float = _si(0.022, "long-term elastic bending stiffness, N m/rad", gt=0, le=100.0)
    damping: float = _si(1.2e-3, "structural viscous damping, N m s/rad", ge=0, le=100.0)
    unbending_damping: float | None = Field(
        default=None,
        ge=0,
        le=100.0,
        allow_inf_nan=False,
        description="structural viscous damping while the finger unbends (theta' < 0), "
        "N m s/rad; absent: equal to damping",
    )


class MaterialConfig(_Model):
    """Elastomer of the physical tier: Bouc-Wen hysteresis, a Maxwell branch and Mullins damage.

    Hysteretic torque ``k_h z`` with z' = w - (beta |w| z + gamma w |z|), beta = share / z_y,
    gamma = (1 - share) / z_y (rate independent); viscoelastic torque ``k_v (theta - theta_v)``
    with theta_v' = (theta - theta_v) / tau_v; every material torque scaled by the Mullins
    factor s = 1 - d_first (1 - exp(-m / theta_s)) - f, m the strain memory (the largest angle
    reached, followed with ``memory_time``), f the cyclic part grown by angle travel.
    """

    hysteresis_stiffness: float = _si(
        0.004, "Bouc-Wen torque per rad of the hysteretic variable z, N m/rad", ge=0, le=100.0
    )
    yield_angle: float = _si(
        0.1, "saturation value z_y of the hysteretic variable, rad", ge=1e-3, le=10.0
    )
    hysteresis_share: float = _si(
        0.5, "beta / (beta + gamma) of the Bouc-Wen element, fraction", ge=0, le=1.0
    )
    viscous_stiffness: float = _si(
        0.006, "stiffness of the Maxwell (viscoelastic) branch, N m/rad", ge=0, le=100.0
    )
    viscous_time: float = _si(
        2.0, "relaxation time tau_v of the Maxwell branch, s", ge=1e-4, le=1e4
    )
    mullins_first: float = _si(
        0.15, "softening reached on the first loading to large strain, fraction", ge=0, lt=0.9
    )
    mullins_strain: float = _si(
        1.0, "strain scale theta_s of the Mullins softening, rad", gt=0, le=10.0
    )
    mullins_cyclic: float = _si(
        0.01, "further softening from repeated cycles at large strain, fraction", ge=0, lt=0.5
    )
    mullins_travel: float = _si(
        20.0, "angle travel over which the cyclic part builds up, rad", gt=0, le=1e6
    )
    memory_time: float = _si(
        0.02, "time constant of the strain memory following a new maximum, s", ge=1e-4, le=10.0
    )
    recovery_time: float = _si(
        0.0,
        "recovery time constant of the softening below the memory, s; 0: none",
        ge=0,
        le=1e12,
    )

    @model_validator(mode="after")
    def _softening_bound(self) -> MaterialConfig:
        if self.mullins_first + self.mullins_cyclic >= 0.9:
            raise ValueError(
                f"mullins_first + mullins_cyclic = {self.mullins_first + self.mullins_cyclic}: "
                "allowed below 0.9 (the stiffness must stay positive)"
            )
        return self


class PhysicalUncertaintyConfig(_Model):
    """Per-trial spread of the physical tier, keyed to the loading motion.

    Each pump keeps a rate memory r (rad/s): r' = |w| (|w| - r) / travel_memory, the motor-
    speed average over the last ``travel_memory`` rad of travel, unchanged at rest. Sample k's
    stiffness scale is 1 + sigma_stiffness(r) xi_1 and its damping scale 1 + sigma_damping(r)
    xi_2 (xi standard normal, as the paper tier's draws). The table is read as the paper's:
    linear inside, extrapolated below its first speed (never below 0), constant above.
    """

    speeds: list[float] = Field(min_length=1, description="motor speeds, rad/s, increasing")
    sigma_stiffness: list[float] = Field(
        min_length=1, description="relative spread of the material stiffness at each speed"
    )
    sigma_damping: list[float] = Field(
        min_length=1, description="relative spread of the structural damping at each speed"
    )
    travel_memory: float = _si(
        2.0, "motor travel over which the rate memory averages, rad", ge=0.1, le=1e4
    )

    @model_validator(mode="after")
    def _table(self) -> PhysicalUncertaintyConfig:
        n = len(self.speeds)
        if len(self.sigma_stiffness) != n or len(self.sigma_damping) != n:
            raise ValueError(
                f"speeds, sigma_stiffness and sigma_damping must have the same length; got "
                f"{n}, {len(self.sigma_stiffness)}, {len(self.sigma_damping)}"
            )
        values = [*self.speeds, *self.sigma_stiffness, *self.sigma_damping]
        if not all(math.isfinite(v) for v in values):
            raise ValueError("the uncertainty table must hold finite numbers")
        if any(b <= a for a, b in zip(self.speeds, self.speeds[1:])) or self.speeds[0] <= 0:
            raise ValueError(f"speeds must be > 0 and strictly increasing; got {self.speeds}")
        if any(v < 0 or v >= 0.5 for v in [*self.sigma_stiffness, *self.sigma_damping]):
            raise ValueError("sigma_stiffness and sigma_damping must lie in [0, 0.5)")
        return self


class PhysicalConfig(_Model):
    """The physical tier: air, finger mechanics, elastomer and motion-keyed spread.

    Present in a config, it replaces the paper tier's fingers-and-pump equations in
    :func:`softtwin.sim.simulate` and :func:`softtwin.sim.monte_carlo`; the fingers' ``pump``,
    ``theta_max`` and the pumps' ``source``, ``max_speed``, ``max_pressure``, ``stroke``,
    ``tau`` and ``rate_limit`` keep their meaning.
    """

    pneumatics: PneumaticsConfig = PneumaticsConfig()
    mechanics: MechanicsConfig = MechanicsConfig()
    material: MaterialConfig = MaterialConfig()
    uncertainty: PhysicalUncertaintyConfig
