"""Evaluate given designs over a fixed set of scenarios: what an optimiser calls once per
population (pistonnes.optimize).

The scenario set is a config's ``[sweep]``: its grid axes (listed scenario values, such as
speeds; drive and piston parameters only) crossed with its ``[sweep.scenarios]`` samples
(pistonnes.config.scenarios). Scenario ``s`` is design id ``s`` of that sweep, so its
operating point, drive and 2-DOF baseline are the sweep's (pistonnes.sweep.grid). A
population of P designs (values of absorber parameters) is flattened with the S scenarios
into one chunk of P x S designs, design-major, integrated as one launch on a GPU (on the
CPU one launch per core), and its rows go through the sweep's tables
(pistonnes.sweep.tables.design_frame). Baselines run once per scenario and replicate,
shared by every design evaluated there.

``replicate`` r gives fresh cycles: an independent realisation of the evaluation cycles,
designs and baselines alike (Grid.replicate: with ``[solver] replicates`` k = 1 they
start r nm off centre, pistonnes.config.scenarios; with k >= 2 their k starts are drawn
from the stream (start_seed, r), pistonnes.solver.starts, and each improvement is paired
with the baseline's replicates, as in a sweep).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pandas as pd

from pistonnes.config import Config, canonical_name, column_of, field_spec
from pistonnes.errors import ConfigError
from pistonnes.model.layout import Model
from pistonnes.sweep.chunk_integrator import ChunkIntegrator
from pistonnes.sweep.grid import Chunk, Grid, parse_sweep
from pistonnes.sweep.tables import baseline_tables, design_frame, parameter_units


class ScenarioEvaluator:
    """Designs over the scenarios of ``cfg.sweep`` on ``device``, integrated as the
    config's model (cfg.model: its absorbers); ``variables``: the dotted absorber
    parameters a design sets (``absorber.k_t``; ``absorber.2.k_t`` with several
    absorbers: config.canonical_name)."""

    def __init__(self, cfg: Config, variables, device: str | None = None, tuning=None, workers: int | None = None):
        for name in variables:
            if name.split(".")[0] != "absorber":
                raise ConfigError(f"design variable {name}: expected an absorber parameter", key=name)
            canonical_name(name, cfg.n_absorbers, f"design variable {name}", name)
        if not cfg.absorber.enabled:
            raise ConfigError(
                "[absorber] enabled = false: designs are absorbers; expected enabled = true", key="absorber.enabled"
            )
        if any(a.kind == "absorber" or a.sampled for a in cfg.sweep.axes):
            raise ConfigError(
                "scenarios: listed scenario values must be drive or piston parameters; expected absorber parameters as design variables",
                key="optimize.scenarios",
            )
        self.cfg = cfg
        self.variables = tuple(variables)
        self.grid: Grid = parse_sweep(cfg)
        self.integrator = ChunkIntegrator(cfg, self.grid, device, tuning, workers)
        self.model = cfg.model
        self._baselines: dict[int, tuple[pd.DataFrame, pd.DataFrame | None]] = {}
        self.evaluations = 0  # design x scenario integrations so far
        self.baseline_runs = 0

    @property
    def n_scenarios(self) -> int:
        return self.grid.size

    @property
    def shape(self) -> tuple[int, int]:
        """(listed scenario combinations L, samples N): scenario s = l N + n."""
        return self.grid.size // self.grid.n_scenarios, self.grid.n_scenarios

    @property
    def description(self) -> str:
        return self.integrator.description

    @property
    def integrate_s(self) -> float:
        """The kernels' time so far, summed over jobs [s]."""
        return self.integrator.integrate_s

    @property
    def tuning_meta(self) -> dict:
        return self.integrator.tuning_meta

    def units(self) -> dict[str, str]:
        units = parameter_units(self.grid)
        for name in self.variables:
            u = field_spec(name)["unit"]
            units[column_of(name)] = "1" if u == "-" else u
        units.update(design="1", scenario_id="1", generation="1", replicate="1")
        return units

    def close(self) -> None:
        self.integrator.close()

    def _run(self, chunk: Chunk, grid: Grid, model: Model):
        return self.integrator.run(chunk, grid, model)

    def baselines(self, replicate: int = 0) -> pd.DataFrame:
        """The 2-DOF baseline of every scenario's operating point, indexed by op_id."""
        return self._baseline_tables(replicate)[0]

    def _baseline_tables(self, replicate: int) -> tuple[pd.DataFrame, pd.DataFrame | None]:
        """baselines(replicate), and with ``[solver] replicates`` k >= 2 their replicates'
        rows (op-major, every op_id), which a design's improvement is paired with."""
        if replicate not in self._baselines:
            grid = dataclasses.replace(self.grid, replicate=replicate)
            ops = grid.op_chunk(0, grid.n_ops)
            frame, replicates = baseline_tables(grid, ops, self._run(ops, grid, self.model.baseline))
            self.baseline_runs += grid.n_ops
            self._baselines[replicate] = (frame.set_index("op_id", drop=False).sort_index(), replicates)
        return self._baselines[replicate]

    def evaluate(self, designs: dict[str, np.ndarray], replicate: int = 0) -> pd.DataFrame:
        """Rows of every design (values of ``variables``, arrays of P) at every scenario:
        ``design`` (0..P-1), ``scenario_id`` (0..S-1), the scenario's values, the design's,
        the sweep's metric and improvement columns, ``replicate``. An evaluator without
        variables evaluates its config's own design (P = 1; ``designs`` empty)."""
        t0 = time.perf_counter()
        grid = dataclasses.replace(self.grid, replicate=replicate)
        base, base_replicates = self._baseline_tables(replicate)
        values = {name: np.asarray(designs[name], dtype=float) for name in self.variables}
        P = len(next(iter(values.values()))) if values else 1
        S = self.n_scenarios
        sc = grid.chunk(0, S)
        chunk = Chunk(
            ids=np.arange(P * S, dtype=np.int64),
            values={
                **{k: np.tile(v, P) for k, v in sc.values.items()},
                **{k: np.repeat(v, S) for k, v in values.items()},
            },
            op_id=np.tile(sc.op_id, P),
            drive_id=np.tile(sc.drive_id, P),
            scenario=np.tile(sc.scenario, P),
            initial=None if sc.initial is None else np.tile(sc.initial, (P, 1)),
        )
        for name, v in values.items():  # every design admissible (the evaluator may come from Python)
            for x in (float(v.min()), float(v.max())):
                self.cfg.replace(**{name: x})
        frame = design_frame(grid, chunk, self._run(chunk, grid, self.model), base, base_replicates)
        self.evaluations += P * S
        lead = pd.DataFrame(
            {
                "design": np.repeat(np.arange(P), S),
                "scenario_id": np.tile(np.arange(S), P),
                "replicate": np.full(P * S, replicate),
                **{column_of(name): chunk.values[name] for name in self.variables},
            }
        )
        frame = pd.concat([lead, frame.drop(columns=["design_id"])], axis=1)
        frame.attrs["wall_s"] = time.perf_counter() - t0
        return frame


def objective_arrays(frame: pd.DataFrame, metric: str, shape: tuple[int, int], base_ok: np.ndarray):
    """values, ses, ok [P, L, N] of ``metric`` from evaluate()'s rows, and valid [L, N]
    (the scenarios whose baseline is ok), for pistonnes.analysis.objectives.reduce_scenarios."""
    L, N = shape
    P = int(frame["design"].max()) + 1
    order = frame.sort_values(["design", "scenario_id"])
    v = order[metric].to_numpy(dtype=float).reshape(P, L, N)
    se_col = metric + "_se"
    se = order[se_col].to_numpy(dtype=float).reshape(P, L, N) if se_col in order else np.zeros((P, L, N))
    ok = (order["status"].astype(str).to_numpy() == "ok").reshape(P, L, N) & np.isfinite(v)
    return v, se, ok, np.asarray(base_ok, dtype=bool).reshape(L, N)


def scenario_base_ok(frame: pd.DataFrame, shape: tuple[int, int]) -> np.ndarray:
    """[L, N]: whether each scenario's 2-DOF baseline is ok (from evaluate()'s rows)."""
    one = frame[frame["design"] == 0].sort_values("scenario_id")
    return (one["base_status"].astype(str).to_numpy() == "ok").reshape(shape)
