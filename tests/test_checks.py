"""The shared validators: what each one takes, what it refuses, and what its message says.

Every refusal is a :class:`ConfigError` (a ``ValueError``) whose message names the field, the
value and what is allowed, so the same check serves a library parameter and a CLI flag.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as hs

from softtwin.checks import (
    finite,
    non_negative,
    output_file,
    output_folder,
    parse_speed,
    positive,
    whole_number,
)
from softtwin.config import ConfigError
from softtwin.plotting.style import speed_label

NOT_NUMBERS = [True, False, "3", "2pi", None, [1.0], 1 + 2j]


# ------------------------------------------------------------------------- whole_number
@pytest.mark.parametrize("value", [0, 3, np.int64(7), 10**30])
def test_whole_number_takes_ints_and_returns_an_int(value):
    got = whole_number(value, "samples")
    assert got == value and type(got) is int


@pytest.mark.parametrize("value", [*NOT_NUMBERS, 3.0, np.float64(2.0), math.nan, math.inf])
def test_whole_number_refuses_everything_else(value):
    with pytest.raises(ConfigError) as err:
        whole_number(value, "samples")
    assert str(err.value) == f"samples = {value!r}: allowed a whole number >= 0"


def test_whole_number_bounds_are_inclusive_and_named():
    assert whole_number(1, "episodes", low=1) == 1
    assert whole_number(5, "k", low=1, high=5) == 5
    with pytest.raises(ConfigError, match=r"^episodes = 0: allowed a whole number >= 1$"):
        whole_number(0, "episodes", low=1)
    with pytest.raises(ConfigError, match=r"^--k = 6: allowed a whole number 1\.\.5$"):
        whole_number(6, "--k", low=1, high=5)
    with pytest.raises(ConfigError, match=r"^seed = -1: allowed a whole number >= 0$"):
        whole_number(-1, "seed")


@given(hs.integers(-(10**6), 10**6), hs.integers(-100, 100), hs.integers(0, 100))
def test_whole_number_accepts_exactly_the_range(value, low, width):
    high = low + width
    if low <= value <= high:
        assert whole_number(value, "n", low=low, high=high) == value
    else:
        with pytest.raises(ConfigError, match=f"n = {value}: allowed a whole number {low}"):
            whole_number(value, "n", low=low, high=high)


# --------------------------------------------------------- finite, positive, non_negative
@pytest.mark.parametrize("check", [finite, positive, non_negative])
@pytest.mark.parametrize("value", [*NOT_NUMBERS, math.nan, math.inf, -math.inf, 10**400])
def test_real_checks_refuse_bools_strings_nan_and_inf(check, value):
    with pytest.raises(ConfigError) as err:
        check(value, "mass", "kg")
    text = str(err.value)
    assert text.startswith(f"mass = {value!r}: allowed a finite number")
    assert text.endswith(" kg")


@pytest.mark.parametrize(
    "check, bound", [(finite, ""), (positive, " > 0"), (non_negative, " >= 0")]
)
def test_real_checks_name_their_bound_and_unit(check, bound):
    with pytest.raises(ConfigError) as err:
        check(math.nan, "speed", "rad/s")
    assert str(err.value) == f"speed = nan: allowed a finite number{bound} rad/s"
    with pytest.raises(ConfigError) as err:
        check("x", "--fps")
    assert str(err.value) == f"--fps = 'x': allowed a finite number{bound}"


def test_zero_and_negative_values_at_the_bounds():
    assert finite(-2, "x") == -2.0 and type(finite(-2, "x")) is float
    assert non_negative(0, "x") == 0.0 and non_negative(0.0, "x") == 0.0
    assert positive(1e-300, "x") == 1e-300
    for check, value in ((positive, 0), (positive, 0.0), (positive, -1), (non_negative, -1e-9)):
        with pytest.raises(ConfigError, match=f"x = {value!r}: allowed"):
            check(value, "x")


@given(hs.floats(allow_nan=True, allow_infinity=True))
def test_real_checks_agree_with_their_definition(x):
    for check, ok in (
        (finite, math.isfinite(x)),
        (positive, math.isfinite(x) and x > 0),
        (non_negative, math.isfinite(x) and x >= 0),
    ):
        if ok:
            assert check(x, "x") == x
        else:
            with pytest.raises(ConfigError):
                check(x, "x")


def test_numpy_scalars_are_numbers():
    assert positive(np.float32(0.5), "x") == 0.5
    assert finite(np.int32(-3), "x") == -3.0
    with pytest.raises(ConfigError):
        finite(np.bool_(True), "x")


# -------------------------------------------------------------------------- parse_speed
@pytest.mark.parametrize(
    "text, value",
    [
        ("2pi", 2 * math.pi),
        ("5pi/3", 5 * math.pi / 3),
        ("pi/12", math.pi / 12),
        ("PI", math.pi),
        ("0.5*pi", 0.5 * math.pi),
        (".5pi", 0.5 * math.pi),
        (" 4pi / 3 ", 4 * math.pi / 3),
        ("3.1", 3.1),
        ("1e-1", 0.1),
        ("6/2", 3.0),
        (2.5, 2.5),
        (3, 3.0),
    ],
)
def test_parse_speed_forms(text, value):
    assert parse_speed(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize(
    "text", ["", " ", "abc", "pi pi", "1/", "-", "+", ".", "+.", "e5", "-pi", "2pi/3/4", "1,5"]
)
def test_parse_speed_refuses_what_is_no_number(text):
    with pytest.raises(ConfigError) as err:
        parse_speed(text, "--speed")
    assert str(err.value) == (
        f"--speed {text!r}: not a number; allowed forms: 3.1, 2pi, 5pi/3, pi/12"
    )


def test_parse_speed_refuses_division_by_zero_and_infinity():
    with pytest.raises(ConfigError, match=r"^speed '2pi/0': division by zero$"):
        parse_speed("2pi/0")
    with pytest.raises(ConfigError, match=r"^speed '1e999': not a finite number"):
        parse_speed("1e999")
    for value in (math.nan, math.inf):
        with pytest.raises(ConfigError, match=f"^--speeds = {value!r}: allowed a finite"):
            parse_speed(value, "--speeds")
    with pytest.raises(ConfigError, match="^speed True: not a number"):
        parse_speed(True)


def test_parse_speed_never_evaluates_code():
    with pytest.raises(ConfigError, match="not a number"):
        parse_speed("__import__('os').getcwd()")


@given(hs.integers(1, 200), hs.integers(1, 60))
def test_parse_speed_reads_fractions_of_pi(k, d):
    assert parse_speed(f"{k}pi/{d}") == pytest.approx(k * math.pi / d, rel=1e-15)
    assert parse_speed(f"{k} * pi / {d}") == parse_speed(f"{k}pi/{d}")


@given(hs.integers(1, 48), hs.sampled_from([1, 2, 3, 4, 6, 12]))
def test_speed_labels_round_trip_through_parse_speed(k, d):
    """``k pi / d`` written by the figures' labels reads back as the same speed."""
    v = k * math.pi / d
    label = speed_label(v)
    frac = Fraction(k, d)
    expected = ("pi" if frac.numerator == 1 else f"{frac.numerator}pi") + (
        "" if frac.denominator == 1 else f"/{frac.denominator}"
    )
    assert label == expected
    assert parse_speed(label) == pytest.approx(v, rel=1e-14)


