"""The ``[sweep]`` section as a frozen, validated object, parsed when the config loads.

Axes are config parameters keyed by name (``k_t``) or ``section.name`` where a name is
in two sections (``[sweep.piston] clearance = ...`` is read as ``piston.clearance``).
Each is a list, ``{start, stop, num}`` or ``{start, stop, step}`` (stop included): grid
axes, whose product is the grid. With ``mode = "random"`` or ``"lhs"``, axes written
``{start, stop}`` are sampled ``n`` times with ``seed`` (pistonnes.sweep.grid). Random
and Latin-hypercube axes may only be absorber parameters: everything that changes the
drive or the baseline must be a grid axis. With ``mode = "sobol"`` the ``{start, stop}``
axes, of any kind, are sampled jointly by Saltelli's scheme on a scrambled Sobol sequence
(SALib): ``n`` base samples (a power of 2), ``n (k + 2)`` points for k axes, the same at
every grid point; where one of them changes the baseline, each point is its own operating
point. ``[sweep.scenarios]`` holds uncertain parameters (pistonnes.config.scenarios): ``n``
samples crossed with every design, each sample an operating point of its own. Counts
(``num``, ``n``, ``seed``, ``limit``) are integers, which may be written as floats with no
fraction (``num = 1e3``); a sweep larger than ``limit`` (20 million unless raised, at most
2**53) is refused before any value is expanded.

:meth:`SweepSpec.parse` checks the section on its own (names, forms, numbers);
:func:`pistonnes.config.core.check_sweep` checks it against the rest of the config (every design admissible,
the absorber enabled where its parameters are swept, the design limit). Both raise a
one-line :class:`ConfigError` that names the key, the value and what was expected.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np

from pistonnes.config.scenarios import ScenarioSpec
from pistonnes.config.sections import axis_kind, canonical_name, column_of, field_spec, resolve_name
from pistonnes.errors import ConfigError, shown

# piston keys that change the drive (reciprocating mass, rod angle) besides the baseline
RESERVED = ("mode", "n", "seed", "limit", "scenarios")
DEFAULT_LIMIT = 20_000_000
MODES = ("grid", "random", "lhs", "sobol")
MAX_SOBOL_BASE = 1 << 20
SECTION_TABLES = ("engine", "pressure", "speed", "piston", "absorber", "solver")
MAX_AXIS_VALUES = 10_000_000  # an axis' values are held in memory (80 MB at this size)
MAX_LIMIT = 2**53  # design ids are 64-bit integers, exact as float64 too


@dataclass(frozen=True)
class AxisSpec:
    """One swept parameter as written: ``key`` as in the section (``k_t``,
    ``piston.clearance``), ``name`` the dotted parameter (``absorber.k_t``), and its
    form: "list" (``items``), "num" (``start``, ``stop``, ``num``), "step" (``start``,
    ``stop``, ``step``) or "range" (``start``, ``stop``: sampled). Values are in the
    key's unit (SI unless its name says otherwise)."""

    key: str
    name: str
    form: str
    items: tuple[float, ...] = ()
    start: float | None = None
    stop: float | None = None
    num: int | None = None
    step: float | None = None

    @property
    def column(self) -> str:
        """Column name in the dataset: the bare key (``k_t``, ``speed_rpm``), ``k_t_2``
        for ``absorber.2.k_t`` (config.column_of)."""
        return column_of(self.name)

    @property
    def kind(self) -> str:
        return axis_kind(self.name)

    @property
    def sampled(self) -> bool:
        return self.form == "range"

    def named(self, name: str) -> AxisSpec:
        """The same axis under another (canonical) parameter name."""
        return dataclasses.replace(self, name=name)

    def count(self) -> int:
        """Number of grid values (0 for a sampled axis)."""
        if self.form == "list":
            return len(self.items)
        if self.form == "num":
            return self.num
        if self.form == "step":
            return _step_count(self.start, self.stop, self.step)
        return 0

    def values(self) -> np.ndarray | None:
        """The grid values, or None for a sampled axis."""
        if self.form == "list":
            return np.array(self.items, dtype=np.float64)
        if self.form == "num":
            return np.linspace(self.start, self.stop, self.num)
        if self.form == "step":
            values = self.start + self.step * np.arange(self.count())
            values[-1] = min(values[-1], self.stop)
            return values
        return None

    def extremes(self) -> tuple[float, float]:
        """The smallest and largest value (without expanding a range's values)."""
        if self.form == "list":
            return (min(self.items), max(self.items))
        if self.form == "step":
            return (self.start, min(self.start + self.step * (self.count() - 1), self.stop))
        if self.form == "num" and self.num == 1:
            return (self.start, self.start)
        return (min(self.start, self.stop), max(self.start, self.stop))

    def raw(self):
        """The axis as TOML writes it (a list or a table)."""
        if self.form == "list":
            return list(self.items)
        if self.form == "num":
            return {"start": self.start, "stop": self.stop, "num": self.num}
        if self.form == "step":
            return {"start": self.start, "stop": self.stop, "step": self.step}
        return {"start": self.start, "stop": self.stop}

    def with_items(self, values) -> AxisSpec:
        """The same parameter swept over the listed ``values`` instead."""
        return AxisSpec(self.key, self.name, "list", tuple(float(v) for v in values))


