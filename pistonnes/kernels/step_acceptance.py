"""A step's acceptance in the integrator's time loop: once the corrector has converged
on step n + 1 (or given up), the lane (kernels/lane.py) takes the candidate state built
from its last iterate, unless that state is unhealthy: non-finite, or a skirt end beyond
DIVERGENCE_FACTOR clearances, which stops the design flagged diverged."""

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.corrector import BRACKET_AFTER
from pistonnes.kernels.corrector import build as build_corrector
from pistonnes.kernels.eom import build as build_eom
from pistonnes.kernels.history_record import build as build_write_history
from pistonnes.kernels.lane import DIVERGED, DONE, RUNNING, lane_struct
from pistonnes.kernels.metrics import build as build_metrics
from pistonnes.model.layout import DIVERGENCE_FACTOR, Model

f64 = wp.float64


@built_once
def health_test(real, dofs: int, accept: str):
    """is_healthy for states of ``dofs`` components in ``real``, in the form that the
    acceptance ``accept`` (Tuning.accept) runs fastest."""
    Vec = wp.types.vector(dofs, real)

    @wp.func
    def state_sum(q: Vec, v: Vec, acc: Vec) -> real:
        """q[2] + ... + q[dofs - 1] + v[0] + ... + acc[dofs - 1]: finite only if every term is."""
        total = q[2]
        for j in range(3, wp.static(dofs)):
            total = total + q[j]
        for j in range(wp.static(dofs)):
            total = total + v[j]
        for j in range(wp.static(dofs)):
            total = total + acc[j]
        return total

    @wp.func
    def is_healthy(q: Vec, v: Vec, acc: Vec, clearance: real) -> bool:
        """Whether a state is finite with both skirt ends within DIVERGENCE_FACTOR
        clearances [m]: a NaN fails every comparison, and one non-finite term makes the
        sum so."""
        bound = real(DIVERGENCE_FACTOR) * clearance
        if wp.static(accept == "select"):
            return wp.abs(q[0]) < bound and wp.abs(q[1]) < bound and wp.isfinite(state_sum(q, v, acc))
        # the same test: |x| < inf is false for +-inf and NaN alike. On the CPU Warp's
        # isfinite is a call into its runtime (native/crt.h), around which the time loop
        # saved every live floating-point register at each step
        return wp.abs(q[0]) < bound and wp.abs(q[1]) < bound and wp.abs(state_sum(q, v, acc)) < real(wp.inf)

    return is_healthy


@built_once
def build(real, model: Model, record: bool, accept: str, order: int):
    """accept_step for ``model`` in floating-point type ``real``, the acceptance
    ``accept`` (Tuning.accept: "branch" or "select") and a predictor of ``order``;
    ``record``: whether it writes the history's rows."""
    eom = build_eom(real, model)
    metrics = build_metrics(real, model)
    corrector = build_corrector(real, order, model.dofs)
    is_healthy = health_test(real, model.dofs, accept)
    write_history = build_write_history(real, model)
    Lane = lane_struct(real, model.shape, order)
    Vec = eom.state  # q, q_dot or q_dd: (e_t, e_b, then the absorbers')
    Sines = eom.absorber.vec

    @wp.func(inline=True)
    def accept_step(
        lane: Lane,
        i: int,
        d: eom.Design,
        params: wp.array2d(dtype=real),
        dt: real,
        converged: int,
        take: bool,
        q1: Vec,
        v1: Vec,
        W_t: real,
        W_b: real,
        sin_g: Sines,
        history: wp.array3d(dtype=f64),
        stride: int,
    ) -> Lane:
        """The lane after this pass, where ``take``: step n + 1 is taken at the
        corrector's iterate (lane.guess [m/s^2, m/s^2, then rad/s^2]) and the candidate
        state q1 [m, m, then rad], v1 [m/s, m/s, then rad/s] built from it, with its
        loads W_t, W_b [N] and the absorbers' sines: the state moves on, the counters
        count the step (``converged`` 0: it ran out of iterations), the cycle's metrics
        take the new state (dt [s]) while the lane runs on (not once it diverged or
        reached its slice's end) and the predictor starts the next step; a recording
        kernel writes the state every ``stride`` steps. Where not, the lane as it is.
        Both acceptances (Tuning.accept) use it: "branch" calls it where the step is
        taken (take True) and folds the metrics in under an if, "select" at every pass
        and keeps them by selects, so both compute the same values (bit for bit on the
        CPU because its float64 build does no SLP vectorization: tuning.CPU_FLAGS). Each
        field is kept or moved on by its own select: a select of the whole Lane struct
        costs the time loop registers (2.84e10 -> 2.37e10 system-steps/s on an H100,
        spills 180 -> 288 B)."""
        s = lane
        n1 = s.n + 1
        acc = s.guess
        if wp.static(record):
            if take and n1 % stride == 0:
                write_history(history, i, n1 // stride, q1, v1, acc, W_t, W_b, s.iterations)
        healthy = is_healthy(q1, v1, acc, d.clearance)
        live = take and healthy and n1 < s.n_end
        if wp.static(accept == "select"):
            cycle, walls = metrics.fold_step(s.cycle, s.walls, params, i, q1, v1, acc, W_t, W_b, sin_g, d, dt)
            s.cycle = wp.where(live, cycle, s.cycle)
            s.walls = wp.where(live, walls, s.walls)
        else:
            # "branch" comes here where the step is taken (take is True): the metrics
            # under an if spare the CPU's time loop the selects of the two structs and
            # the registers holding both their versions (benchmarks/RESULTS.md)
            if live:
                cycle, walls = metrics.fold_step(s.cycle, s.walls, params, i, q1, v1, acc, W_t, W_b, sin_g, d, dt)
                s.cycle = cycle
                s.walls = walls
        previous = corrector.shifted(s.acc, s.previous)
        s.guess = wp.where(live, corrector.extrapolate(acc, previous), acc)
        s.previous = wp.where(take, previous, s.previous)
        s.acc = wp.where(take, acc, s.acc)
        s.q = wp.where(take, q1, s.q)
        s.v = wp.where(take, v1, s.v)
        s.n = wp.where(take, n1, s.n)
        s.evals = s.evals + wp.where(take, s.iterations, 0)
        s.maxiter_steps = s.maxiter_steps + wp.where(take and converged == 0, 1, 0)
        s.bracketed = s.bracketed + wp.where(take and s.iterations > BRACKET_AFTER, 1, 0)
        s.iterations = wp.where(take, 0, s.iterations)
        # the cycle's last state is the next cycle's first: DONE leaves it to the carry
        s.state = wp.where(take and not healthy, DIVERGED, wp.where(take and n1 >= s.n_end, DONE, RUNNING))
        return s

    return accept_step
