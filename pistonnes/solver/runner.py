"""Prepare the arrays of a batch of designs, launch the integrator once, read back.

A :class:`Batch` is designs (rows of per-design parameters, SI, in the layout of the
model they are integrated with: layout.Model.params, layout.PARAMS for the one-pendulum
model) and the drives of the operating points they run at. One Warp launch integrates
them all, one thread per design; designs at different speeds may share a launch.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pistonnes.config import Config, Solver
from pistonnes.drive.tables import Drive
from pistonnes.kernels import Tuning, carry_struct, integrator_kernel, trig, wp
from pistonnes.kernels.series import build as series_kernels
from pistonnes.kernels.series import checks_stationarity
from pistonnes.model.layout import ONE_PENDULUM, S_STATIONARY, Model
from pistonnes.solver.launch_plan import MIN_STREAM_DESIGNS, LaunchPlan  # noqa: F401 (MIN_STREAM_DESIGNS re-exported)
from pistonnes.solver.warmup import cycle_seconds, least_warmup

REALS = {"float64": (wp.float64, np.float64), "float32": (wp.float32, np.float32)}


@dataclass(frozen=True)
class Batch:
    """params [n, len(model.params)] float64 SI, in the layout of the model the batch is
    integrated with (layout.PARAMS for the one-pendulum model); op_index [n] int into
    ``drives``; initial [n, 2 model.dofs] (q = (e_t, e_b, gamma_1 ..) [m, m, rad ..],
    then its rates [m/s, m/s, rad/s ..]) at t = 0, or None for MODEL.md's start
    (centred, along the axis, at rest)."""

    params: np.ndarray
    op_index: np.ndarray
    drives: tuple[Drive, ...]
    initial: np.ndarray | None = None

    def __post_init__(self):
        # the width is the model's (a contact law's parameters set it): integrate checks it
        if self.params.ndim != 2:
            raise ValueError(f"params must be [n, len(model.params)], got {self.params.shape}")
        if len(self.op_index) != len(self.params):
            raise ValueError("op_index must have one entry per design")

    @property
    def size(self) -> int:
        return len(self.params)


@dataclass
class BatchResult:
    """stats [n, model.n_stats] float64 (layout: window statistics, warm-up used,
    stationary, counters, then the statistics of absorbers 2..n); flags [n] int32;
    history [n, n_records, model.n_history] float64 or None; wall times [s] of
    compilation (first use) and of the launches; series, when kept; the model."""

    stats: np.ndarray
    flags: np.ndarray
    history: np.ndarray | None
    compile_s: float
    run_s: float
    series: np.ndarray | None = None  # [n, cycles run, model.n_series] float32, when asked for
    model: Model = ONE_PENDULUM


def design_row(cfg: Config) -> np.ndarray:
    """The per-design parameter row of a config, SI, in the layout of its absorbers
    (cfg.row_model: layout.PARAMS for one pendulum, enabled or not)."""
    absorbers = [vars(a) for a in cfg.absorbers]
    return model_row(cfg.row_model, vars(cfg.piston), absorbers, cfg.engine.bore)


def model_row(model: Model, piston: Mapping[str, float], absorbers: Sequence[Mapping[str, float]], bore: float):
    """The per-design parameter row of ``model`` (layout.Model.params order, SI) from the
    piston's and contact law's parameters (``piston``: a mapping holding at least
    model.piston_params, e.g. vars(cfg.piston)), one mapping per absorber (each holding
    its type's parameters, e.g. mass_ratio, L_t, k_t, k_l, c_t) and the bore [m]. The
    2-DOF baseline takes no absorber (its unused place is zero) or the absorbers of the
    model it is the baseline of (it reads none of them)."""
    if len(absorbers) != model.absorbers and not (model.absorbers == 0 and len(absorbers) <= 1):
        raise ValueError(f"model {model.name} has {model.absorbers} absorbers: got parameters for {len(absorbers)}")
    values = {name: float(piston[name]) for name in model.piston_params}
    values["bore"] = float(bore)
    names = model.kind.param_names
    for j in range(1, model.slots + 1):
        given = absorbers[j - 1] if j <= len(absorbers) else dict.fromkeys(names, 0.0)
        missing = [p for p in names if p not in given]
        if missing:
            raise ValueError(f"absorber {j} of model {model.name}: missing {', '.join(missing)}")
        values.update({model.column(p, j): float(given[p]) for p in names})
    return np.array([values[name] for name in model.params], dtype=np.float64)


def _drive_arrays(drives, np_real, device):
    if any(d.dt != drives[0].dt for d in drives):
        raise ValueError("every drive of a batch must share one time step")
    n_max = max(d.n_steps for d in drives) + 1
    table = np.zeros((len(drives), n_max, 3), dtype=np_real)
    k = len(drives[0].cycle_start)
    starts = np.zeros((len(drives), k), dtype=np.int32)
    for j, d in enumerate(drives):
        if len(d.cycle_start) != k:
            raise ValueError("every drive of a batch must cover the same number of cycles")
        table[j, : d.n_steps + 1] = d.kernel_table()
        starts[j] = d.cycle_start
    return table, starts


class Workspace:
    """Per-design device arrays for up to ``capacity`` designs of a model's layout (the
    one-pendulum model's by default, which its 2-DOF baseline shares: one workspace
    serves both), reused launch after launch: inputs (params, op index, initial state),
    the state between launches, the per-cycle series and the outputs (stats, flags).
    Their size depends on the number of designs and of cycles, never on the number of
    steps: the metrics are accumulated in place and no time history is kept. Per design:
    the series take model.series_bytes a cycle (48 B for one pendulum; 2.6 kB for the
    default 13 to 53 cycles), the rest about 0.9 kB in float64 (``bytes_per_design``)."""

    def __init__(
        self, capacity: int, device: str, precision: str = "float64", cycles: int = 1, model: Model = ONE_PENDULUM
    ):
        wp_real, _ = REALS[precision]
        self.capacity, self.device, self.precision = int(capacity), device, precision
        self.model = model.shape
        m = self.model
        # devices are named in every call, never through Warp's process-wide default
        # device, so that threads may drive different devices (or the CPU) at once
        self.params = wp.zeros((capacity, len(m.params)), dtype=wp_real, device=device)
        self.op_index = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.initial = wp.zeros((capacity, 2 * m.dofs), dtype=wp_real, device=device)
        self.stats = wp.zeros((capacity, m.n_stats), dtype=wp.float64, device=device)
        self.flags = wp.zeros(capacity, dtype=wp.int32, device=device)
        # the state between one cycle's launch and the next, and the corrector's
        # scratch for stalled steps
        self.carry = wp.zeros(capacity, dtype=carry_struct(wp_real, m), device=device)
        self.bracket = wp.zeros((capacity, 2), dtype=wp.types.vector(m.dofs, wp_real), device=device)
        # which designs still run (their slots) and settle's verdict; the order the
        # designs were loaded in (the queues' designs, the waiting ones too) and the
        # launch cycle each one's cycle 0 ran at (solver/launch_plan.py, the conveyor)
        self.active = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.spare = wp.zeros(capacity, dtype=wp.int32, device=device)  # the list compaction writes
        self.state = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.order = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.begin = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.warmup = wp.zeros(capacity, dtype=wp.int32, device=device)  # each design's least warm-up [cycles]
        self.series = wp.zeros((capacity, max(1, int(cycles)), m.n_series), dtype=wp.float32, device=device)

    def serves(self, model: Model) -> bool:
        """Whether this workspace's arrays fit ``model``'s designs."""
        return model.shape == self.model

    def ensure_cycles(self, cycles: int) -> None:
        """Room for ``cycles`` engine cycles of series a design."""
        if self.series.shape[1] < cycles:
            shape = (self.capacity, cycles, self.model.n_series)
            self.series = wp.zeros(shape, dtype=wp.float32, device=self.device)

    @property
    def nbytes(self) -> int:
        arrays = (self.params, self.op_index, self.initial, self.stats, self.flags, self.carry, self.bracket)
        arrays += (self.active, self.spare, self.state, self.order, self.begin, self.warmup, self.series)
        return sum(a.capacity for a in arrays)

    @staticmethod
    def bytes_per_design(precision: str, cycles: int, model: Model = ONE_PENDULUM) -> int:
        """Device memory [B] one design of ``model`` takes in a workspace covering ``cycles`` cycles."""
        wp_real, _ = REALS[precision]
        m = model.shape
        real = 8 if wp_real == wp.float64 else 4
        carry = wp.types.type_size_in_bytes(carry_struct(wp_real, m))
        return (
            (len(m.params) + 2 * m.dofs + 2 * m.dofs) * real + 8 * m.n_stats + 4 * 8 + carry + m.series_bytes * cycles
        )

    def load(self, batch: Batch, order: np.ndarray | None = None, warmup: np.ndarray | None = None) -> None:
        """Copy a batch's per-design inputs in and reset the outputs; ``order``, the
        designs' slots in the order threads take them (default: slot order); ``warmup``
        each design's least warm-up [cycles] (pistonnes.solver.warmup; default 0)."""
        n = batch.size
        if n > self.capacity:
            raise ValueError(f"batch of {n} designs exceeds the workspace's {self.capacity}")
        slots = np.arange(n, dtype=np.int32) if order is None else np.asarray(order, dtype=np.int32)
        _, np_real = REALS[self.precision]
        m = self.model
        stats = np.zeros((n, m.n_stats))
        stats[:, S_STATIONARY] = np.nan  # until settle's verdict
        initial = np.zeros((n, 2 * m.dofs)) if batch.initial is None else batch.initial
        for dst, src in (
            (self.params, np.ascontiguousarray(batch.params[:, : len(m.params)], dtype=np_real)),
            (self.op_index, batch.op_index.astype(np.int32)),
            (self.initial, np.asarray(initial, dtype=np_real)),
            (self.stats, stats),
            (self.flags, np.zeros(n, dtype=np.int32)),
            (self.active, slots),
            (self.order, slots),
            (self.begin, np.zeros(n, dtype=np.int32)),
            (self.state, np.zeros(n, dtype=np.int32)),
            (self.warmup, np.zeros(n, dtype=np.int32) if warmup is None else np.asarray(warmup, dtype=np.int32)),
        ):
            wp.copy(dst, wp.array(src, dtype=dst.dtype, device=self.device), count=src.size)
        self.series.zero_()


