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
exceeds DIVERGENCE_FACTOR clearances (step_acceptance.health_test).

The kernel (``integrate``, below) reads as the steps of one launch for one design, each
a Warp function of its own module, built for the kernel's precision, model, record
option, acceptance (Tuning.accept) and predictor order, and testable on its own
(tests/test_kernel_pieces.py):

- kernels/lane.py: the Lane, a design's state on its way through a launch (registers),
  and the Carry, what crosses from one launch to the next (memory);
- kernels/lane_start.py, ``start_lane``: the lane from the carry, or from ``initial`` at
  the first slice of the design's cycle 0;
- kernels/corrector_pass.py, ``corrector_pass``: one pass of the time loop, the Newmark
  candidate, one force evaluation and one corrector iteration;
- kernels/step_acceptance.py, ``accept_step``: the converged step taken, or a diverged
  state stopping the lane;
- kernels/launch_close.py, ``close_launch``: after the loop, the counters, the cycle's
  metrics at its last slice and the carry;
- what a state leaves on its way: metrics.fold_step (the cycle's metrics) and
  kernels/history_record.py's ``write_history`` (a kernel built with ``record``).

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

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.corrector import predictor_weights
from pistonnes.kernels.corrector_pass import build as build_corrector_pass
from pistonnes.kernels.eom import build as build_eom
from pistonnes.kernels.lane import RUNNING, carry_struct
from pistonnes.kernels.lane_start import build as build_start_lane
from pistonnes.kernels.launch_close import build as build_close_launch
from pistonnes.kernels.tuning import Tuning
from pistonnes.model.layout import Model

__all__ = ["carry_struct", "integrator_kernel"]

f32 = wp.float32
f64 = wp.float64


def integrator_kernel(real, model: Model, record: bool, tuning: Tuning, predictor: int):
    """The batch kernel for one precision, model (layout.Model: BASELINE, ONE_PENDULUM,
    pendulums(n)), history option,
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
    return _integrator_kernel(real, model, bool(record), tuning.kernel(), int(predictor))


@built_once
def _integrator_kernel(real, model: Model, record: bool, tuning: Tuning, predictor: int):
    eom = build_eom(real, model)
    Carry = carry_struct(real, model)
    start_lane = build_start_lane(real, model, record, predictor)
    corrector_pass = build_corrector_pass(real, model, record, tuning.accept, predictor)
    close_launch = build_close_launch(real, model, predictor)
    Vec = eom.state  # q, q_dot or q_dd: (e_t, e_b, then the absorbers')
    vec3 = eom.vec3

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
        poly: eom.SinCosPoly,
    ):
        t = wp.tid()
        if t >= running[queue]:  # beyond the queue's designs still running (kernels/active_list.py)
            return
        i = int(active[first + t])
        if flags[i] != 0:
            return
        d = eom.load_design(params, i)
        op = int(op_of[i])
        own = k - int(begin[i])  # the design's own cycle
        s = start_lane(i, d, op, params, initial, drive, cycle_start, own, part, parts, dt, carry, history, poly)
        # One force evaluation per pass of this loop. A lane whose step has converged
        # starts its next step on the next pass, so the lanes of a warp (designs that
        # need different numbers of corrector iterations) never wait for one another:
        # the warp pays the mean iteration count, not the maximum.
        while s.state == RUNNING:
            s = corrector_pass(s, i, d, op, params, drive, dt, tol, atol, max_iter, bracket, history, stride, poly)
        close_launch(s, i, own, int(part == parts - 1), carry, stats, flags, series)

    return integrate
