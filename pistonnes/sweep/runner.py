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
from ..layout import N_HISTORY, N_STATS, PARAMS, S_BORE_MIN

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
    """stats [n, N_STATS] float64; flags [n] int32; history [n, n_records, N_HISTORY]
    float64 or None; wall times [s] of compilation (first use) and of the launch."""

    stats: np.ndarray
    flags: np.ndarray
    history: np.ndarray | None
    compile_s: float
    run_s: float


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
    launch: inputs (params, op index, initial state) and outputs (stats, flags). Their
    size depends on the number of designs only, never on the number of steps: the
    metrics are accumulated in place, and no time history is kept."""

    def __init__(self, capacity: int, device: str, precision: str = "float64"):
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

    @property
    def nbytes(self) -> int:
        arrays = (
            self.params,
            self.op_index,
            self.initial,
            self.stats,
            self.flags,
            self.carry,
            self.bracket,
        )
        return sum(a.capacity for a in arrays)

    def load(self, batch: Batch) -> None:
        """Copy a batch's per-design inputs in and reset the outputs."""
        n = batch.size
        if n > self.capacity:
            raise ValueError(f"batch of {n} designs exceeds the workspace's {self.capacity}")
        _, np_real = REALS[self.precision]
        stats = np.zeros((n, N_STATS))
        stats[:, S_BORE_MIN] = 1.0e30
        initial = np.zeros((n, 6)) if batch.initial is None else batch.initial
        for dst, src in (
            (self.params, batch.params.astype(np_real)),
            (self.op_index, batch.op_index.astype(np.int32)),
            (self.initial, np.asarray(initial, dtype=np_real)),
            (self.stats, stats),
            (self.flags, np.zeros(n, dtype=np.int32)),
        ):
            wp.copy(dst, wp.array(src, dtype=dst.dtype, device=self.device), count=src.size)


def integrate(
    batch: Batch,
    solver: Solver,
    with_absorber: bool,
    device: str,
    record_stride: int | None = None,
    workspace: Workspace | None = None,
    tuning: Tuning | None = None,
) -> BatchResult:
    """Integrate every design of ``batch`` on ``device`` (a resolved Warp alias).

    with_absorber False integrates the 2-DOF piston (the absorber parameters are
    ignored). The time step is the drives' (they are tabulated on it); ``solver`` gives
    the tolerances, iteration limit and cycle counts. record_stride, when given,
    keeps every n-th step's state in ``history`` (memory n x steps / stride: for single
    designs, not for sweeps). A ``workspace`` is reused if given, else made for the batch.
    ``tuning`` says how the kernel is built and launched (speed only; None: Tuning()).
    """
    wp_real, np_real = REALS[solver.precision]
    n_cycles = len(batch.drives[0].cycle_start) - 1
    tuning = (tuning or Tuning()).for_device(wp.get_device(device).is_cuda)
    kernel = integrator_kernel(wp_real, bool(with_absorber), record_stride is not None, tuning, solver.predictor)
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
    wp.load_module(kernel.module, device=device)
    compile_s = time.perf_counter() - t0

    ws = workspace or Workspace(n, device, solver.precision)
    if ws.device != device or ws.precision != solver.precision:
        raise ValueError("the workspace belongs to another device or precision")
    ws.load(batch)
    drive_d = wp.array(table, dtype=wp.types.vector(3, wp_real), device=device)
    poly = eom.build(wp_real).sincos_poly()
    starts_d = wp.array(starts, dtype=wp.int32, device=device)
    history_d = wp.full(history_shape, np.nan, dtype=wp.float64, device=device)
    slices, parts = _launch_plan(tuning, device, n, starts)
    wp.synchronize_device(device)
    t1 = time.perf_counter()
    for k in range(n_cycles):  # launches per engine cycle: see integrator_kernel and Tuning
        for part in range(slices):
            for (first, count), stream in parts:
                wp.launch(
                    kernel,
                    dim=count,
                    inputs=[
                        ws.params,
                        ws.op_index,
                        ws.initial,
                        drive_d,
                        starts_d,
                        k,
                        int(k >= solver.warmup_cycles),
                        part,
                        slices,
                        first,
                        np_real(batch.drives[0].dt),
                        np_real(solver.tol),
                        np_real(solver.atol),
                        int(solver.max_iter),
                        ws.carry,
                        ws.stats,
                        ws.flags,
                        ws.bracket,
                        history_d,
                        int(stride),
                        poly,
                    ],
                    device=device,
                    stream=stream,
                    block_dim=tuning.block_dim,
                )
    wp.synchronize_device(device)
    run_s = time.perf_counter() - t1
    return BatchResult(
        stats=ws.stats.numpy()[:n].copy(),
        flags=ws.flags.numpy()[:n].copy(),
        history=history_d.numpy() if record_stride is not None else None,
        compile_s=compile_s,
        run_s=run_s,
    )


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
