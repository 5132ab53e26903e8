"""The design space of a sweep: its validated ``[sweep]`` section (pistonnes.sweep.spec),
expanded lazily into chunks.

Grid axes' product is the grid; with ``mode = "random"`` or ``"lhs"`` the sampled axes
are drawn ``n`` times per grid point with ``seed`` and crossed with the grid axes.

Ids are arithmetic, so nothing grows with the number of designs:
- design_id: mixed-radix index over (grid axes..., sample), last axis fastest;
- op_id: the same over the axes that change the 2-DOF baseline (drive and piston), so
  designs that share an operating point share its baseline;
- drive_id: the same over the axes that change the engine drive alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config
from .spec import axis_kind, check_sweep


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
    """The :class:`Grid` of a config's ``[sweep]`` section (an empty one: one design),
    checked against the rest of the config (pistonnes.sweep.spec.check_sweep)."""
    check_sweep(cfg)
    spec = cfg.sweep
    axes = tuple(Axis(a.name, a.values(), *(a.extremes() if a.sampled else (math.nan, math.nan))) for a in spec.axes)
    return Grid(base=cfg, axes=axes, mode=spec.mode, n_samples=int(spec.n or 1), seed=int(spec.seed))


def config_at(grid: Grid, values: dict[str, float]) -> Config:
    """The full config of one design or operating point (validated)."""
    return grid.base.replace(**values) if values else grid.base
