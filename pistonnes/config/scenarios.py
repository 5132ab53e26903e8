"""Scenarios: what every design is evaluated over besides its own parameters.

A scenario is an operating point (MODEL.md §6: everything but the absorber) plus the
pendulum's initial state. Listed scenario values (``speed_rpm = [3000.0, 4200.0]``) are
ordinary grid axes of the sweep (they already give operating points). This module holds
the *uncertain* ones: ``n`` samples of parameters drawn from distributions with bounds,
the same samples for every design and every grid point (common random numbers, so that
designs are compared on the same pistons), as::

    [sweep.scenarios]                  # or [optimize.scenarios]
    n = 16                             # samples
    seed = 1
    m_pis = { distribution = "uniform", start = 0.19, stop = 0.34 }
    I_pis = { distribution = "normal", mean = 2.2e-4, std = 3e-5, start = 1.5e-4, stop = 3e-4 }
    a = { distribution = "triangular", start = 0.015, mode = 0.022, stop = 0.03 }
    gamma0 = { distribution = "uniform", start = -0.2, stop = 0.2 }   # initial pendulum angle [rad]

Any float key of [engine], [pressure], [speed] or [piston] can be uncertain (absorber
keys are design variables, not scenarios); ``gamma0`` is the pendulum's initial angle
[rad] (MODEL.md §5 starts it at 0), a per-design initial state that leaves the 2-DOF
baseline unchanged. A normal distribution is truncated to its bounds.

Samples are counter-based: sample s takes the k uniforms of a PCG64 stream (keyed by the
seed) jumped to position s k, mapped through each distribution's inverse CDF, so any
chunking, and any subset of samples, gives the same values.

A *replicate* r >= 1 ("fresh cycles") starts the piston's top eccentricity at r nm
instead of 0 (6e-5 clearances): the vibro-impact response is so sensitive that this
gives an independent realisation of the evaluation cycles from the first cycle on
(docs/robust_design.md), while replicate 0 is MODEL.md's start.
"""

from __future__ import annotations

import math
import statistics as stdlib_statistics
from dataclasses import dataclass

import numpy as np

from pistonnes.config.sections import axis_kind, field_spec, resolve_name
from pistonnes.errors import ConfigError

DISTRIBUTIONS = ("uniform", "normal", "triangular")
INITIAL_ANGLE = "gamma0"  # the pendulum's initial angle [rad]
REPLICATE_OFFSET = 1e-9  # [m] initial e_t of replicate r is r times this
STREAM_KEY = 0x5CE4  # keeps the scenario stream apart from the design sampler's
MAX_SCENARIO_SAMPLES = 1_000_000


@dataclass(frozen=True)
class Uncertain:
    """One uncertain parameter: ``name`` dotted (``piston.m_pis``) or ``gamma0``, its
    distribution and bounds [the key's unit]; ``mean``/``std`` (normal), ``mode``
    (triangular)."""

    key: str
    name: str
    distribution: str
    start: float
    stop: float
    mean: float | None = None
    std: float | None = None
    mode: float | None = None

    @property
    def column(self) -> str:
        return self.name.split(".")[-1]

    @property
    def kind(self) -> str:
        """'drive', 'piston' or 'initial': what a change of it invalidates."""
        if self.name == INITIAL_ANGLE:
            return "initial"
        return axis_kind(self.name)

    def unit(self) -> str:
        if self.name == INITIAL_ANGLE:
            return "rad"
        u = field_spec(self.name)["unit"]
        return "1" if u == "-" else u

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Values for uniforms u in [0, 1): the distribution's inverse CDF."""
        lo, hi = self.start, self.stop
        if self.distribution == "uniform":
            return lo + (hi - lo) * u
        if self.distribution == "triangular":
            c = (self.mode - lo) / (hi - lo)
            left = lo + np.sqrt(u * (hi - lo) * (self.mode - lo))
            right = hi - np.sqrt((1 - u) * (hi - lo) * (hi - self.mode))
            return np.where(u < c, left, right)
        nd = stdlib_statistics.NormalDist(self.mean, self.std)
        p_lo, p_hi = nd.cdf(lo), nd.cdf(hi)
        p = p_lo + (p_hi - p_lo) * np.asarray(u, dtype=float)
        eps = 1e-300
        return np.clip([nd.inv_cdf(min(max(x, eps), 1 - 1e-16)) for x in p.ravel()], lo, hi).reshape(p.shape)

    def raw(self) -> dict:
        out = {"distribution": self.distribution, "start": self.start, "stop": self.stop}
        if self.distribution == "normal":
            out.update(mean=self.mean, std=self.std)
        if self.distribution == "triangular":
            out["mode"] = self.mode
        return out


