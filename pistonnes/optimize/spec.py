"""The ``[optimize]`` section of a config, parsed and validated (``pistonnes optimize``).

::

    [optimize]
    method = "cmaes"                          # or "nsga2" (several objectives)
    objectives = ["worst:dV_severity_top"]    # reduction:metric (pistonnes.analysis.objectives)
    generations = 20
    population = 64
    seed = 1
    sigma0 = 0.3                              # cmaes: first step, in units of each variable's range
    reevaluate = 5                            # final candidates re-evaluated on fresh cycles
    [optimize.variables]                      # absorber parameters and their bounds
    k_t = { start = 10.0, stop = 110.0 }
    c_t = { start = 0.0, stop = 0.045 }
    [optimize.scenarios]                      # what every design is evaluated over
    speed_rpm = [3000.0, 3400.0, 3800.0, 4200.0]   # listed: crossed
    n = 8                                     # samples of uncertain parameters (optional)
    seed = 2
    m_pis = { distribution = "uniform", start = 0.19, stop = 0.34 }

Listed scenario values become grid axes of the evaluator's sweep, uncertain ones its
``[sweep.scenarios]`` (pistonnes.config.scenarios). Every message names the key, the value
and what was expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pistonnes.analysis.objectives import Objective
from pistonnes.config import Config, canonical_name, column_of, resolve_name
from pistonnes.config.sweep import SweepSpec, flatten_axes
from pistonnes.errors import ConfigError

METHODS = ("cmaes", "nsga2")
KEYS = (
    "method",
    "objectives",
    "generations",
    "population",
    "seed",
    "sigma0",
    "reevaluate",
    "variables",
    "scenarios",
    "reference",
)
MAX_EVALUATIONS = 10_000_000


@dataclass(frozen=True)
class Variable:
    """A design variable: dotted absorber parameter (``absorber.k_t``; ``absorber.2.k_t``
    with several absorbers) and its bounds [its unit]."""

    name: str
    start: float
    stop: float

    @property
    def column(self) -> str:
        """Its column in the results: ``k_t``, ``k_t_2`` (config.column_of)."""
        return column_of(self.name)


@dataclass(frozen=True)
class Reference:
    """``[optimize.reference]``: a design of any number of absorbers (its own
    ``absorber`` table or ``[[optimize.reference.absorber]]`` tables, read as the
    config's [absorber] / [[absorber]]) that the final pick is set against on the same
    scenarios and the same fresh cycles; ``config``: the study's config with those
    absorbers instead of its own."""

    name: str
    config: Config


@dataclass(frozen=True)
class OptimizeSpec:
    method: str
    objectives: tuple[Objective, ...]
    generations: int
    population: int
    seed: int
    sigma0: float
    reevaluate: int
    variables: tuple[Variable, ...]
    scenarios: SweepSpec  # the evaluator's [sweep]: listed axes and uncertain samples
    raw: dict
    reference: Reference | None = None  # a design the pick is compared with at the end

    def to_dict(self) -> dict:
        return self.raw

    def scenario_config(self, cfg: Config) -> Config:
        """The config whose sweep is the scenario set (validated: every scenario admissible)."""
        try:
            return cfg.with_sweep(self.scenarios)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("[sweep]", "[optimize.scenarios]"), key="optimize.scenarios") from None


def _int(raw, key, default, lo, what):
    v = raw.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(f"[optimize] {key} = {v!r}: expected {what}, an integer >= {lo}", key=f"optimize.{key}")
    return int(v)


def parse_optimize(raw, cfg: Config) -> OptimizeSpec:
    """Validate an ``[optimize]`` mapping (as TOML reads it) against ``cfg``."""
    if not isinstance(raw, dict):
        raise ConfigError(f"[optimize] = {raw!r}: expected a table of keys", key="optimize")
    unknown = sorted(set(raw) - set(KEYS))
    if unknown:
        raise ConfigError(
            f"[optimize] {unknown[0]} = {raw[unknown[0]]!r}: unknown key; expected one of " + ", ".join(KEYS),
            key=f"optimize.{unknown[0]}",
        )
    method = raw.get("method", "cmaes")
    if method not in METHODS:
        raise ConfigError(
            f"[optimize] method = {method!r}: expected 'cmaes' (one objective) or 'nsga2' (several)",
            key="optimize.method",
        )
    objectives = raw.get("objectives")
    if isinstance(objectives, str):
        objectives = [objectives]
    if not isinstance(objectives, list) or not objectives:
        raise ConfigError(
            f"[optimize] objectives = {objectives!r}: expected a list of 'reduction:metric', e.g. ['worst:dV_severity_top']",
            key="optimize.objectives",
        )
    objs = tuple(Objective.parse(o) for o in objectives)
    if len({o.name for o in objs}) != len(objs):
        raise ConfigError(
            f"[optimize] objectives = {objectives!r}: expected distinct objectives", key="optimize.objectives"
        )
    if method == "cmaes" and len(objs) != 1:
        raise ConfigError(
            f"[optimize] objectives = {objectives!r}: cmaes optimises one objective; expected one, or method = 'nsga2'",
            key="optimize.objectives",
        )
    generations = _int(raw, "generations", 20, 1, "the number of generations")
    population = _int(raw, "population", 16, 2, "the designs a generation")
    seed = _int(raw, "seed", 0, 0, "the random seed")
    reevaluate = _int(raw, "reevaluate", 5, 1, "the number of final candidates re-evaluated")
    sigma0 = raw.get("sigma0", 0.3)
    if isinstance(sigma0, bool) or not isinstance(sigma0, (int, float)) or not 0 < sigma0 <= 1:
        raise ConfigError(
            f"[optimize] sigma0 = {sigma0!r}: expected a number in (0, 1] (the first step, in units of each variable's range)",
            key="optimize.sigma0",
        )
    variables = _variables(raw.get("variables"), cfg)
    scenarios = _scenarios(raw.get("scenarios", {}))
    total = generations * population * scenarios.size()
    if total > MAX_EVALUATIONS:
        raise ConfigError(
            f"[optimize]: {total:,} evaluations (generations x population x scenarios); expected at most {MAX_EVALUATIONS:,}",
            key="optimize.generations",
        )
    reference = _reference(raw["reference"], cfg, len(objs)) if "reference" in raw else None
    return OptimizeSpec(
        method, objs, generations, population, seed, float(sigma0), reevaluate, variables, scenarios, raw, reference
    )


def _reference(raw, cfg: Config, n_objectives: int) -> Reference:
    """[optimize.reference]: name (text) and absorber (a table or tables), validated as
    a config's absorbers are."""
    from pistonnes.config import config_from_dict

    where = "[optimize.reference]"
    if not isinstance(raw, dict):
        raise ConfigError(f"{where} = {raw!r}: expected a table with name and absorber", key="optimize.reference")
    unknown = sorted(set(raw) - {"name", "absorber"})
    if unknown:
        raise ConfigError(
            f"{where} {unknown[0]} = {raw[unknown[0]]!r}: unknown key; expected name, absorber",
            key=f"optimize.reference.{unknown[0]}",
        )
    if "absorber" not in raw:
        raise ConfigError(
            f"{where}: no absorber; expected the reference design as [optimize.reference.absorber] or [[optimize.reference.absorber]] tables",
            key="optimize.reference",
        )
    name = raw.get("name", "reference")
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{where} name = {name!r}: expected a text naming the design", key="optimize.reference.name")
    if n_objectives != 1:
        raise ConfigError(
            f"{where}: a reference is set against the one pick of a single objective; expected one objective",
            key="optimize.reference",
        )
    d = {k: v for k, v in cfg.to_dict().items() if k not in ("sweep", "plots")}
    d["absorber"] = raw["absorber"]
    try:
        ref = config_from_dict(d, base_dir=cfg.base_dir, source=cfg.source)
    except ConfigError as exc:
        raise ConfigError(f"{where} {exc}", key="optimize.reference") from None
    if not ref.absorber.enabled:
        raise ConfigError(
            f"{where} absorber enabled = false: expected a design with its absorbers", key="optimize.reference"
        )
    return Reference(name.strip(), ref)


def _variables(raw, cfg: Config) -> tuple[Variable, ...]:
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(
            f"[optimize.variables] = {raw!r}: expected design variables with bounds, e.g. k_t = {{ start = 10.0, stop = 110.0 }}",
            key="optimize.variables",
        )
    out = []
    seen = set()
    for key, spec in flatten_axes(raw).items():  # absorber.2.k_t = {...}: nested tables
        try:
            name = resolve_name(key)
        except ConfigError as exc:
            raise ConfigError(f"[optimize.variables] {exc}", key=f"optimize.variables.{key}") from None
        if name.split(".")[0] != "absorber" or name.endswith(".enabled"):
            raise ConfigError(
                f"[optimize.variables] {key}: {name} is not an absorber parameter; expected one of mass_ratio, L_t, k_t, k_l, c_t",
                key=f"optimize.variables.{key}",
            )
        try:
            name = canonical_name(name, cfg.n_absorbers, f"[optimize.variables] {key}", spec)
        except ConfigError as exc:
            raise ConfigError(str(exc), key=f"optimize.variables.{key}") from None
        if name in seen:
            raise ConfigError(
                f"[optimize.variables] {key}: {name} is given twice; expected one bound per parameter",
                key=f"optimize.variables.{key}",
            )
        seen.add(name)
        if not isinstance(spec, dict) or set(spec) != {"start", "stop"}:
            raise ConfigError(
                f"[optimize.variables] {key} = {spec!r}: expected {{ start = ..., stop = ... }}",
                key=f"optimize.variables.{key}",
            )
        lo, hi = spec["start"], spec["stop"]
        for what, v in (("start", lo), ("stop", hi)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(
                    f"[optimize.variables] {key} {what} = {v!r}: expected a finite number",
                    key=f"optimize.variables.{key}",
                )
        if not hi > lo:
            raise ConfigError(
                f"[optimize.variables] {key} stop = {hi:g}: expected stop > start = {lo:g}",
                key=f"optimize.variables.{key}",
            )
        for v in (float(lo), float(hi)):
            try:
                cfg.replace(**{name: v})
            except ConfigError as exc:
                raise ConfigError(
                    f"[optimize.variables] {key}: bound {v:g} is not admissible: {exc}", key=f"optimize.variables.{key}"
                ) from None
        out.append(Variable(name, float(lo), float(hi)))
    return tuple(out)


def _scenarios(raw) -> SweepSpec:
    """[optimize.scenarios] as the evaluator's [sweep]: lists are grid axes, the rest (with
    n and seed) its [sweep.scenarios]."""
    if not isinstance(raw, dict):
        raise ConfigError(f"[optimize.scenarios] = {raw!r}: expected a table", key="optimize.scenarios")
    listed = {k: v for k, v in raw.items() if isinstance(v, list)}
    uncertain = {k: v for k, v in raw.items() if k not in listed}
    sweep = dict(listed)
    if uncertain:
        if "n" not in uncertain:
            raise ConfigError(
                "[optimize.scenarios]: uncertain parameters need n, the number of samples; expected n = 8, say",
                key="optimize.scenarios.n",
            )
        sweep["scenarios"] = uncertain
    try:
        spec = SweepSpec.parse(sweep)
    except ConfigError as exc:
        msg = str(exc).replace("[sweep.scenarios]", "[optimize.scenarios]").replace("[sweep]", "[optimize.scenarios]")
        raise ConfigError(msg, key="optimize.scenarios") from None
    for a in spec.axes:
        if a.kind == "absorber":
            raise ConfigError(
                f"[optimize.scenarios] {a.key}: {a.name} is an absorber parameter; expected drive or piston parameters (absorber ones are [optimize.variables])",
                key=f"optimize.scenarios.{a.key}",
            )
    return spec


def load_optimize(path) -> tuple[Config, OptimizeSpec]:
    """A TOML file's config (every section but [optimize], validated as pistonnes.load_config
    does) and its [optimize] section; errors are located FILE:LINE like the config's."""
    from pathlib import Path

    from pistonnes.config import config_from_dict
    from pistonnes.io.config import load_config_file, located, parse_toml

    p = Path(path)
    load_config_file(p) if not p.exists() or p.is_dir() else None  # the loader's own one-line errors
    text = p.read_text()
    raw = parse_toml(text, str(p))
    section = raw.pop("optimize", None)
    if section is None:
        raise ConfigError(f"{p}: no [optimize] section; expected one (see docs/robust_design.md)", key="optimize")
    try:
        cfg = config_from_dict(raw, base_dir=str(p.resolve().parent), source=str(p))
        spec = parse_optimize(section, cfg)
        spec.scenario_config(cfg)
    except ConfigError as exc:
        raise located(exc, text, str(p)) from None
    return cfg, spec
