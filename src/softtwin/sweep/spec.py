"""Sweep specifications: what to vary, which job to run per point, and the points themselves.

A spec is a TOML file::

    base = "paper"                 # a preset name or a config path (relative to the spec file)
    job = "montecarlo"             # montecarlo | grasp | train-q
    seeds = 2                      # seeds 0..n-1 per point, or an explicit list [3, 7]
    points_per_task = 4            # points batched into one task

    [command]                      # command fields fixed for every point
    speed = "2pi"
    samples = 500

    [grid]                         # cartesian product; config fields by dotted path
    "fingers.0.wn" = [1.5, 1.9, 2.3]
    speed = ["pi/3", "2pi"]

    [random]                       # seeded draws, added to every grid point
    draws = 8
    seed = 1
    method = "lhs"                 # uniform (default) | lhs | sobol
    "fingers.1.wn" = [1.5, 2.0]    # low, high

``method`` chooses the design of the random draws: independent uniform draws, a Latin
hypercube or a scrambled Sobol' sequence (:mod:`scipy.stats.qmc`), each seeded from ``seed``.

Every point gets an id that hashes the base config, the job, the command and the point's own
values and seed, so a rerun recognises the points it already has. Values are normalised when
the spec is read (speeds to rad/s, config values to the type of their field), so ``1.9``,
``"1.9"`` and ``19e-1`` are one value; a value or seed given twice, or a sweep of more than
:data:`MAX_POINTS` points, is refused.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from softtwin.checks import finite, parse_speed, whole_number
from softtwin.config import ConfigError, GripperConfig, load_config

__all__ = [
    "COMMAND_FIELDS",
    "JOBS",
    "MAX_POINTS",
    "RANDOM_METHODS",
    "OBJECT_FIELDS",
    "Point",
    "SweepSpec",
    "grasp_inputs",
    "load_spec",
    "point_id",
    "spec_from_dict",
]

#: The jobs a spec may run at each point.
JOBS = ("montecarlo", "grasp", "train-q")

#: The designs of a spec's random draws: independent uniform draws, a Latin hypercube and a
#: scrambled Sobol' sequence.
RANDOM_METHODS = ("uniform", "lhs", "sobol")

#: Largest number of points (values x seeds) of one sweep.
MAX_POINTS = 100_000

#: Command fields a spec may fix or vary, with what each job accepts.
COMMAND_FIELDS = {
    "speed": ("montecarlo", "grasp"),
    "target": ("montecarlo", "grasp"),
    "samples": ("montecarlo", "grasp", "train-q"),
    "duration": ("montecarlo",),
    "episodes": ("train-q",),
    "object": ("grasp",),
    "mass": ("grasp",),
    "radius": ("grasp",),
    "width": ("grasp",),
    "depth": ("grasp",),
    "mu": ("grasp",),
}


class _SpecModel(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    base: str = "paper"
    job: str
    seeds: int | list[int] = 1
    points_per_task: int = Field(default=4, ge=1, le=10_000)
    command: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: dict[str, Any] = Field(default_factory=dict)


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its index, id, seed and the values it sets.

    Parameters
    ----------
    index : int
        Position in the sweep, from 0.
    point_id : str
        Hash of the base config, the job, the command, ``values`` and ``seed``
        (:func:`point_id`), so a rerun recognises the points it already has.
    seed : int
        The seed of the point's job.
    values : dict
        What the point sets: command fields (``speed`` in rad/s, ``mass`` in kg, ...) and
        dotted config paths (``fingers.0.wn``).
    """

    index: int
    point_id: str
    seed: int
    values: dict[str, Any]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: base config, job, fixed command and the list of points.

    Parameters
    ----------
    base : GripperConfig
        The config every point starts from.
    job : str
        One of :data:`JOBS`.
    command : dict
        The command fields fixed for every point (speeds in rad/s).
    varied : tuple of str
        The fields the points vary: the grid's, then the random draws'.
    points : tuple of Point
        Every point, each seed of a set of values being a point of its own.
    points_per_task : int
        Points run together in one task.
    """

    base: GripperConfig
    job: str
    command: dict[str, Any]
    varied: tuple[str, ...]
    points: tuple[Point, ...]
    points_per_task: int

    def payload(self) -> dict[str, Any]:
        """Return the plain data a worker needs to run points.

        Returns
        -------
        dict
            ``base`` (the base config as a dict), ``job`` and ``command``.
        """
        return {"base": self.base.model_dump(), "job": self.job, "command": dict(self.command)}


def _normalise(field: str, value: Any, where: str) -> Any:
    if field == "speed":
        return parse_speed(value, where)
    if field in ("samples", "episodes"):
        return whole_number(value, f"{where}: {field}", low=1)
    if field == "object":
        if value not in ("cylinder", "box"):
            raise ConfigError(f"{where}: object = {value!r}: allowed 'cylinder' or 'box'")
        return value
    return finite(value, f"{where}: {field}")


def _check_field(base: GripperConfig, job: str, field: str, value: Any, where: str) -> Any:
    """Validate one varied or fixed value: a command field of the job or a config path.

    Returns the value normalised: a command field as :func:`_normalise` reads it, a config
    value as the validated config holds it (an int given for a float field becomes a float).
    """
    if field in COMMAND_FIELDS:
        if job not in COMMAND_FIELDS[field]:
            raise ConfigError(f"{where}: {field!r} is not a field of job {job!r}")
        return _normalise(field, value, where)
    try:
        updated = base.with_updates({field: value})
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None
    node: Any = updated.model_dump()
    for part in field.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def _key(value: Any) -> str:
    """A value's identity for duplicate checks: its JSON (1.9 and 1.90 are one value)."""
    return json.dumps(value, sort_keys=True, default=float)


