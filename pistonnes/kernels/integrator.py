"""The time loop: one thread per design, Newmark average acceleration with a
fixed-point corrector, metrics accumulated as it goes (MODEL.md §5-6).

Newmark (beta_N = 1/4, gamma_N = 1/2) at a fixed step h:
    q_{n+1} = q_n + h v_n + h^2/4 (a_n + a_{n+1}),  v_{n+1} = v_n + h/2 (a_n + a_{n+1}).
The corrector iterates a^(k+1) = M^-1 f(q_{n+1}(a^(k)), v_{n+1}(a^(k)), t_{n+1}) from a
predictor that extrapolates the last accelerations by a polynomial (quartic by default,
5 a_n - 10 a_{n-1} + 10 a_{n-2} - 5 a_{n-3} + a_{n-4}: predictor_weights, Tuning) until
every component changes by less than tol |a| + atol. At tol 1e-3 the constant predictor
a_n takes about 2.5 iterations a step, the linear one 1.86, the quadratic one 1.73 and
the quartic one 1.37 (docs/convergence.md). The accepted step keeps the state built from
the last iterate and the acceleration evaluated there, so that state, loads and
acceleration of a step are consistent. A step still unconverged after BRACKET_AFTER iterations (a contact onset) is
bracketed and bisected, and accepted once its bracket is narrower than the tolerance
(docs/model.md, "Stalled steps").

One launch integrates one engine cycle, or a slice of one (Tuning.slices), of a range of
designs; the state, and the cycle's metrics so far, cross between launches in a small
per-design carry.

A design stops early, flagged diverged, when a state is non-finite or an eccentricity
exceeds DIVERGENCE_FACTOR clearances.

What the GPU kernel's shape is for (measured in benchmarks/RESULTS.md): the FP64 pipe of
an H100 or H200 is latency-bound at low occupancy, so registers decide the speed. The loop
carries one Lane struct; the cycle's maxima are float32 and its counts int32; the
corrector's bracket for stalled steps lives in memory; and the cycle's close (Welford
update of stats) runs after the loop, once per launch. The design constants stay in
registers, with launch bounds that leave 168 a thread and let the compiler spill the
rest to shared memory: reading them from memory at each pass (Tuning.designs) was slower,
most of all from an array of structs, whose loads touch 32 cache lines a warp.
"""

import functools
import math
from dataclasses import dataclass, replace

import warp as wp

from ..layout import (
    DIVERGENCE_FACTOR,
    FLAG_DIVERGED,
    S_BRACKETED,
    S_EVALS,
    S_MAXITER_STEPS,
    S_STEPS,
    H,
)
from . import eom, metrics

f64 = wp.float64
BRACKET_AFTER = 8  # corrector iterations before a stalled step is bracketed and bisected
MAX_PREDICTOR = 5  # highest order of the predictor's extrapolation (Tuning.predictor)


def predictor_weights(order: int) -> tuple:
    """Weights w_0..w_order of the predictor a_(n+1) ~ sum_j w_j a_(n-j): the polynomial
    of degree ``order`` through the last order + 1 accelerations, at the next step,
    w_j = (-1)^j C(order + 1, j + 1) (order 2: 3, -3, 1). They sum to 1."""
    if not 1 <= order <= MAX_PREDICTOR:
        raise ValueError(f"kernel tuning predictor={order!r}: expected an order from 1 to {MAX_PREDICTOR}")
    return tuple(float((-1) ** j * math.comb(order + 1, j + 1)) for j in range(order + 1))


@functools.cache
def history_type(real, rows: int):
    """The previous accelerations a_(n-1), ..., a_(n-rows) as the rows of a matrix."""
    return wp.types.matrix(shape=(rows, 3), dtype=real)


@functools.cache
def carry_struct(real):
    """What a design carries from one launch to the next: the state at the launch's
    first step (q [m, m, rad], q_dot, q_dd), the previous steps' q_dd for the predictor
    (rows a_(n-1), a_(n-2), ...: as many as the predictor's order uses, up to
    MAX_PREDICTOR), the walls its skirt ends touch (metrics.Walls), and, when a cycle is
    integrated in several slices (Tuning.slices), the cycle's metrics so far
    (metrics.Cycle)."""
    vec3 = eom.build(real).vec3
    M = metrics.build(real)

    @wp.struct
    class Carry:
        q: vec3
        v: vec3
        acc: vec3
        history: history_type(real, MAX_PREDICTOR)
        walls: M.Walls
        cycle: M.Cycle

    return Carry


