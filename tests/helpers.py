"""Shared helpers for the tests: designs as dicts, hand-made drives, batch runs."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pandas as pd

from pistonnes.analysis.estimates import metric_columns
from pistonnes.config import Config, Solver
from pistonnes.drive.tables import Drive, OperatingPoint, build_drive
from pistonnes.model.layout import ONE_PENDULUM, PARAMS, H, Model
from pistonnes.solver.runner import Batch, design_row, integrate
from pistonnes.solver.starts import initial_for, replicate_initial, start_draws


def params_dict(cfg: Config | None = None, **changes) -> dict:
    """The per-design parameters of a config (default: MODEL.md's), with changes, SI."""
    row = design_row(cfg or Config())
    p = dict(zip(PARAMS, row, strict=True))
    p.update(changes)
    return p


def params_array(*designs: dict, model: Model = ONE_PENDULUM) -> np.ndarray:
    """Rows of the model's layout (model.params) from design dicts keyed by its columns."""
    names = PARAMS if model.slots == 1 else model.params
    return np.array([[float(d[name]) for name in names] for d in designs])


def pendulum_design(model: Model, base: dict, *pendulums: dict) -> dict:
    """A design dict of ``model`` (keyed by model.params): the piston and bore of
    ``base`` (a params_dict), one dict of (mass_ratio, L_t, k_t, k_l, c_t) per pendulum,
    each defaulting to base's for the keys it leaves out."""
    assert len(pendulums) == model.absorbers
    design = {name: base[name] for name in (*model.piston_params, "bore")}
    own = model.kind.param_names
    for j, pendulum in enumerate(pendulums, start=1):
        design.update({model.column(name, j): pendulum.get(name, base[name]) for name in own})
    return design


def drawn_starts(clearance, seed: int, model: Model = ONE_PENDULUM, fresh: int = 0) -> np.ndarray:
    """Initial rows [n, 2 model.dofs], one start of its own per row, drawn from ``seed``
    as the replicates' are (row i takes start i of pistonnes.solver.starts.start_draws(n,
    seed, fresh)): the eccentricities uniform in (-c, c) with the row's clearance c [m]
    (``clearance``, [n]), every pendulum at one angle uniform in [-start_angle,
    start_angle] [rad], at rest. The statistical tests start their trajectories here, so
    that tests/conftest.py's START_SEED changes the realisation."""
    c = np.asarray(clearance, dtype=np.float64).ravel()
    draws = start_draws(len(c), seed, fresh)
    rows = np.zeros((len(c), 6))
    rows[:, 0], rows[:, 1], rows[:, 2] = draws[:, 0] * c, draws[:, 1] * c, draws[:, 2] * Solver().start_angle
    return initial_for(model, rows)


def replicated(batch: Batch, s: Solver, model: Model, k: int, seed: int, device: str = "cpu") -> pd.DataFrame:
    """Each design of ``batch`` (its rows, op_index and drives; not its initial states)
    integrated from the k starts that ``[solver] replicates = k``, ``start_seed = seed``
    draw (pistonnes.solver.starts: start r the same for every design), with solver ``s``.
    Per design: ``starts_ok``, the starts that ended ok, and for each metric its mean over
    them and the standard error from their spread (sd / sqrt(starts_ok)): about a Student
    t with starts_ok - 1 degrees of freedom around the design's mean over starts, whatever
    its trajectories do. A start that ends otherwise is left out (a step at max_iter
    flags about one trajectory in 5000), where a sweep would flag its design."""
    n = len(batch.params)
    clearance = batch.params[:, model.params.index("clearance")]
    initial = initial_for(model, replicate_initial(clearance, None, k, seed, 0, s.start_angle, False))
    rows = Batch(np.repeat(batch.params, k, axis=0), np.repeat(batch.op_index, k), batch.drives, initial)
    res = integrate(rows, s, model, device)
    table = metric_columns(res.stats, res.flags, model)
    ok = (table["status"] == "ok").to_numpy().reshape(n, k)
    out = {"starts_ok": ok.sum(axis=1)}
    with warnings.catch_warnings():  # a 2-DOF piston's pendulum columns are all null
        warnings.simplefilter("ignore", RuntimeWarning)
        for name in (*model.metric_names, "iterations_per_step"):
            v = np.where(ok, table[name].to_numpy(dtype=np.float64, na_value=np.nan).reshape(n, k), np.nan)
            out[name] = np.nanmean(v, axis=1)
            out[name + "_se"] = np.nanstd(v, axis=1, ddof=1) / np.sqrt(ok.sum(axis=1))
    return pd.DataFrame(out)


def replicate_z(a, b, names, b_names=None) -> np.ndarray:
    """[designs, metrics] z = (b - a) / sqrt(se_a^2 + se_b^2) of two replicated() tables
    (metrics ``names`` of a, ``b_names`` of b, default the same): equal means with no
    spread score 0, a difference with no spread inf."""
    z = []
    for name, other in zip(names, b_names or names, strict=True):
        se = np.hypot(np.asarray(a[name + "_se"], float), np.asarray(b[other + "_se"], float))
        diff = np.asarray(b[other], float) - np.asarray(a[name], float)
        z.append(np.where(se > 0, diff / np.where(se > 0, se, 1.0), np.where(diff == 0, 0.0, np.inf)))
    return np.column_stack(z)


def solver(**changes) -> Solver:
    return dataclasses.replace(Solver(), **changes)


def constant_drive(n_steps: int, dt: float, A: float = 0.0, tan_phi: float = 0.0, F_G: float = 0.0) -> Drive:
    """A drive with the crank locked: constant ydd + g = A, tan_phi and F_G, one cycle."""
    return function_drive(n_steps, dt, lambda t: (np.full_like(t, A), np.full_like(t, tan_phi), np.full_like(t, F_G)))


def function_drive(n_steps: int, dt: float, fn) -> Drive:
    """A hand-made drive: fn(t) -> (ydd + g [m/s^2], tan_phi, F_G [N]), one cycle of n_steps."""
    t = np.arange(n_steps + 1) * dt
    A, tan_phi, F_G = fn(t)
    zeros = np.zeros_like(t)
    return Drive(
        dt=dt,
        period=n_steps * dt,
        g=0.0,
        t=t,
        theta=zeros,
        omega=zeros,
        alpha=zeros,
        ydd=A,
        tan_phi=tan_phi,
        p=zeros,
        F_G=F_G,
        cycle_start=np.array([0, n_steps]),
    )


def engine_drive(cfg: Config | None = None, n_cycles: int | None = None, dt: float | None = None) -> Drive:
    cfg = cfg or Config()
    s = cfg.solver
    return build_drive(OperatingPoint.from_config(cfg), dt or s.dt, n_cycles or (s.warmup_cycles + s.eval_cycles))


def run(
    designs,
    drive: Drive,
    model: Model,
    device: str = "cpu",
    initial=None,
    stride: int | None = None,
    warmup: int = 0,
    keep_series: bool = False,
    **solver_changes,
):
    """Integrate a list of design dicts on one drive (all its cycles, the first
    ``warmup`` unmeasured: a fixed warm-up, since the drive holds no more cycles) with a
    ``model`` (layout.Model); returns the BatchResult."""
    designs = designs if isinstance(designs, (list, tuple)) else [designs]
    n_cycles = len(drive.cycle_start) - 1
    s = solver(warmup_cycles=warmup, eval_cycles=n_cycles - warmup, **solver_changes)
    batch = Batch(
        params=params_array(*designs, model=model),
        op_index=np.zeros(len(designs), dtype=np.int64),
        drives=(drive,),
        initial=None if initial is None else np.atleast_2d(np.asarray(initial, dtype=float)),
    )
    return integrate(batch, s, model, device, record_stride=stride, keep_series=keep_series)


def column(history: np.ndarray, name: str, model: Model = ONE_PENDULUM) -> np.ndarray:
    """One field of a design's history [n_records, model.n_history]."""
    return history[:, (H if model.slots == 1 else model.H)[name]]
