"""A finished sweep's picks integrated again on a fresh set of starts (``pistonnes best``,
the sweep's summary).

The designs that ``pistonnes best`` picks (the best at each operating point, the design
whose worst point is best, the default beside them) are maxima over noisy estimates, so
their values are biased upward: the design that looked best was, in part, lucky (the
winner's curse; over a million designs, by several standard errors). Integrating the few
picks again on starts that their choice did not see gives values without that bias.

Each pick's row is a design_id of the sweep. It is integrated again exactly as the sweep
integrated it (the sweep's grid, rebuilt from the dataset's config: the same drive,
scenario, piston and absorber values; the same build_batch, kernels and design_tables),
but for its starts: Grid.replicate = FRESH, a fresh set (pistonnes.solver.starts: with
``[solver] replicates`` k = 1 the piston starts 1 nm off centre, with k >= 2 the k starts
are drawn from the stream (start_seed, 1) instead of (start_seed, 0)). The 2-DOF baseline
of each pick's operating point is integrated again on the same fresh set, and the
improvement is taken over that fresh baseline (paired by replicate where k >= 2), as the
sweep takes it over its own. The fresh set is seeded: a second re-evaluation gives the
same numbers on the same device. Nothing is written.

What it costs: one design integration per row re-evaluated (n per operating point, and
the robust and default designs' at every point; the summary's two alone) and one
baseline per operating point of a pick, at the sweep's cycles, as one chunk: on one CPU
core at the default cycles four rows and their two baselines take 0.3 s (kernels
cached), whatever the size of the sweep they were picked from.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pistonnes.analysis.best import BestDesigns, Reevaluation, with_reevaluation
from pistonnes.config import Config
from pistonnes.config.scenarios import REPLICATE_OFFSET
from pistonnes.errors import QueryError
from pistonnes.sweep.chunk_integrator import ChunkIntegrator
from pistonnes.sweep.grid import parse_sweep
from pistonnes.sweep.tables import baseline_tables, design_tables

FRESH = 1  # the fresh set of starts the picks are re-evaluated on (the sweep's own is 0)


def integrate_again(
    cfg: Config,
    design_ids,
    fresh: int = FRESH,
    device: str | None = None,
    workers: int | None = None,
    tuning=None,
) -> tuple[pd.DataFrame, dict]:
    """The designs-table rows of ``design_ids`` of the sweep of ``cfg`` (a design at an
    operating point each), integrated again on the fresh set ``fresh`` with their
    operating points' baselines (module doc), in the order given; and what it took
    (``baselines``: operating points integrated, ``device``, ``wall_s`` [s]). Set 0 is
    the sweep's own starts: its rows again, value for value (a check)."""
    if fresh < 0:
        raise QueryError(f"fresh set {fresh}: expected an integer >= 0 (0: the sweep's own starts, its rows again)")
    t0 = time.perf_counter()
    grid = dataclasses.replace(parse_sweep(cfg), replicate=int(fresh))
    chunk = grid.chunk_of(design_ids)
    op_ids, position = np.unique(chunk.op_id, return_inverse=True)
    ops = grid.op_chunk_of(op_ids)
    with ChunkIntegrator(cfg, grid, device, tuning, workers, check_drives=False) as integrator:
        base, base_replicates = baseline_tables(grid, ops, integrator.run(ops, grid, cfg.model.baseline))
        designs = integrator.run(chunk, grid, cfg.model)
        # design_tables finds a row's baseline by position: the ops' positions stand in for their ids
        local = dataclasses.replace(chunk, op_id=position.astype(np.int64))
        frame, _ = design_tables(grid, local, designs, base, base_replicates)
        description = integrator.description
    frame["op_id"] = chunk.op_id
    return frame, {"baselines": len(op_ids), "device": description, "wall_s": time.perf_counter() - t0}


def fresh_starts(cfg: Config, fresh: int = FRESH) -> str:
    """The fresh set's starts in words, for the text."""
    s = cfg.solver
    if s.replicates == 1:
        return f"the piston started {fresh * REPLICATE_OFFSET * 1e9:g} nm off centre"
    return f"{s.replicates} starts drawn from start_seed = {s.start_seed}, stream {fresh}, where the sweep's came from stream 0"


def default_device(metadata: dict) -> str:
    """Where a sweep's picks are integrated again by default: on the CPU where the sweep
    ran there, else on this machine's GPU where it has one ('auto')."""
    return "cpu" if str(metadata.get("device", "")).startswith("cpu") else "auto"


def reevaluate_best(
    folder: str | Path,
    b: BestDesigns,
    fresh: int = FRESH,
    device: str | None = None,
    workers: int | None = None,
    tuning=None,
    short: bool = False,
) -> BestDesigns:
    """``b`` (best_from_folder of ``folder``) with its picks re-evaluated on the fresh set
    ``fresh`` (analysis.best.with_reevaluation); ``short``: the robust and default designs'
    rows alone (what the sweep's summary shows). ``device`` None: default_device. A sweep
    without a pick (no design ok) comes back as it is."""
    from pistonnes.io.config import load_config
    from pistonnes.io.dataset import finished_metadata

    ids = b.pick_ids(short)
    if not len(ids):
        if any(len(t) and "design_id" not in t for t in (b.best, b.robust, b.default)):
            raise QueryError("the dataset holds no design_id: its picks cannot be integrated again")
        return b
    meta = finished_metadata(folder)
    cfg = load_config(meta["config"])
    rows, took = integrate_again(cfg, ids, fresh, device or default_device(meta), workers, tuning)
    _check_same_rows(b, rows)
    info = Reevaluation(
        fresh=int(fresh),
        starts=fresh_starts(cfg, fresh),
        rows=len(rows),
        baselines=took["baselines"],
        device=took["device"],
        wall_s=took["wall_s"],
    )
    return with_reevaluation(b, rows, info)


def _check_same_rows(b: BestDesigns, rows: pd.DataFrame) -> None:
    """The rows integrated again are the picks': each design_id's point and design values
    as the dataset holds them (a config that no longer rebuilds its sweep's grid would
    re-evaluate other designs)."""
    by_id = rows.set_index("design_id")
    for table in (b.best, b.robust, b.default):
        if "design_id" not in table or table.empty:
            continue
        mine = table[table["design_id"].isin(by_id.index)]
        for column in (*b.points, *b.design):
            want = mine[column].to_numpy(dtype=float)
            got = by_id.loc[mine["design_id"], column].to_numpy(dtype=float)
            if not np.array_equal(want, got):
                k = int(np.flatnonzero(want != got)[0])
                raise QueryError(
                    f"design_id {int(mine['design_id'].iloc[k])}: the dataset's config gives {column} = {got[k]:g}, "
                    f"its row holds {want[k]:g}; expected the config the sweep ran (its picks cannot be integrated again)"
                )