# Warp's own CPU flags, plus floating-point contraction: a * b + c becomes one fused
# multiply-add, as nvcc does on the GPU by default (fewer instructions, shorter chains)
CPU_FLAGS = (
    "-march=native -mllvm=-inline-threshold=9000 -mllvm=-inline-cold-callsite-threshold=3000"
    " -mllvm=-slp-recursion-max-depth=4 -ffp-contract=fast"
)


DESIGN_LAYOUTS = ("struct", "columns", "tiles", "registers")
ACCEPTS = ("branch", "select")
# what a Tuning left None is on each kind of device (Tuning.for_device). The CUDA values
# were the fastest measured on an H100 (benchmarks/RESULTS.md, fifth session); on the CPU
# the select acceptance ran 15 % slower than the branch, and slices and streams buy nothing
DEVICE_DEFAULTS = {
    "cpu": dict(accept="branch", slices=1, streams=1),
    "cuda": dict(accept="select", slices=8, streams=3),
}
TILE = 32  # designs in one tile of the "tiles" layout: a warp
# the predictor's order when a Tuning leaves it None (docs/convergence.md, "Predictor order"):
# on an H100, float64, orders 2 to 5 ran at 2.41e10, 2.52e10, 2.84e10 and 2.80e10
# system-steps/s (1.73, 1.56, 1.37, 1.31 iterations a step); on a CPU core order 5 equals 4
DEFAULT_PREDICTOR = 4  # in float64 and float32 alike


