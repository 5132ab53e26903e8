"""The search methods behind ``pistonnes optimize``, batched: ``ask()`` returns a whole
population, ``tell()`` takes its objective values, so one population is one evaluation
(one launch over every scenario).

- ``cmaes``: CMA-ES (the ``cmaes`` library), one objective. It searches the unit cube
  (each variable scaled by its bounds, so ``sigma0`` is a fraction of each range) with
  the cube as its bounds.
- ``nsga2``: NSGA-II (Optuna's ``NSGAIISampler``), one or several objectives, through
  Optuna's ask-and-tell interface with an in-memory study.

Both maximise or minimise as each objective's sense says. An infeasible design (no value:
it failed in some scenario, pistonnes.analysis.objectives) is told a value worse than every feasible
one of its generation (cmaes ranks, so only the order matters; NSGA-II sees a value
below any it met), so it never ranks above a feasible design.
"""

from __future__ import annotations

import numpy as np

from pistonnes.errors import ConfigError

PENALTY_GAP = 1.0  # below the worst feasible value of the generation, in the objective's unit


def _missing(library: str):
    return ConfigError(
        f"[optimize] method needs {library}, which is not installed; expected pip install -e '.[optimize]'",
        key="optimize.method",
    )


def _penalised(values: np.ndarray, feasible: np.ndarray, senses) -> np.ndarray:
    """Objective values with infeasible rows replaced by a value worse than every feasible one."""
    out = np.array(values, dtype=float, copy=True)
    for j, sense in enumerate(senses):
        good = out[feasible, j]
        if sense == "max":
            floor = (good.min() if len(good) else 0.0) - PENALTY_GAP
            out[~feasible, j] = floor - 1e3 if not len(good) else floor
        else:
            ceiling = (good.max() if len(good) else 0.0) + PENALTY_GAP
            out[~feasible, j] = ceiling + 1e3 if not len(good) else ceiling
    return out


class CmaesEngine:
    def __init__(self, lows, highs, population: int, seed: int, sigma0: float, senses):
        try:
            from cmaes import CMA
        except ImportError:
            raise _missing("cmaes") from None
        self.lows, self.highs = np.asarray(lows, float), np.asarray(highs, float)
        k = len(self.lows)
        self.senses = tuple(senses)
        self.cma = CMA(
            mean=np.full(k, 0.5),
            sigma=sigma0,
            bounds=np.array([[0.0, 1.0]] * k),
            seed=seed,
            population_size=population,
        )
        self._asked: np.ndarray | None = None

    def ask(self) -> np.ndarray:
        """[population, k] designs in the variables' units."""
        unit = np.array([self.cma.ask() for _ in range(self.cma.population_size)])
        self._asked = unit
        return self.lows + (self.highs - self.lows) * unit

    def tell(self, values: np.ndarray, feasible: np.ndarray) -> None:
        v = _penalised(np.asarray(values, float).reshape(len(feasible), -1), feasible, self.senses)[:, 0]
        f = -v if self.senses[0] == "max" else v  # cmaes minimises
        self.cma.tell(list(zip(self._asked, f, strict=True)))


class Nsga2Engine:
    def __init__(self, names, lows, highs, population: int, seed: int, senses):
        try:
            import optuna
        except ImportError:
            raise _missing("optuna") from None
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.optuna = optuna
        self.names = list(names)
        self.distributions = {
            n: optuna.distributions.FloatDistribution(float(lo), float(hi))
            for n, lo, hi in zip(names, lows, highs, strict=True)
        }
        self.senses = tuple(senses)
        self.population = population
        self.study = optuna.create_study(
            directions=["maximize" if s == "max" else "minimize" for s in senses],
            sampler=optuna.samplers.NSGAIISampler(population_size=population, seed=seed),
        )
        self._trials = []

    def ask(self) -> np.ndarray:
        self._trials = [self.study.ask(self.distributions) for _ in range(self.population)]
        return np.array([[t.params[n] for n in self.names] for t in self._trials])

    def tell(self, values: np.ndarray, feasible: np.ndarray) -> None:
        v = _penalised(np.asarray(values, float).reshape(len(feasible), -1), feasible, self.senses)
        for trial, row in zip(self._trials, v, strict=True):
            self.study.tell(trial, [float(x) for x in row])


def make_engine(spec):
    lows = [v.start for v in spec.variables]
    highs = [v.stop for v in spec.variables]
    senses = [o.sense for o in spec.objectives]
    if spec.method == "cmaes":
        return CmaesEngine(lows, highs, spec.population, spec.seed, spec.sigma0, senses)
    return Nsga2Engine([v.column for v in spec.variables], lows, highs, spec.population, spec.seed, senses)