def _no_duplicates(values: list[Any], where: str) -> None:
    seen: dict[str, int] = {}
    for k, v in enumerate(values):
        key = _key(v)
        if key in seen:
            raise ConfigError(
                f"{where}: value {v!r} given twice (items {seen[key]} and {k}, after reading "
                "numbers and speeds); give each value once"
            )
        seen[key] = k


def point_id(base: GripperConfig, job: str, command: dict, values: dict, seed: int) -> str:
    """Return the id of a point: a hash of everything that decides its row.

    Parameters
    ----------
    base : GripperConfig
        The sweep's base config.
    job : str
        One of :data:`JOBS`.
    command : dict
        The command fields fixed for every point.
    values : dict
        The point's own values.
    seed : int
        The point's seed.

    Returns
    -------
    str
        20 hexadecimal digits of a SHA-256 over the JSON of the arguments.
    """
    blob = json.dumps(
        {"base": base.model_dump(), "job": job, "command": command, "values": values, "seed": seed},
        sort_keys=True,
        default=float,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (the TOML format of the module docstring).

    Parameters
    ----------
    path : str or Path
        The spec file; a ``base`` naming a file is read relative to its folder.

    Returns
    -------
    SweepSpec

    Raises
    ------
    ConfigError
        If the file cannot be read, is not TOML, or any field is wrong; the message names the
        file and the field, and nothing has run.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text("utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"sweep spec {path}: cannot be read ({err})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"sweep spec {path}: not valid TOML ({err})") from None
    return spec_from_dict(data, source=str(path), root=path.parent)


def spec_from_dict(data: dict, source: str = "sweep spec", root: Path | None = None) -> SweepSpec:
    """Validate a sweep spec given as a dict (the parsed TOML of :func:`load_spec`).

    Parameters
    ----------
    data : dict
        The spec's keys: ``base``, ``job``, ``seeds``, ``points_per_task``, ``command``,
        ``grid``, ``random``.
    source : str, optional
        Where the spec comes from, named first in every error message.
    root : Path, optional
        The folder a ``base`` naming a config file is read relative to; None: the working
        folder.

    Returns
    -------
    SweepSpec

    Raises
    ------
    ConfigError
        If any field is wrong, naming ``source`` and the field. For a grasp job every point's
        object is also built and placed between its fingers first.
    """
    try:
        raw = _SpecModel.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        msg = "unknown key" if first["type"] == "extra_forbidden" else first["msg"]
        raise ConfigError(f"{source}: {loc}: {msg}") from None
    if raw.job not in JOBS:
        raise ConfigError(f"{source}: job = {raw.job!r}: allowed {', '.join(JOBS)}")
    base_ref = raw.base
    if root is not None and (root / base_ref).exists():
        base_ref = str(root / base_ref)
    base = load_config(base_ref)
    command = {
        k: _check_field(base, raw.job, k, v, f"{source}: command.{k}")
        for k, v in raw.command.items()
    }
    n_seeds = raw.seeds if isinstance(raw.seeds, int) else len(raw.seeds)
    n_draws = raw.random.get("draws", 1) if raw.random else 1
    size = float(max(n_seeds, 1)) * float(n_draws if isinstance(n_draws, int) else 1)
    for values in raw.grid.values():
        size *= max(len(values), 1)
    if size > MAX_POINTS:
        raise ConfigError(
            f"{source}: the grid, draws and seeds give {size:.4g} points; allowed at most "
            f"{MAX_POINTS} per sweep"
        )
    grid: dict[str, list[Any]] = {}
    for key, values in raw.grid.items():
        if len(values) == 0:
            raise ConfigError(f"{source}: grid.{key}: empty list; give at least one value")
        grid[key] = [_check_field(base, raw.job, key, v, f"{source}: grid.{key}") for v in values]
        _no_duplicates(grid[key], f"{source}: grid.{key}")
    draws = _random_draws(raw.random, base, raw.job, source)
    if isinstance(raw.seeds, int):
        seeds = list(range(whole_number(raw.seeds, f"{source}: seeds", low=1)))
    else:
        seeds = [whole_number(s, f"{source}: seeds[{k}]") for k, s in enumerate(raw.seeds)]
    if not seeds:
        raise ConfigError(f"{source}: seeds: give at least one seed")
    _no_duplicates(seeds, f"{source}: seeds")
    if raw.job != "train-q" and "speed" not in command and "speed" not in grid:
        raise ConfigError(f"{source}: speed: job {raw.job!r} needs a speed (command or grid)")
    overlap = set(command) & (set(grid) | set(draws[0] if draws else {}))
    if overlap:
        raise ConfigError(f"{source}: {sorted(overlap)[0]}: both fixed in [command] and varied")
    keys = list(grid)
    combos = [dict(zip(keys, c)) for c in itertools.product(*grid.values())] if keys else [{}]
    values_list = [{**c, **d} for c in combos for d in (draws or [{}])]
    if raw.job == "grasp":
        _check_grasp_points(base, command, values_list, source)
    points = []
    ids: dict[str, int] = {}
    for values in values_list:
        for seed in seeds:
            pid = point_id(base, raw.job, command, values, seed)
            if pid in ids:
                raise ConfigError(
                    f"{source}: points {ids[pid]} and {len(points)} are the same point "
                    f"({values}, seed {seed}); give each point once"
                )
            ids[pid] = len(points)
            points.append(Point(len(points), pid, int(seed), values))
    varied = tuple(keys) + tuple(k for k in (draws[0] if draws else {}) if k not in keys)
    return SweepSpec(base, raw.job, command, varied, tuple(points), raw.points_per_task)


#: The object fields a grasp point may set: mass (kg), radius, width, depth (m), mu.
OBJECT_FIELDS = ("mass", "radius", "width", "depth", "mu")


def grasp_inputs(cfg: GripperConfig, cmd: dict):
    """Return the validated object and task of a grasp point.

    Parameters
    ----------
    cfg : GripperConfig
        The point's config; its ``contact`` section places the fingers.
    cmd : dict
        The point's command: ``object`` ("cylinder" by default), the fields of
        :data:`OBJECT_FIELDS` and optionally ``target`` (rad).

    Returns
    -------
    obj : Cylinder or Box
    task : GraspTask

    Raises
    ------
    ConfigError
        If the object is not valid or does not fit between the config's fingers; the message
        names the field.
    """
    from softtwin.contact.objects import make_object, make_task
    from softtwin.contact.params import contact_arrays

    fields = {k: cmd[k] for k in OBJECT_FIELDS if k in cmd}
    obj = make_object({"kind": cmd.get("object", "cylinder"), **fields})
    task = make_task({"target": cmd["target"]} if "target" in cmd else None)
    contact_arrays(cfg, obj)  # the object must fit between this config's fingers
    return obj, task


def _check_grasp_points(
    base: GripperConfig, command: dict, values_list: list[dict], source: str
) -> None:
    """Every grasp point's object must be valid and fit its config's fingers: checked here, so
    a bad object stops the sweep before any work (one check per distinct object and layout)."""
    seen = set()
    for values in values_list:
        cmd = {**command, **{k: v for k, v in values.items() if k in COMMAND_FIELDS}}
        updates = {k: v for k, v in values.items() if k not in COMMAND_FIELDS}
        geometry = {k: v for k, v in updates.items() if k.startswith("contact.")}
        key = json.dumps(
            [cmd.get(k) for k in ("object", "mass", "radius", "width", "depth", "mu", "target")]
            + sorted(geometry.items())
        )
        if key in seen:
            continue
        seen.add(key)
        cfg = base.with_updates(geometry) if geometry else base
        try:
            grasp_inputs(cfg, cmd)
        except ConfigError as err:
            where = ", ".join(f"{k} = {v}" for k, v in values.items()) or "every point"
            raise ConfigError(f"{source}: grasp point ({where}): {err}") from None


def _random_draws(section: dict, base: GripperConfig, job: str, source: str) -> list[dict]:
    if not section:
        return []
    section = dict(section)
    n = section.pop("draws", None)
    seed = whole_number(section.pop("seed", 0), f"{source}: random.seed")
    n = whole_number(n, f"{source}: random.draws", low=1)
    method = section.pop("method", "uniform")
    if method not in RANDOM_METHODS:
        raise ConfigError(
            f"{source}: random.method = {method!r}: allowed "
            + ", ".join(repr(m) for m in RANDOM_METHODS)
        )
    if not section:
        raise ConfigError(f"{source}: random: name at least one field with [low, high]")
    ranges = {}
    for key, bounds in section.items():
        ok = (
            isinstance(bounds, list)
            and len(bounds) == 2
            and all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in bounds)
        )
        if not ok or bounds[1] < bounds[0]:
            raise ConfigError(f"{source}: random.{key} = {bounds!r}: give [low, high], low <= high")
        _check_field(base, job, key, float(bounds[0]), f"{source}: random.{key}")
        ranges[key] = (float(bounds[0]), float(bounds[1]))
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    if method == "uniform":
        rows = [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()} for _ in range(n)]
    else:
        unit = _qmc_unit(method, n, len(ranges), rng, source)
        lo = np.array([b[0] for b in ranges.values()])
        hi = np.array([b[1] for b in ranges.values()])
        values = lo + (hi - lo) * unit
        rows = [{k: float(v) for k, v in zip(ranges, row)} for row in values]
    draws = []
    for d in rows:
        for k, v in d.items():
            _check_field(base, job, k, v, f"{source}: random.{k}")
        draws.append(d)
    return draws


def _qmc_unit(method: str, n: int, dims: int, rng: np.random.Generator, source: str) -> np.ndarray:
    """n points of a quasi-Monte Carlo design in [0, 1)^dims, (n, dims)."""
    from scipy.stats import qmc  # scipy.stats is slow to import; only these designs need it

    cls = qmc.LatinHypercube if method == "lhs" else qmc.Sobol
    try:
        engine = cls(dims, rng=rng)
    except TypeError:  # scipy < 1.15 calls the generator argument seed
        engine = cls(dims, seed=rng)
    if method == "lhs":
        return engine.random(n)
    if n & (n - 1):
        warnings.warn(
            f"{source}: random.draws = {n}: Sobol' points keep their balance properties only "
            f"for a power of 2 draws (e.g. {1 << (n - 1).bit_length()})",
            UserWarning,
            stacklevel=4,
        )
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message=".*balance properties of Sobol", category=UserWarning
        )
        return engine.random(n)