@dataclass(frozen=True)
class Tuning:
    """How the kernel is built; none of it changes what is computed beyond rounding,
    except ``predictor``, which changes the corrector's start (and so its iterations).

    predictor: order of the polynomial extrapolation that starts the corrector, 1 to
        MAX_PREDICTOR (predictor_weights): 1 linear (2 a_n - a_(n-1)), 2 quadratic
        (3 a_n - 3 a_(n-1) + a_(n-2)), ... None takes DEFAULT_PREDICTOR.
    block_dim: CUDA threads per block, fixed at compile time (launch bounds). Small
        blocks let a register saving become resident warps (at 200 registers a thread,
        one block of 256 fills an H100 SM's share; blocks of 64 fill it in steps of 2 warps).
    max_registers: CUDA register cap per thread (None: the compiler's choice).
    designs: where each pass of the time loop finds the design's constants (eom.Design):
        "struct", an array of Design structs (one design's constants contiguous: what a
        CPU core reads best; on a GPU the 32 lanes of a warp touch 32 cache lines per
        load); "columns", a flat table with constant k of design i at k n + i (a warp's
        load of one constant is one coalesced 256-byte read, but each constant needs its
        own address arithmetic); "tiles", the same by tiles of 32 designs, constant k of
        design i at (i // 32) 32 N_DESIGN + 32 k + i % 32 (coalesced, and fixed offsets
        from one address); "registers", loaded once before the loop and kept in
        registers (no loads; the compiler spills what does not fit), the default: on an
        H200 2.04e10 system-steps/s against 1.52e10 (struct), 1.63e10 (columns) and
        1.65e10 (tiles), the same launch bounds for all.
    min_blocks: CUDA blocks per SM that the launch bounds ask for, instead of a cap;
        with smem_spilling, the registers that no longer fit spill to shared memory.
        The default, 6 blocks of 64 (168 registers, 12 warps an SM, the rest spilled
        to shared memory), was the fastest measured (benchmarks/RESULTS.md).
    accept: how a pass takes a converged step: "branch", only the lanes that accept run
        the state update and the metrics (a warp whose lanes accept at different passes
        runs both paths, with their register shuffles); "select", every lane computes
        the candidate update and keeps it or not by selects (one straight path). Both
        compute the same values (tests/test_tuning.py). On an H100 "select" is 4 %
        faster with the quadratic predictor, 8 % with the quartic one; on a CPU core
        15 % slower (DEVICE_DEFAULTS).
    slices, streams: the launch plan, not the kernel. A GPU runs as many designs at once
        as its SMs hold (12 warps an SM: 50,688 designs on 132 SMs), each for a whole
        launch; a batch of 5.2 such waves takes 6 waves' time. Cut into ``slices``
        launches per engine cycle (the cycle's metrics so far cross in the carry) and
        split over ``streams`` CUDA streams, the next slice of one part fills the SMs that
        the last wave of another leaves idle. Computed values do not change. On an H100 at
        262,144 designs: 2.15e10 system-steps/s in one launch a cycle, 2.30e10 in 4 slices
        over 2 streams (with "select": 2.24e10 and 2.38e10; 8 slices, 3 streams: 2.39e10).
    """

    predictor: int | None = None  # None: DEFAULT_PREDICTOR
    block_dim: int = 64
    max_registers: int | None = None
    min_blocks: int | None = 6
    smem_spilling: bool = True
    cpu_flags: str | None = None  # clang flags for the CPU kernel; None: CPU_FLAGS in float64, Warp's in float32
    designs: str = "registers"  # where the time loop reads the design constants: DESIGN_LAYOUTS
    accept: str | None = None  # how a pass takes an accepted step: ACCEPTS; None: DEVICE_DEFAULTS
    slices: int | None = None  # launches per engine cycle; None: DEVICE_DEFAULTS
    streams: int | None = None  # CUDA streams the designs are split over; None: DEVICE_DEFAULTS

    def __post_init__(self):
        if self.designs not in DESIGN_LAYOUTS:
            raise ValueError(f"kernel tuning designs={self.designs!r}: expected one of {', '.join(DESIGN_LAYOUTS)}")
        if self.accept is not None and self.accept not in ACCEPTS:
            raise ValueError(f"kernel tuning accept={self.accept!r}: expected one of {', '.join(ACCEPTS)}")
        if self.predictor is not None:
            predictor_weights(self.predictor)  # raises on an order out of range

    def predictor_order(self) -> int:
        """The predictor's order."""
        return self.predictor or DEFAULT_PREDICTOR

    @classmethod
    def from_spec(cls, spec: str) -> "Tuning":
        """'predictor=2,block_dim=64,max_registers=200' (benchmarks); '' is the default."""
        fields = {}
        names = cls.__dataclass_fields__
        for item in filter(None, (x.strip() for x in spec.split(","))):
            key, sep, value = item.partition("=")
            if not sep or key not in names:
                raise ValueError(f"kernel tuning {item!r}: expected key=value with key one of {', '.join(names)}")
            if key in ("designs", "accept"):
                allowed = DESIGN_LAYOUTS if key == "designs" else ACCEPTS
                if value not in allowed:
                    raise ValueError(f"kernel tuning {item!r}: expected {key} one of {', '.join(allowed)}")
                fields[key] = value
            elif key == "smem_spilling":
                fields[key] = value.lower() in ("1", "true")
            elif key == "cpu_flags":
                fields[key] = value.replace("+", " ")
            else:
                try:
                    fields[key] = None if value.lower() == "none" else int(value)
                except ValueError:
                    raise ValueError(f"kernel tuning {item!r}: expected an integer or none") from None
                if key == "predictor" and fields[key] is not None and not 1 <= fields[key] <= MAX_PREDICTOR:
                    raise ValueError(f"kernel tuning {item!r}: expected an order from 1 to {MAX_PREDICTOR}")
        return cls(**fields)

    def for_device(self, device_is_cuda: bool) -> "Tuning":
        """This tuning with the fields it left None taken from DEVICE_DEFAULTS for a CUDA
        device or the CPU (where streams are always 1)."""
        defaults = DEVICE_DEFAULTS["cuda" if device_is_cuda else "cpu"]
        chosen = {key: value if getattr(self, key) is None else getattr(self, key) for key, value in defaults.items()}
        if not device_is_cuda:
            chosen["streams"] = 1
        return replace(self, **chosen)

    def kernel(self) -> "Tuning":
        """This tuning without its launch plan: what the kernel's build depends on."""
        return replace(self, slices=None, streams=None)

    def kernel_options(self, real) -> dict:
        module_options = {"block_dim": self.block_dim}
        # float32 keeps Warp's flags: with contraction its test designs (tests/
        # test_precision.py) took other rounding paths and 3 of 12 met stalled contact
        # onsets that ran out of iterations; float64 is unaffected
        flags = self.cpu_flags if self.cpu_flags is not None else (CPU_FLAGS if real == wp.float64 else "")
        if flags:
            module_options["cpu_compiler_flags"] = flags
        options = dict(module_options=module_options, grid_stride=False)
        if self.max_registers is not None:
            options["cuda_max_registers"] = self.max_registers  # Warp allows no launch bounds with it
        elif self.min_blocks is not None:
            options["launch_bounds"] = (self.block_dim, self.min_blocks)
        else:
            options["launch_bounds"] = self.block_dim
        if self.smem_spilling:
            options["enable_cuda_smem_spilling"] = True
        return options


