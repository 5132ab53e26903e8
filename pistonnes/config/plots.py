"""The ``[plots]`` section: which maps a sweep draws, validated when the config
loads (no matplotlib here: the sweep layer and the config loader import this module).

Keys: ``maps`` (list of [x, y] axis columns; default the pairs of k_t, c_t, speed_rpm
that are swept, else the first two axes), ``slice`` ({column = value}: where to hold an
axis, in the axis' unit; default the config's base value, or each speed for maps without
speed) and ``metrics`` (criteria of CRITERIA, the metrics table's; default all of them).
A sampled axis cannot be held, so it must be x or y of every map. :class:`PlotsSpec` is the validated section;
:func:`plot_spec` the maps it asks for, which ``pistonnes.plots.sweep`` draws.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NoReturn

from pistonnes.config.sections import value_in_dict
from pistonnes.errors import ConfigError, shown
from pistonnes.model.metrics import criteria

CRITERIA = criteria()  # the metrics table's (pistonnes.model.metrics): those with an improvement dV_
MAX_BEST_N = 10_000  # designs listed per operating point, at most (pistonnes best --n, GET .../best?n=)
PREFERRED_MAPS = (("k_t", "c_t"), ("k_t", "speed_rpm"), ("c_t", "speed_rpm"))
SPEED = "speed_rpm"  # drawn once per value when a map neither shows nor slices it
PLOT_KEYS = ("maps", "slice", "metrics")


@dataclass(frozen=True)
class MapSpec:
    """One map: the ``metrics`` (criteria) over axis columns ``x`` and ``y``.

    ``held``: each other grid axis and the value to hold it at, in the axis' unit (the
    nearest swept value is drawn); ``per``: an axis drawn once per swept value (speed),
    or None.
    """

    x: str
    y: str
    metrics: tuple[str, ...]
    held: dict[str, float]
    per: str | None = None


@dataclass(frozen=True)
class PlotsSpec:
    """The validated ``[plots]`` section; a key left out is None (its default).

    maps: (x, y) column pairs; slice: (column, value) pairs, value in the column's unit;
    metrics: criteria of CRITERIA."""

    maps: tuple[tuple[str, str], ...] | None = None
    slice: tuple[tuple[str, float], ...] | None = None
    metrics: tuple[str, ...] | None = None

    @property
    def empty(self) -> bool:
        return self.maps is None and self.slice is None and self.metrics is None

    def to_dict(self) -> dict:
        """The section as TOML would hold it (only the keys given)."""
        out = {}
        if self.maps is not None:
            out["maps"] = [list(p) for p in self.maps]
        if self.slice is not None:
            out["slice"] = dict(self.slice)
        if self.metrics is not None:
            out["metrics"] = list(self.metrics)
        return out

    @classmethod
    def parse(cls, section, axes: list[dict]) -> PlotsSpec:
        """Validate a ``[plots]`` mapping against the sweep's ``axes`` (dicts with
        ``name`` "section.key", ``column``, ``sampled``). Raises ConfigError, one line."""
        if not isinstance(section, dict):
            raise ConfigError(f"[plots] = {shown(section)}: expected a table of keys", key="plots")
        for key, value in section.items():
            if key not in PLOT_KEYS:
                _fail(key, value, "unknown key; expected maps, slice or metrics")
        columns = [a["column"] for a in axes]
        sampled = {a["column"] for a in axes if a["sampled"]}
        metrics = _metrics(section["metrics"]) if "metrics" in section else None
        sliced = _slice(section["slice"], columns, sampled) if "slice" in section else None
        maps = _maps(section["maps"], columns, sampled) if "maps" in section else None
        return cls(
            maps=tuple(maps) if maps is not None else None,
            slice=tuple((c, float(v)) for c, v in sliced.items()) if sliced is not None else None,
            metrics=metrics,
        )


def plot_spec(config: dict, axes: list[dict]) -> list[MapSpec]:
    """The maps that the ``[plots]`` section of ``config`` (a resolved config as a dict,
    as in a dataset's metadata) asks for, validated; ``axes`` as for PlotsSpec.parse."""
    spec = PlotsSpec.parse(config.get("plots") or {}, axes)
    columns = [a["column"] for a in axes]
    sampled = {a["column"] for a in axes if a["sampled"]}
    metrics = spec.metrics if spec.metrics is not None else CRITERIA
    sliced = dict(spec.slice or ())
    pairs = list(spec.maps) if spec.maps is not None else _default_maps(columns, sampled)
    base = {a["column"]: _base_value(config, a["name"]) for a in axes}
    specs = []
    for x, y in pairs:
        others = [c for c in columns if c not in (x, y)]
        per = SPEED if SPEED in others and SPEED not in sliced else None
        held = {c: float(sliced.get(c, base[c])) for c in others if c != per}
        specs.append(MapSpec(x, y, metrics, held, per))
    return specs


def _fail(key: str, value, expected: str) -> NoReturn:
    raise ConfigError(f"[plots] {key} = {shown(value)}: {expected}", key=f"plots.{key}")


def _base_value(config: dict, name: str) -> float:
    """The config's (non-swept) value of parameter ``name`` ("section.key", or
    "absorber.J.key")."""
    return value_in_dict(config, name)


def _drawable(pair, sampled: set[str]) -> bool:
    return sampled <= set(pair)


def _default_maps(columns: list[str], sampled: set[str]) -> list[tuple[str, str]]:
    pairs = [p for p in PREFERRED_MAPS if set(p) <= set(columns) and _drawable(p, sampled)]
    return pairs or [p for p in itertools.combinations(columns, 2) if _drawable(p, sampled)][:1]


def _maps(value, columns: list[str], sampled: set[str]) -> list[tuple[str, str]]:
    names = ", ".join(columns)
    if not isinstance(value, list):
        _fail("maps", value, f"expected a list of [x, y] pairs of {names}")
    for pair in value:
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            _fail("maps", value, f"{shown(pair)} is not an [x, y] pair; expected two of {names}")
        for column in pair:
            if column not in columns:
                _fail("maps", value, f"{shown(column)} is not a swept axis; expected two of {names}")
        if pair[0] == pair[1]:
            _fail("maps", value, f"{list(pair)!r} names {pair[0]!r} twice; expected two different axes of {names}")
        if not _drawable(pair, sampled):
            _fail(
                "maps",
                value,
                f"{list(pair)!r} would hold a sampled axis, which has no grid; expected {', '.join(sorted(sampled))} as x or y",
            )
    return [tuple(p) for p in value]


def _slice(value, columns: list[str], sampled: set[str]) -> dict[str, float]:
    grid = ", ".join(c for c in columns if c not in sampled)
    if not isinstance(value, dict):
        _fail("slice", value, f"expected a table {{axis = value}} of {grid}")
    for column, v in value.items():
        if column not in columns:
            _fail("slice", value, f"{column!r} is not a swept axis; expected keys among {grid}")
        if column in sampled:
            _fail("slice", value, f"{column!r} is sampled and cannot be held; expected keys among the grid axes {grid}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            _fail(
                "slice",
                value,
                f"{column} = {shown(v)} is not a number; expected a finite number in the unit of {column}",
            )
    return dict(value)


def _metrics(value) -> tuple[str, ...]:
    names = ", ".join(CRITERIA)
    if not isinstance(value, list) or not value:
        _fail("metrics", value, f"expected a non-empty list of {names}")
    for metric in value:
        if metric not in CRITERIA:
            _fail("metrics", value, f"{shown(metric)} is not a criterion; expected some of {names}")
    return tuple(value)


def figure_count(config: dict, axes: list[dict], n_values: dict[str, int]) -> int:
    """How many figures the maps of a sweep draw (before it has run: to start as many
    drawing workers ahead): one a map and slice, a map drawn per swept value of its
    ``per`` axis (``n_values``: column -> number of swept values), one for a sweep of
    one axis, none where no map can be drawn."""
    if len(axes) == 1:
        return 1
    try:
        specs = plot_spec(config, axes)
    except ConfigError:
        return 0
    return sum(n_values.get(s.per, 1) if s.per else 1 for s in specs)