@dataclass(frozen=True)
class ScenarioSpec:
    """``n`` samples of the ``uncertain`` parameters with ``seed`` (see the module doc)."""

    uncertain: tuple[Uncertain, ...]
    n: int
    seed: int = 0

    @property
    def kind(self) -> str:
        """The most a scenario changes: 'drive' (a new engine drive), 'piston' (a new
        2-DOF baseline) or 'initial' (the pendulum's start only)."""
        kinds = {u.kind for u in self.uncertain}
        for k in ("drive", "piston"):
            if k in kinds:
                return k
        return "initial"

    @property
    def columns(self) -> list[str]:
        return [u.column for u in self.uncertain]

    def to_dict(self) -> dict:
        out = {u.key: u.raw() for u in self.uncertain}
        out.update(n=self.n, seed=self.seed)
        return out

    def values(self, sample: np.ndarray) -> dict[str, np.ndarray]:
        """Per uncertain parameter (dotted name, or gamma0), its value in each of the
        scenario samples ``sample`` (ints in [0, n)), the same whatever the grouping."""
        sample = np.asarray(sample, dtype=np.int64)
        k = len(self.uncertain)
        unique, inverse = np.unique(sample, return_inverse=True)
        u_unique = np.empty((len(unique), k))
        # each run of consecutive samples: jump the stream to its first sample's draws
        for run in np.split(np.arange(len(unique)), np.flatnonzero(np.diff(unique) != 1) + 1):
            if len(run):
                seq = np.random.SeedSequence([self.seed, STREAM_KEY])
                bitgen = np.random.PCG64(seq).advance(int(unique[run[0]]) * k)
                u_unique[run] = np.random.Generator(bitgen).random((len(run), k))
        u = u_unique[inverse.reshape(-1)] if len(sample) else np.empty((0, k))
        return {x.name: x.from_unit(u[:, j]) for j, x in enumerate(self.uncertain)}

    def table(self) -> dict[str, np.ndarray]:
        """Every sample's values, by column."""
        return {name.split(".")[-1]: v for name, v in self.values(np.arange(self.n)).items()}

    @classmethod
    def parse(cls, raw, where: str = "[sweep.scenarios]") -> ScenarioSpec:
        """Validate a scenarios mapping as TOML reads it (lists not allowed here: listed
        scenario values are grid axes)."""
        prefix = where.strip("[]")
        if not isinstance(raw, dict):
            raise ConfigError(f"{where} = {raw!r}: expected a table of uncertain parameters", key=prefix)
        raw = dict(raw)
        n = raw.pop("n", None)
        seed = raw.pop("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_SCENARIO_SAMPLES:
            raise ConfigError(
                f"{where} n = {n!r}: expected the number of scenario samples, an integer from 1 to {MAX_SCENARIO_SAMPLES:,}",
                key=f"{prefix}.n",
            )
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"{where} seed = {seed!r}: expected an integer >= 0", key=f"{prefix}.seed")
        if not raw:
            raise ConfigError(
                f"{where}: no uncertain parameter; expected at least one, e.g. m_pis = {{ distribution = 'uniform', start = 0.19, stop = 0.34 }}",
                key=prefix,
            )
        uncertain = []
        seen = set()
        for key, spec in raw.items():
            u = _uncertain(key, spec, where, prefix)
            if u.name in seen:
                raise ConfigError(f"{where} {key}: {u.name} is given twice; expected it once", key=f"{prefix}.{key}")
            seen.add(u.name)
            uncertain.append(u)
        return cls(tuple(uncertain), int(n), int(seed))