def launch_inputs(kernel, **values) -> list:
    """A kernel's inputs in its own argument order, from keywords: a missing, unknown or
    misspelt argument raises instead of shifting the others."""
    names = [arg.label for arg in kernel.adj.args]
    if set(values) != set(names):
        missing, extra = sorted(set(names) - set(values)), sorted(set(values) - set(names))
        raise TypeError(f"{kernel.key}: arguments missing {missing}, unknown {extra}")
    return [values[name] for name in names]


def integrate(
    batch: Batch,
    solver: Solver,
    model: Model,
    device: str,
    record_stride: int | None = None,
    workspace: Workspace | None = None,
    tuning: Tuning | None = None,
    keep_series: bool = False,
) -> BatchResult:
    """Integrate every design of ``batch`` on ``device`` (a resolved Warp alias).

    ``model`` (layout.Model) says what is integrated: the 2-DOF baseline
    (layout.BASELINE: the absorber parameters are ignored, and the rows may be those of
    any model of its absorber type, which share their first len(BASELINE.params)
    columns), the one-pendulum model (layout.ONE_PENDULUM) or n pendulums
    (layout.pendulums(n)). The batch's rows are in the model's layout
    (model.params; model_row builds one). The time step is the drives' (they are tabulated on it, for as many cycles
    as a design may run: solver.max_cycles, or fewer); ``solver`` gives the tolerances,
    iteration limit, predictor and cycle counts. Every design runs in lockstep, engine
    cycle after engine cycle, while it still needs cycles: after each cycle the series
    kernel ``settle`` says which designs are done (kernels/series.py), and only the others
    are launched again. record_stride, when given, keeps every n-th step's state in
    ``history`` (memory n x steps / stride: for single designs, not for sweeps);
    keep_series returns the per-cycle series too. A ``workspace`` is reused if given,
    else made for the batch. ``tuning`` says how the kernel is built and launched (speed
    only; None: Tuning()).
    """
    wp_real, np_real = REALS[solver.precision]
    _check_layout(batch, model)
    n_cycles = min(len(batch.drives[0].cycle_start) - 1, solver.max_cycles)
    if n_cycles < solver.warmup_cycles + solver.eval_cycles:
        raise ValueError(
            f"the drives cover {n_cycles} cycles: expected at least warmup_cycles + eval_cycles = "
            f"{solver.warmup_cycles + solver.eval_cycles}"
        )
    tuning = (tuning or Tuning()).for_device(wp.get_device(device).is_cuda)
    kernel = integrator_kernel(wp_real, model, record_stride is not None, tuning, solver.predictor)
    settle, window_stats = series_kernels(wp_real, model)
    table, starts = _drive_arrays(batch.drives, np_real, device)
    n = batch.size
    if record_stride is not None:
        n_records = max(d.n_steps for d in batch.drives) // record_stride + 1
        history_shape = (n, n_records, model.n_history)
        stride = record_stride
    else:
        history_shape = (1, 1, 1)
        stride = 1

    t0 = time.perf_counter()
    for module in (kernel.module, settle.module, window_stats.module):
        wp.load_module(module, device=device)
    compile_s = time.perf_counter() - t0

    ws = workspace or Workspace(n, device, solver.precision, n_cycles, model)
    if ws.device != device or ws.precision != solver.precision or not ws.serves(model):
        raise ValueError(f"the workspace belongs to another device, precision or model than {model.name}")
    ws.ensure_cycles(n_cycles)
    least = least_warmup(batch.params, cycle_seconds(batch.drives, batch.op_index), model, solver, n_cycles)
    plan = LaunchPlan(tuning, device, n, starts, (ws.active, ws.spare), ws.state, ws.order, ws.begin)
    ws.load(batch, plan.load_order(least), least)
    drive_d = wp.array(table, dtype=wp.types.vector(3, wp_real), device=device)
    starts_d = wp.array(starts, dtype=wp.int32, device=device)
    history_d = wp.full(history_shape, np.nan, dtype=wp.float64, device=device)
    constant = dict(
        params=ws.params,
        op_of=ws.op_index,
        initial=ws.initial,
        drive=drive_d,
        cycle_start=starts_d,
        dt=np_real(batch.drives[0].dt),
        tol=np_real(solver.tol),
        atol=np_real(solver.atol),
        max_iter=int(solver.max_iter),
        carry=ws.carry,
        stats=ws.stats,
        flags=ws.flags,
        bracket=ws.bracket,
        series=ws.series,
        history=history_d,
        stride=int(stride),
        poly=trig.build(wp_real).sincos_poly(),
    )
    # no design can be done before its warm-up, a check window (where the run holds
    # one) and its window have run
    checked = checks_stationarity(solver.warmup_cycles, solver.eval_cycles, n_cycles)
    first_check = solver.warmup_cycles + (2 if checked else 1) * solver.eval_cycles - 1
    wp.synchronize_device(device)  # the inputs above were copied on the device's own stream
    t1 = time.perf_counter()
    # launch cycle k runs each design's own cycle k - begin (all begin at 0 but those
    # the conveyor starts later: solver/launch_plan.py)
    for k in range(n_cycles * plan.turns):
        if plan.finished:
            break
        checks = k >= first_check
        for q in plan.live(k):
            lists = dict(active=plan.active, first=q.first, running=plan.running, queue=q.index, begin=ws.begin)
            for part in range(plan.slices):  # launches per engine cycle: see integrator_kernel and Tuning
                inputs = launch_inputs(kernel, **constant, **lists, k=k, part=part, parts=plan.slices)
                wp.launch(
                    kernel, dim=q.known, inputs=inputs, device=device, stream=q.stream, block_dim=tuning.block_dim
                )
            if checks:
                settle_inputs = launch_inputs(
                    settle,
                    series=ws.series,
                    **lists,
                    flags=ws.flags,
                    k=k,
                    warmup=ws.warmup,
                    eval_cycles=int(solver.eval_cycles),
                    max_cycles=int(n_cycles),
                    budget=int(solver.settle_budget_cycles),
                    stats=ws.stats,
                    state=ws.state,
                )
                wp.launch(settle, dim=q.known, inputs=settle_inputs, device=device, stream=q.stream)
                plan.compact(q, k)
        if checks:
            plan.swap()
    wp.synchronize_device(device)  # the last cycle's launches ran on the queues' streams
    window_inputs = launch_inputs(
        window_stats,
        series=ws.series,
        params=ws.params,
        flags=ws.flags,
        eval_cycles=int(solver.eval_cycles),
        stats=ws.stats,
    )
    wp.launch(window_stats, dim=n, inputs=window_inputs, device=device)
    wp.synchronize_device(device)
    run_s = time.perf_counter() - t1
    return BatchResult(
        stats=ws.stats.numpy()[:n].copy(),
        flags=ws.flags.numpy()[:n].copy(),
        history=history_d.numpy() if record_stride is not None else None,
        compile_s=compile_s,
        run_s=run_s,
        series=ws.series.numpy()[:n, :n_cycles].copy() if keep_series else None,
        model=model,
    )


