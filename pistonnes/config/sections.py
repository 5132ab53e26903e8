"""The sections of a run's configuration: one frozen dataclass per section, and the names.

Every field carries its unit, a one-line meaning and its admissible range in its
metadata, so that the default config file, the validation messages and the Parquet
units all come from one place. Defaults are those of MODEL.md §2; SI units unless the
key's name says otherwise (``speed_rpm``, ``*_deg``, ``*_bar``). Also here: how a
parameter is named (``section.key``, ``absorber.J.key`` with several absorbers) and
its dataset column (:func:`column_of`), and each section's parsing from a plain dict.
The whole config (pistonnes.config.core.Config) is built from these.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from pistonnes.config.fields import param
from pistonnes.config.piston import BASE_KEYS, Piston, law_fields, law_keys, law_of_key, piston_section
from pistonnes.errors import ConfigError, shown
from pistonnes.model.contacts import DEFAULT_CONTACT
from pistonnes.model.layout import MAX_ABSORBERS
from pistonnes.model.parameters import (  # noqa: F401 (the checks of every key, re-exported)
    Check,
    at_least,
    below,
    between,
    integer_from,
    nonnegative,
    one_of,
    positive,
)

MAX_INT = 2**31 - 1  # every integer key fits 32 bits (no OverflowError where it reaches numpy or a kernel)

# --------------------------------------------------------------------------- checks
# A check takes a value and returns None when it is admissible, else the phrase that
# completes "expected ..." (pistonnes.model.parameters holds the numeric ones, which
# the contact laws' parameters use too).


def device_name(v):
    if v in ("auto", "cpu", "cuda") or (v.startswith("cuda:") and v[5:].isdigit()):
        return None
    return "'auto', 'cpu', 'cuda' or 'cuda:N'"


# ------------------------------------------------------------------------- sections


@dataclass(frozen=True, kw_only=True)
class Engine:
    """Crank train geometry (MODEL.md §2-3)."""

    bore: float = param(0.096, "m", "cylinder bore B", positive)
    stroke: float = param(0.0621, "m", "stroke, twice the crank radius r", positive)
    conrod: float = param(0.1047, "m", "connecting-rod length l, centre to centre", positive)
    compression_ratio: float = param(12.0, "-", "compression ratio CR", lambda v: None if v > 1 else "a number > 1")
    crank_offset: float = param(0.0, "m", "crank offset d, lateral, + toward the thrust side")
    g: float = param(9.81, "m/s^2", "gravity along -y (vertical engine, head up)", nonnegative)


@dataclass(frozen=True, kw_only=True)
class Pressure:
    """Cylinder pressure p(theta): single-zone Wiebe model or measured traces (MODEL.md §3)."""

    model: str = param(
        "wiebe", "-", "'wiebe' (single-zone closed cycle) or 'trace' (measured)", one_of("wiebe", "trace")
    )
    p_crankcase_bar: float = param(1.0, "bar", "crankcase pressure p_cc under the piston", nonnegative)
    ivc_deg: float = param(
        -140.0, "deg", "inlet valve closing: start of the closed cycle, after intake BDC", between(-180, 0)
    )
    p_ivc_bar: float = param(1.0, "bar", "cylinder pressure at inlet valve closing", positive)
    kappa: float = param(
        1.32, "-", "ratio of specific heats of the charge", lambda v: None if v > 1 else "a number > 1"
    )
    soc_deg: float = param(-15.0, "deg", "start of combustion", between(-180, 180))
    burn_deg: float = param(50.0, "deg", "combustion duration (Wiebe Delta theta)", positive)
    wiebe_a: float = param(5.0, "-", "Wiebe efficiency factor a_w", positive)
    wiebe_m: float = param(2.0, "-", "Wiebe form factor m_w", nonnegative)
    q_total: float = param(900.0, "J", "heat released per cycle Q_tot", nonnegative)
    evo_deg: float = param(130.0, "deg", "exhaust valve opening: end of the closed cycle", between(0, 360))
    blowdown_end_deg: float = param(180.0, "deg", "end of blow-down to exhaust pressure", between(0, 360))
    p_exhaust_bar: float = param(1.1, "bar", "cylinder pressure in the exhaust stroke", positive)
    p_intake_bar: float = param(0.95, "bar", "cylinder pressure in the intake stroke", positive)
    gas_exchange_deg: float = param(
        20.0, "deg", "half-width of the exhaust-to-intake blend around gas-exchange TDC", between(0, 90)
    )
    trace: str = param("", "-", "trace model: CSV or Parquet with columns speed_rpm, theta_deg, p")
    trace_unit: str = param("bar", "-", "unit of the trace's p column: 'bar' or 'Pa'", one_of("bar", "Pa"))


@dataclass(frozen=True, kw_only=True)
class Speed:
    """Mean engine speed and the crank-speed model theta_dot(theta) (MODEL.md §3)."""

    speed_rpm: float = param(3500.0, "rpm", "mean engine speed N", positive)
    model: str = param(
        "flywheel",
        "-",
        "'flywheel', 'constant', 'harmonic' or 'trace'",
        one_of("flywheel", "constant", "harmonic", "trace"),
    )
    flywheel_inertia: float = param(0.02, "kg m^2", "flywheel model: lumped crank-train inertia J", positive)
    orders: tuple = param((), "-", "harmonic model: engine orders of the speed ripple (multiples of crank frequency)")
    amplitudes: tuple = param((), "-", "harmonic model: ripple amplitude per order, as a fraction of the mean speed")
    phases_deg: tuple = param((), "deg", "harmonic model: phase per order")
    trace: str = param("", "-", "trace model: CSV or Parquet with columns speed_rpm, theta_deg, omega")
    trace_unit: str = param("rpm", "-", "unit of the trace's omega column: 'rpm' or 'rad/s'", one_of("rpm", "rad/s"))


@dataclass(frozen=True, kw_only=True)
class Absorber:
    """Pendulum nonlinear energy sink on the piston pin (MODEL.md §2, §4)."""

    enabled: bool = param(True, "-", "integrate the 3-DOF piston with absorber beside its 2-DOF baseline")
    mass_ratio: float = param(0.125, "-", "absorber mass ratio mu = m_t / (m_pis + m_pin)", positive)
    L_t: float = param(0.05, "m", "pendulum length", positive)
    k_t: float = param(65.0, "N m/rad^3", "cubic torsional stiffness", nonnegative)
    k_l: float = param(0.0, "N m/rad", "linear torsional stiffness", nonnegative)
    c_t: float = param(0.01, "N m s/rad", "torsional damping", nonnegative)


@dataclass(frozen=True, kw_only=True)
class Solver:
    """Newmark average acceleration with fixed-point corrector (MODEL.md §5-6)."""

    dt: float = param(5e-6, "s", "time step h", positive, below(1e-3))
    tol: float = param(
        1e-3,
        "-",
        "corrector's relative tolerance on each acceleration component (docs/convergence.md)",
        positive,
        below(1.0),
    )
    atol: float = param(
        1e-3, "m/s^2, rad/s^2", "absolute floor of the convergence test on e_t_dd, e_b_dd, gamma_dd", nonnegative
    )
    max_iter: int = param(20, "-", "corrector iterations allowed per step", at_least(1))
    predictor: int = param(
        4,
        "-",
        "order of the polynomial through the last accelerations that starts each step's corrector, 1 to 5 (docs/convergence.md)",
        integer_from(1, 5),
    )
    warmup_cycles: int = param(
        3,
        "-",
        "engine cycles (720 deg each) integrated before measuring, at least; more where a design's start-up transient needs them",
        at_least(0),
    )
    eval_cycles: int = param(10, "-", "engine cycles measured for the cycle statistics", at_least(1))
    warmup_decay_times: float = param(
        30.0,
        "-",
        "least warm-up of a damped pendulum, in its decay times 2 m_t L_t^2 / c_t, before its window is checked (docs/convergence.md, 'Replicates')",
        nonnegative,
    )
    settle_budget_cycles: int = param(
        27,
        "-",
        "engine cycles a design's stationarity check may go on past its first chance (its least warm-up, a check window and a window) before it is flagged unsettled (docs/convergence.md)",
        at_least(0),
    )
    max_warmup_cycles: int = param(
        150,
        "-",
        "most warm-up cycles a design may take to become stationary before it is flagged unsettled (docs/convergence.md)",
        at_least(0),
    )
    replicates: int = param(
        8,
        "-",
        "independent starts of every design and baseline (docs/convergence.md, 'Replicates'): k >= 2 draws k starts from start_seed, as rows of the same batch; 1 is MODEL.md's start alone",
        integer_from(1, 64),
    )
    start_seed: int = param(
        1,
        "-",
        "seed of the replicates' drawn starts (the same k starts for every design and its baseline)",
        at_least(0),
    )
    start_angle: float = param(
        0.2,
        "rad",
        "replicates' initial pendulum angles are drawn uniformly in [-start_angle, start_angle]",
        between(0.0, 1.5),
    )
    precision: str = param(
        "float64", "-", "floating point of the integration: 'float64' or 'float32'", one_of("float64", "float32")
    )
    device: str = param("auto", "-", "'auto' (CUDA if present, else CPU), 'cpu', 'cuda' or 'cuda:N'", device_name)
    history_stride: int = param(1, "-", "pistonnes run: keep every n-th step in history.parquet", at_least(1))

    @property
    def max_cycles(self) -> int:
        """Engine cycles a design may run at most: max_warmup_cycles + eval_cycles (the
        drive tables cover as many)."""
        return self.max_warmup_cycles + self.eval_cycles


SECTIONS: dict[str, type] = {
    "engine": Engine,
    "pressure": Pressure,
    "speed": Speed,
    "piston": piston_section(DEFAULT_CONTACT),  # another law's: piston.piston_section
    "absorber": Absorber,
    "solver": Solver,
}


# Keys added after datasets were first written, with their defaults: a config that
# leaves one at its default hashes as it did before the key existed (hashed_settings),
# and a dataset written before it resumes (its settings read as holding the default).
LATER_KEYS = {"piston.contact": DEFAULT_CONTACT}


def hashed_settings(config: dict, ignore: tuple[str, ...] = ()) -> dict:
    """What a config's hash is of: a resolved config (Config.to_dict) less ``ignore``
    (as :func:`without`) and less the LATER_KEYS that hold their default."""
    at_default = tuple(name for name, default in LATER_KEYS.items() if _lookup(config, name) == default)
    return without(config, (*ignore, *at_default))


def with_later_keys(config: dict) -> dict:
    """A resolved config (a manifest's, a dataset's) with the LATER_KEYS it lacks at
    their defaults, as the config would have been resolved today; the dict given is left
    as it is."""
    out = {s: dict(keys) if isinstance(keys, dict) else keys for s, keys in config.items()}
    for name, default in LATER_KEYS.items():
        section, _, key = name.partition(".")
        if isinstance(out.get(section), dict):
            out[section].setdefault(key, default)
    return out


def _lookup(config: dict, name: str):
    section, _, key = name.partition(".")
    table = config.get(section)
    return table.get(key) if isinstance(table, dict) else None


def without(config: dict, ignore: tuple[str, ...]) -> dict:
    """A resolved config (a dict, Config.to_dict) less the ``section.key`` names and
    whole sections in ``ignore``; the dict given is left as it is."""
    out = {s: dict(keys) if isinstance(keys, dict) else keys for s, keys in config.items()}
    for name in ignore:
        section, _, key = name.partition(".")
        if not key:
            out.pop(section, None)
        elif isinstance(out.get(section), dict):
            out[section].pop(key, None)
    return out


def section_dict(section) -> dict:
    return {
        f.name: (list(v) if isinstance(v := getattr(section, f.name), tuple) else v)
        for f in dataclasses.fields(section)
    }


# ------------------------------------------------------------------ parameter index


def section_fields(section: str) -> dict[str, dataclasses.Field]:
    """Every key a section may have, with its field: for ``piston``, the parameters of
    every registered contact law besides the geometry and ``contact``."""
    fields = {f.name: f for f in dataclasses.fields(SECTIONS[section])}
    if section == "piston":
        fields.update({f.name: f for f in law_fields() if f.name not in fields})
    return fields


def parameter_names() -> dict[str, list[str]]:
    """Map each key name to the sections that define it (``trace`` is in two)."""
    index: dict[str, list[str]] = {}
    for section in SECTIONS:
        for name in section_fields(section):
            index.setdefault(name, []).append(section)
    return index


def split_name(name: str) -> tuple[str, int | None, str]:
    """``section.key`` -> (section, None, key); ``absorber.J.key`` -> ('absorber', J, key).
    The name is one resolve_name returned (nothing is checked here)."""
    parts = name.split(".")
    if len(parts) == 3:
        return parts[0], int(parts[1]), parts[2]
    section, key = parts
    return section, None, key


def column_of(name: str) -> str:
    """The dataset column of a dotted parameter: the bare key (``k_t``, ``speed_rpm``),
    or ``key_J`` for absorber J of a config of several (``absorber.2.k_t`` -> ``k_t_2``):
    the names layout.Model gives the columns of its design rows."""
    _, j, key = split_name(name)
    return key if j is None else f"{key}_{j}"


def absorbers_phrase(n: int) -> str:
    return "1 absorber" if n == 1 else f"{n} absorbers"


def absorber_names(key: str, n: int) -> str:
    """How absorber parameter ``key`` is named in a config of ``n`` absorbers, for
    messages: ``k_t`` for one, ``absorber.1.k_t to absorber.3.k_t`` for several."""
    if n == 1:
        return f"{key} (or absorber.{key}, absorber.1.{key})"
    listed = " or ".join(f"absorber.{j}.{key}" for j in range(1, n + 1)) if n <= 3 else None
    return listed or f"absorber.1.{key} to absorber.{n}.{key}"


def canonical_name(name: str, n: int, where: str, value) -> str:
    """A resolved name (resolve_name) against a config of ``n`` absorbers: with one,
    absorber 1 is ``absorber.key`` (``absorber.1.key`` accepted); with several, every
    absorber parameter needs its index, 1 to n. ``where`` (``[sweep] absorber.3.k_t``)
    and ``value`` (as written) start the message of a ConfigError."""
    section, j, key = split_name(name)
    if section != "absorber":
        return name
    written = shown(value)
    if j is not None and j > n:
        raise ConfigError(
            f"{where} = {written}: absorber {j} does not exist, the config has {absorbers_phrase(n)}; "
            f"expected {absorber_names(key, n)}",
            key=name,
        )
    if n == 1:
        return f"absorber.{key}"
    if j is None:
        raise ConfigError(
            f"{where} = {written}: the config has {n} absorbers ([[absorber]] tables), so {key} does not say which; "
            f"expected {absorber_names(key, n)}",
            key=name,
        )
    return name


ABSORBER_INDEX = "absorbers are numbered 1, 2, ... in the order of their [[absorber]] tables"


def resolve_name(name: str) -> str:
    """``k_t`` -> ``absorber.k_t``; ``section.name`` passes through once checked;
    ``absorber.J.name`` (J = 1, 2, ...: the J-th [[absorber]] table) likewise, with J
    written canonically. Whether absorber J exists is for canonical_name to say."""
    index = parameter_names()
    if name.count(".") == 2:
        section, number, key = name.split(".")
        if section != "absorber":
            raise ConfigError(
                f"unknown parameter {name!r}: only absorbers are numbered; expected section.key, or absorber.J.key",
                key=name,
            )
        if not number.isdigit() or int(number) < 1:
            raise ConfigError(
                f"unknown parameter {name!r}: absorber index {number!r}: {ABSORBER_INDEX}; "
                f"expected absorber.1.{key}, absorber.2.{key}, ...",
                key=name,
            )
        keys = [f.name for f in dataclasses.fields(Absorber)]
        if key not in keys:
            raise ConfigError(
                f"unknown parameter {name!r}: an absorber has no key {key!r}; expected absorber.{int(number)}.KEY with KEY one of "
                + ", ".join(keys),
                key=name,
            )
        return f"absorber.{int(number)}.{key}"
    if "." in name:
        section, key = name.split(".", 1)
        if section in SECTIONS and key in index and section in index[key]:
            return name
        raise ConfigError(f"unknown parameter {shown(name)}: expected section.key of a known parameter", key=name)
    sections = index.get(name)
    if not sections:
        raise ConfigError(
            f"unknown parameter {name!r}: expected a key of " + ", ".join(f"[{s}]" for s in SECTIONS), key=name
        )
    if len(sections) > 1:
        raise ConfigError(
            f"parameter {name!r} is in " + " and ".join(f"[{s}]" for s in sections) + ": write it as section.name",
            key=name,
        )
    return f"{sections[0]}.{name}"


def field_spec(dotted: str) -> dict:
    section, _, key = split_name(dotted)
    f = section_fields(section).get(key)
    if f is None:
        raise KeyError(dotted)
    return dict(f.metadata, default=f.default)


def value_in_dict(config: dict, name: str):
    """The value of dotted parameter ``name`` in a resolved config as plain data
    (Config.to_dict, a dataset's metadata): ``absorber`` is a table or, with several
    absorbers, a list of tables."""
    section, j, key = split_name(name)
    table = config[section]
    if isinstance(table, list):
        table = table[(j or 1) - 1]
    return table[key]


# ---------------------------------------------------------------------- validation


def coerce(section: str, f: dataclasses.Field, value):
    """Type-check one value from TOML against its field; returns the typed value."""
    name = f"[{section}] {f.name} = {shown(value)}"
    kind = f.metadata["kind"]
    unit = f.metadata["unit"]
    unit_note = f" ({unit})" if unit not in ("-", "") else ""
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: expected a number{unit_note}", key=f"{section}.{f.name}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name}: expected a finite number{unit_note}", key=f"{section}.{f.name}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name}: expected an integer", key=f"{section}.{f.name}")
        if not -MAX_INT - 1 <= value <= MAX_INT:  # it reaches the kernels and numpy as a 32-bit integer
            raise ConfigError(
                f"{name}: expected an integer from {-MAX_INT - 1:,} to {MAX_INT:,} (32 bits)", key=f"{section}.{f.name}"
            )
    elif kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected true or false", key=f"{section}.{f.name}")
    elif kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string", key=f"{section}.{f.name}")
    elif kind is tuple:
        if not isinstance(value, (list, tuple)) or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in value
        ):
            raise ConfigError(f"{name}: expected a list of finite numbers{unit_note}", key=f"{section}.{f.name}")
        value = tuple(float(x) for x in value)
    for check in f.metadata["checks"]:
        expected = check(value)
        if expected:
            raise ConfigError(f"{name}: expected {expected}{unit_note}", key=f"{section}.{f.name}")
    return value


_CONTACT = next(f for f in dataclasses.fields(Piston) if f.name == "contact")  # checked before the law's keys


def build_section(section: str, raw, label: str | None = None) -> Any:
    """A section's dataclass from its table; ``label`` names it in messages and error
    keys (``absorber.2`` for the second [[absorber]] table; default the section)."""
    cls = SECTIONS[section]
    label = label or section
    if not isinstance(raw, dict):
        raise ConfigError(f"[{label}] = {shown(raw)}: expected a table of keys", key=label)
    if section == "piston":  # its law says which keys it has
        cls = piston_section(coerce(label, _CONTACT, raw.get("contact", DEFAULT_CONTACT)))
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in raw.items():
        if key not in fields:
            raise ConfigError(
                f"[{label}] {key} = {shown(value)}: {_not_a_key(section, key, raw)}; expected one of "
                + ", ".join(fields),
                key=f"{label}.{key}",
            )
        values[key] = coerce(label, fields[key], value)
    return cls(**values)


def _not_a_key(section: str, key: str, values: dict) -> str:
    """Why ``key`` is not one of the section's: unknown, or another contact law's."""
    law = law_of_key(key) if section == "piston" else None
    if law is None:
        return "unknown key"
    return f"a parameter of contact law {law!r}, not of contact = {values.get('contact', DEFAULT_CONTACT)!r}"


def replaced_piston(piston: Piston, changes: dict) -> Piston:
    """``piston`` with some keys changed (their values unchecked: check_config checks
    them). A change of ``contact`` makes a section of the new law: the geometry kept,
    the law's parameters at their defaults but those ``changes`` gives."""
    contact = changes.get("contact", piston.contact)
    if contact != piston.contact:
        coerce("piston", _CONTACT, contact)  # a registered law, or its one-line error
    keys = law_keys(contact)
    for key, value in changes.items():
        if key not in keys:
            raise ConfigError(
                f"[piston] {key} = {shown(value)}: {_not_a_key('piston', key, {'contact': contact})}; expected one of "
                + ", ".join(keys),
                key=f"piston.{key}",
            )
    if contact == piston.contact:
        return dataclasses.replace(piston, **changes)
    kept = {k: getattr(piston, k) for k in BASE_KEYS}
    return piston_section(contact)(**{**kept, **changes})


def absorber_label(j: int, n: int) -> str:
    """How absorber j of n is named in messages and error keys: ``absorber`` for one,
    ``absorber.J`` for several."""
    return "absorber" if n == 1 else f"absorber.{j}"


def build_absorbers(raw) -> tuple[Absorber, tuple[Absorber, ...]]:
    """The first absorber and the others from ``[absorber]`` (a table) or ``[[absorber]]``
    (a list of tables, as TOML reads an array of tables)."""
    if isinstance(raw, dict):
        return build_section("absorber", raw), ()
    if not isinstance(raw, list):
        raise ConfigError(
            f"absorber = {shown(raw)}: expected an [absorber] table or [[absorber]] tables", key="absorber"
        )
    n = len(raw)
    if not 1 <= n <= MAX_ABSORBERS:
        raise ConfigError(
            f"[[absorber]]: {n} tables; expected 1 to {MAX_ABSORBERS} absorbers, one [[absorber]] table each",
            key="absorber",
        )
    for j, table in enumerate(raw, start=1):
        if not isinstance(table, dict):
            raise ConfigError(
                f"[[absorber]] {j} = {shown(table)}: expected a table of keys ({ABSORBER_INDEX})",
                key=f"absorber.{j}",
            )
    first = build_section("absorber", raw[0], absorber_label(1, n))
    rest = []
    for j, table in enumerate(raw[1:], start=2):
        label = absorber_label(j, n)
        if "enabled" in table and table["enabled"] != first.enabled:
            raise ConfigError(
                f"[{label}] enabled = {shown(table['enabled'])}: the absorbers are switched on and off together, "
                f"by the first [[absorber]] table (enabled = {shown(first.enabled)}); expected enabled in the first table only",
                key=f"{label}.enabled",
            )
        rest.append(build_section("absorber", {**table, "enabled": first.enabled}, label))
    return first, tuple(rest)


# parameters of the piston section that change the drive tables (its baseline's too)
DRIVE_PISTON_KEYS = {"piston.m_pis", "piston.m_pin", "piston.C_p"}


def axis_kind(name: str) -> str:
    """'drive', 'piston' or 'absorber': what a change of this parameter invalidates."""
    section = name.split(".")[0]
    if section in ("engine", "pressure", "speed") or name in DRIVE_PISTON_KEYS:
        return "drive"
    return section  # piston or absorber