@given(hs.floats(0.01, 1000, allow_nan=False))
def test_parse_speed_reads_plain_numbers_back(x):
    assert parse_speed(repr(x)) == x


# ------------------------------------------------------------------ output_file / folder
def test_output_file_takes_a_file_in_an_existing_folder(tmp_path):
    path = tmp_path / "run.PNG"
    assert output_file(str(path), "out", (".png",)) == path
    assert output_file(tmp_path / "any.thing", "out") == tmp_path / "any.thing"
    (tmp_path / "old.png").write_bytes(b"x")  # an existing file may be replaced
    assert output_file(tmp_path / "old.png", "out", (".png",)) == tmp_path / "old.png"
    assert list(tmp_path.iterdir()) == [tmp_path / "old.png"]  # nothing was made


@pytest.mark.parametrize(
    "rel, suffixes, message",
    [
        ("a.txt", (".png",), "--plot {p}: must end in .png"),
        ("a.txt", (".npz", ".json"), "--plot {p}: must end in .npz or .json"),
        ("a", (".gif",), "--plot {p}: must end in .gif"),
        ("sub", None, "--plot {p}: is a folder, expected a file path"),
        ("sub.png", (".png",), "--plot {p}: is a folder, expected a file path"),
        ("missing/a.png", (".png",), "--plot {p}: folder {parent} does not exist"),
        ("file.png/a.png", (".png",), "--plot {p}: folder {parent} does not exist"),
    ],
)
def test_output_file_refusals_name_the_flag_the_path_and_what_is_allowed(
    tmp_path, rel, suffixes, message
):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub.png").mkdir()
    (tmp_path / "file.png").write_bytes(b"x")
    path = tmp_path / rel
    with pytest.raises(ConfigError) as err:
        output_file(path, "--plot", suffixes)
    assert str(err.value) == message.format(p=path, parent=path.parent)


