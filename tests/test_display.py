"""Display names and rounding: one table names every column on figures and in text, and
rounded values keep distinct swept values distinct."""

import numpy as np
import pytest

from pistonnes.config import SECTIONS
from pistonnes.model.display import (
    DISPLAY,
    decimals,
    display,
    label,
    number,
    parameter_decimals,
    value_se,
    value_text,
)
from pistonnes.model.layout import METRIC_NAMES


@pytest.mark.parametrize(
    "values",
    [
        np.linspace(10.0, 110.0, 20),
        np.linspace(0.0, 0.045, 10),
        np.linspace(5.0, 200.0, 40),
        np.arange(3000.0, 4201.0, 100.0),
        [1e-3, 0.125],
        [0.05, 0.075, 0.1, 0.125, 0.15, 0.2],
        [1e-6, 1.0000001e-6, 2e-6],
        [-0.05, 0.0, 0.05],
    ],
)
def test_rounded_swept_values_stay_distinct_and_keep_two_significant_digits(values):
    values = np.asarray(values, dtype=float)
    d = decimals(values)
    texts = [number(v, d) for v in values]
    assert len(set(texts)) == len(values), texts
    for v, t in zip(values, texts, strict=True):
        assert float(t) == pytest.approx(v, rel=0.05, abs=1e-12), (v, t)
        assert "e" not in t and t != "-0"


def test_rounding_examples():
    assert number(66.5789, decimals(np.linspace(10.0, 110.0, 20))) == "67"
    assert decimals([3000.0, 3500.0]) == -2 and number(3512.0, -2) == "3500"
    assert number(0.0100, 4) == "0.01" and number(-0.0001, 2) == "0"
    assert value_text("k_t", 66.5789, 0) == "k_t = 67 N m/rad³"
    assert value_text("clearance", 1.8e-5) == "c = 18 µm"
    assert value_text("mass_ratio", 0.125) == "μ = 0.125"
    assert value_se(13823.0, 221.0) == "13820 ± 220" and value_se(36.74, 1.13) == "36.7 ± 1.1"


def test_a_parameter_that_a_few_digits_write_is_shown_in_full_and_others_are_rounded_as_before():
    """0.125 beside 0.25 keeps its three digits (two significant digits read 0.12, a value
    of its own), 12.5 keeps its 5; a value no six digits write (66.5789... of a linspace)
    is rounded as decimals rounds it, and distinct values stay distinct."""
    assert decimals([0.125, 0.25]) == 2, "two significant digits alone: 0.12"
    assert [number(v, parameter_decimals([0.125, 0.25])) for v in (0.125, 0.25)] == ["0.125", "0.25"]
    assert number(12.5, parameter_decimals([12.5, 20.0])) == "12.5"
    assert number(18.0, parameter_decimals([1.8e-5 * 1e6])) == "18", "a display scale's rounding error is not a digit"
    values = np.linspace(10.0, 110.0, 20)
    assert parameter_decimals(values) == decimals(values) and number(66.5789, parameter_decimals(values)) == "67"
    assert [number(v, parameter_decimals([0.12, 0.125])) for v in (0.12, 0.125)] == ["0.12", "0.125"]
    assert number(0.0125, parameter_decimals([0.0125], 3)) == "0.0125"


def test_labels_carry_words_symbols_and_pretty_units():
    assert label("speed_rpm") == "engine speed [rpm]"
    assert label("k_t") == "cubic stiffness k_t [N m/rad³]"
    assert label("mass_ratio") == "mass ratio μ"
    assert label("dV_severity_top") == "improvement in severity at the skirt top ΔV S_t [%]"
    assert label("base_energy") == "2-DOF baseline's energy transferred to the liner E [mJ/cycle]"
    assert label("unlisted", {"unlisted": "m/s^2"}) == "unlisted [m/s²]"


def test_every_swept_parameter_and_metric_has_a_display_name():
    """Any float parameter of the config can be an axis; the common ones and every
    metric are in the table, named in words, not by their key."""
    for name in METRIC_NAMES:
        assert name in DISPLAY and DISPLAY[name].name != name
    for key in ("speed_rpm", "k_t", "c_t", "k_l", "mass_ratio", "L_t", "clearance", "C_p", "crank_offset"):
        assert key in DISPLAY
    floats = [
        f.name
        for section in ("absorber", "piston")
        for f in SECTIONS[section].__dataclass_fields__.values()
        if f.type in ("float", float)
    ]
    assert len(floats) == 16
    for name in floats:
        assert display(name).name != name, name
