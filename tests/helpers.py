"""Shared helpers for the tests: designs as dicts, hand-made drives, batch runs."""

from __future__ import annotations

import dataclasses

import numpy as np

from pistonnes.config import Config, Solver
from pistonnes.drive.tables import Drive, OperatingPoint, build_drive
from pistonnes.layout import PARAMS, H
from pistonnes.sweep.runner import Batch, design_row, integrate


def params_dict(cfg: Config | None = None, **changes) -> dict:
    """The per-design parameters of a config (default: MODEL.md's), with changes, SI."""
    row = design_row(cfg or Config())
    p = dict(zip(PARAMS, row, strict=True))
    p.update(changes)
    return p


def params_array(*designs: dict) -> np.ndarray:
    return np.array([[float(d[name]) for name in PARAMS] for d in designs])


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
    absorber: bool,
    device: str = "cpu",
    initial=None,
    stride: int | None = None,
    warmup: int = 0,
    keep_series: bool = False,
    **solver_changes,
):
    """Integrate a list of design dicts on one drive (all its cycles, the first
    ``warmup`` unmeasured: a fixed warm-up, since the drive holds no more cycles);
    returns the BatchResult."""
    designs = designs if isinstance(designs, (list, tuple)) else [designs]
    n_cycles = len(drive.cycle_start) - 1
    s = solver(warmup_cycles=warmup, eval_cycles=n_cycles - warmup, **solver_changes)
    batch = Batch(
        params=params_array(*designs),
        op_index=np.zeros(len(designs), dtype=np.int64),
        drives=(drive,),
        initial=None if initial is None else np.atleast_2d(np.asarray(initial, dtype=float)),
    )
    return integrate(batch, s, absorber, device, record_stride=stride, keep_series=keep_series)


def column(history: np.ndarray, name: str) -> np.ndarray:
    """One field of a design's history [n_records, N_HISTORY]."""
    return history[:, H[name]]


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
