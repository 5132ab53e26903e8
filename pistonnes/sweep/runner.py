"""Prepare the arrays of a batch of designs, launch the integrator once, read back.

A :class:`Batch` is designs (rows of per-design parameters, layout.PARAMS, SI) and the
drives of the operating points they run at. One Warp launch integrates them all, one
thread per design; designs at different speeds may share a launch.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np

from ..config import Config, Solver
from ..drive.tables import Drive
from ..kernels import Tuning, carry_struct, eom, integrator_kernel, wp
from ..kernels.series import RUNNING, checks_stationarity
from ..kernels.series import build as series_kernels
from ..layout import N_HISTORY, N_SERIES, N_STATS, PARAMS, S_STATIONARY, SERIES_BYTES, P

REALS = {"float64": (wp.float64, np.float64), "float32": (wp.float32, np.float32)}


@dataclass(frozen=True)
class Batch:
    """params [n, len(PARAMS)] float64 SI; op_index [n] int into ``drives``;
    initial [n, 6] (e_t, e_b, gamma [m, m, rad], then their rates [m/s, m/s, rad/s])
    at t = 0, or None for MODEL.md's start (centred, along the axis, at rest)."""

    params: np.ndarray
    op_index: np.ndarray
    drives: tuple[Drive, ...]
    initial: np.ndarray | None = None

    def __post_init__(self):
        if self.params.ndim != 2 or self.params.shape[1] != len(PARAMS):
            raise ValueError(f"params must be [n, {len(PARAMS)}], got {self.params.shape}")
        if len(self.op_index) != len(self.params):
            raise ValueError("op_index must have one entry per design")

    @property
    def size(self) -> int:
        return len(self.params)


@dataclass
class BatchResult:
    """stats [n, N_STATS] float64 (layout: window statistics, warm-up used, stationary,
    counters); flags [n] int32; history [n, n_records, N_HISTORY] float64 or None; wall
    times [s] of compilation (first use) and of the launches; series, when kept."""

    stats: np.ndarray
    flags: np.ndarray
    history: np.ndarray | None
    compile_s: float
    run_s: float
    series: np.ndarray | None = None  # [n, cycles run, N_SERIES] float32, when asked for


def design_row(cfg: Config) -> np.ndarray:
    """The per-design parameter row of a config, in layout.PARAMS order, SI."""
    values = {**vars(cfg.piston), **vars(cfg.absorber), "bore": cfg.engine.bore}
    return np.array([float(values[name]) for name in PARAMS], dtype=np.float64)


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
    """Per-design device arrays for up to ``capacity`` designs, reused launch after
    launch: inputs (params, op index, initial state), the state between launches, the
    per-cycle series and the outputs (stats, flags). Their size depends on the number of
    designs and of cycles, never on the number of steps: the metrics are accumulated in
    place and no time history is kept. Per design: the series take layout.SERIES_BYTES
    a cycle (48 B; 2.6 kB for the default 13 to 53 cycles), the rest about 0.9 kB in
    float64 (``bytes_per_design``)."""

    def __init__(self, capacity: int, device: str, precision: str = "float64", cycles: int = 1):
        wp_real, _ = REALS[precision]
        self.capacity, self.device, self.precision = int(capacity), device, precision
        # devices are named in every call, never through Warp's process-wide default
        # device, so that threads may drive different devices (or the CPU) at once
        self.params = wp.zeros((capacity, len(PARAMS)), dtype=wp_real, device=device)
        self.op_index = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.initial = wp.zeros((capacity, 6), dtype=wp_real, device=device)
        self.stats = wp.zeros((capacity, N_STATS), dtype=wp.float64, device=device)
        self.flags = wp.zeros(capacity, dtype=wp.int32, device=device)
        # the state between one cycle's launch and the next, and the corrector's
        # scratch for stalled steps
        self.carry = wp.zeros(capacity, dtype=carry_struct(wp_real), device=device)
        self.bracket = wp.zeros((capacity, 2), dtype=wp.types.vector(3, wp_real), device=device)
        # which designs still run (their slots) and settle's verdict
        self.active = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.state = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.series = wp.zeros((capacity, max(1, int(cycles)), N_SERIES), dtype=wp.float32, device=device)

    def ensure_cycles(self, cycles: int) -> None:
        """Room for ``cycles`` engine cycles of series a design."""
        if self.series.shape[1] < cycles:
            self.series = wp.zeros((self.capacity, cycles, N_SERIES), dtype=wp.float32, device=self.device)

    @property
    def nbytes(self) -> int:
        arrays = (self.params, self.op_index, self.initial, self.stats, self.flags, self.carry, self.bracket)
        arrays += (self.active, self.state, self.series)
        return sum(a.capacity for a in arrays)

    @staticmethod
    def bytes_per_design(precision: str, cycles: int) -> int:
        """Device memory [B] one design takes in a workspace covering ``cycles`` cycles."""
        wp_real, _ = REALS[precision]
        real = 8 if wp_real == wp.float64 else 4
        carry = wp.types.type_size_in_bytes(carry_struct(wp_real))
        return (len(PARAMS) + 6 + 6) * real + 8 * N_STATS + 4 * 3 + carry + SERIES_BYTES * cycles

    def load(self, batch: Batch, order: np.ndarray | None = None) -> None:
        """Copy a batch's per-design inputs in and reset the outputs; ``order``, the
        designs' slots in the order threads take them (default: slot order)."""
        n = batch.size
        if n > self.capacity:
            raise ValueError(f"batch of {n} designs exceeds the workspace's {self.capacity}")
        _, np_real = REALS[self.precision]
        stats = np.zeros((n, N_STATS))
        stats[:, S_STATIONARY] = np.nan  # until settle's verdict
        initial = np.zeros((n, 6)) if batch.initial is None else batch.initial
        for dst, src in (
            (self.params, batch.params.astype(np_real)),
            (self.op_index, batch.op_index.astype(np.int32)),
            (self.initial, np.asarray(initial, dtype=np_real)),
            (self.stats, stats),
            (self.flags, np.zeros(n, dtype=np.int32)),
            (self.active, np.arange(n, dtype=np.int32) if order is None else np.asarray(order, dtype=np.int32)),
            (self.state, np.zeros(n, dtype=np.int32)),
        ):
            wp.copy(dst, wp.array(src, dtype=dst.dtype, device=self.device), count=src.size)
        self.series.zero_()


