"""Bad configs and oversized requests: NaN, infinity, strings and booleans refused in every
numeric field, every field bounded, extreme legal values giving finite runs, the leak's no-leak
limit, the RK4 stability bound, deep nesting, and work refused before it starts."""

from __future__ import annotations

import json
import math
import re
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import softtwin.config as config_module
from softtwin import sim
from softtwin.checks import MAX_STEPS, MAX_WORK
from softtwin.cli import main
from softtwin.config import RK4_LIMIT, ConfigError, GripperConfig, load_config

PAPER = load_config("paper")


def numeric_paths(data, prefix=""):
    """Dotted paths of every numeric leaf (ints and floats, not booleans) of a config dump."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from numeric_paths(v, f"{prefix}{k}.")
    elif isinstance(data, (list, tuple)):
        if data and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in data):
            yield prefix[:-1]  # a list of numbers: set as a whole
        else:
            for k, v in enumerate(data):
                yield from numeric_paths(v, f"{prefix}{k}.")
    elif isinstance(data, (int, float)) and not isinstance(data, bool):
        yield prefix[:-1]


def value_at(cfg: GripperConfig, path: str):
    node = cfg.model_dump()
    for part in path.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


PATHS = sorted(set(numeric_paths(PAPER.model_dump())))


def like(path, value):
    """``value`` in the shape of the field at ``path`` (a list field gets a list)."""
    old = value_at(PAPER, path)
    return [value] * len(old) if isinstance(old, list) else value


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.5", True])
@pytest.mark.parametrize("path", PATHS)
def test_every_numeric_field_refuses_non_finite_and_coerced_values(path, bad):
    with pytest.raises(ConfigError, match=path.split(".")[-1]):
        PAPER.with_updates({path: like(path, bad)})


def _numeric(annotation) -> bool:
    if annotation in (float, int):
        return True
    return any(_numeric(a) for a in typing.get_args(annotation) if a is not type(None))


def _bounds(field) -> tuple[float | None, float | None, bool, bool]:
    low = high = None
    low_open = high_open = False
    for m in field.metadata:
        for name in ("ge", "gt", "le", "lt"):
            if getattr(m, name, None) is not None:
                v = float(getattr(m, name))
                if name in ("ge", "gt"):
                    low, low_open = v, name == "gt"
                else:
                    high, high_open = v, name == "lt"
    return low, high, low_open, high_open


#: Numeric fields bounded by their block's validator instead of the field's limits.
BOUNDED_BY_VALIDATOR = {
    ("UncertaintyConfig", "speeds"),
    ("UncertaintyConfig", "sigma_zeta"),
    ("UncertaintyConfig", "sigma_wn"),
    ("FingerPlacement", "base"),
    ("FingerPlacement", "bend"),
    ("PhysicalUncertaintyConfig", "speeds"),
    ("PhysicalUncertaintyConfig", "sigma_stiffness"),
    ("PhysicalUncertaintyConfig", "sigma_damping"),
}


def test_every_numeric_field_has_a_plausible_range():
    blocks = [
        c
        for c in vars(config_module).values()
        if isinstance(c, type)
        and issubclass(c, config_module._Model)
        and c is not config_module._Model
    ]
    assert len(blocks) >= 9
    unbounded = []
    for cls in blocks:
        for name, field in cls.model_fields.items():
            if not _numeric(field.annotation) or (cls.__name__, name) in BOUNDED_BY_VALIDATOR:
                continue
            low, high, _, _ = _bounds(field)
            if low is None or high is None:
                unbounded.append(f"{cls.__name__}.{name}")
    assert not unbounded, unbounded
    with pytest.raises(ConfigError, match="speeds must lie in"):
        PAPER.with_updates({"uncertainty.speeds": [1.0, 2.0, 3.0, 4.0, 5.0, 2e3]})
    with pytest.raises(ConfigError, match="sigma_wn must lie in"):
        PAPER.with_updates({"uncertainty.sigma_wn": [0.1] * 5 + [2e3]})


def _field_of(path: str):
    """The pydantic field a dotted path of a GripperConfig names."""
    cls: type = GripperConfig
    field = None
    for part in path.split("."):
        if part.isdigit():
            continue
        field = cls.model_fields[part]
        if part == "physical":  # annotated by a forward reference
            cls = config_module.PhysicalConfig
            continue
        inner = [a for a in typing.get_args(field.annotation) or (field.annotation,)]
        sub = [a for a in inner if isinstance(a, type) and issubclass(a, config_module._Model)]
        if sub:
            cls = sub[0]
        else:
            for a in inner:
                for b in typing.get_args(a):
                    if isinstance(b, type) and issubclass(b, config_module._Model):
                        cls = b
    return field


def _ends(path: str) -> list[float]:
    low, high, low_open, high_open = _bounds(_field_of(path))
    ends = []
    if low is not None:
        ends.append(low if not low_open else (low * (1 + 1e-9) if low > 0 else low + 1e-9))
    if high is not None:
        ends.append(high if not high_open else high * (1 - 1e-9) if high > 0 else high - 1e-9)
    return ends


def _short_run(cfg: GripperConfig):
    """50 steps at full speed then 50 standing still: every field is exercised, no plan."""
    w = np.concatenate(
        [
            np.full((cfg.n_pumps, 50), min(p.max_speed for p in cfg.pumps)),
            np.zeros((cfg.n_pumps, 50)),
        ],
        axis=1,
    )
    return [
        sim.simulate(cfg, motor_speed=w, nominal=True),
        sim.simulate(cfg, motor_speed=w, seed=3),
    ]


SCALAR_PATHS = [p for p in PATHS if not isinstance(value_at(PAPER, p), list)]


@pytest.mark.parametrize("path", SCALAR_PATHS)
def test_extreme_legal_values_give_finite_runs(path):
    tried = 0
    for end in _ends(path):
        value = int(end) if isinstance(value_at(PAPER, path), int) else end
        try:
            cfg = PAPER.with_updates({path: value})
        except ConfigError:
            continue  # outside a joint bound (stability, radius < length, ...): refused, fine
        tried += 1
        for run in _short_run(cfg):
            assert np.isfinite(run.theta).all() and np.isfinite(run.pressure).all()
            assert np.all(run.theta >= 0) and np.all(
                run.theta <= np.array([f.theta_max for f in cfg.fingers])[:, None] + 1e-12
            )
            assert np.all(run.pressure >= 0) and np.all(
                run.pressure <= np.array([p.max_pressure for p in cfg.pumps])[:, None] + 1e-9
            )
    assert tried or path.startswith("contact"), f"no legal end of {path} was tried"


PNEUMATIC = load_config("pneumatic")
PHYSICAL_PATHS = sorted(
    p
    for p in set(numeric_paths(PNEUMATIC.model_dump()))
    if p.startswith("physical.") and not isinstance(value_at(PNEUMATIC, p), list)
)


@pytest.mark.parametrize("path", PHYSICAL_PATHS)
def test_extreme_legal_physical_values_give_finite_runs(path):
    tried = 0
    for end in _ends(path):
        try:
            cfg = PNEUMATIC.with_updates({path: end})
        except ConfigError:
            continue
        tried += 1
        for run in _short_run(cfg):
            assert np.isfinite(run.theta).all() and np.isfinite(run.pressure).all(), (path, end)
    assert tried, f"no legal end of {path} was tried"


def test_extreme_stiffening_and_table_values_give_finite_runs():
    cases = [
        {"fingers.0.k2": 100.0, "fingers.0.k3": 1e3, "fingers.0.theta_max": 0.5},
        {"fingers.0.k2": -0.17, "fingers.0.theta_max": 2.79},  # the slope stays just positive
        {
            "uncertainty.speeds": [1e-6, 1e3],
            "uncertainty.sigma_zeta": [10.0, 0.0],
            "uncertainty.sigma_wn": [0.0, 0.01],
        },
    ]
    for updates in cases:
        try:
            cfg = PAPER.with_updates(updates)
        except ConfigError as err:
            assert "RK4" in str(err) or "slope" in str(err)
            continue
        for run in _short_run(cfg):
            assert np.isfinite(run.theta).all()


def test_a_long_leak_time_gives_the_no_leak_limit():
    w = np.full((1, 200), 2.0)
    exact = sim.simulate(PAPER, motor_speed=w, nominal=True)
    for backend in ("numba", "numpy"):
        slow = sim.simulate(
            PAPER.with_updates({"pumps.0.tau_leak": 1e14}),
            motor_speed=w,
            nominal=True,
            backend=backend,
        )
        np.testing.assert_allclose(slow.pressure, exact.pressure, rtol=1e-9, atol=1e-9)
        assert slow.pressure.max() > 40.0  # 10.9 kPa/rad x 2 rad/s x 2 s, not 0
    # and a short one the closed form: p = B w tau (1 - exp(-t / tau))
    tau = 0.5
    leak = sim.simulate(PAPER.with_updates({"pumps.0.tau_leak": tau}), motor_speed=w, nominal=True)
    t = leak.t[:150]
    np.testing.assert_allclose(
        leak.pressure[0, :150], 10.9 * 2.0 * tau * -np.expm1(-t / tau), rtol=1e-9
    )


def test_stiffness_beyond_rk4_stability_is_refused_with_the_bound():
    h = PAPER.dt / PAPER.substeps
    with pytest.raises(ConfigError, match="RK4 stability") as info:
        PAPER.with_updates({"fingers.0.wn": 600.0})
    assert f"<= {RK4_LIMIT}" in str(info.value)
    # just inside the bound the run is finite and stays between the stops
    rate_per_wn = PAPER.fastest_rate(0) / (
        PAPER.fingers[0].wn + 6 * max(PAPER.uncertainty.sigma_wn)
    )
    wn = 0.95 * RK4_LIMIT / h / rate_per_wn - 6 * max(PAPER.uncertainty.sigma_wn)
    cfg = PAPER.with_updates({"fingers.0.wn": wn})
    assert h * cfg.fastest_rate(0) <= RK4_LIMIT
    for run in _short_run(cfg):
        assert np.isfinite(run.theta).all()
    with pytest.raises(ConfigError, match="less than or equal to 100"):
        PAPER.with_updates({"fingers.0.k2": 1e10})


def test_deep_nesting_and_huge_files_are_config_errors(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("name = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match="nested too deeply|not valid TOML"):
        load_config(deep)
    nested = tmp_path / "nested.toml"
    nested.write_text("name = " + "[" * 500 + "1" + "]" * 500 + "\n")
    with pytest.raises(ConfigError):
        load_config(nested)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (2 << 20) + "\n")
    with pytest.raises(ConfigError, match="allowed at most"):
        load_config(big)


@settings(max_examples=60, deadline=None)
@given(
    path=st.sampled_from(SCALAR_PATHS),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**30), 10**30),
        st.text(max_size=5),
        st.booleans(),
        st.none(),
        st.lists(st.floats(), max_size=2),
    ),
)
def test_any_value_either_validates_finite_or_is_a_config_error(path, value):
    try:
        cfg = PAPER.with_updates({path: value})
    except ConfigError as err:
        assert "\n" not in str(err)
        return
    got = value_at(cfg, path)
    assert got is None or (isinstance(got, (int, float)) and math.isfinite(got))
    assert not isinstance(value, (str, bool))


# ---------------------------------------------------------------- budgets and NaN outputs
def one_line(capsys, argv) -> str:
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert not captured.out.strip(), captured.out
    return lines[0]


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["simulate", "--speed", "1e-12"], "--speed"),
        (["simulate", "--duration", "1e12"], "--duration"),
        (["simulate", "--dt", "1e-9", "--duration", "50"], "--duration"),
        (["montecarlo", "--samples", "1000000000000", "-q"], "--samples"),
        (["montecarlo", "--samples", "1", "--json", "-q"], "--samples"),
        (["montecarlo", "--speed", "1e-9", "-q"], "--speed"),
        (["grasp", "--mass", "0.05", "--radius", "0.03", "--samples", "100000000"], "--samples"),
        (["grasp", "--mass", "0.05", "--radius", "0.03", "--speed", "1e-9", "-q"], "--speed"),
        (["train-q", "--episodes", "1000000000"], "--episodes"),
        (["reproduce", "--grasps", "1000000000"], "--grasps"),
        (["animate", "--out", "{tmp}/a.gif", "--duration", "10000"], "--duration"),
    ],
)
def test_oversized_requests_are_refused_naming_the_flag(capsys, tmp_path, argv, flag):
    line = one_line(capsys, [a.format(tmp=tmp_path) for a in argv])
    assert line.startswith(f"softtwin: error: {flag}"), line
    assert "allowed" in line


def test_api_refuses_oversized_work_before_allocating():
    with pytest.raises(ConfigError, match=re.escape(f"allowed at most {MAX_STEPS:.0e}")):
        sim.simulate(PAPER, speed=1e-12)
    with pytest.raises(ConfigError, match=re.escape(f"allowed at most {MAX_WORK:.0e}")):
        sim.monte_carlo(PAPER, speed=2.0, samples=10**12, seed=0)
    with pytest.raises(ConfigError, match="samples"):
        sim.monte_carlo(PAPER, speed=2.0, samples=2.5, seed=0)


def test_one_sample_has_no_spread_in_the_summary():
    mc = sim.monte_carlo(PAPER, speed=2.0, samples=1, seed=0)
    summary = mc.to_dict()
    assert summary["sigma_ess"] is None
    json.dumps(summary, allow_nan=False)  # no NaN reaches the JSON


def test_a_non_finite_config_file_is_refused_in_one_line_also_with_json(tmp_path, capsys):
    text = Path(config_module.__file__).with_name("presets").joinpath("paper.toml").read_text()
    bad = tmp_path / "inf.toml"
    bad.write_text(text.replace("wn = 1.9 ", "wn = inf ", 1))
    assert "wn = inf" in bad.read_text()
    for extra in ([], ["--json"]):
        line = one_line(capsys, ["simulate", "--config", str(bad), *extra])
        assert "fingers.0.wn" in line and "finite" in line