def _check_model(model) -> None:
    """A layout.Model, or a TypeError naming the ones there are."""
    if not isinstance(model, Model):
        raise TypeError(
            f"model = {model!r}: expected a pistonnes.model.layout.Model (BASELINE, ONE_PENDULUM or pendulums(n))"
        )


def _check_layout(batch: Batch, model: Model) -> None:
    """The model is one, and the batch's rows and initial states fit its layout, or raise."""
    _check_model(model)
    need, width = len(model.params), batch.params.shape[1]
    if width != need and not (model.absorbers == 0 and width > need):
        raise ValueError(f"params for model {model.name} must be [n, {need}], got [n, {width}]")
    if batch.initial is not None and np.shape(batch.initial) != (batch.size, 2 * model.dofs):
        raise ValueError(
            f"initial states for model {model.name} must be [n, {2 * model.dofs}], got {list(np.shape(batch.initial))}"
        )


def evaluate_accelerations(
    params: np.ndarray,
    state: np.ndarray,
    drive: np.ndarray,
    model: Model,
    device: str = "cpu",
    precision: str = "float64",
) -> np.ndarray:
    """q_dd and corner loads at given states of ``model`` (layout.Model): params [n, len(model.params)], state [n, 2 model.dofs] (q,
    q_dot), drive [n, 3] (ydd + g [m/s^2], tan_phi, F_G [N]) -> [n, model.dofs + 2]
    (e_t_dd, e_b_dd, the absorbers' gamma_dd .., W_top, W_bottom)."""
    from pistonnes.kernels.probe import acceleration_kernel

    wp_real, np_real = REALS[precision]
    _check_model(model)
    if params.shape[1] != len(model.params) or state.shape[1] != 2 * model.dofs:
        raise ValueError(
            f"model {model.name} takes params [n, {len(model.params)}] and states [n, {2 * model.dofs}], "
            f"got {list(params.shape)} and {list(state.shape)}"
        )
    kernel = acceleration_kernel(wp_real, model)
    out = wp.zeros((len(params), model.dofs + 2), dtype=wp_real, device=device)
    wp.launch(
        kernel,
        dim=len(params),
        inputs=[
            wp.array(params.astype(np_real), dtype=wp_real, device=device),
            wp.array(state.astype(np_real), dtype=wp_real, device=device),
            wp.array(drive.astype(np_real), dtype=wp.types.vector(3, wp_real), device=device),
            out,
            trig.build(wp_real).sincos_poly(),
        ],
        device=device,
    )
    return out.numpy().astype(np.float64)
