"""Configs and arguments: every preset loads, bad input is refused with the field named."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as hs

import softtwin as st
from softtwin.cli import main
from softtwin.config import ConfigError


@pytest.mark.parametrize("name", st.list_presets())
def test_every_preset_loads_and_runs(name):
    cfg = st.load_config(name)
    assert cfg.name == name
    run = st.simulate(cfg, speed=np.pi, duration=2.0, nominal=True)
    assert run.theta.shape == (cfg.n_fingers, run.t.size)
    assert run.pressure.shape == (cfg.n_pumps, run.t.size)


def test_required_presets_exist():
    assert {"paper", "three-finger", "nonlinear"} <= set(st.list_presets())
    assert st.load_config("three-finger").n_fingers == 3
    nl = st.load_config("nonlinear")
    assert all(f.k3 > 0 for f in nl.fingers)


def test_one_finger_preset(capsys):
    cfg = st.load_config("one-finger")
    assert (cfg.n_pumps, cfg.n_fingers) == (1, 1)
    assert cfg.softening.d_inf == 0.0
    finger, pump = cfg.fingers[0], cfg.pumps[0]
    assert finger.k2 == 0.0 and finger.k3 == 0.0
    # the default target is reachable below the pump's largest pressure
    assert finger.G * pump.max_pressure > cfg.default_target
    run = st.simulate(cfg, speed=pump.max_speed, duration=3.0, nominal=True)
    assert run.theta.shape == (1, run.t.size)
    assert run.theta[0, -1] == pytest.approx(cfg.default_target, abs=0.01)
    assert np.all(np.isfinite(run.theta)) and run.theta.max() < finger.theta_max
    assert main(["presets"]) == 0
    assert "one-finger" in capsys.readouterr().out


BAD_CONFIGS = [
    (lambda d: d["fingers"][0].update(wn=-1.9), "fingers.0.wn"),
    (lambda d: d["fingers"][1].update(wn=0.0), "fingers.1.wn"),
    (lambda d: d["fingers"][0].update(zeta_load=0.0), "fingers.0.zeta_load"),
    (lambda d: d["fingers"][0].update(zeta_unload=-0.1), "fingers.0.zeta_unload"),
    (
        lambda d: d["uncertainty"].update(speeds=[2.0, 1.0, 3.0, 4.0, 5.0, 6.0]),
        "strictly increasing",
    ),
    (lambda d: d["uncertainty"].update(sigma_wn=[0.1, 0.1]), "same length"),
    (lambda d: d["fingers"][0].update(pump=1), "fingers.0.pump = 1 names no pump"),
    (lambda d: d.update(colour="red"), "colour: unknown key"),
    (lambda d: d["fingers"][0].update(zeta_lod=0.7), "fingers.0.zeta_lod: unknown key"),
    (lambda d: d["pumps"][0].update(B=0), "pumps.0.B"),
    (lambda d: d["fingers"][0].update(k2=-2.0), "positive slope"),
    (lambda d: d["fingers"][0].update(E=1e5), "not both"),
    (lambda d: d["fingers"][0].pop("wn"), "wn is missing"),
]


@pytest.mark.parametrize("edit,message", BAD_CONFIGS)
def test_bad_config_names_the_field(paper_dict, write_config, edit, message):
    edit(paper_dict)
    path = write_config(paper_dict)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        st.load_config(path)


def test_unreadable_and_unknown_sources(tmp_path):
    with pytest.raises(ConfigError, match="not a preset"):
        st.load_config("no-such-preset")
    bad = tmp_path / "broken.toml"
    bad.write_text("fingers = [", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        st.load_config(bad)
    with pytest.raises(ConfigError, match="cannot be read"):
        st.load_config(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"target": -0.1, "speed": 1.0}, "target = -0.1 rad"),
        ({"target": 3.0, "speed": 1.0}, r"allowed \[0, theta_max"),
        ({"target": 1.8, "speed": 1.0}, "reachable targets"),
        ({"target": 1.0, "speed": 7.0}, "speed = 7 rad/s: allowed 0 < speed <= max_speed"),
        ({"target": 1.0, "speed": 0.0}, "speed = 0"),
        ({"target": 1.0, "speed": 1.0, "dt": 0.0}, "dt = 0"),
        ({"target": 1.0, "speed": 1.0, "duration": -1.0}, "duration = -1"),
        ({"target": [1.0, 1.0, 1.0], "speed": 1.0}, "one per finger"),
        ({"target": 1.0}, "speed: required"),
        ({"motor_speed": np.full((1, 5), 9.0)}, r"motor_speed\[0, 0\] = 9"),
        ({"motor_speed": np.full((2, 5), 1.0)}, "expected shape"),
        ({"motor_speed": np.array([[1.0, np.nan]])}, "NaN"),
    ],
)
def test_bad_arguments_are_refused(paper, kwargs, message):
    with pytest.raises(ConfigError, match=message):
        st.simulate(paper, **kwargs)


def test_monte_carlo_arguments(paper):
    with pytest.raises(ConfigError, match="samples = 0"):
        st.monte_carlo(paper, speed=1.0, samples=0, nominal=True)
    with pytest.raises(ConfigError, match="speed = 7"):
        st.monte_carlo(paper, speed=7.0, samples=10, nominal=True)


def test_config_errors_are_value_errors():
    assert issubclass(ConfigError, ValueError)


def test_with_updates_validates(paper):
    assert paper.with_updates({"fingers.0.wn": 2.0}).fingers[0].wn == 2.0
    with pytest.raises(ConfigError, match="fingers.0.wnn: unknown"):
        paper.with_updates({"fingers.0.wnn": 2.0})
    with pytest.raises(ConfigError, match="fingers.7: index"):
        paper.with_updates({"fingers.7.wn": 2.0})
    with pytest.raises(ConfigError, match="fingers.0.wn"):
        paper.with_updates({"fingers.0.wn": -2.0})


@pytest.mark.parametrize(
    "text,value",
    [
        ("2pi", 2 * math.pi),
        ("5pi/3", 5 * math.pi / 3),
        ("pi/12", math.pi / 12),
        ("3.5", 3.5),
        ("pi", math.pi),
        ("0.5*pi", 0.5 * math.pi),
        ("1e-1", 0.1),
        (" 4pi / 3 ", 4 * math.pi / 3),
    ],
)
def test_parse_speed(text, value):
    assert st.parse_speed(text) == pytest.approx(value)


@pytest.mark.parametrize("text", ["", "abc", "2pi/0", "pi pi", "__import__('os')", "1/", "-"])
def test_parse_speed_refuses(text):
    with pytest.raises(ConfigError):
        st.parse_speed(text)


@given(hs.integers(1, 50), hs.integers(1, 50))
def test_parse_speed_fractions_of_pi(num, den):
    assert st.parse_speed(f"{num}pi/{den}") == pytest.approx(num * math.pi / den)


@given(hs.floats(0.01, 1000, allow_nan=False))
def test_parse_speed_plain_numbers(x):
    assert st.parse_speed(repr(x)) == pytest.approx(x)