def design_table_type(real, layout: str):
    """The Warp array type of the kernel's ``designs`` argument for a Tuning.designs layout:
    [n] Design structs, or a flat table of reals (passed, unread, for "registers")."""
    if layout == "struct":
        return wp.array(dtype=eom.build(real).Design)
    return wp.array(dtype=real)


def design_table_size(layout: str, n: int) -> int:
    """Entries of the ``designs`` table for n designs."""
    if layout == "tiles":
        return eom.N_DESIGN * TILE * -(-n // TILE)
    return eom.N_DESIGN * n if layout == "columns" else 1


def integrator_kernel(real, with_absorber: bool, record: bool, tuning: Tuning):
    """The batch kernel for one precision, model (2-DOF or 3-DOF), history option and
    :class:`Tuning`, resolved for its device (Tuning.for_device); one kernel serves all
    launch plans of a tuning.

    One launch integrates slice ``part`` of ``parts`` of engine cycle k (the steps
    from cycle_start[op, k] + part L // parts on, L the cycle's length) of the designs
    first to first + dim - 1, and, at the cycle's last slice, folds that cycle's metrics
    into ``stats`` when ``evaluate`` is 1 (0 for a warm-up cycle). The state and the
    cycle so far cross from one launch to the next in ``carry``; slice 0 of k = 0 starts
    from ``initial``. Keeping the cycle's close
    out of the time loop keeps its stores (and their addresses) out of the loop's registers.

    Inputs: params [n, len(PARAMS)] (real), op_of [n] (int32: row of the drive tables),
    initial [n, 6] (real: q then q_dot at t = 0, zero for MODEL.md's start), drive
    [n_ops, n_steps_max + 1] of (ydd + g [m/s^2], tan_phi, F_G [N]), cycle_start
    [n_ops, K + 1] (int32), k, evaluate, part, parts, first, dt [s], tol, atol [m/s^2],
    max_iter.
    In-out: carry [n] (carry_struct), stats [n, N_STATS] (float64, pre-filled by the
    host), flags [n] (int32; a flagged design is skipped), bracket [n, 2] (vec3 scratch
    for stalled corrector steps), designs (design_table_type: the constants, for a
    Tuning.designs that reads them from memory). Output: history [n, n_records,
    N_HISTORY] (float64; written only when ``record``) every ``stride`` steps. Last,
    poly: eom's sincos_poly() (constants that the GPU reads from its constant memory).
    """
    if tuning.accept is None:
        raise ValueError("integrator_kernel needs a tuning resolved for its device: Tuning.for_device")
    return _integrator_kernel(real, with_absorber, record, tuning.kernel())


@functools.cache
def _integrator_kernel(real, with_absorber: bool, record: bool, tuning: Tuning):
    E = eom.build(real)
    M = metrics.build(real)
    Carry = carry_struct(real)
    vec3 = E.vec3
    order = tuning.predictor_order()
    weights = predictor_weights(order)
    History = history_type(real, order)
    absorber = 1 if with_absorber else 0
    layout = tuning.designs
    DesignTable = design_table_type(real, layout)
    accelerations = E.accelerations_3dof if with_absorber else E.accelerations_2dof

    @wp.func
    def write_history(
        history: wp.array3d(dtype=f64),
        i: int,
        rec: int,
        q: vec3,
        v: vec3,
        acc: vec3,
        W_t: real,
        W_b: real,
        iterations: int,
    ):
        for j in range(3):
            history[i, rec, wp.static(H["e_t"]) + j] = f64(q[j])
            history[i, rec, wp.static(H["e_t_d"]) + j] = f64(v[j])
            history[i, rec, wp.static(H["e_t_dd"]) + j] = f64(acc[j])
        zero = f64(0.0)
        history[i, rec, wp.static(H["W_tT"])] = wp.where(q[0] > real(0.0), f64(W_t), zero)
        history[i, rec, wp.static(H["W_tA"])] = wp.where(q[0] > real(0.0), zero, f64(W_t))
        history[i, rec, wp.static(H["W_bT"])] = wp.where(q[1] > real(0.0), f64(W_b), zero)
        history[i, rec, wp.static(H["W_bA"])] = wp.where(q[1] > real(0.0), zero, f64(W_b))
        history[i, rec, wp.static(H["iterations"])] = f64(iterations)

    @wp.func
    def design_slot(i: int, designs: DesignTable):
        """Where design i's constants start in a flat designs table, and their spacing."""
        if wp.static(layout == "tiles"):
            return (i // wp.static(TILE)) * wp.static(TILE * eom.N_DESIGN) + i % wp.static(TILE), wp.static(TILE)
        return i, designs.shape[0] // wp.static(eom.N_DESIGN)

    @wp.func
    def bisect(guess: real, new: real, lo: real, hi: real):
        """One bracketing step on a component whose iteration stalls: the residual's
        sign says on which side of the guess the fixed point lies. Returns (next guess,
        lo, hi); halves the step while the bracket is still open."""
        if new > guess:
            lo = wp.max(lo, guess)
        else:
            hi = wp.min(hi, guess)
        nxt = guess + real(0.5) * (new - guess)
        if lo > real(-1.0e29) and hi < real(1.0e29):
            nxt = real(0.5) * (lo + hi)
        return nxt, lo, hi

    @wp.func
    def extrapolate(a: vec3, previous: History):
        """The predictor of a_(n+1) from a = a_n and the previous accelerations."""
        guess = real(wp.static(weights[0])) * a
        for j in range(wp.static(order)):
            guess = guess + real(wp.static(weights[j + 1])) * previous[j]
        return guess

    @wp.func
    def shifted(a: vec3, previous: History):
        """The previous accelerations one step on: a = a_n becomes the first row."""
        out = History()
        out[0] = a
        for j in range(wp.static(order - 1)):
            out[j + 1] = previous[j]
        return out

    RUNNING, DONE, DIVERGED = 0, 1, 2

    @wp.struct
    class Lane:
        """One design on its way through a cycle: its state, the corrector's iterate and
        counters, and the cycle's metrics so far."""

        q: vec3  # at the last accepted step n [m, m, rad]
        v: vec3  # [m/s, m/s, rad/s]
        acc: vec3  # [m/s^2, m/s^2, rad/s^2]
        previous: History  # the accelerations at steps n - 1, ..., n - order
        guess: vec3  # the corrector's iterate for step n + 1
        n: int
        n_end: int
        iterations: int  # force evaluations of step n + 1 so far
        evals: int
        maxiter_steps: int
        bracketed: int
        state: int  # RUNNING, DONE or DIVERGED
        walls: M.Walls
        cycle: M.Cycle

    @wp.func
    def start(
        i: int,
        d: E.Design,
        op: int,
        params: wp.array2d(dtype=real),
        initial: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        cycle_start: wp.array2d(dtype=wp.int32),
        k: int,
        part: int,
        parts: int,
        dt: real,
        carry: wp.array(dtype=Carry),
        history: wp.array3d(dtype=f64),
        poly: E.SinCosPoly,
    ) -> Lane:
        """Lane of design i at the first step of slice ``part`` of ``parts`` of cycle k:
        from carry, or from initial at the first slice of k = 0."""
        s = Lane()
        first = int(cycle_start[op, k])
        length = int(cycle_start[op, k + 1]) - first
        s.n = first + (part * length) // parts
        s.n_end = first + ((part + 1) * length) // parts
        c = Carry()
        if k == 0 and part == 0:
            # MODEL.md §5 starts centred, along the axis, at rest (initial = 0 from the host)
            c.q = vec3(initial[i, 0], initial[i, 1], initial[i, 2])
            c.v = vec3(initial[i, 3], initial[i, 4], initial[i, 5])
            acc_0, W_t, W_b, sin_g = accelerations(c.q, c.v, drive[op, s.n], d, poly)
            c.acc = acc_0
            for j in range(wp.static(order)):
                c.history[j] = acc_0
            c.walls = M.new_walls()
            c.cycle = M.new_cycle()
            if wp.static(record):
                write_history(history, i, 0, c.q, c.v, c.acc, W_t, W_b, 0)
        else:
            c = carry[i]
            # the loads at the launch's first step, for its metrics (the same evaluation
            # as the previous launch's accepted one)
            unused, W_t, W_b, sin_g = accelerations(c.q, c.v, drive[op, s.n], d, poly)
            if part == 0:
                c.cycle = M.new_cycle()
        s.q = c.q
        s.v = c.v
        s.acc = c.acc
        for j in range(wp.static(order)):
            s.previous[j] = c.history[j]
        # the launch's first state is the previous launch's last, which no launch has
        # folded into a cycle yet
        cycle, walls = M.accumulate(
            c.cycle,
            c.walls,
            params,
            i,
            s.q[0],
            s.q[1],
            s.q[2],
            s.v[0],
            s.v[1],
            s.acc[0],
            s.acc[1],
            W_t,
            W_b,
            sin_g,
            d.clearance,
            d.inv_L,
            d.a,
            d.L_t,
            d.C_p,
            dt,
            absorber,
        )
        s.cycle = cycle
        s.walls = walls
        s.guess = extrapolate(s.acc, s.previous)
        s.iterations = 0
        s.evals = 0
        s.maxiter_steps = 0
        s.bracketed = 0
        s.state = RUNNING
        if s.n >= s.n_end:
            s.state = DONE
        return s

    @wp.func
    def is_healthy(q: vec3, v: vec3, acc: vec3, clearance: real) -> bool:
        """Whether a state is finite with both skirt ends within DIVERGENCE_FACTOR
        clearances [m]: a NaN fails every comparison, and one non-finite term makes the
        sum so."""
        bound = real(DIVERGENCE_FACTOR) * clearance
        return (
            wp.abs(q[0]) < bound
            and wp.abs(q[1]) < bound
            and wp.isfinite(q[2] + v[0] + v[1] + v[2] + acc[0] + acc[1] + acc[2])
        )

    @wp.func(inline=True)
    def take_step(
        lane: Lane,
        i: int,
        d: E.Design,
        params: wp.array2d(dtype=real),
        dt: real,
        max_iter: int,
        converged: int,
        q1: vec3,
        v1: vec3,
        W_t: real,
        W_b: real,
        sin_g: real,
        history: wp.array3d(dtype=f64),
        stride: int,
    ) -> Lane:
        """The acceptance of Tuning.accept = "select": the lane's next state is chosen by
        selects from the pass's candidate (q1, v1, the iterate in lane.guess), whether the
        step is taken or not, so that a warp whose lanes accept at different passes runs
        one straight path (no divergent accept branch, no register shuffles on two paths).
        What is computed is the "branch" path's, bit for bit where the compiler fuses the
        same multiply-adds in both."""
        s = lane
        take = converged != 0 or s.iterations >= max_iter
        guess = s.guess
        healthy = is_healthy(q1, v1, guess, d.clearance)
        n1 = s.n + 1
        if wp.static(record):
            if take and n1 % stride == 0:
                write_history(history, i, n1 // stride, q1, v1, guess, W_t, W_b, s.iterations)
        live = take and healthy and n1 < s.n_end
        cycle, walls = M.accumulate(
            s.cycle,
            s.walls,
            params,
            i,
            q1[0],
            q1[1],
            q1[2],
            v1[0],
            v1[1],
            guess[0],
            guess[1],
            W_t,
            W_b,
            sin_g,
            d.clearance,
            d.inv_L,
            d.a,
            d.L_t,
            d.C_p,
            dt,
            absorber,
        )
        s.cycle = wp.where(live, cycle, s.cycle)
        s.walls = wp.where(live, walls, s.walls)
        previous = shifted(s.acc, s.previous)
        predicted = extrapolate(guess, previous)
        s.previous = wp.where(take, previous, s.previous)
        s.acc = wp.where(take, guess, s.acc)
        s.q = wp.where(take, q1, s.q)
        s.v = wp.where(take, v1, s.v)
        s.guess = wp.where(live, predicted, guess)
        s.n = wp.where(take, n1, s.n)
        s.evals = s.evals + wp.where(take, s.iterations, 0)
        s.maxiter_steps = s.maxiter_steps + wp.where(take and converged == 0, 1, 0)
        s.bracketed = s.bracketed + wp.where(take and s.iterations > BRACKET_AFTER, 1, 0)
        s.iterations = wp.where(take, 0, s.iterations)
        s.state = wp.where(take and not healthy, DIVERGED, wp.where(take and n1 >= s.n_end, DONE, RUNNING))
        return s

    @wp.func(inline=True)
    def advance(
        lane: Lane,
        i: int,
        designs: DesignTable,
        d_kept: E.Design,
        op: int,
        params: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        dt: real,
        tol: real,
        atol: real,
        max_iter: int,
        bracket: wp.array2d(dtype=vec3),
        history: wp.array3d(dtype=f64),
        stride: int,
        poly: E.SinCosPoly,
    ) -> Lane:
        """One force evaluation of the lane's next step, and the step's acceptance when
        the corrector has converged (or given up)."""
        s = lane
        # the design's constants (Tuning.designs): kept in registers through the loop,
        # the default, or read from memory at every pass (L1 hits)
        if wp.static(layout == "struct"):
            d = designs[i]
        elif wp.static(layout == "registers"):
            d = d_kept
        else:
            base, step = design_slot(i, designs)
            d = E.read_design(designs, base, step)
        h = dt
        h_half = real(0.5) * h
        h2_quarter = real(0.25) * h * h
        huge = real(1.0e30)  # open bracket; fits float32 too
        guess = s.guess
        q1 = s.q + h * s.v + h2_quarter * (s.acc + guess)
        v1 = s.v + h_half * (s.acc + guess)
        new, W_t, W_b, sin_g = accelerations(q1, v1, drive[op, s.n + 1], d, poly)
        s.iterations = s.iterations + 1
        change = new - guess
        converged = 0
        if (
            wp.abs(change[0]) <= tol * wp.abs(new[0]) + atol
            and wp.abs(change[1]) <= tol * wp.abs(new[1]) + atol
            and wp.abs(change[2]) <= tol * wp.abs(new[2]) + atol
        ):
            converged = 1
            guess = new
        elif s.iterations >= BRACKET_AFTER:
            # at a contact onset c_H ~ delta^(1/4) has an unbounded slope and the
            # iterates can flip between touching and free forever; the map is
            # monotone there, so bracket each component's fixed point and bisect.
            # The bracket lives in memory: it is rare, and registers are not.
            lo = vec3(-huge, -huge, -huge)
            hi = vec3(huge, huge, huge)
            if s.iterations > BRACKET_AFTER:
                lo = bracket[i, 0]
                hi = bracket[i, 1]
            g0, lo0, hi0 = bisect(guess[0], new[0], lo[0], hi[0])
            g1, lo1, hi1 = bisect(guess[1], new[1], lo[1], hi[1])
            g2, lo2, hi2 = bisect(guess[2], new[2], lo[2], hi[2])
            guess = vec3(g0, g1, g2)
            bracket[i, 0] = vec3(lo0, lo1, lo2)
            bracket[i, 1] = vec3(hi0, hi1, hi2)
            # a component whose bracket is narrower than the tolerance has its fixed
            # point located as closely as the test above asks; where the rounded map
            # jumps across such a bracket (float32 at a contact onset) no iterate can
            # pass that test, so the step is accepted at the bracket's midpoint
            if (
                (hi0 - lo0 <= tol * wp.abs(g0) + atol or wp.abs(change[0]) <= tol * wp.abs(new[0]) + atol)
                and (hi1 - lo1 <= tol * wp.abs(g1) + atol or wp.abs(change[1]) <= tol * wp.abs(new[1]) + atol)
                and (hi2 - lo2 <= tol * wp.abs(g2) + atol or wp.abs(change[2]) <= tol * wp.abs(new[2]) + atol)
            ):
                converged = 1
        else:
            guess = new
        s.guess = guess
        if wp.static(tuning.accept == "select"):
            return take_step(s, i, d, params, dt, max_iter, converged, q1, v1, W_t, W_b, sin_g, history, stride)
        if converged == 0 and s.iterations < max_iter:
            return s

        # the step is accepted
        s.q = q1
        s.v = v1
        s.previous = shifted(s.acc, s.previous)
        s.acc = guess
        s.n = s.n + 1
        s.evals = s.evals + s.iterations
        if converged == 0:
            s.maxiter_steps = s.maxiter_steps + 1
        if s.iterations > BRACKET_AFTER:
            s.bracketed = s.bracketed + 1
        if wp.static(record):
            if s.n % stride == 0:
                write_history(history, i, s.n // stride, s.q, s.v, s.acc, W_t, W_b, s.iterations)
        s.iterations = 0

        q = s.q
        v = s.v
        acc = s.acc
        if not is_healthy(q, v, acc, d.clearance):
            s.state = DIVERGED
        elif s.n < s.n_end:
            cycle, walls = M.accumulate(
                s.cycle,
                s.walls,
                params,
                i,
                q[0],
                q[1],
                q[2],
                v[0],
                v[1],
                acc[0],
                acc[1],
                W_t,
                W_b,
                sin_g,
                d.clearance,
                d.inv_L,
                d.a,
                d.L_t,
                d.C_p,
                dt,
                absorber,
            )
            s.cycle = cycle
            s.walls = walls
            s.guess = extrapolate(s.acc, s.previous)
        else:
            s.state = DONE  # the cycle's last state is the next cycle's first
        return s

    @wp.func
    def finish(
        lane: Lane,
        i: int,
        evaluate: int,
        closes: int,
        params: wp.array2d(dtype=real),
        carry: wp.array(dtype=Carry),
        stats: wp.array2d(dtype=f64),
        flags: wp.array(dtype=wp.int32),
    ):
        """Fold a lane's counters into stats, and its cycle too when this launch ``closes``
        the cycle (its last slice); carry the state and the cycle so far on."""
        s = lane
        stats[i, wp.static(S_EVALS)] = stats[i, wp.static(S_EVALS)] + f64(s.evals)
        stats[i, wp.static(S_MAXITER_STEPS)] = stats[i, wp.static(S_MAXITER_STEPS)] + f64(s.maxiter_steps)
        stats[i, wp.static(S_STEPS)] = f64(s.n)
        stats[i, wp.static(S_BRACKETED)] = stats[i, wp.static(S_BRACKETED)] + f64(s.bracketed)
        if s.state == DIVERGED:
            flags[i] = wp.int32(FLAG_DIVERGED)
        else:
            if evaluate != 0 and closes != 0:
                M.close_cycle(stats, params, i, s.cycle)
            c = Carry()
            c.q = s.q
            c.v = s.v
            c.acc = s.acc
            for j in range(wp.static(order)):
                c.history[j] = s.previous[j]
            c.walls = s.walls
            c.cycle = s.cycle
            carry[i] = c

    @wp.kernel(module="unique", enable_backward=False, **tuning.kernel_options(real))
    def integrate(
        params: wp.array2d(dtype=real),
        op_of: wp.array(dtype=wp.int32),
        initial: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        cycle_start: wp.array2d(dtype=wp.int32),
        k: int,
        evaluate: int,
        part: int,
        parts: int,
        first: int,
        dt: real,
        tol: real,
        atol: real,
        max_iter: int,
        carry: wp.array(dtype=Carry),
        stats: wp.array2d(dtype=f64),
        flags: wp.array(dtype=wp.int32),
        bracket: wp.array2d(dtype=vec3),
        designs: DesignTable,
        history: wp.array3d(dtype=f64),
        stride: int,
        poly: E.SinCosPoly,
    ):
        i = first + wp.tid()
        if flags[i] != 0:
            return
        d = E.load_design(params, i, absorber)
        if wp.static(layout == "struct"):
            designs[i] = d
        elif wp.static(layout != "registers"):
            base, step = design_slot(i, designs)
            E.store_design(designs, base, step, d)
        op = int(op_of[i])
        s = start(i, d, op, params, initial, drive, cycle_start, k, part, parts, dt, carry, history, poly)
        # One force evaluation per pass of this loop. A lane whose step has converged
        # starts its next step on the next pass, so the lanes of a warp (designs that
        # need different numbers of corrector iterations) never wait for one another:
        # the warp pays the mean iteration count, not the maximum.
        while s.state == RUNNING:
            s = advance(s, i, designs, d, op, params, drive, dt, tol, atol, max_iter, bracket, history, stride, poly)
        finish(s, i, evaluate, int(part == parts - 1), params, carry, stats, flags)

    return integrate
