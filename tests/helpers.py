"""Shared helpers for the tests: designs as dicts, hand-made drives, batch runs."""

from __future__ import annotations

import dataclasses

import numpy as np

from pistonnes.config import Config, Solver
from pistonnes.drive.tables import Drive, OperatingPoint, build_drive
from pistonnes.layout import ONE_PENDULUM, PARAMS, H, Model, as_model
from pistonnes.sweep.runner import Batch, design_row, integrate
from pistonnes.sweep.scenarios import initial_for
from pistonnes.sweep.starts import start_draws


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


def drawn_starts(clearance, seed: int, model: Model | bool = ONE_PENDULUM, fresh: int = 0) -> np.ndarray:
    """Initial rows [n, 2 model.dofs], one start of its own per row, drawn from ``seed``
    as the replicates' are (row i takes start i of pistonnes.sweep.starts.start_draws(n,
    seed, fresh)): the eccentricities uniform in (-c, c) with the row's clearance c [m]
    (``clearance``, [n]), every pendulum at one angle uniform in [-start_angle,
    start_angle] [rad], at rest. The statistical tests start their trajectories here, so
    that tests/conftest.py's START_SEED changes the realisation."""
    c = np.asarray(clearance, dtype=np.float64).ravel()
    draws = start_draws(len(c), seed, fresh)
    rows = np.zeros((len(c), 6))
    rows[:, 0], rows[:, 1], rows[:, 2] = draws[:, 0] * c, draws[:, 1] * c, draws[:, 2] * Solver().start_angle
    return initial_for(as_model(model), rows)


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
    absorber: bool | Model,
    device: str = "cpu",
    initial=None,
    stride: int | None = None,
    warmup: int = 0,
    keep_series: bool = False,
    **solver_changes,
):
    """Integrate a list of design dicts on one drive (all its cycles, the first
    ``warmup`` unmeasured: a fixed warm-up, since the drive holds no more cycles) with a
    model (layout.Model, or the with_absorber flag); returns the BatchResult."""
    designs = designs if isinstance(designs, (list, tuple)) else [designs]
    n_cycles = len(drive.cycle_start) - 1
    s = solver(warmup_cycles=warmup, eval_cycles=n_cycles - warmup, **solver_changes)
    model = as_model(absorber)
    batch = Batch(
        params=params_array(*designs, model=model),
        op_index=np.zeros(len(designs), dtype=np.int64),
        drives=(drive,),
        initial=None if initial is None else np.atleast_2d(np.asarray(initial, dtype=float)),
    )
    return integrate(batch, s, absorber, device, record_stride=stride, keep_series=keep_series)


def column(history: np.ndarray, name: str, model: Model = ONE_PENDULUM) -> np.ndarray:
    """One field of a design's history [n_records, model.n_history]."""
    return history[:, (H if model.slots == 1 else model.H)[name]]


def cycle_mean_z_scores(a, b, names, cycles: int) -> np.ndarray:
    """|mean_a - mean_b| / combined standard error, per design and metric, of two
    metric_columns tables over ``cycles`` evaluation cycles: equal means with no spread
    score 0, a difference with no spread scores inf."""
    z = []
    for name in names:
        se = np.sqrt((a[name + "_std"] ** 2 + b[name + "_std"] ** 2) / cycles)
        diff = np.abs(a[name] - b[name])
        z.extend(np.where(se > 0, diff / np.where(se > 0, se, 1.0), np.where(diff == 0, 0.0, np.inf)))
    return np.array(z)
