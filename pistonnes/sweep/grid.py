"""The design space of a sweep: the ``[sweep]`` section, expanded lazily into chunks.

Axes are config parameters keyed by name (``k_t``) or ``section.name`` where a name is
in two sections. Each is a list, ``{start, stop, num}`` or ``{start, stop, step}``
(stop included): grid axes, whose product is the grid. With ``mode = "random"`` or
``"lhs"``, axes written ``{start, stop}`` are sampled uniformly (or by Latin hypercube)
``n`` times with ``seed``, and the samples are crossed with the grid axes.

Ids are arithmetic, so nothing grows with the number of designs:
- design_id: mixed-radix index over (grid axes..., sample), last axis fastest;
- op_id: the same over the axes that change the 2-DOF baseline (drive and piston), so
  designs that share an operating point share its baseline;
- drive_id: the same over the axes that change the engine drive alone.
Sampled axes may only be absorber parameters: everything that changes the drive or the
baseline must be a grid axis.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, field_spec, resolve_name
from ..errors import ConfigError

# piston keys that change the drive (reciprocating mass, rod angle) besides the baseline
DRIVE_PISTON_KEYS = {"piston.m_pis", "piston.m_pin", "piston.C_p"}
RESERVED = {"mode", "n", "seed", "limit"}
DEFAULT_LIMIT = 20_000_000
MODES = ("grid", "random", "lhs")


def axis_kind(name: str) -> str:
    """'drive', 'piston' or 'absorber': what a change of this parameter invalidates."""
    section = name.split(".")[0]
    if section in ("engine", "pressure", "speed") or name in DRIVE_PISTON_KEYS:
        return "drive"
    return section  # piston or absorber


@dataclass(frozen=True)
class Axis:
    name: str  # dotted, e.g. absorber.k_t
    values: np.ndarray | None  # grid values [SI or as the key's unit], or None if sampled
    low: float = math.nan  # sampled range
    high: float = math.nan

    @property
    def kind(self) -> str:
        return axis_kind(self.name)

    @property
    def column(self) -> str:
        """Column name in the dataset: the bare key (``k_t``, ``speed_rpm``)."""
        return self.name.split(".")[1]

    @property
    def sampled(self) -> bool:
        return self.values is None

    def extremes(self) -> tuple[float, float]:
        return (self.low, self.high) if self.sampled else (float(self.values.min()), float(self.values.max()))


def _where(name):
    return f"[sweep] {name}"


def _axis_from_spec(key: str, spec, mode: str) -> Axis:
    try:
        name = resolve_name(key)
    except ConfigError as exc:
        raise ConfigError(f"[sweep] {exc}", key=f"sweep.{key}") from None
    f = field_spec(name)
    if f["kind"] is not float:
        raise ConfigError(
            f"{_where(key)} = {spec!r}: {name} is not a numeric parameter; expected an axis of a float parameter",
            key=f"sweep.{key}",
        )
    if name.split(".")[0] == "solver":
        raise ConfigError(
            f"{_where(key)} = {spec!r}: solver settings cannot be swept; expected a parameter of [engine], [pressure], [speed], [piston] or [absorber]",
            key=f"sweep.{key}",
        )

    def number(v, what):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{_where(key)} {what} = {v!r}: expected a finite number", key=f"sweep.{key}")
        return float(v)

    if isinstance(spec, list):
        if not spec:
            raise ConfigError(f"{_where(key)} = []: expected at least one value", key=f"sweep.{key}")
        values = np.array([number(v, "value") for v in spec])
        if len(np.unique(values)) != len(values):
            raise ConfigError(f"{_where(key)} = {spec!r}: expected distinct values", key=f"sweep.{key}")
        return Axis(name, values)
    if isinstance(spec, dict):
        keys = set(spec)
        if keys == {"start", "stop", "num"}:
            start, stop = number(spec["start"], "start"), number(spec["stop"], "stop")
            num = spec["num"]
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise ConfigError(f"{_where(key)} num = {num!r}: expected an integer >= 1", key=f"sweep.{key}")
            if num > 1 and stop == start:
                raise ConfigError(f"{_where(key)} = {spec!r}: expected stop != start for num > 1", key=f"sweep.{key}")
            return Axis(name, np.linspace(start, stop, num))
        if keys == {"start", "stop", "step"}:
            start, stop, step = (number(spec[k], k) for k in ("start", "stop", "step"))
            if step <= 0 or stop < start:
                raise ConfigError(f"{_where(key)} = {spec!r}: expected step > 0 and stop >= start", key=f"sweep.{key}")
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if count > 10_000_000:
                raise ConfigError(
                    f"{_where(key)} = {spec!r}: {count} values on one axis; expected fewer than 10 million",
                    key=f"sweep.{key}",
                )
            values = start + step * np.arange(count)
            values[-1] = min(values[-1], stop)
            return Axis(name, values)
        if keys == {"start", "stop"}:
            if mode == "grid":
                raise ConfigError(
                    f"{_where(key)} = {spec!r}: a range without num or step is sampled; expected num or step, or mode = 'random' or 'lhs'",
                    key=f"sweep.{key}",
                )
            low, high = number(spec["start"], "start"), number(spec["stop"], "stop")
            if not high > low:
                raise ConfigError(f"{_where(key)} = {spec!r}: expected stop > start", key=f"sweep.{key}")
            if axis_kind(name) != "absorber":
                raise ConfigError(
                    f"{_where(key)} = {spec!r}: only absorber parameters can be sampled; {name} changes the baseline, expected a list or {{start, stop, num}}",
                    key=f"sweep.{key}",
                )
            return Axis(name, None, low, high)
    raise ConfigError(
        f"{_where(key)} = {spec!r}: expected a list, {{start, stop, num}}, {{start, stop, step}} or (random/lhs) {{start, stop}}",
        key=f"sweep.{key}",
    )


@dataclass(frozen=True)
class Grid:
    """The expanded sweep. ``axes`` in config order; grid axes first in id order."""

    base: Config
    axes: tuple[Axis, ...]
    mode: str
    n_samples: int
    seed: int

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.sampled)

    @property
    def sampled_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.sampled)

    @property
    def size(self) -> int:
        return int(np.prod([len(a.values) for a in self.grid_axes], dtype=object)) * self.samples_per_point

    @property
    def samples_per_point(self) -> int:
        return self.n_samples if self.mode != "grid" else 1

    def _radices(self, axes) -> list[int]:
        return [len(a.values) for a in axes]

    @property
    def base_axes(self) -> tuple[Axis, ...]:
        """Grid axes that change the baseline (drive or piston)."""
        return tuple(a for a in self.grid_axes if a.kind != "absorber")

    @property
    def drive_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.grid_axes if a.kind == "drive")

    @property
    def n_ops(self) -> int:
        return int(np.prod(self._radices(self.base_axes), dtype=np.int64))

    @property
    def n_drives(self) -> int:
        return int(np.prod(self._radices(self.drive_axes), dtype=np.int64))

    def digits(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        """Per grid axis, the value index of each design id (and 'sample')."""
        rest = np.asarray(ids, dtype=np.int64)
        out = {}
        if self.mode != "grid":
            out["sample"] = rest % self.n_samples
            rest = rest // self.n_samples
        for a in reversed(self.grid_axes):
            out[a.name] = rest % len(a.values)
            rest = rest // len(a.values)
        return out

    def _compose(self, digits, axes) -> np.ndarray:
        idx = np.zeros(len(next(iter(digits.values()))) if digits else 0, dtype=np.int64)
        for a in axes:
            idx = idx * len(a.values) + digits[a.name]
        return idx

    def chunk(self, start: int, stop: int) -> Chunk:
        """Designs [start, stop): their parameter values and ids."""
        ids = np.arange(start, stop, dtype=np.int64)
        d = self.digits(ids)
        values = {a.name: a.values[d[a.name]] for a in self.grid_axes}
        if self.sampled_axes:
            u = self._unit_samples(d["sample"], self._compose(d, self.grid_axes))
            for j, a in enumerate(self.sampled_axes):
                values[a.name] = a.low + (a.high - a.low) * u[:, j]
        return Chunk(
            ids=ids,
            values=values,
            op_id=self._compose(d, self.base_axes) if self.base_axes else np.zeros(len(ids), np.int64),
            drive_id=self._compose(d, self.drive_axes) if self.drive_axes else np.zeros(len(ids), np.int64),
        )

    def op_chunk(self, start: int, stop: int) -> Chunk:
        """Operating points [start, stop) (baselines): values of the base axes."""
        ids = np.arange(start, stop, dtype=np.int64)
        rest = ids.copy()
        d = {}
        for a in reversed(self.base_axes):
            d[a.name] = rest % len(a.values)
            rest = rest // len(a.values)
        values = {a.name: a.values[d[a.name]] for a in self.base_axes}
        drive_id = self._compose(d, self.drive_axes) if self.drive_axes else np.zeros(len(ids), np.int64)
        return Chunk(ids=ids, values=values, op_id=ids, drive_id=drive_id)

    def drive_values(self, drive_id: int) -> dict[str, float]:
        """Values of the drive axes at one drive id."""
        rest = int(drive_id)
        out = {}
        for a in reversed(self.drive_axes):
            out[a.name] = float(a.values[rest % len(a.values)])
            rest //= len(a.values)
        return out

    def _unit_samples(self, sample: np.ndarray, point: np.ndarray) -> np.ndarray:
        """Uniform [0, 1) samples [n, n_sampled] for (grid point, sample index), the
        same whatever the chunking: counter-based, from the seed, point and index."""
        k = len(self.sampled_axes)
        flat = point * self.n_samples + sample  # the design id
        u = np.empty((len(flat), k))
        # k draws per design, in id order: jump the stream to the start of each run of
        # consecutive ids, so that any chunking draws the same numbers
        if len(flat):
            breaks = np.flatnonzero(np.diff(flat) != 1) + 1
            for seg in np.split(np.arange(len(flat)), breaks):
                bitgen = np.random.PCG64(self.seed).advance(int(flat[seg[0]]) * k)
                u[seg] = np.random.Generator(bitgen).random((len(seg), k))
        if self.mode == "lhs":
            # Latin hypercube per grid point: stratum of sample s on axis j is a keyed
            # permutation of s, jittered inside the stratum by the uniform draw
            for j in range(k):
                strata = feistel_permutation(sample, self.n_samples, key=(self.seed, j, point))
                u[:, j] = (strata + u[:, j]) / self.n_samples
        return u


@dataclass(frozen=True)
class Chunk:
    ids: np.ndarray
    values: dict[str, np.ndarray]  # dotted name -> per-design values
    op_id: np.ndarray
    drive_id: np.ndarray


def feistel_permutation(i: np.ndarray, n: int, key) -> np.ndarray:
    """A keyed pseudo-random permutation of [0, n), evaluated pointwise: a balanced
    Feistel network on the next even power of two, cycle-walked back into range.
    ``key`` may vary per element (arrays broadcast)."""
    i = np.asarray(i, dtype=np.uint64)
    bits = max(2, int(math.ceil(math.log2(max(n, 2)))))
    bits += bits % 2
    half = bits // 2
    mask = np.uint64((1 << half) - 1)
    seed_a, seed_b, point = key
    point = np.broadcast_to(np.asarray(point, dtype=np.uint64), i.shape).copy()
    round_keys = [
        np.uint64((seed_a * 0x9E3779B1 + seed_b * 0x85EBCA77 + r * 0xC2B2AE3D) & 0xFFFFFFFF) for r in range(4)
    ]

    def mix(x, rk, pt):
        z = (x ^ rk ^ (pt * np.uint64(0x27D4EB2F))) * np.uint64(0x9E3779B97F4A7C15)
        z ^= z >> np.uint64(29)
        z *= np.uint64(0xBF58476D1CE4E5B9)
        z ^= z >> np.uint64(32)
        return z & mask

    def encrypt(x, pt):
        left, right = x >> np.uint64(half), x & mask
        for rk in round_keys:
            left, right = right, left ^ mix(right, rk, pt)
        return (left << np.uint64(half)) | right

    with np.errstate(over="ignore"):
        out = encrypt(i, point)
        todo = out >= np.uint64(n)
        while np.any(todo):
            out[todo] = encrypt(out[todo], point[todo])
            todo = out >= np.uint64(n)
    return out.astype(np.int64)


def parse_sweep(cfg: Config) -> Grid:
    """The :class:`Grid` of a config's ``[sweep]`` section (an empty one: one design)."""
    raw = dict(cfg.sweep)
    mode = raw.pop("mode", "grid")
    if mode not in MODES:
        raise ConfigError(
            f"[sweep] mode = {mode!r}: expected one of " + ", ".join(repr(m) for m in MODES), key="sweep.mode"
        )
    n = raw.pop("n", None)
    seed = raw.pop("seed", 0)
    limit = raw.pop("limit", DEFAULT_LIMIT)
    if mode == "grid" and n is not None:
        raise ConfigError(
            f"[sweep] n = {n!r}: sample counts go with mode = 'random' or 'lhs'; expected no n in a grid sweep",
            key="sweep.n",
        )
    if mode != "grid" and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ConfigError(
            f"[sweep] n = {n!r}: expected the number of samples, an integer >= 1, for mode = {mode!r}", key="sweep.n"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"[sweep] seed = {seed!r}: expected an integer >= 0", key="sweep.seed")
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise ConfigError(
            f"[sweep] limit = {limit!r}: expected an integer >= 1 (the most designs this sweep may have)",
            key="sweep.limit",
        )

    # nested tables ([sweep.piston] clearance = ...) are section.name axes
    flat = {}
    for key, spec in raw.items():
        if (
            isinstance(spec, dict)
            and key in ("engine", "pressure", "speed", "piston", "absorber", "solver")
            and not ({"start", "stop"} & set(spec))
        ):
            for sub, subspec in spec.items():
                flat[f"{key}.{sub}"] = subspec
        else:
            flat[key] = spec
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
            f"[sweep] mode = {mode!r}: expected at least one sampled axis written {{start, stop}}", key="sweep.mode"
        )
    if any(a.kind == "absorber" for a in axes) and not cfg.absorber.enabled:
        raise ConfigError(
            "[sweep] sweeps absorber parameters but [absorber] enabled = false; expected enabled = true",
            key="absorber.enabled",
        )
    grid = Grid(base=cfg, axes=tuple(axes), mode=mode, n_samples=int(n or 1), seed=int(seed))
    if grid.size > limit:
        raise ConfigError(
            f"[sweep]: {grid.size:,} designs exceed the limit of {limit:,}; expected a smaller grid, or raise it explicitly with [sweep] limit = N",
            key="sweep.limit",
        )
    _check_combinations(grid)
    return grid


def _check_combinations(grid: Grid) -> None:
    """Every design of the grid must be a valid config: each axis value alone, then the
    corners of the box for the checks that involve several keys (all are monotone in
    each parameter, so the corners bound them)."""
    base = grid.base
    for a in grid.axes:
        values = a.extremes() if a.sampled else a.values
        for v in values:
            try:
                base.replace(**{a.name: float(v)})
            except ConfigError as exc:
                raise ConfigError(
                    f"[sweep] {a.column}: value {v!r} is not admissible: {exc}", key=f"sweep.{a.column}"
                ) from None
    if 1 < len(grid.axes) <= 12:
        for corner in itertools.product(*(a.extremes() for a in grid.axes)):
            changes = {a.name: v for a, v in zip(grid.axes, corner, strict=True)}
            try:
                base.replace(**changes)
            except ConfigError as exc:
                combo = ", ".join(f"{a.column} = {v:g}" for a, v in zip(grid.axes, corner, strict=True))
                raise ConfigError(f"[sweep]: the combination {combo} is not admissible: {exc}", key="sweep") from None


def config_at(grid: Grid, values: dict[str, float]) -> Config:
    """The full config of one design or operating point (validated)."""
    return grid.base.replace(**values) if values else grid.base