def test_output_folder_takes_an_existing_or_a_new_folder(tmp_path):
    assert output_folder(tmp_path, "out") == tmp_path
    assert output_folder(str(tmp_path / "new"), "out") == tmp_path / "new"
    assert output_folder(tmp_path / "a" / "b", "out", parents=True) == tmp_path / "a" / "b"
    assert list(tmp_path.iterdir()) == []  # nothing is created by the check


def test_output_folder_refusals(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("keep")
    with pytest.raises(ConfigError) as err:
        output_folder(taken, "--report")
    assert str(err.value) == f"--report {taken}: is an existing file, expected a folder"
    deep = tmp_path / "a" / "b"
    with pytest.raises(ConfigError) as err:
        output_folder(deep, "--report")
    assert str(err.value) == f"--report {deep}: parent folder {deep.parent} does not exist"
    under_file = taken / "x" / "y"
    with pytest.raises(ConfigError) as err:
        output_folder(under_file, "out", parents=True)
    assert str(err.value) == f"out {under_file}: {taken} is a file, not a folder"
    with pytest.raises(ConfigError, match="is an existing file"):
        output_folder(taken, "out", parents=True)
    assert taken.read_text() == "keep" and sorted(tmp_path.iterdir()) == [taken]


def test_every_refusal_is_a_value_error():
    with pytest.raises(ValueError):
        positive(-1, "x")
    with pytest.raises(ValueError):
        parse_speed("fast")


def test_budgets_refuse_what_exceeds_the_limits_naming_the_parameter():
    import os

    from softtwin.checks import (
        MAX_STEPS,
        MAX_WORK,
        available_memory,
        memory_budget,
        step_budget,
        work_budget,
        worker_budget,
    )

    assert step_budget(MAX_STEPS, "duration") == MAX_STEPS
    for steps in (MAX_STEPS + 1, float("inf"), float("nan")):
        with pytest.raises(ConfigError, match="^duration: the request needs"):
            step_budget(steps, "duration")
    work_budget("samples", steps=MAX_WORK // 4, samples=2, fingers=2)
    with pytest.raises(ConfigError, match="^samples: .* finger-steps; allowed at most 1e\\+11"):
        work_budget("samples", steps=MAX_WORK // 4, samples=2, fingers=3)
    free = available_memory()
    assert free > 0
    memory_budget("samples", 0.05 * free)  # wide margins: free memory moves between calls
    with pytest.raises(ConfigError, match="^samples: the request needs .* MiB"):
        memory_budget("samples", 1.5 * free)
    assert worker_budget(os.cpu_count() or 1) == (os.cpu_count() or 1)
    for bad in (0, (os.cpu_count() or 1) + 1, 1.0, True, "2"):
        with pytest.raises(ConfigError, match="^workers = "):
            worker_budget(bad)
