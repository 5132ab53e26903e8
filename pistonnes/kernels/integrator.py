"""The time loop: one thread per design, Newmark average acceleration with a
fixed-point corrector, metrics accumulated as it goes (MODEL.md §5-6).

Newmark (beta_N = 1/4, gamma_N = 1/2) at a fixed step h:
    q_{n+1} = q_n + h v_n + h^2/4 (a_n + a_{n+1}),  v_{n+1} = v_n + h/2 (a_n + a_{n+1}).
The corrector iterates a^(k+1) = M^-1 f(q_{n+1}(a^(k)), v_{n+1}(a^(k)), t_{n+1}) from a
predictor that extrapolates the last accelerations by a polynomial (quartic by default,
5 a_n - 10 a_{n-1} + 10 a_{n-2} - 5 a_{n-3} + a_{n-4}: predictor_weights, [solver] predictor) until
every component changes by less than tol |a| + atol. At tol 1e-3 the constant predictor
a_n takes about 2.5 iterations a step, the linear one 1.86, the quadratic one 1.73 and
the quartic one 1.37 (docs/convergence.md). The accepted step keeps the state built from
the last iterate and the acceleration evaluated there, so that state, loads and
acceleration of a step are consistent. A step still unconverged after BRACKET_AFTER iterations (a contact onset) is
bracketed and bisected, and accepted once its bracket is narrower than the tolerance
(docs/model.md, "Stalled steps").

One launch integrates one engine cycle, or a slice of one (Tuning.slices), of the
designs still running (an active list of their slots, compacted on the device after
each cycle: kernels/series.py decides which are done, kernels/active_list.py compacts); the state, and the cycle's metrics so
far, cross between launches in a small per-design carry. The predictor and the
corrector's test are in kernels/corrector.py.

A design stops early, flagged diverged, when a state is non-finite or an eccentricity
exceeds DIVERGENCE_FACTOR clearances.

A kernel is built for one model (layout.Model: the 2-DOF baseline, one pendulum, or n
pendulums on the pin): the state vector has model.dofs components and every loop over
them or over the pendulums is unrolled at build time, so that the one-pendulum kernel
is the seed model's, instruction for instruction in its arithmetic (kernels/eom.py,
benchmarks/kernel_resources.py).

What the GPU kernel's shape is for (measured in benchmarks/RESULTS.md): the FP64 pipe of
an H100 or H200 is latency-bound at low occupancy, so registers decide the speed. The loop
carries one Lane struct; the cycle's maxima are float32 and its counts int32; the
corrector's bracket for stalled steps lives in memory; and the cycle's close (its
values into the per-cycle series) runs after the loop, once per launch. The design constants stay in
registers, with launch bounds that leave 168 a thread and let the compiler spill the
rest to shared memory: reading them from memory at each pass was slower on an H200
(1.52e10 system-steps/s from an array of structs, whose loads touch 32 cache lines a
warp, 1.63e10 from columns, 1.65e10 from warp-wide tiles, against 2.04e10 in registers;
benchmarks/RESULTS.md, fourth session: those layouts are in the git history).
"""

import warp as wp

from pistonnes.kernels import corrector, eom, metrics
from pistonnes.kernels.cache import built_once
from pistonnes.kernels.corrector import BRACKET_AFTER, MAX_PREDICTOR, history_type, predictor_weights
from pistonnes.kernels.tuning import Tuning
from pistonnes.model.layout import (
    DIVERGENCE_FACTOR,
    FLAG_DIVERGED,
    S_BRACKETED,
    S_EVALS,
    S_MAXITER_STEPS,
    S_STEPS,
    Model,
    as_model,
)

f32 = wp.float32
f64 = wp.float64


def carry_struct(real, model=True):
    """What a design of ``model`` (layout.Model, or the older with_absorber flag; both
    2-DOF and one-pendulum designs carry the same) carries from one launch to the next:
    the state at the launch's first step (q [m, m, then the absorbers' rad], q_dot, q_dd),
    the previous steps' q_dd for the predictor (rows a_(n-1), a_(n-2), ...: as many as the
    predictor's order uses, up to MAX_PREDICTOR), the walls its skirt ends touch
    (metrics.Walls), and, when a cycle is integrated in several slices (Tuning.slices),
    the cycle's metrics so far (metrics.Cycle)."""
    return _carry_struct(real, as_model(model).shape)


