"""One configured design and its 2-DOF baseline, with time histories and per-cycle
metrics (``pistonnes run``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pistonnes.analysis.estimates import improvement_columns, metric_columns
from pistonnes.config import Config
from pistonnes.drive.tables import Drive, OperatingPoint, build_drive
from pistonnes.io.traces import load_pressure_traces, load_speed_traces
from pistonnes.kernels.lock import locked_cycles
from pistonnes.kernels.series import peak_angles
from pistonnes.model.layout import EXCURSION, S_STEPS, Model
from pistonnes.solver.devices import resolve_device
from pistonnes.solver.runner import Batch, design_row, integrate


@dataclass
class SingleRun:
    """The drive, per-model histories ([n_records, model.n_history], SI: every ``stride``-th
    step up to the last one the model ran, which differs between models where their
    warm-ups do), per-model series ([cycles run, model.n_series] float32: each engine
    cycle's metrics, layout.Model.series, warm-up included) and metric rows."""

    config: Config
    device: str
    drive: Drive
    histories: dict[str, np.ndarray]
    metrics: pd.DataFrame
    stride: int
    run_s: float
    compile_s: float
    tuning: object = None  # the pistonnes.kernels.Tuning it ran with
    series: dict[str, np.ndarray] | None = None


def operating_point(cfg: Config) -> OperatingPoint:
    return OperatingPoint.from_config(cfg, load_pressure_traces(cfg), load_speed_traces(cfg))


def run_single(
    cfg, device: str | None = None, stride: int | None = None, tuning=None, initial: np.ndarray | None = None
) -> SingleRun:
    """Integrate the config's design (if its absorber is enabled: its n pendulums, one
    per [[absorber]] table, layout.pendulums(n)) and its 2-DOF baseline, keeping every
    ``stride``-th step's state (default: [solver] history_stride).

    cfg: a Config, or what pistonnes.load_config reads (a path, TOML text, a dict);
    device: 'auto' | 'cpu' | 'cuda' | 'cuda:N' (default: the config's); tuning: a
    pistonnes.kernels.Tuning or its spec (speed only); initial: [2 (2 + n)] the start
    of the design's model (e_t, e_b [m], the n pendulums' angles [rad], then their rates
    [m/s, rad/s]), the baseline reading the piston's part, or None for MODEL.md's
    (centred, along the axis, at rest)."""
    from pistonnes.io.config import load_config
    from pistonnes.solver.kernel_tuning import resolve_tuning

    cfg = load_config(cfg)
    tuning = resolve_tuning(tuning)
    alias = resolve_device(device or cfg.solver.device)
    s = cfg.solver
    stride = stride or s.history_stride
    drive = build_drive(operating_point(cfg), s.dt, s.max_cycles)
    params = design_row(cfg)[None, :]
    models = [cfg.model.baseline] + ([cfg.model] if cfg.absorber.enabled else [])
    histories, series, rows = {}, {}, []
    run_s = compile_s = 0.0
    for model in models:
        start = None if initial is None else _start(initial, model, models[-1])
        batch = Batch(params=params, op_index=np.zeros(1, dtype=np.int64), drives=(drive,), initial=start)
        res = integrate(batch, s, model, alias, record_stride=stride, tuning=tuning, keep_series=True)
        steps = int(res.stats[0, S_STEPS])
        histories[model.name] = res.history[0][: steps // stride + 1]
        # the cycles it completed (a diverged run stops within one; a settled one after its window)
        done = int(np.searchsorted(drive.cycle_start, steps, side="right")) - 1
        series[model.name] = res.series[0, : max(0, min(done, res.series.shape[1]))]
        row = metric_columns(res.stats, res.flags, model)
        row.insert(0, "model", model.name)
        rows.append(row)
        run_s += res.run_s
        compile_s += res.compile_s
    # the baseline's row in the columns of the config's model (each pendulum's null)
    table = cfg.row_model
    columns = metric_columns(np.zeros((1, table.n_stats)), np.zeros(1, dtype=np.int8), table).columns  # its names
    rows[0] = rows[0].reindex(columns=["model", *columns])
    metrics = pd.concat(rows, ignore_index=True)
    if cfg.absorber.enabled:
        imp = improvement_columns(metrics.iloc[[1]].reset_index(drop=True), metrics.iloc[[0]].reset_index(drop=True))
        imp.index = [1]
        metrics = metrics.join(imp)
    return SingleRun(cfg, alias, drive, histories, metrics, stride, run_s, compile_s, tuning, series)


def _start(initial, model: Model, design: Model) -> np.ndarray:
    """``model``'s [1, 2 * dofs] start from ``initial``, the state of the design's model
    ``design`` (q then its rates: 2 * design.dofs values): the design's as given; the
    baseline's its first three components of each (the piston's, and the first
    pendulum's in its unused place)."""
    x = np.asarray(initial, dtype=np.float64).ravel()
    if x.size != 2 * design.dofs:
        raise ValueError(
            f"initial: {x.size} values; expected {2 * design.dofs}, q and its rates for the {design.name} model"
        )
    q, rates = x[: design.dofs], x[design.dofs :]
    return np.concatenate([q[: model.dofs], rates[: model.dofs]]).reshape(1, -1)


def cycle_frame(run: SingleRun) -> pd.DataFrame:
    """Long table: one row per model and engine cycle it ran (warm-up included), cycles
    counted from 0: ``window`` (whether the cycle is in the model's evaluation window),
    each per-cycle metric of the config's layout.Model.metrics (SI; each pendulum's,
    ``gamma_peak`` or ``gamma_peak_1`` .. ``gamma_peak_n``, null for the 2-DOF piston),
    the cycle's ``bore_margin`` B/2 - the masses' largest distance from the axis [m] and
    ``locked``: whether every pendulum's peak angle had repeated itself over the last
    LOCK_RUN cycles (NES capture, kernels/lock.locked_cycles; the rule window_stats
    counts into ``locked_share``), false for the 2-DOF piston."""
    frames = []
    bore = run.config.engine.bore
    table = run.config.row_model  # the table's columns: the piston's metrics, then each pendulum's
    pendulum = {table.column(m, j) for j in range(1, table.slots + 1) for m, _ in table.kind.metrics}
    baseline = run.config.model.baseline
    for model_name, series in (run.series or {}).items():
        model = baseline if model_name == baseline.name else run.config.model
        layout = model.shape  # the baseline's series have the one-pendulum layout
        n = len(series)
        row = run.metrics[run.metrics["model"] == model_name].iloc[0]
        first, count = int(row["warmup_used"]), int(row["cycles"])
        cycle = np.arange(n, dtype=np.int64)
        cols: dict[str, object] = {
            "model": model_name,
            "cycle": cycle,
            "window": (cycle >= first) & (cycle < first + count),
        }
        for name in table.metric_names:
            if model.absorbers == 0 and name in pendulum:
                cols[name] = np.full(n, np.nan)
            else:
                cols[name] = series[:, layout.series_column(name)].astype(np.float64)
        if model.absorbers == 0:
            cols["bore_margin"] = np.full(n, np.nan)
            cols["locked"] = np.zeros(n, dtype=bool)
        else:
            cols["bore_margin"] = 0.5 * bore - series[:, layout.series_column(EXCURSION)].astype(np.float64)
            cols["locked"] = locked_cycles(series[:, list(peak_angles(layout))])
        frames.append(pd.DataFrame(cols))
    return pd.concat(frames, ignore_index=True)


def history_frame(run: SingleRun) -> pd.DataFrame:
    """Long table: one row per model and recorded step: time [s], crank angle [deg],
    the piston's eccentricities, tilt ``beta`` [rad] and each pendulum's angle (``gamma``,
    or ``gamma_1`` .. ``gamma_n`` with several: layout.Model.column; null for the 2-DOF
    piston), their rates and accelerations, the corner loads [N] and the corrector's
    iterations."""
    table = run.config.row_model  # the table's columns: each pendulum's of the config's model
    name, _ = table.kind.coordinate
    own = [[table.column(f"{name}{level}", j) for j in range(1, table.slots + 1)] for level in ("", "_d", "_dd")]
    order = [
        "model",
        "t",
        "theta_deg",
        "e_t",
        "e_b",
        "beta",
        *own[0],
        "e_t_d",
        "e_b_d",
        *own[1],
        "e_t_dd",
        "e_b_dd",
        *own[2],
        "W_tT",
        "W_tA",
        "W_bT",
        "W_bA",
        "iterations",
    ]
    frames = []
    t_all = run.drive.t
    theta_all = np.rad2deg(run.drive.theta)
    baseline = run.config.model.baseline
    for model_name, h in run.histories.items():
        model = baseline if model_name == baseline.name else run.config.model
        idx = np.arange(len(h)) * run.stride
        cols = {"model": model_name, "t": t_all[idx], "theta_deg": theta_all[idx]}
        for j, (field, _) in enumerate(model.shape.history):  # the baseline's: the one-pendulum layout
            cols[field] = h[:, j]
        cols["beta"] = (cols["e_t"] - cols["e_b"]) / run.config.piston.L
        if model.absorbers == 0:
            for field in (*own[0], *own[1], *own[2]):
                cols[field] = np.full(len(idx), np.nan)
        frames.append(pd.DataFrame(cols)[order])
    df = pd.concat(frames, ignore_index=True)
    df["iterations"] = df["iterations"].astype(np.int32)
    return df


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
