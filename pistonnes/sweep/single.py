"""One configured design and its 2-DOF baseline, with time histories (``pistonnes run``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config import Config
from ..drive.tables import Drive, OperatingPoint, build_drive
from ..errors import ConfigError
from ..io.traces import load_pressure_traces, load_speed_traces
from ..layout import BASELINE, HISTORY, ONE_PENDULUM, S_STEPS
from ..statistics import improvement_columns, metric_columns
from .devices import resolve_device
from .runner import Batch, design_row, integrate


@dataclass
class SingleRun:
    """The drive, per-model histories ([n_records, N_HISTORY], SI: every ``stride``-th
    step up to the last one the model ran, which differs between models where their
    warm-ups do), and metric rows."""

    config: Config
    device: str
    drive: Drive
    histories: dict[str, np.ndarray]
    metrics: pd.DataFrame
    stride: int
    run_s: float
    compile_s: float
    tuning: object = None  # the pistonnes.kernels.Tuning it ran with


def operating_point(cfg: Config) -> OperatingPoint:
    return OperatingPoint.from_config(cfg, load_pressure_traces(cfg), load_speed_traces(cfg))


def run_single(
    cfg, device: str | None = None, stride: int | None = None, tuning=None, initial: np.ndarray | None = None
) -> SingleRun:
    """Integrate the config's design (if its absorber is enabled) and its 2-DOF baseline,
    keeping every ``stride``-th step's state (default: [solver] history_stride).

    cfg: a Config, or what pistonnes.load_config reads (a path, TOML text, a dict);
    device: 'auto' | 'cpu' | 'cuda' | 'cuda:N' (default: the config's); tuning: a
    pistonnes.kernels.Tuning or its spec (speed only); initial: [6] the start of both
    models (e_t, e_b, gamma [m, m, rad], then their rates), the baseline reading the
    piston's part, or None for MODEL.md's (centred, along the axis, at rest)."""
    from ..io.config import load_config
    from .kernel_tuning import resolve_tuning

    cfg = load_config(cfg)
    if cfg.n_absorbers > 1:
        from ..io.config import locate_later_error

        raise locate_later_error(
            cfg,
            ConfigError(
                f"[[absorber]]: {cfg.n_absorbers} absorbers; pistonnes run integrates one design of at most one pendulum "
                "(its histories and figures are the one-pendulum model's); expected one [absorber] table, or pistonnes sweep "
                "for several absorbers",
                key="absorber",
            ),
        )
    tuning = resolve_tuning(tuning)
    alias = resolve_device(device or cfg.solver.device)
    s = cfg.solver
    stride = stride or s.history_stride
    drive = build_drive(operating_point(cfg), s.dt, s.max_cycles)
    start = None if initial is None else np.asarray(initial, dtype=np.float64).reshape(1, 6)
    batch = Batch(params=design_row(cfg)[None, :], op_index=np.zeros(1, dtype=np.int64), drives=(drive,), initial=start)
    models = [BASELINE] + ([ONE_PENDULUM] if cfg.absorber.enabled else [])
    histories, rows = {}, []
    run_s = compile_s = 0.0
    for model in models:
        res = integrate(batch, s, model, alias, record_stride=stride, tuning=tuning)
        histories[model.name] = res.history[0][: int(res.stats[0, S_STEPS]) // stride + 1]
        row = metric_columns(res.stats, res.flags, model)
        row.insert(0, "model", model.name)
        rows.append(row)
        run_s += res.run_s
        compile_s += res.compile_s
    metrics = pd.concat(rows, ignore_index=True)
    if cfg.absorber.enabled:
        imp = improvement_columns(metrics.iloc[[1]].reset_index(drop=True), metrics.iloc[[0]].reset_index(drop=True))
        imp.index = [1]
        metrics = metrics.join(imp)
    return SingleRun(cfg, alias, drive, histories, metrics, stride, run_s, compile_s, tuning)


def history_frame(run: SingleRun) -> pd.DataFrame:
    """Long table: one row per model and recorded step."""
    frames = []
    t_all = run.drive.t
    theta_all = np.rad2deg(run.drive.theta)
    for model, h in run.histories.items():
        idx = np.arange(len(h)) * run.stride
        cols = {"model": model, "t": t_all[idx], "theta_deg": theta_all[idx]}
        names = [n for n, _ in HISTORY]
        for j, name in enumerate(names):
            cols[name] = h[:, j]
        L = run.config.piston.L
        cols["beta"] = (h[:, names.index("e_t")] - h[:, names.index("e_b")]) / L
        if model == "2dof":
            for name in ("gamma", "gamma_d", "gamma_dd"):
                cols[name] = np.full(len(idx), np.nan)
        frames.append(pd.DataFrame(cols))
    df = pd.concat(frames, ignore_index=True)
    df["iterations"] = df["iterations"].astype(np.int32)
    order = [
        "model",
        "t",
        "theta_deg",
        "e_t",
        "e_b",
        "beta",
        "gamma",
        "e_t_d",
        "e_b_d",
        "gamma_d",
        "e_t_dd",
        "e_b_dd",
        "gamma_dd",
        "W_tT",
        "W_tA",
        "W_bT",
        "W_bA",
        "iterations",
    ]
    return df[order]


def drive_frame(drive: Drive) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "t": drive.t,
            "theta_deg": np.rad2deg(drive.theta),
            "omega": drive.omega,
            "alpha": drive.alpha,
            "ydd": drive.ydd,
            "tan_phi": drive.tan_phi,
            "p": drive.p,
            "F_G": drive.F_G,
        }
    )