def _step_count(start: float, stop: float, step: float) -> int:
    ratio = min((stop - start) / step, 1e300)  # a step too small to count: more values than any limit
    return int(math.floor(ratio + 1e-9)) + 1


def whole(value) -> int | None:
    """An integer count as TOML may write it (``1000`` or ``1e3``), or None if it is not
    one (a fraction, a boolean, text)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
        return int(value)
    return None


def count_text(n: int) -> str:
    """A count for a message: digits with commas, or 1.2e+17 past a quadrillion."""
    return f"{n:,}" if n < 10**15 else f"{float(n):.3g}"


@dataclass(frozen=True)
class SweepSpec:
    """The ``[sweep]`` section: axes in config order (the last varies fastest in
    design_id), the sampling ``mode`` with ``n`` samples per grid point and their
    ``seed``, and the most designs allowed (``limit``). An empty spec is one design."""

    axes: tuple[AxisSpec, ...] = ()
    mode: str = "grid"
    n: int | None = None
    seed: int = 0
    limit: int = DEFAULT_LIMIT
    scenarios: ScenarioSpec | None = None

    @property
    def empty(self) -> bool:
        return not self.axes and self.mode == "grid" and self.limit == DEFAULT_LIMIT and self.scenarios is None

    def samples_per_point(self) -> int:
        """Designs sampled per grid point (and scenario): n, or n (k + 2) for Sobol."""
        if self.mode == "grid":
            return 1
        if self.mode == "sobol":
            return self.n * (sum(a.sampled for a in self.axes) + 2)
        return self.n

    def size(self) -> int:
        """Number of designs: the product of the grid axes' lengths, times the samples per
        point and the scenarios."""
        grid = math.prod(a.count() for a in self.axes if not a.sampled)
        return grid * self.samples_per_point() * (self.scenarios.n if self.scenarios else 1)

    def axis(self, column: str) -> AxisSpec:
        for a in self.axes:
            if a.column == column or a.key == column or a.name == column:
                return a
        raise KeyError(column)

    def to_dict(self) -> dict:
        """The section as TOML would hold it (``SweepSpec.parse`` reads it back equal)."""
        out = {a.key: a.raw() for a in self.axes}
        if self.mode != "grid":
            out.update(mode=self.mode, n=self.n, seed=self.seed)
        if self.limit != DEFAULT_LIMIT:
            out["limit"] = self.limit
        if self.scenarios is not None:
            out["scenarios"] = self.scenarios.to_dict()
        return out

    def with_axes(self, **values) -> SweepSpec:
        """A copy with some axes (by column or key) swept over listed values instead,
        in the same order."""
        unknown = set(values) - {a.column for a in self.axes} - {a.key for a in self.axes}
        if unknown:
            raise KeyError(", ".join(sorted(unknown)))
        axes = tuple(
            a.with_items(values[a.key if a.key in values else a.column]) if a.key in values or a.column in values else a
            for a in self.axes
        )
        return SweepSpec(axes, self.mode, self.n, self.seed, self.limit, self.scenarios)

    def for_absorbers(self, n: int) -> SweepSpec:
        """The spec with its absorber axes named for a config of ``n`` absorbers
        (config.canonical_name: ``absorber.k_t`` with one, ``absorber.J.k_t`` with
        several); a missing index, or one past n, is a ConfigError."""
        axes = []
        for a in self.axes:
            try:
                name = canonical_name(a.name, n, f"[sweep] {a.key}", a.raw())
            except ConfigError as exc:
                raise ConfigError(str(exc), key=f"sweep.{a.key}") from None
            axes.append(a if name == a.name else a.named(name))
        names = [a.name for a in axes]
        for a in axes:
            if names.count(a.name) > 1:
                raise ConfigError(
                    f"[sweep] {a.key}: {a.name} is swept twice; expected one axis per parameter", key=f"sweep.{a.key}"
                )
        if names == [a.name for a in self.axes]:
            return self
        return dataclasses.replace(self, axes=tuple(axes))

    @classmethod
    def parse(cls, raw) -> SweepSpec:
        """Validate a ``[sweep]`` mapping (as read from TOML) on its own."""
        if not isinstance(raw, dict):
            raise ConfigError(f"[sweep] = {shown(raw)}: expected a table of keys", key="sweep")
        raw = dict(raw)
        scenarios = raw.pop("scenarios", None)
        scenarios = None if scenarios is None else ScenarioSpec.parse(scenarios, "[sweep.scenarios]")
        mode = raw.pop("mode", "grid")
        if mode not in MODES:
            raise ConfigError(
                f"[sweep] mode = {shown(mode)}: expected one of " + ", ".join(repr(m) for m in MODES), key="sweep.mode"
            )
        n = raw.pop("n", None)
        seed = raw.pop("seed", 0)
        limit = raw.pop("limit", DEFAULT_LIMIT)
        if mode == "grid" and n is not None:
            raise ConfigError(
                f"[sweep] n = {shown(n)}: sample counts go with mode = 'random', 'lhs' or 'sobol'; expected no n in a grid sweep",
                key="sweep.n",
            )
        if mode != "grid" and n is None:
            raise ConfigError(
                f"[sweep] mode = {mode!r} without n: expected n = the number of samples per grid point, an integer >= 1",
                key="sweep.mode",
            )
        if mode != "grid" and (whole(n) is None or whole(n) < 1):
            raise ConfigError(
                f"[sweep] n = {shown(n)}: expected the number of samples per grid point, an integer >= 1, for mode = {mode!r}",
                key="sweep.n",
            )
        if whole(seed) is None or whole(seed) < 0:
            raise ConfigError(f"[sweep] seed = {shown(seed)}: expected an integer >= 0", key="sweep.seed")
        if whole(limit) is None or not 1 <= whole(limit) <= MAX_LIMIT:
            raise ConfigError(
                f"[sweep] limit = {shown(limit)}: expected an integer from 1 to {MAX_LIMIT:,} (the most designs this sweep may have)",
                key="sweep.limit",
            )
        n, seed, limit = whole(n), whole(seed), whole(limit)
        flat = flatten_axes(raw)
        axes = []
        seen = set()
        for key, spec in flat.items():
            axis = _axis_from_spec(key, spec, mode)
            if axis.name in seen:
                raise ConfigError(
                    f"[sweep] {key}: {axis.name} is swept twice; expected one axis per parameter", key=f"sweep.{key}"
                )
            seen.add(axis.name)
            axes.append(axis)
        if mode != "grid" and not any(a.sampled for a in axes):
            raise ConfigError(
                f"[sweep] mode = {shown(mode)}: expected at least one sampled axis written {{start, stop}}",
                key="sweep.mode",
            )
        if mode == "sobol" and (n & (n - 1) or n > MAX_SOBOL_BASE):
            raise ConfigError(
                f"[sweep] n = {n}: Saltelli's scheme on a Sobol sequence needs a power of 2; expected 1, 2, 4, ... up to {MAX_SOBOL_BASE:,}",
                key="sweep.n",
            )
        if scenarios is not None:
            for u in scenarios.uncertain:
                if u.name in seen:
                    raise ConfigError(
                        f"[sweep.scenarios] {u.key}: {u.name} is also a [sweep] axis; expected it in one of the two",
                        key=f"sweep.scenarios.{u.key}",
                    )
        return cls(
            axes=tuple(axes),
            mode=mode,
            n=n if mode != "grid" else None,
            seed=seed,
            limit=limit,
            scenarios=scenarios,
        )


def _is_range(spec) -> bool:
    return isinstance(spec, dict) and bool({"start", "stop"} & set(spec))


def flatten_axes(raw: dict) -> dict:
    """Nested tables as dotted keys: ``[sweep.piston] clearance = ...`` is the axis
    ``piston.clearance``, ``[sweep.absorber.2] k_t = ...`` (or ``absorber.2.k_t = ...``,
    which TOML reads as the same tables) the axis ``absorber.2.k_t``. A table with
    ``start`` or ``stop`` is an axis, not a nesting."""
    flat = {}
    for key, spec in raw.items():
        if isinstance(spec, dict) and key in SECTION_TABLES and not _is_range(spec):
            for sub, subspec in spec.items():
                if key == "absorber" and isinstance(subspec, dict) and not _is_range(subspec):
                    for leaf, leafspec in subspec.items():  # absorber.J.key
                        flat[f"{key}.{sub}.{leaf}"] = leafspec
                else:
                    flat[f"{key}.{sub}"] = subspec
        else:
            flat[key] = spec
    return flat


def _where(name):
    return f"[sweep] {name}"


def _axis_from_spec(key: str, spec, mode: str) -> AxisSpec:
    try:
        name = resolve_name(key)
    except ConfigError as exc:
        raise ConfigError(f"[sweep] {exc}", key=f"sweep.{key}") from None
    f = field_spec(name)
    if f["kind"] is not float:
        raise ConfigError(
            f"{_where(key)} = {shown(spec)}: {name} is not a numeric parameter; expected an axis of a float parameter",
            key=f"sweep.{key}",
        )
    if name.split(".")[0] == "solver":
        raise ConfigError(
            f"{_where(key)} = {shown(spec)}: solver settings cannot be swept; expected a parameter of [engine], [pressure], [speed], [piston] or [absorber]",
            key=f"sweep.{key}",
        )

    def number(v, what):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise ConfigError(f"{_where(key)} {what} = {shown(v)}: expected a finite number", key=f"sweep.{key}")
        return float(v)

    if hasattr(spec, "tolist") and getattr(spec, "ndim", 0) == 1:  # a numpy array, from Python
        spec = spec.tolist()
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise ConfigError(f"{_where(key)} = []: expected at least one value", key=f"sweep.{key}")
        values = tuple(number(v, "value") for v in spec)
        if len(set(values)) != len(values):
            raise ConfigError(f"{_where(key)} = {shown(spec)}: expected distinct values", key=f"sweep.{key}")
        return AxisSpec(key, name, "list", values)
    if isinstance(spec, dict):
        keys = set(spec)
        if keys == {"start", "stop", "num"}:
            start, stop = number(spec["start"], "start"), number(spec["stop"], "stop")
            num = whole(spec["num"])
            if num is None or num < 1:
                raise ConfigError(
                    f"{_where(key)} num = {shown(spec['num'])}: expected an integer >= 1", key=f"sweep.{key}"
                )
            if num > 1 and stop == start:
                raise ConfigError(
                    f"{_where(key)} = {shown(spec)}: expected stop != start for num > 1", key=f"sweep.{key}"
                )
            return AxisSpec(key, name, "num", start=start, stop=stop, num=num)
        if keys == {"start", "stop", "step"}:
            start, stop, step = (number(spec[k], k) for k in ("start", "stop", "step"))
            if step <= 0 or stop < start:
                raise ConfigError(
                    f"{_where(key)} = {shown(spec)}: expected step > 0 and stop >= start", key=f"sweep.{key}"
                )
            return AxisSpec(key, name, "step", start=start, stop=stop, step=step)
        if keys == {"start", "stop"}:
            if mode == "grid":
                raise ConfigError(
                    f"{_where(key)} = {shown(spec)}: a range without num or step is sampled; expected num or step, or mode = 'random' or 'lhs'",
                    key=f"sweep.{key}",
                )
            low, high = number(spec["start"], "start"), number(spec["stop"], "stop")
            if not high > low:
                raise ConfigError(f"{_where(key)} = {shown(spec)}: expected stop > start", key=f"sweep.{key}")
            if axis_kind(name) != "absorber" and mode != "sobol":
                raise ConfigError(
                    f"{_where(key)} = {shown(spec)}: only absorber parameters can be sampled at random; {name} changes the baseline, expected a list or {{start, stop, num}}, mode = 'sobol', or an uncertain parameter in [sweep.scenarios]",
                    key=f"sweep.{key}",
                )
            return AxisSpec(key, name, "range", start=low, stop=high)
    raise ConfigError(
        f"{_where(key)} = {shown(spec)}: expected a list, {{start, stop, num}}, {{start, stop, step}} or (random/lhs) {{start, stop}}",
        key=f"sweep.{key}",
    )