@built_once
def _carry_struct(real, shape: Model):
    Vec = wp.types.vector(shape.dofs, real)
    M = metrics.structs(real, shape)

    @wp.struct
    class Carry:
        q: Vec
        v: Vec
        acc: Vec
        history: history_type(real, MAX_PREDICTOR, shape.dofs)
        walls: M.Walls
        cycle: M.Cycle

    return Carry


def integrator_kernel(real, model, record: bool, tuning: Tuning, predictor: int):
    """The batch kernel for one precision, model (layout.Model, or the older
    with_absorber flag: False the 2-DOF baseline, True the one-pendulum model), history option,
    :class:`Tuning` resolved for its device (Tuning.for_device; one kernel serves all
    launch plans of a tuning) and predictor order (``[solver] predictor``, 1 to
    MAX_PREDICTOR: predictor_weights).

    One launch, the batch's k-th cycle of launches, integrates slice ``part`` of
    ``parts`` of each design's own engine cycle k - begin[i] (the steps from
    cycle_start[op, k - begin[i]] + part L // parts on, L the cycle's length: a design
    that joined the launches late, solver/launch_plan.py, runs its own cycles from its
    own start) of the designs whose slots are active[first] to active[first +
    running[queue] - 1] (a thread beyond returns: the launch's dim may exceed the count),
    and, at the cycle's last slice, writes that cycle's metrics to ``series`` at its own
    cycle. The state and the cycle so far cross from one launch to the next in
    ``carry``; slice 0 of a design's cycle 0 starts from ``initial``. Keeping the cycle's close out of the time loop keeps its stores (and
    their addresses) out of the loop's registers.

    Inputs: params [n, len(model.params)] (real), op_of [n] (int32: row of the drive
    tables), initial [n, 2 model.dofs] (real: q then q_dot at t = 0, zero for MODEL.md's start), drive
    [n_ops, n_steps_max + 1] of (ydd + g [m/s^2], tan_phi, F_G [N]), cycle_start
    [n_ops, K + 1] (int32), active [n] (int32 slots), first, running [queues] (int32), queue,
    begin [n] (int32: the launch cycle of each design's cycle 0), k, part, parts, dt [s],
    tol, atol [m/s^2], max_iter.
    In-out: carry [n] (carry_struct), stats [n, N_STATS] (float64: the counters
    S_EVALS .. S_BRACKETED), flags [n] (int32; a flagged design is skipped), bracket
    [n, 2] (state-vector scratch for stalled corrector steps). Output: series [n, K,
    model.n_series] (float32), history [n, n_records, model.n_history] (float64; written only when
    ``record``) every ``stride`` steps. Last, poly: eom's sincos_poly() (constants that
    the GPU reads from its constant memory). Launch with runner.launch_inputs, which
    takes these by name.
    """
    if tuning.accept is None:
        raise ValueError("integrator_kernel needs a tuning resolved for its device: Tuning.for_device")
    predictor_weights(predictor)  # raises on an order out of range
    return _integrator_kernel(real, as_model(model), bool(record), tuning.kernel(), int(predictor))