def _number(v, what: str, where: str, key: str, prefix: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        shown = v if isinstance(v, (str, int, float, bool)) else type(v).__name__
        raise ConfigError(f"{where} {key} {what} = {shown!r}: expected a finite number", key=f"{prefix}.{key}")
    return float(v)


def _uncertain(key: str, spec, where: str, prefix: str) -> Uncertain:
    if key == INITIAL_ANGLE:
        name = INITIAL_ANGLE
    else:
        try:
            name = resolve_name(key)
        except ConfigError as exc:
            raise ConfigError(f"{where} {exc}", key=f"{prefix}.{key}") from None
        section = name.split(".")[0]
        if field_spec(name)["kind"] is not float or section in ("solver", "absorber"):
            what = "an absorber parameter is a design variable" if section == "absorber" else "not a float parameter"
            raise ConfigError(
                f"{where} {key}: {name} cannot be uncertain ({what}); expected a float key of [engine], [pressure], [speed] or [piston], or gamma0",
                key=f"{prefix}.{key}",
            )
    if isinstance(spec, (list, tuple)):
        raise ConfigError(
            f"{where} {key} = {list(spec)!r}: listed scenario values are grid axes; expected a distribution {{ distribution = 'uniform', start = ..., stop = ... }} (put lists in [sweep])",
            key=f"{prefix}.{key}",
        )
    if not isinstance(spec, dict):
        raise ConfigError(
            f"{where} {key} = {spec!r}: expected {{ distribution = 'uniform' | 'normal' | 'triangular', start = ..., stop = ... }}",
            key=f"{prefix}.{key}",
        )
    dist = spec.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise ConfigError(
            f"{where} {key} distribution = {dist!r}: expected one of " + ", ".join(repr(d) for d in DISTRIBUTIONS),
            key=f"{prefix}.{key}",
        )
    allowed = {"distribution", "start", "stop"} | {"normal": {"mean", "std"}, "triangular": {"mode"}}.get(dist, set())
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise ConfigError(
            f"{where} {key} {unknown[0]} = {spec[unknown[0]]!r}: not a key of a {dist} distribution; expected "
            + ", ".join(sorted(allowed)),
            key=f"{prefix}.{key}",
        )
    for needed in sorted(allowed - {"distribution"}):
        if needed not in spec:
            raise ConfigError(
                f"{where} {key}: a {dist} distribution needs {needed}; expected keys " + ", ".join(sorted(allowed)),
                key=f"{prefix}.{key}",
            )
    lo, hi = (_number(spec[k], k, where, key, prefix) for k in ("start", "stop"))
    if not hi > lo:
        raise ConfigError(f"{where} {key} stop = {hi:g}: expected stop > start = {lo:g}", key=f"{prefix}.{key}")
    extra = {}
    if dist == "normal":
        extra["mean"] = _number(spec["mean"], "mean", where, key, prefix)
        extra["std"] = _number(spec["std"], "std", where, key, prefix)
        if extra["std"] <= 0:
            raise ConfigError(f"{where} {key} std = {extra['std']:g}: expected a number > 0", key=f"{prefix}.{key}")
    if dist == "triangular":
        extra["mode"] = _number(spec["mode"], "mode", where, key, prefix)
        if not lo <= extra["mode"] <= hi:
            raise ConfigError(
                f"{where} {key} mode = {extra['mode']:g}: expected start <= mode <= stop ({lo:g} to {hi:g})",
                key=f"{prefix}.{key}",
            )
    return Uncertain(key, name, dist, lo, hi, **extra)
