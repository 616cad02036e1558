"""The config TOML writer: round trips through tomllib and load_config, comments, refusals."""

from __future__ import annotations

import math
import tomllib

import pytest
import tomlkit
from hypothesis import given, settings
from hypothesis import strategies as st

from softtwin.config import GripperConfig, list_presets, load_config
from softtwin.sysid.toml_writer import dumps, dumps_config, write_config


@pytest.mark.parametrize("name", list_presets())
def test_every_preset_round_trips(tmp_path, name):
    cfg = load_config(name)
    path = write_config(
        tmp_path / f"{name}.toml",
        cfg,
        comments={"fingers.0.wn": "a comment"},
        header="line one\nline two",
    )
    assert load_config(path) == cfg
    text = path.read_text()
    assert text.startswith("# line one\n# line two\n")
    assert "# a comment" in text


text_st = st.text(st.characters(blacklist_categories=("Cs",)), max_size=40)


@settings(max_examples=60, deadline=None)
@given(
    name=text_st,
    description=text_st,
    wn=st.floats(1e-3, 10.0),  # the config's plausible ranges and RK4 stability bound
    g=st.floats(1e-6, 100.0),
    zeta=st.floats(1e-3, 5.0),
    sigma=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=5),
    comment=text_st,
)
def test_random_values_and_strings_round_trip(name, description, wn, g, zeta, sigma, comment):
    cfg = load_config("paper").with_updates(
        {
            "name": name,
            "description": description,
            "fingers.0.wn": wn,
            "fingers.1.G": g,
            "fingers.0.zeta_unload": zeta,
            "uncertainty.speeds": [float(k + 1) for k in range(len(sigma))],
            "uncertainty.sigma_zeta": sigma,
            "uncertainty.sigma_wn": sigma[::-1],
        }
    )
    text = dumps_config(cfg, comments={"fingers.0.wn": comment, "name": comment}, header=comment)
    assert GripperConfig.model_validate(tomllib.loads(text)) == cfg


def test_geometric_finger_form_survives(tmp_path):
    cfg = load_config("paper").with_updates(
        {"fingers.0.wn": None, "fingers.0.E": 3.0e5, "fingers.0.I": 2.0e-10, "fingers.0.L": 0.1}
    )
    text = dumps_config(cfg)
    assert "wn" not in text.split("[[fingers]]")[1].split("[[fingers]]")[0]
    assert GripperConfig.model_validate(tomllib.loads(text)) == cfg


def test_refuses_non_finite_values_and_writes_nothing(tmp_path):
    base = load_config("paper")  # validation refuses inf: build the bad config unvalidated
    pump = base.pumps[0].model_copy(update={"max_pressure": math.inf})
    cfg = base.model_copy(update={"pumps": [pump]})
    path = tmp_path / "bad.toml"
    with pytest.raises(ValueError, match="finite"):
        write_config(path, cfg)
    assert not path.exists()
    with pytest.raises(TypeError, match="nested"):
        dumps({"a": [[1, 2]]})


def test_integers_stay_integers_and_floats_stay_floats():
    text = dumps({"a": 1, "b": 2.0, "c": 1e-7, "d": True, "e": [1.0, 2], "t": {"x": 3}})
    back = tomllib.loads(text)
    assert back == {"a": 1, "b": 2.0, "c": 1e-7, "d": True, "e": [1.0, 2], "t": {"x": 3}}
    assert isinstance(back["b"], float) and isinstance(back["a"], int)


def _preset_text(name: str) -> str:
    from pathlib import Path

    import softtwin.presets

    return (Path(softtwin.presets.__file__).parent / f"{name}.toml").read_text()


def _comment_lines(text: str) -> list[str]:
    """Every comment of a TOML text, whole-line or end-of-line, in order."""
    return [line[line.index("#") :] for line in text.splitlines() if "#" in line]


@pytest.mark.parametrize("name", list_presets())
def test_base_keeps_comments_and_order(tmp_path, name):
    base = _preset_text(name)
    cfg = load_config(name).with_updates({"dt": 0.02, "fingers.0.zeta_load": 0.65})
    base_file = tmp_path / "base.toml"
    base_file.write_text(base)
    path = write_config(tmp_path / "fit.toml", cfg, base=base_file)
    text = path.read_text()
    assert load_config(path) == cfg
    for comment in _comment_lines(base):
        assert comment in text

    # every table keeps the base's keys in the base's order; keys it lacks come after them
    old, new = tomlkit.parse(base), tomlkit.parse(text)
    assert list(new)[: len(old)] == list(old)
    for key in old:
        tables = old[key] if isinstance(old[key], list) else [old[key]]
        for n, table in enumerate(tables):
            if isinstance(table, dict):
                written = new[key][n] if isinstance(old[key], list) else new[key]
                assert list(written)[: len(table)] == list(table)
    # the same text, given as a string, gives the same file
    assert dumps_config(cfg, base=base) == text


def test_base_values_change_and_given_comments_win():
    base = _preset_text("paper")
    cfg = load_config("paper").with_updates({"fingers.0.wn": 2.5})
    text = dumps_config(cfg, comments={"fingers.0.wn": "fitted: 2.5 +- 0.1"}, base=base)
    finger0 = text.split("[[fingers]]")[1]
    assert "wn = 2.5  # fitted: 2.5 +- 0.1" in finger0
    assert "Sec. IV-A" in finger0  # M_eq keeps its comment
    assert GripperConfig.model_validate(tomllib.loads(text)) == cfg


@pytest.mark.parametrize(
    ("base_name", "name"), [("three-finger", "paper"), ("paper", "three-finger")]
)
def test_base_with_other_tables_loads_as_the_config(base_name, name):
    """Fingers missing from the config leave the file; new ones are appended."""
    cfg = load_config(name).with_updates(
        {"fingers.0.wn": None, "fingers.0.E": 3.0e5, "fingers.0.I": 2.0e-10, "fingers.0.L": 0.1}
    )
    text = dumps_config(cfg, base=_preset_text(base_name))
    assert text.count("[[fingers]]") == cfg.n_fingers
    assert GripperConfig.model_validate(tomllib.loads(text)) == cfg