@built_once
def _integrator_kernel(real, model: Model, record: bool, tuning: Tuning, predictor: int):
    E = eom.build(real, model)
    M = metrics.build(real, model)
    Carry = carry_struct(real, model)
    vec3 = E.vec3
    Vec = E.state  # q, q_dot or q_dd: (e_t, e_b, then the absorbers')
    dofs = model.dofs
    Sines = E.absorber.vec
    order = predictor
    C = corrector.build(real, order, dofs)
    History = C.History
    extrapolate, shifted = C.extrapolate, C.shifted
    accelerations = E.accelerations
    HISTORY_COLUMNS = tuple(model.history_columns(j) for j in range(dofs))
    H = model.H

    @wp.func
    def write_history(
        history: wp.array3d(dtype=f64),
        i: int,
        rec: int,
        q: Vec,
        v: Vec,
        acc: Vec,
        W_t: real,
        W_b: real,
        iterations: int,
    ):
        for j in range(wp.static(dofs)):
            history[i, rec, wp.static(HISTORY_COLUMNS[j][0])] = f64(q[j])
            history[i, rec, wp.static(HISTORY_COLUMNS[j][1])] = f64(v[j])
            history[i, rec, wp.static(HISTORY_COLUMNS[j][2])] = f64(acc[j])
        zero = f64(0.0)
        history[i, rec, wp.static(H["W_tT"])] = wp.where(q[0] > real(0.0), f64(W_t), zero)
        history[i, rec, wp.static(H["W_tA"])] = wp.where(q[0] > real(0.0), zero, f64(W_t))
        history[i, rec, wp.static(H["W_bT"])] = wp.where(q[1] > real(0.0), f64(W_b), zero)
        history[i, rec, wp.static(H["W_bA"])] = wp.where(q[1] > real(0.0), zero, f64(W_b))
        history[i, rec, wp.static(H["iterations"])] = f64(iterations)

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
        if wp.static(tuning.accept == "select"):
            return wp.abs(q[0]) < bound and wp.abs(q[1]) < bound and wp.isfinite(state_sum(q, v, acc))
        # the same test: |x| < inf is false for +-inf and NaN alike. On the CPU Warp's
        # isfinite is a call into its runtime (native/crt.h), around which the time loop
        # saved every live floating-point register at each step
        return wp.abs(q[0]) < bound and wp.abs(q[1]) < bound and wp.abs(state_sum(q, v, acc)) < real(wp.inf)

    @wp.func
    def fold(
        cycle: M.Cycle,
        walls: M.Walls,
        params: wp.array2d(dtype=real),
        i: int,
        q: Vec,
        v: Vec,
        acc: Vec,
        W_t: real,
        W_b: real,
        sin_g: Sines,
        d: E.Design,
        dt: real,
    ):
        """The state (q [m, m, then rad], v, acc, skirt loads W_t, W_b [N], the absorbers'
        sines) of one step folded into the cycle's metrics; returns (cycle, walls)."""
        return M.accumulate(
            cycle, walls, params, i, q, v[0], v[1], acc[0], acc[1], W_t, W_b, sin_g,
            d.clearance, d.inv_L, d.a, d.C_p, d.absorber, dt,
        )  # fmt: skip

    RUNNING, DONE, DIVERGED = 0, 1, 2

    @wp.struct
    class Lane:
        """One design on its way through a cycle: its state, the corrector's iterate and
        counters, and the cycle's metrics so far."""

        q: Vec  # at the last accepted step n [m, m, then rad]
        v: Vec  # [m/s, m/s, then rad/s]
        acc: Vec  # [m/s^2, m/s^2, then rad/s^2]
        previous: History  # the accelerations at steps n - 1, ..., n - order
        guess: Vec  # the corrector's iterate for step n + 1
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
            q0 = Vec()
            v0 = Vec()
            for j in range(wp.static(dofs)):
                q0[j] = initial[i, j]
                v0[j] = initial[i, wp.static(dofs) + j]
            c.q = q0
            c.v = v0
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
        cycle, walls = fold(c.cycle, c.walls, params, i, s.q, s.v, s.acc, W_t, W_b, sin_g, d, dt)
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

    @wp.func(inline=True)
    def accepted(
        lane: Lane,
        i: int,
        d: E.Design,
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
        corrector's iterate (lane.guess) and the candidate state q1, v1 built from it:
        the state moves on, the counters count the step, the cycle's metrics take the
        new state while the lane runs on (not once it diverged or reached its slice's
        end) and the predictor starts the next step; where not, the lane as it is. Both
        acceptances (Tuning.accept) use it: "branch" calls it where the step is taken
        (take True) and folds the metrics in under an if, "select" at every pass and
        keeps them by selects, so both compute the same values (bit for bit on the CPU
        because its float64 build does no SLP vectorization: tuning.CPU_FLAGS). Each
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
        if wp.static(tuning.accept == "select"):
            cycle, walls = fold(s.cycle, s.walls, params, i, q1, v1, acc, W_t, W_b, sin_g, d, dt)
            s.cycle = wp.where(live, cycle, s.cycle)
            s.walls = wp.where(live, walls, s.walls)
        else:
            # "branch" comes here where the step is taken (take is True): the metrics
            # under an if spare the CPU's time loop the selects of the two structs and
            # the registers holding both their versions (benchmarks/RESULTS.md)
            if live:
                cycle, walls = fold(s.cycle, s.walls, params, i, q1, v1, acc, W_t, W_b, sin_g, d, dt)
                s.cycle = cycle
                s.walls = walls
        previous = shifted(s.acc, s.previous)
        s.guess = wp.where(live, extrapolate(acc, previous), acc)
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

    @wp.func(inline=True)
    def advance(
        lane: Lane,
        i: int,
        d: E.Design,
        op: int,
        params: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        dt: real,
        tol: real,
        atol: real,
        max_iter: int,
        bracket: wp.array2d(dtype=Vec),
        history: wp.array3d(dtype=f64),
        stride: int,
        poly: E.SinCosPoly,
    ) -> Lane:
        """One force evaluation of the lane's next step, and the step's acceptance when
        the corrector has converged (or given up)."""
        s = lane
        h = dt
        h_half = real(0.5) * h
        h2_quarter = real(0.25) * h * h
        guess = s.guess
        q1 = s.q + h * s.v + h2_quarter * (s.acc + guess)
        v1 = s.v + h_half * (s.acc + guess)
        new, W_t, W_b, sin_g = accelerations(q1, v1, drive[op, s.n + 1], d, poly)
        s.iterations = s.iterations + 1
        guess, converged = C.correct(guess, new, s.iterations, i, bracket, tol, atol)
        s.guess = guess
        take = converged != 0 or s.iterations >= max_iter
        if wp.static(tuning.accept == "select"):
            # one straight path for the warp: the taken step is computed at every pass
            # and kept by selects where it is taken (no divergent accept branch)
            return accepted(s, i, d, params, dt, converged, take, q1, v1, W_t, W_b, sin_g, history, stride)
        if not take:
            return s
        return accepted(s, i, d, params, dt, converged, True, q1, v1, W_t, W_b, sin_g, history, stride)

    @wp.func
    def finish(
        lane: Lane,
        i: int,
        k: int,
        closes: int,
        carry: wp.array(dtype=Carry),
        stats: wp.array2d(dtype=f64),
        flags: wp.array(dtype=wp.int32),
        series: wp.array3d(dtype=f32),
    ):
        """Fold a lane's counters into stats, and write its cycle k into ``series`` when
        this launch ``closes`` the cycle (its last slice); carry the state and the cycle
        so far on."""
        s = lane
        stats[i, wp.static(S_EVALS)] = stats[i, wp.static(S_EVALS)] + f64(s.evals)
        stats[i, wp.static(S_MAXITER_STEPS)] = stats[i, wp.static(S_MAXITER_STEPS)] + f64(s.maxiter_steps)
        stats[i, wp.static(S_STEPS)] = f64(s.n)
        stats[i, wp.static(S_BRACKETED)] = stats[i, wp.static(S_BRACKETED)] + f64(s.bracketed)
        if s.state == DIVERGED:
            flags[i] = wp.int32(FLAG_DIVERGED)
        else:
            if closes != 0:
                M.record_cycle(series, i, k, s.cycle)
            c = Carry()
            c.q = s.q
            c.v = s.v
            c.acc = s.acc
            for j in range(wp.static(order)):
                c.history[j] = s.previous[j]
            c.walls = s.walls
            c.cycle = s.cycle
            carry[i] = c

    @wp.kernel(module="unique", enable_backward=False, **tuning.kernel_options(wp.types.type_repr(real)))
    def integrate(
        params: wp.array2d(dtype=real),
        op_of: wp.array(dtype=wp.int32),
        initial: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        cycle_start: wp.array2d(dtype=wp.int32),
        active: wp.array(dtype=wp.int32),
        first: int,
        running: wp.array(dtype=wp.int32),
        queue: int,
        begin: wp.array(dtype=wp.int32),
        k: int,
        part: int,
        parts: int,
        dt: real,
        tol: real,
        atol: real,
        max_iter: int,
        carry: wp.array(dtype=Carry),
        stats: wp.array2d(dtype=f64),
        flags: wp.array(dtype=wp.int32),
        bracket: wp.array2d(dtype=Vec),
        series: wp.array3d(dtype=f32),
        history: wp.array3d(dtype=f64),
        stride: int,
        poly: E.SinCosPoly,
    ):
        t = wp.tid()
        if t >= running[queue]:  # beyond the queue's designs still running (kernels/active_list.py)
            return
        i = int(active[first + t])
        if flags[i] != 0:
            return
        d = E.load_design(params, i)
        op = int(op_of[i])
        own = k - int(begin[i])  # the design's own cycle
        s = start(i, d, op, params, initial, drive, cycle_start, own, part, parts, dt, carry, history, poly)
        # One force evaluation per pass of this loop. A lane whose step has converged
        # starts its next step on the next pass, so the lanes of a warp (designs that
        # need different numbers of corrector iterations) never wait for one another:
        # the warp pays the mean iteration count, not the maximum.
        while s.state == RUNNING:
            s = advance(s, i, d, op, params, drive, dt, tol, atol, max_iter, bracket, history, stride, poly)
        finish(s, i, own, int(part == parts - 1), carry, stats, flags, series)

    return integrate
