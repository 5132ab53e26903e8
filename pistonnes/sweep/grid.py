"""The design space of a sweep: its validated ``[sweep]`` section (pistonnes.config.sweep),
expanded lazily into chunks.

Grid axes' product is the grid; with ``mode = "random"`` or ``"lhs"`` the sampled axes
are drawn ``n`` times per grid point with ``seed`` and crossed with the grid axes; with
``mode = "sobol"`` they are the rows of one Saltelli matrix (SALib), the same at every
grid point. ``[sweep.scenarios]`` adds ``n`` samples of uncertain parameters
(pistonnes.config.scenarios), crossed with everything else.

Ids are arithmetic, so nothing grows with the number of designs:
- design_id: mixed-radix index over (grid axes..., scenario, sample), last fastest;
- op_id: the same over what changes the 2-DOF baseline: the drive and piston grid axes,
  the scenario where its parameters do, and the Sobol sample where one of its axes does,
  so designs that share an operating point share its baseline;
- drive_id: the same over what changes the engine drive alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pistonnes.config import Config, column_of
from pistonnes.config.core import check_sweep
from pistonnes.config.scenarios import INITIAL_ANGLE, ScenarioSpec
from pistonnes.config.sections import axis_kind
from pistonnes.errors import ConfigError
from pistonnes.solver.starts import initial_states


@dataclass(frozen=True)
class Axis:
    name: str  # dotted, e.g. absorber.k_t, absorber.2.k_t
    values: np.ndarray | None  # grid values [SI or as the key's unit], or None if sampled
    low: float = math.nan  # sampled range
    high: float = math.nan

    @property
    def kind(self) -> str:
        return axis_kind(self.name)

    @property
    def column(self) -> str:
        """Column name in the dataset: the bare key (``k_t``, ``speed_rpm``), ``k_t_2``
        for ``absorber.2.k_t`` (config.column_of)."""
        return column_of(self.name)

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
    scenarios: ScenarioSpec | None = None
    replicate: int = 0  # fresh cycles: see pistonnes.config.scenarios

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.sampled)

    @property
    def sampled_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.sampled)

    @property
    def size(self) -> int:
        grid = int(np.prod([len(a.values) for a in self.grid_axes], dtype=object))
        return grid * self.n_scenarios * self.samples_per_point

    @property
    def samples_per_point(self) -> int:
        if self.mode == "sobol":
            return self.n_samples * (len(self.sampled_axes) + 2)
        return self.n_samples if self.mode != "grid" else 1

    @property
    def n_scenarios(self) -> int:
        return self.scenarios.n if self.scenarios is not None else 1

    def _scenario_is(self, kinds) -> bool:
        return self.scenarios is not None and self.scenarios.kind in kinds

    def _sample_is(self, kinds) -> bool:
        return self.mode == "sobol" and any(a.kind in kinds for a in self.sampled_axes)

    @cached_property
    def sobol_matrix(self) -> np.ndarray:
        """[samples_per_point, sampled axes]: Saltelli's points (first-order and total
        indices, no second order) on a scrambled Sobol sequence seeded with ``seed``."""
        try:
            from SALib.sample import sobol
        except ImportError:
            raise ConfigError(
                "[sweep] mode = 'sobol' needs SALib, which is not installed; expected pip install -e '.[optimize]'",
                key="sweep.mode",
            ) from None
        problem = {
            "num_vars": len(self.sampled_axes),
            "names": [a.column for a in self.sampled_axes],
            "bounds": [[a.low, a.high] for a in self.sampled_axes],
        }
        return sobol.sample(problem, self.n_samples, calc_second_order=False, scramble=True, seed=self.seed)

    def _radices(self, axes) -> list[int]:
        return [len(a.values) for a in axes]

    @property
    def base_axes(self) -> tuple[Axis, ...]:
        """Grid axes that change the baseline (drive or piston)."""
        return tuple(a for a in self.grid_axes if a.kind != "absorber")

    @property
    def drive_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.grid_axes if a.kind == "drive")

    def _extra(self, kinds) -> list[tuple[str, int]]:
        """The pseudo-axes ('scenario', 'sample') that change what ``kinds`` name, with
        their lengths, slowest first."""
        out = []
        if self._scenario_is(kinds):
            out.append(("scenario", self.n_scenarios))
        if self._sample_is(kinds):
            out.append(("sample", self.samples_per_point))
        return out

    @property
    def n_ops(self) -> int:
        extra = math.prod(n for _, n in self._extra(("drive", "piston")))
        return int(np.prod(self._radices(self.base_axes), dtype=np.int64)) * extra

    @property
    def n_drives(self) -> int:
        extra = math.prod(n for _, n in self._extra(("drive",)))
        return int(np.prod(self._radices(self.drive_axes), dtype=np.int64)) * extra

    def digits(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        """Per grid axis, the value index of each design id (and 'sample', 'scenario')."""
        rest = np.asarray(ids, dtype=np.int64)
        out = {}
        if self.mode != "grid":
            out["sample"] = rest % self.samples_per_point
            rest = rest // self.samples_per_point
        if self.scenarios is not None:
            out["scenario"] = rest % self.n_scenarios
            rest = rest // self.n_scenarios
        for a in reversed(self.grid_axes):
            out[a.name] = rest % len(a.values)
            rest = rest // len(a.values)
        return out

    def _compose(self, digits, axes, extra=(), n: int | None = None) -> np.ndarray:
        if n is None:
            n = len(next(iter(digits.values()))) if digits else 0
        idx = np.zeros(n, dtype=np.int64)
        for a in axes:
            idx = idx * len(a.values) + digits[a.name]
        for name, radix in extra:
            idx = idx * radix + digits[name]
        return idx

    def _decode(self, ids: np.ndarray, axes, extra) -> dict[str, np.ndarray]:
        """Inverse of _compose: the digits of ids composed over ``axes`` then ``extra``."""
        rest = np.asarray(ids, dtype=np.int64).copy()
        d = {}
        for name, radix in reversed(extra):
            d[name] = rest % radix
            rest = rest // radix
        for a in reversed(axes):
            d[a.name] = rest % len(a.values)
            rest = rest // len(a.values)
        return d

    def _pseudo_values(self, d: dict, kinds) -> dict[str, np.ndarray]:
        """Values that the scenario and Sobol-sample digits in ``d`` give to parameters
        of ``kinds`` ('drive', 'piston', 'absorber', 'initial')."""
        values = {}
        if "scenario" in d and self.scenarios is not None:
            for u in self.scenarios.uncertain:
                if u.kind in kinds:
                    values[u.name] = None
            if values:
                drawn = self.scenarios.values(d["scenario"])
                values = {name: drawn[name] for name in values}
        if "sample" in d and self.mode == "sobol":
            rows = self.sobol_matrix[d["sample"]]
            for j, a in enumerate(self.sampled_axes):
                if a.kind in kinds:
                    values[a.name] = rows[:, j]
        return values

    def _initial(self, n: int, values: dict) -> np.ndarray | None:
        return initial_states(n, values.get(INITIAL_ANGLE), self.replicate)

    def chunk(self, start: int, stop: int) -> Chunk:
        """Designs [start, stop): their parameter values and ids."""
        return self.chunk_of(np.arange(start, stop, dtype=np.int64))

    def chunk_of(self, ids) -> Chunk:
        """The designs of any ids, in their order: each the same as in chunk() (every
        value is a function of the id alone), e.g. a sweep's picks to integrate again."""
        ids = np.asarray(ids, dtype=np.int64)
        d = self.digits(ids)
        values = {a.name: a.values[d[a.name]] for a in self.grid_axes}
        if self.sampled_axes and self.mode != "sobol":
            u = self._unit_samples(d["sample"], self._compose(d, self.grid_axes))
            for j, a in enumerate(self.sampled_axes):
                values[a.name] = a.low + (a.high - a.low) * u[:, j]
        values.update(self._pseudo_values(d, ("drive", "piston", "absorber", "initial")))
        scenario = d.get("scenario", np.zeros(len(ids), np.int64))
        return Chunk(
            ids=ids,
            values=values,
            op_id=self._compose(d, self.base_axes, self._extra(("drive", "piston")), len(ids)),
            drive_id=self._compose(d, self.drive_axes, self._extra(("drive",)), len(ids)),
            scenario=scenario,
            initial=self._initial(len(ids), values),
        )

    def op_chunk(self, start: int, stop: int) -> Chunk:
        """Operating points [start, stop) (baselines): values of the base axes."""
        return self.op_chunk_of(np.arange(start, stop, dtype=np.int64))

    def op_chunk_of(self, ids) -> Chunk:
        """The operating points of any op ids, in their order, as op_chunk() gives them."""
        ids = np.asarray(ids, dtype=np.int64)
        extra = self._extra(("drive", "piston"))
        d = self._decode(ids, self.base_axes, extra)
        values = {a.name: a.values[d[a.name]] for a in self.base_axes}
        values.update(self._pseudo_values(d, ("drive", "piston")))
        drive_extra = self._extra(("drive",))
        return Chunk(
            ids=ids,
            values=values,
            op_id=ids,
            drive_id=self._compose(d, self.drive_axes, drive_extra, len(ids)),
            scenario=d.get("scenario", np.zeros(len(ids), np.int64)),
            initial=initial_states(len(ids), None, self.replicate),
        )

    def drive_values(self, drive_id: int) -> dict[str, float]:
        """Values of the drive axes at one drive id."""
        d = self._decode(np.array([int(drive_id)]), self.drive_axes, self._extra(("drive",)))
        values = {a.name: a.values[d[a.name]] for a in self.drive_axes}
        values.update(self._pseudo_values(d, ("drive",)))
        return {name: float(v[0]) for name, v in values.items()}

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
    scenario: np.ndarray | None = None  # scenario sample of each design (0 without scenarios)
    initial: np.ndarray | None = None  # Batch.initial rows, None for MODEL.md's start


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
    checked against the rest of the config (pistonnes.config.core.check_sweep)."""
    check_sweep(cfg)
    spec = cfg.sweep.for_absorbers(cfg.n_absorbers)
    axes = tuple(Axis(a.name, a.values(), *(a.extremes() if a.sampled else (math.nan, math.nan))) for a in spec.axes)
    grid = Grid(
        base=cfg, axes=axes, mode=spec.mode, n_samples=int(spec.n or 1), seed=int(spec.seed), scenarios=spec.scenarios
    )
    if grid.mode == "sobol":
        grid.sobol_matrix  # noqa: B018 -- SALib missing fails now, not mid-sweep
    return grid


def config_at(grid: Grid, values: dict[str, float]) -> Config:
    """The full config of one design or operating point (validated)."""
    return grid.base.replace(**values) if values else grid.base
