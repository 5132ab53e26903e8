"""Display names: what a column is called on a figure or in a table a person reads.

One table, ``DISPLAY``, maps a dataset column (a swept parameter, a metric) to its words,
its symbol and the unit it is shown in, with the factor from the dataset's SI value to
that unit (a clearance of 1.8e-5 m is shown as 18 µm); a metric's entry comes from the
metrics table (pistonnes.model.metrics). Every figure and the ``best`` text take their
labels from here, so a column is called the same everywhere.
``dV_<metric>`` is the improvement in that metric [%] and ``base_<metric>`` the 2-DOF
baseline's value; a column the table lacks is shown by its name and the unit the
dataset gives it.

``decimals`` and ``number`` round values for titles and file names: to the fewest
decimals that keep every distinct swept value of an axis distinct and give each
non-zero value at least two significant digits (k_t = 66.5789 -> 67, c_t = 0.005 ->
0.005, speed 3500 -> 3500). ``parameter_decimals``, for design parameters in text,
also keeps every digit of a value that a few digits write (μ = 0.125, not 0.12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pistonnes.model.metrics import owned_by, table


@dataclass(frozen=True)
class Display:
    """How one column is shown: ``name`` in words, ``symbol`` (may be empty), ``unit``
    as shown ("" when dimensionless), ``scale``: shown value = dataset value × scale."""

    name: str
    symbol: str = ""
    unit: str = ""
    scale: float = 1.0


MM, UM = 1e3, 1e6
DISPLAY: dict[str, Display] = {
    # swept parameters (config keys)
    "speed_rpm": Display("engine speed", "", "rpm"),
    "k_t": Display("cubic stiffness", "k_t", "N m/rad³"),
    "k_l": Display("linear stiffness", "k_l", "N m/rad"),
    "c_t": Display("damping", "c_t", "N m s/rad"),
    "mass_ratio": Display("mass ratio", "μ", ""),
    "L_t": Display("pendulum length", "L_t", "mm", MM),
    "clearance": Display("radial clearance", "c", "µm", UM),
    "C_p": Display("pin offset", "C_p", "mm", MM),
    "C_g": Display("CG offset", "C_g", "mm", MM),
    "crank_offset": Display("crank offset", "d", "mm", MM),
    "m_pis": Display("piston mass", "m_pis", "g", 1e3),
    "m_pin": Display("pin mass", "m_pin", "g", 1e3),
    "I_pis": Display("piston inertia", "I_pis", "kg m²"),
    "a": Display("skirt top to pin", "a", "mm", MM),
    "b": Display("skirt top to CG", "b", "mm", MM),
    "L": Display("skirt length", "L", "mm", MM),
    "k_H": Display("Hertz stiffness", "k_H", "N/m^1.5"),
    "zeta_H": Display("contact damping ratio", "ζ_H", ""),
    "bore": Display("bore", "B", "mm", MM),
    "stroke": Display("stroke", "", "mm", MM),
    "conrod": Display("connecting-rod length", "l", "mm", MM),
    "compression_ratio": Display("compression ratio", "CR", ""),
    "g": Display("gravity", "g", "m/s²"),
    "q_total": Display("heat released per cycle", "Q", "J"),
    "soc_deg": Display("start of combustion", "", "deg"),
    "burn_deg": Display("combustion duration", "", "deg"),
    "flywheel_inertia": Display("crank-train inertia", "J", "kg m²"),
    # metrics, per evaluation cycle: their words, symbol and unit are the metrics table's
    **{m.name: Display(m.words, m.symbol, m.shown_unit, m.scale) for m in table()},
    "bore_margin": Display("bore margin", "", "mm", MM),
}
DIMENSIONLESS = ("1", "-", "")


def pretty_unit(unit: str) -> str:
    """A dataset unit as shown: ``N m/rad^3`` -> ``N m/rad³``; "1" and "-" -> ""."""
    if unit in DIMENSIONLESS:
        return ""
    return unit.replace("^2", "²").replace("^3", "³")


PER_PENDULUM = ("k_t", "k_l", "c_t", "mass_ratio", "L_t", *(m.name for m in owned_by("pendulum")))


def display(column: str, units: dict | None = None) -> Display:
    """The display entry of ``column``; ``units``: the dataset's column -> unit, used
    for a column the table lacks. Pendulum j's columns of a model of several
    (``k_t_2``, ``gamma_peak_2``) are shown as the plain ones, with the pendulum named."""
    if column in DISPLAY:
        return DISPLAY[column]
    base, _, j = column.rpartition("_")
    if base in PER_PENDULUM and j.isdigit():
        d = DISPLAY[base]
        return Display(f"{d.name}, pendulum {j}", f"{d.symbol},{j}" if d.symbol else "", d.unit, d.scale)
    if column.startswith("dV_"):
        inner = display(column[3:], units)
        return Display(f"improvement in {inner.name}", f"ΔV {inner.symbol}".rstrip(), "%")
    if column.startswith("base_"):
        inner = display(column[5:], units)
        return Display(f"2-DOF baseline's {inner.name}", inner.symbol, inner.unit, inner.scale)
    return Display(column, "", pretty_unit((units or {}).get(column, "")))


def label(column: str, units: dict | None = None) -> str:
    """Axis label: ``cubic stiffness k_t [N m/rad³]``, ``mass ratio μ`` (no unit)."""
    d = display(column, units)
    text = f"{d.name} {d.symbol}".rstrip()
    return f"{text} [{d.unit}]" if d.unit else text


def short(column: str, units: dict | None = None) -> str:
    """The symbol where there is one, else the words: ``k_t``, ``engine speed``."""
    d = display(column, units)
    return d.symbol or d.name


def shown(column: str, values, units: dict | None = None) -> np.ndarray:
    """Dataset values of ``column`` in the unit they are shown in."""
    return np.asarray(values, dtype=float) * display(column, units).scale


def decimals(values, significant: int = 2) -> int:
    """Fewest decimals (negative: round to tens, hundreds) at which the distinct finite
    ``values`` stay distinct and each non-zero one keeps ``significant`` digits."""
    v = np.unique(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    nonzero = np.abs(v[v != 0])
    d = int(max((significant - 1 - math.floor(math.log10(x)) for x in nonzero), default=0))
    while d < 15 and len(np.unique(np.round(v, d))) < len(v):
        d += 1
    return d


SHORT_DIGITS = 6  # a value that this many significant digits write exactly is shown in full


def parameter_decimals(values, significant: int = 2) -> int:
    """decimals(values, significant), or more where a value is short: one that at most
    SHORT_DIGITS significant digits write exactly (as a config gives it: 0.125, 12.5)
    keeps all of them, so that a parameter never reads as another value (0.125 as 0.12);
    a longer one (66.5789... of a linspace) is rounded as decimals rounds it."""
    d = decimals(values, significant)
    v = np.asarray(values, dtype=float)
    for x in np.abs(v[np.isfinite(v) & (v != 0)]):
        top = math.floor(math.log10(x))
        short = (k - top for k in range(SHORT_DIGITS) if math.isclose(round(x, k - top), x, rel_tol=1e-9))
        d = max(d, next(short, d))
    return d


def number(value: float, digits: int) -> str:
    """``value`` rounded to ``digits`` decimals, trailing zeros dropped: 0.0100 -> 0.01,
    66.58 at 0 -> 67, 3512 at -2 -> 3500; no exponent, no "-0"."""
    rounded = round(float(value), digits)
    text = f"{rounded:.{max(digits, 0)}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def value_text(column: str, value: float, digits: int | None = None, units: dict | None = None) -> str:
    """``k_t = 67 N m/rad³``, ``engine speed = 3500 rpm``, ``μ = 0.125``: ``value`` in
    the dataset's unit, shown in the display unit at ``digits`` decimals (default:
    three significant digits)."""
    d = display(column, units)
    v = float(value) * d.scale
    text = number(v, decimals([v], 3) if digits is None else digits)
    return f"{short(column, units)} = {text} {d.unit}".rstrip()


def value_se(value: float, se: float) -> str:
    """``13820 ± 220``, ``36.7 ± 1.1``: the se to two significant digits, the value to
    the same decimal place (three significant digits where there is no se)."""
    if not np.isfinite(se) or se <= 0:
        return number(value, decimals([value], 3))
    digits = decimals([se], 2)
    return f"{number(value, digits)} ± {number(se, digits)}"