def thread_order(batch: Batch, tuning: Tuning) -> np.ndarray | None:
    """The slots of a batch's designs in the order consecutive threads take them
    (Tuning.order): None for slot order, or sorted by operating point and absorber
    parameters, so that the 32 lanes of a warp integrate alike designs. Rows, and what
    is computed, stay those of slot order."""
    if tuning.order == "slots":
        return None
    p = batch.params
    keys = [p[:, P[name]] for name in reversed(("mass_ratio", "L_t", "c_t", "k_t", "k_l"))]
    return np.lexsort([*keys, batch.op_index]).astype(np.int32)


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
    with_absorber: bool,
    device: str,
    record_stride: int | None = None,
    workspace: Workspace | None = None,
    tuning: Tuning | None = None,
    keep_series: bool = False,
) -> BatchResult:
    """Integrate every design of ``batch`` on ``device`` (a resolved Warp alias).

    with_absorber False integrates the 2-DOF piston (the absorber parameters are
    ignored). The time step is the drives' (they are tabulated on it, for as many cycles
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
    n_cycles = min(len(batch.drives[0].cycle_start) - 1, solver.max_cycles)
    if n_cycles < solver.warmup_cycles + solver.eval_cycles:
        raise ValueError(
            f"the drives cover {n_cycles} cycles: expected at least warmup_cycles + eval_cycles = "
            f"{solver.warmup_cycles + solver.eval_cycles}"
        )
    tuning = (tuning or Tuning()).for_device(wp.get_device(device).is_cuda)
    kernel = integrator_kernel(wp_real, bool(with_absorber), record_stride is not None, tuning, solver.predictor)
    settle, window_stats = series_kernels(wp_real)
    table, starts = _drive_arrays(batch.drives, np_real, device)
    n = batch.size
    if record_stride is not None:
        n_records = max(d.n_steps for d in batch.drives) // record_stride + 1
        history_shape = (n, n_records, N_HISTORY)
        stride = record_stride
    else:
        history_shape = (1, 1, 1)
        stride = 1

    t0 = time.perf_counter()
    for module in (kernel.module, settle.module):
        wp.load_module(module, device=device)
    compile_s = time.perf_counter() - t0

    ws = workspace or Workspace(n, device, solver.precision, n_cycles)
    if ws.device != device or ws.precision != solver.precision:
        raise ValueError("the workspace belongs to another device or precision")
    ws.ensure_cycles(n_cycles)
    ws.load(batch, thread_order(batch, tuning))
    drive_d = wp.array(table, dtype=wp.types.vector(3, wp_real), device=device)
    starts_d = wp.array(starts, dtype=wp.int32, device=device)
    history_d = wp.full(history_shape, np.nan, dtype=wp.float64, device=device)
    constant = dict(
        params=ws.params,
        op_of=ws.op_index,
        initial=ws.initial,
        drive=drive_d,
        cycle_start=starts_d,
        active=ws.active,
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
        poly=eom.build(wp_real).sincos_poly(),
    )
    # no design can be done before its warm-up, a check window (where the run holds
    # one) and its window have run
    checked = checks_stationarity(solver.warmup_cycles, solver.eval_cycles, n_cycles)
    first_check = solver.warmup_cycles + (2 if checked else 1) * solver.eval_cycles - 1
    n_active = n
    wp.synchronize_device(device)
    t1 = time.perf_counter()
    for k in range(n_cycles):
        if n_active == 0:
            break
        slices, parts = _launch_plan(tuning, device, n_active, starts)
        for part in range(slices):  # launches per engine cycle: see integrator_kernel and Tuning
            for (first, count), stream in parts:
                inputs = launch_inputs(kernel, **constant, first=first, k=k, part=part, parts=slices)
                wp.launch(kernel, dim=count, inputs=inputs, device=device, stream=stream, block_dim=tuning.block_dim)
        if k >= first_check:
            wp.synchronize_device(device)
            settle_inputs = launch_inputs(
                settle,
                series=ws.series,
                active=ws.active,
                flags=ws.flags,
                k=k,
                warmup_cycles=int(solver.warmup_cycles),
                eval_cycles=int(solver.eval_cycles),
                max_cycles=int(n_cycles),
                stats=ws.stats,
                state=ws.state,
            )
            wp.launch(settle, dim=n_active, inputs=settle_inputs, device=device)
            n_active = _still_running(ws, n_active)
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
    )


def _still_running(ws: Workspace, n_active: int) -> int:
    """Compact the workspace's active list to the designs settle left RUNNING (in their
    order there); returns their number."""
    active = ws.active.numpy()[:n_active]
    running = active[ws.state.numpy()[active] == RUNNING]
    if len(running):
        wp.copy(ws.active, wp.array(running, dtype=wp.int32, device=ws.device), count=len(running))
    return len(running)


MIN_STREAM_DESIGNS = 16384  # fewer designs than this a stream: one stream (no tail to fill)


def _launch_plan(tuning: Tuning, device: str, n: int, starts: np.ndarray):
    """(slices per cycle, [((first design, count), stream)]) for a batch: the plan of a
    tuning resolved for the device, with no slice shorter than a step and no stream of
    fewer than MIN_STREAM_DESIGNS."""
    slices = max(1, min(tuning.slices, int(np.diff(starts, axis=1).min())))
    streams = max(1, min(tuning.streams, n // MIN_STREAM_DESIGNS))
    bounds = np.linspace(0, n, streams + 1).astype(int)
    ranges = [(int(a), int(b - a)) for a, b in itertools.pairwise(bounds)]
    if streams == 1:
        return slices, [(ranges[0], None)]
    return slices, [(r, wp.Stream(device)) for r in ranges]


def evaluate_accelerations(
    params: np.ndarray,
    state: np.ndarray,
    drive: np.ndarray,
    with_absorber: bool,
    device: str = "cpu",
    precision: str = "float64",
) -> np.ndarray:
    """q_dd and corner loads at given states: params [n, P], state [n, 6] (q, q_dot),
    drive [n, 3] (ydd + g [m/s^2], tan_phi, F_G [N]) -> [n, 5] (e_t_dd, e_b_dd,
    gamma_dd, W_top, W_bottom)."""
    from ..kernels.probe import acceleration_kernel

    wp_real, np_real = REALS[precision]
    kernel = acceleration_kernel(wp_real, bool(with_absorber))
    out = wp.zeros((len(params), 5), dtype=wp_real, device=device)
    wp.launch(
        kernel,
        dim=len(params),
        inputs=[
            wp.array(params.astype(np_real), dtype=wp_real, device=device),
            wp.array(state.astype(np_real), dtype=wp_real, device=device),
            wp.array(drive.astype(np_real), dtype=wp.types.vector(3, wp_real), device=device),
            out,
            eom.build(wp_real).sincos_poly(),
        ],
        device=device,
    )
    return out.numpy().astype(np.float64)
